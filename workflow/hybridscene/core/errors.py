"""Errors that stages turn into a one-line message and a non-zero exit."""

from __future__ import annotations

from pathlib import Path


class PipelineError(Exception):
    """A problem with the input or the configuration that the user must fix.

    Its message is one line that names the file (when there is one) and the problem.
    """

    def __init__(self, problem: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path is not None else problem)
