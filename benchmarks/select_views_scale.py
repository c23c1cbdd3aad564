"""select_views' pair scoring at 24, 96 and 200 views: the vectorized view_selection.pair_scores against the
loop over pairs it replaced (tests/test_mvs.py keeps that loop as the reference), seconds and peak memory.

    .venv/bin/python benchmarks/select_views_scale.py [--points 20000] [--views 24 96 200] [--no-loop]

A ring of cameras 4 m around a box of random sparse points (each view sees most of them: the worst case, every
pair co-visible). Prints a Markdown table; needs no pipeline run."""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def ring(n: int):
    from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at

    cams = []
    for k in range(n):
        a = 2 * np.pi * k / n
        R, t = look_at([4 * np.sin(a), 0.2, 4 * np.cos(a)], [0.3 * np.cos(a), 0, 0], up=(0, 1, 0))
        cams.append(Camera(f"v{k:03d}", 320, 240, intrinsics_from_fov(320, 240, 60), R, t))
    return cams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--views", type=int, nargs="+", default=[24, 96, 200])
    ap.add_argument("--no-loop", action="store_true", help="leave out the old loop (slow at 200 views)")
    args = ap.parse_args()
    from hybridscene.geometry.view_selection import SelectParams, pair_scores, visibility
    from test_mvs import _pair_scores_loop

    pts = np.random.default_rng(0).uniform([-2, -1, -2], [2, 1, 2], (args.points, 3))
    p = SelectParams()
    print("| views | points | visible per view | vectorized s | loop s | max relative difference |")
    print("| --- | --- | --- | --- | --- | --- |")
    for n in args.views:
        cams = ring(n)
        vis, _ = visibility(cams, pts)
        t0 = time.perf_counter()
        new = pair_scores(cams, pts, vis, p)
        t_new = time.perf_counter() - t0
        loop, diff = "-", "-"
        if not args.no_loop:
            t0 = time.perf_counter()
            old = _pair_scores_loop(cams, pts, p)
            loop = f"{time.perf_counter() - t0:.2f}"
            diff = f"{np.max(np.abs(new - old) / np.maximum(np.abs(old), 1e-12)):.1e}"
        print(f"| {n} | {len(pts)} | {vis.sum(1).mean():.0f} | {t_new:.2f} | {loop} | {diff} |", flush=True)
    print(f"\npeak RSS of the process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
