"""Atomic file writes and small JSON helpers."""

from __future__ import annotations

import contextlib
import glob
import json
import os
import uuid
from pathlib import Path
from typing import Iterator

import numpy as np


@contextlib.contextmanager
def atomic_path(final: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``final`` (same suffix); rename it to ``final`` on success.

    On an exception the temporary file is removed and ``final`` is left untouched; an ``OSError`` (disk full,
    read-only folder, no permission) becomes a ``PipelineError`` naming ``final``. Temporary files of ``final``
    left by a killed process (kill -9, power loss: nothing removed them) are removed first: one job writes a
    given file at a time.
    """
    from .errors import PipelineError

    final = Path(final)
    tmp = final.with_name(f".{final.stem}.tmp-{uuid.uuid4().hex[:8]}{final.suffix}")
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        for stale in final.parent.glob(glob.escape(f".{final.stem}.tmp-") + "*" + glob.escape(final.suffix)):
            stale.unlink(missing_ok=True)
        yield tmp
        os.replace(tmp, final)
    except OSError as e:
        raise PipelineError(f"cannot write ({e.strerror or e})", final) from None
    finally:
        if tmp.exists():
            tmp.unlink()


def _to_jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        raise ValueError(f"refusing to write non-finite number {obj} to JSON")
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | Path, data) -> None:
    """Write ``data`` (dicts, lists, numpy values) as indented JSON, atomically; NaN/Inf raise."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(_to_jsonable(data), indent=1, allow_nan=False))


def read_yaml(path: str | Path):
    """The YAML document in ``path`` (None when empty); ``PipelineError`` naming the file when it is missing,
    not UTF-8 text or not valid YAML (the parser's message on one line)."""
    import yaml

    from .errors import PipelineError

    path = Path(path)
    try:
        return yaml.safe_load(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise PipelineError("file not found", path) from None
    except UnicodeDecodeError as e:
        raise PipelineError(f"not a UTF-8 text file ({e.reason} at byte {e.start})", path) from None
    except yaml.YAMLError as e:
        raise PipelineError(f"invalid YAML ({' '.join(str(e).split())})", path) from None


def read_json(path: str | Path):
    from .errors import PipelineError

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise PipelineError("file not found", path) from None
    except json.JSONDecodeError as e:
        raise PipelineError(f"invalid JSON ({e})", path) from None
