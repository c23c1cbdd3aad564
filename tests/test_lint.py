"""Static checks of the code base (pyflakes errors, style) with ruff."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from conftest import REPO


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(REPO / ".venv" / "bin" / "ruff")
    if not shutil.which(ruff):
        pytest.skip("ruff is not installed (pip install -e .[test])")
    res = subprocess.run([ruff, "check", "--select", "E,F,W", "workflow", "tests", "benchmarks"], cwd=REPO,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


# The package's imports (layering, no stage scripts or Snakemake, torch / Mitsuba only where used) are
# checked on its syntax trees in test_layering.py.
