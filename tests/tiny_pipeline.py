"""Helpers of the tests that run the tiny toy scene with Snakemake in a temporary folder (test_workflow.py,
test_slurm.py, test_faults.py): the command, the targets, and the comparison of two runs' files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import REPO

SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile")]
SCENE = "results/toy_tiny"
TARGET = f"{SCENE}/report/sfm.json"
TARGETS = [TARGET, f"{SCENE}/report/mvs.json", f"{SCENE}/report/texture.json"]
# Files that differ between identical runs by design: logs and timings.
NOT_COMPARED = ("logs", "benchmarks")
# JSON keys whose values are measured times or machine load, not results.
TIMING_KEYS = ("seconds", "time", "timing", "elapsed", "load", "duration")


def snakemake(workdir: Path, *args: str, check: bool = True, env: dict | None = None,
              timeout: float = 1800) -> subprocess.CompletedProcess:
    res = subprocess.run(SNAKEMAKE + ["--directory", str(workdir), *args], check=False, capture_output=True,
                         text=True, timeout=timeout, env=env)
    if check and res.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}")
    return res


def result_files(workdir: Path, under: str = SCENE) -> list[str]:
    """The files of a run under ``under`` (relative to ``workdir``), without logs and timings, sorted."""
    root = workdir / under
    return sorted(str(p.relative_to(workdir)) for p in root.rglob("*")
                  if p.is_file() and not set(p.relative_to(root).parts[:1]) & set(NOT_COMPARED))


def _drop_timings(obj):
    if isinstance(obj, dict):
        return {k: _drop_timings(v) for k, v in obj.items() if not any(t in k.lower() for t in TIMING_KEYS)}
    if isinstance(obj, list):
        return [_drop_timings(v) for v in obj]
    return obj


def _differing_keys(a, b, path: str = "") -> list[str]:
    """The key paths (``a.b.0.c``) where two parsed JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [p for k in sorted(set(a) | set(b), key=str) for p in
                (_differing_keys(a[k], b[k], f"{path}{k}.") if k in a and k in b else [f"{path}{k} (missing)"])]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [p for i, (u, v) in enumerate(zip(a, b)) for p in _differing_keys(u, v, f"{path}{i}.")]
    return [] if a == b else [path.rstrip(".") or "(root)"]


def file_difference(a: Path, b: Path) -> str | None:
    """None when ``a`` and ``b`` hold the same result: the same bytes; or, for JSON, the same values once the
    timing keys (:data:`TIMING_KEYS`) are dropped; or, for EXR, the same channels and pixel values bit for bit
    (headers may differ). Else what differs, in a few words."""
    if a.read_bytes() == b.read_bytes():
        return None
    if a.suffix == ".json":
        ja, jb = (_drop_timings(json.loads(p.read_text())) for p in (a, b))
        return None if ja == jb else f"JSON values differ: {', '.join(_differing_keys(ja, jb)[:5])}"
    if a.suffix == ".exr":
        from hybridscene.core.image_io import exr_channel_names, read_exr

        ca, cb = exr_channel_names(a), exr_channel_names(b)
        if ca != cb:
            return f"channels {ca} != {cb}"
        xa, xb = read_exr(a, ca), read_exr(b, cb)
        if xa.shape != xb.shape:
            return f"shape {xa.shape} != {xb.shape}"
        if np.array_equal(xa, xb):
            return None
        return f"pixels differ: max |diff| {np.abs(xa - xb).max():.3g}, {np.mean(xa != xb):.2%} of values"
    return f"bytes differ ({a.stat().st_size} and {b.stat().st_size} bytes)"


def compare_runs(ref: Path, other: Path, files: list[str]) -> dict[str, str]:
    """relative path -> difference, for each of ``files`` that differs between the two work folders (missing
    in one of them included)."""
    diffs = {}
    for rel in files:
        a, b = ref / rel, other / rel
        if not (a.is_file() and b.is_file()):
            diffs[rel] = f"missing in {'the reference' if not a.is_file() else 'the other run'}"
            continue
        why = file_difference(a, b)
        if why:
            diffs[rel] = why
    return diffs
