"""Would a free-space test across all views find the metal sphere's wrong depth? (issue 7, part 3)

A depth map's pixel claims that its ray is empty up to the surface it found. Another view's point that lies on
that ray clearly in front of the surface (nearer to the camera by more than ``tolerance`` of the depth, and in
front of all the pixel's 3 x 3 neighbours, so that a point just across a depth edge does not count) contradicts
it: one of the two depths is wrong. The consistency filter only compares neighbouring views, which see a convex
mirror's virtual image alike; this test takes every other view, so the rim of the metal sphere seen from the
side (near the true surface) should contradict the too-deep interior seen from the front.

For every ``--stride``-th view of the scene's filtered depth maps (``mvs/depth``), the other views' filtered points
are splatted into it (nearest pixel, nearest point) and a pixel is flagged where at least ``min_views`` views
contradict it. Per material class of the true surface (``hybridscene.core.material_classes``): the share of the
valid pixels flagged, the share of the flagged pixels that were right (within 1% of the true depth) and the share
within 1% before and after dropping the flagged pixels. Reads ``results/<scene>/mvs/{cameras.json,depth/}`` and
``capture/gt/mesh.ply`` (``snakemake results/<scene>/report/mvs.json``); writes
``results/<scene>/report/benchmark_free_space.{json,md}``. About 15 s for the toy scene on 2 cores.

    .venv/bin/python benchmarks/mvs_free_space.py [--scene toy] [--stride 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from capture_sfm import write_table  # noqa: E402
from hybridscene.core.cameras import load_cameras  # noqa: E402
from hybridscene.core.image_io import read_depth  # noqa: E402
from hybridscene.core.material_classes import MATERIAL_CLASSES  # noqa: E402
from hybridscene.core.mesh_io import read_ply  # noqa: E402
from hybridscene.core.pixels import pixel_grid  # noqa: E402
from hybridscene.eval.geometry_metrics import face_classes, gt_depth_for_camera  # noqa: E402
from hybridscene.render.scene import mesh_scene  # noqa: E402

TOLERANCES = (0.01, 0.015, 0.03)  # relative depth
MIN_VIEWS = (1, 2, 3)


def contradictions(cam, depth, valid, points: list[np.ndarray], tolerances) -> np.ndarray:
    """(T, H, W) int32: per tolerance of ``tolerances`` (T,) and valid pixel of ``cam`` (``depth`` (H, W) z in m,
    ``valid`` (H, W) bool) the number of the (N_j, 3) world point sets ``points`` with a point on the pixel (nearest
    pixel) nearer to the camera than (1 - tolerance) x the smallest valid depth of the pixel's 3 x 3 neighbourhood
    (none where a neighbour is invalid). Each point set is projected and splatted once for all tolerances."""
    from scipy import ndimage

    h, w = depth.shape
    nearest = ndimage.minimum_filter(np.where(valid, depth, 0.0), size=3)  # 0 where a neighbour is invalid
    usable = (valid & (nearest > 0)).ravel()
    factors = (1.0 - np.asarray(tolerances, np.float64)).astype(nearest.dtype)[:, None]  # in the depth's precision
    limits = np.where(usable, nearest.ravel() * factors, 0.0)  # (T, N)
    count = np.zeros((len(limits), h * w), np.int32)
    for pts in points:
        xy, z = cam.project(pts)
        x, y = np.floor(xy[:, 0]), np.floor(xy[:, 1])
        ok = (z > 1e-6) & (x >= 0) & (y >= 0) & (x < w) & (y < h)
        splat = np.full(h * w, np.inf)
        np.minimum.at(splat, (y[ok] * w + x[ok]).astype(np.int64), z[ok])
        count += splat < limits
    return count.reshape(len(limits), h, w)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="toy")
    ap.add_argument("--stride", type=int, default=3, help="every stride-th view is tested (all views contradict)")
    args = ap.parse_args(argv)
    root = REPO / "results" / args.scene
    cams = load_cameras(root / "mvs" / "cameras.json")
    gt = read_ply(root / "capture" / "gt" / "mesh.ply")
    classes = face_classes(gt)
    if classes is None:
        raise SystemExit(f"{root / 'capture/gt/mesh.ply'} has no material_class face property")
    scene = mesh_scene(gt, "gt")
    maps = {c.name: read_depth(root / "mvs" / "depth" / f"{c.name}.exr", c) for c in cams}
    points = {c.name: c.unproject(pixel_grid(c.width, c.height)[maps[c.name].valid.ravel()],
                                  maps[c.name].z[maps[c.name].valid].astype(np.float64)) for c in cams}
    # per (tolerance, min_views, class): valid, right, flagged, flagged and right
    sums = np.zeros((len(TOLERANCES), len(MIN_VIEWS), len(MATERIAL_CLASSES), 4))
    t0 = time.perf_counter()
    tested = cams[::max(1, args.stride)]
    for cam in tested:
        m = maps[cam.name]
        true_z, _, tri = gt_depth_for_camera(scene, cam, with_triangle=True)
        cls = np.where(tri >= 0, classes[np.maximum(tri, 0)], -1)
        right = m.valid & (np.abs(m.z - true_z) <= 0.01 * true_z)
        others = [points[c.name] for c in cams if c.name != cam.name]
        for i, count in enumerate(contradictions(cam, m.z, m.valid, others, TOLERANCES)):
            for j, k in enumerate(MIN_VIEWS):
                flagged = m.valid & (count >= k)
                for c in range(len(MATERIAL_CLASSES)):
                    q = m.valid & (cls == c)
                    sums[i, j, c] += [q.sum(), (q & right).sum(), (q & flagged).sum(), (q & flagged & right).sum()]
    seconds = time.perf_counter() - t0
    rows = []
    for i, tol in enumerate(TOLERANCES):
        for j, k in enumerate(MIN_VIEWS):
            for c, name in enumerate(MATERIAL_CLASSES):
                n, good, flag, flag_good = sums[i, j, c]
                if n == 0:
                    continue
                rows.append({"tolerance": tol, "min_views": k, "class": name, "valid_pixels": int(n),
                             "flagged": flag / n, "right_among_flagged": flag_good / max(flag, 1),
                             "within_1pct_before": good / n,
                             "within_1pct_after": (good - flag_good) / max(n - flag, 1)})
    report = root / "report"
    report.mkdir(parents=True, exist_ok=True)
    meta = {"scene": args.scene, "views_tested": [c.name for c in tested], "views": len(cams),
            "seconds": round(seconds, 1)}
    (report / "benchmark_free_space.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    write_table(report / "benchmark_free_space.md", rows, list(rows[0]),
                f"Free-space contradictions of the filtered depth maps ({len(tested)} of {len(cams)} views tested "
                f"against all others, {seconds:.0f} s)")
    print((report / "benchmark_free_space.md").read_text())


if __name__ == "__main__":
    main()
