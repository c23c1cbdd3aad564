"""The reprojected statistics' seconds per 640x480 view on a synthetic room that needs no files and no Mitsuba:
the issue 9 goal (<= 0.15 s per 640x480 view) measured where only torch and NumPy are, e.g. a GPU machine.

The room is ray cast analytically (NumPy): the inside of a box (4 x 2.6 x 5 m) with spheres on the floor, its
colour a smooth procedural texture of the world position (linear RGB in [0.05, 0.6]); ``--views`` cameras of
``--width`` x ``--height`` (focal length 0.8 x the width) on an ellipse at varying heights, each looking at a
point near the room's centre. Then for ``--refs`` reference views
:func:`hybridscene.appearance.view_statistics.reproject_statistics` runs with every other view as a candidate
(what ``candidate_views`` gives when all may see the view: the toy's 41), default settings (12 selected views),
on each device asked for (``--devices``: ``cuda`` where torch sees a GPU, ``cpu``), best of ``--repeats`` timed
calls after one warm-up; the time includes moving the inputs to the device and the results back. The
statistics of the first two devices are compared (largest absolute difference of the medians, share of the values
differing by more than 1e-4). Then the shipped ``ours`` networks (``resources/models/materials_ours.pt``) predict
each reference view from its image and those statistics, as ``predict_materials`` does (its default scale and
precision), timed the same way: issue 11's "statistics + prediction + merge <= 1 s per 640x480 view" without the
merge, which needs Mitsuba.

    python benchmarks/material_stats_device.py [--devices cuda cpu] [--threads 2] [--out DIR]

Writes ``<DIR>/benchmark_material_stats_device.{json,md}`` (default ``results/benchmarks``) and prints the table.
The package's image and mesh readers are not needed: where OpenImageIO or plyfile is missing (the GPU machine),
empty modules stand in for them, as nothing here reads or writes a file through them.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import time
import types
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow"))
for _missing in ("OpenImageIO", "plyfile"):  # imported at the top of core.image_io / core.mesh_io, unused here
    if importlib.util.find_spec(_missing) is None:
        stub = types.ModuleType(_missing)
        stub.PlyData = stub.PlyElement = stub.PlyElementParseError = None
        sys.modules[_missing] = stub

from hybridscene.appearance.view_statistics import SourceView, StatsParams, reproject_statistics  # noqa: E402
from hybridscene.core.cameras import Camera, look_at  # noqa: E402
from hybridscene.core.pixels import pixel_grid  # noqa: E402
from hybridscene.materials.inference import PredictParams, predict_view  # noqa: E402
from hybridscene.materials.training import load_weights  # noqa: E402

ROOM = np.array([[-2.0, 0.0, -2.5], [2.0, 2.6, 2.5]])  # box corners (m), y up
SPHERES = [((-0.8, 0.45, 0.6), 0.45), ((0.9, 0.35, -0.4), 0.35), ((0.1, 0.3, -1.3), 0.3), ((0.5, 0.25, 1.2), 0.25)]


def room_cameras(n: int, width: int, height: int, seed: int = 0) -> list[Camera]:
    """``n`` cameras on an ellipse (semi-axes 1.5 x 2.0 m) at heights 1.0-1.8 m, looking at jittered points near
    the room's centre; focal length 0.8 x ``width`` pixels, principal point at the image centre."""
    rng = np.random.default_rng(seed)
    K = np.array([[0.8 * width, 0, width / 2], [0, 0.8 * width, height / 2], [0, 0, 1]])
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = np.array([1.5 * np.cos(a), 1.0 + 0.8 * (i % 3) / 2, 2.0 * np.sin(a)])
        target = np.array([0.0, 0.7, 0.0]) + rng.uniform(-0.5, 0.5, 3) * [1, 0.3, 1]
        R, t = look_at(eye, target)
        cams.append(Camera(f"view_{i:03d}", width, height, K, R, t))
    return cams


def cast(cam: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray cast of the room from ``cam``: (H, W) float32 depth z (m), (H, W, 3) float64 world points, (H, W, 3)
    float64 unit normals facing the camera. Every pixel sees a surface (the camera is inside the box)."""
    h, w = cam.height, cam.width
    far = cam.unproject(pixel_grid(w, h), np.ones(w * h))
    o = cam.center
    d = far - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        exits = np.where(d > 0, (ROOM[1] - o) / d, (ROOM[0] - o) / d)  # (N, 3) per axis, +inf where d is 0
    axis = np.argmin(exits, axis=1)
    t = exits[np.arange(len(d)), axis]
    normal = np.zeros_like(d)
    normal[np.arange(len(d)), axis] = -np.sign(d[np.arange(len(d)), axis])  # the wall faces inwards
    for c, r in SPHERES:
        oc = o - np.asarray(c)
        b = d @ oc
        disc = b * b - (oc @ oc - r * r)
        ts = -b - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc > 0) & (ts > 1e-6) & (ts < t)
        t = np.where(hit, ts, t)
        p = o + ts[:, None] * d
        normal = np.where(hit[:, None], (p - np.asarray(c)) / r, normal)
    points = o + t[:, None] * d
    z = cam.world_to_camera(points)[:, 2]
    return z.reshape(h, w).astype(np.float32), points.reshape(h, w, 3), normal.reshape(h, w, 3)


def texture(points: np.ndarray) -> np.ndarray:
    """(..., 3) float32 linear RGB of world points: smooth stripes of a few frequencies per channel."""
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    rgb = [np.sin(7 * x + 3 * z) + np.sin(5 * y + 1), np.sin(6 * z + 2) + np.sin(4 * x - 3 * y),
           np.sin(9 * y + 2 * x) + np.sin(3 * z + 5 * x + 2)]
    return (0.325 + 0.1375 * np.stack(rgb, axis=-1)).astype(np.float32)


def timed(run, repeats: int):
    """(the result of the last of ``repeats`` timed calls of ``run()`` after one warm-up call (kernels, allocator),
    their wall seconds)."""
    run()
    seconds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = run()
        seconds.append(time.perf_counter() - t0)
    return result, seconds


def main(argv=None) -> None:
    import torch

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--devices", nargs="+", default=["cuda", "cpu"], help="torch devices (cuda is skipped if absent)")
    ap.add_argument("--views", type=int, default=42)
    ap.add_argument("--refs", type=int, default=3, help="reference views (evenly spaced)")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--out", default=str(REPO / "results" / "benchmarks"))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    devices = [d for d in args.devices if d != "cuda" or torch.cuda.is_available()]
    t0 = time.perf_counter()
    cams = room_cameras(args.views, args.width, args.height)
    casts = {c.name: cast(c) for c in cams}
    images = {c.name: texture(casts[c.name][1]) for c in cams}
    scene_seconds = time.perf_counter() - t0
    sources = [SourceView(c, casts[c.name][0], images[c.name]) for c in cams]
    refs = cams[:: max(1, len(cams) // args.refs)][: args.refs]
    params, predict = StatsParams(), PredictParams()
    rows, medians = [], {}
    for dev_name in devices:
        dev = torch.device(dev_name)
        nets, net_params, _ = load_weights(REPO / "resources" / "models" / "materials_ours.pt", dev)
        for ref in refs:
            z, points, normals = casts[ref.name]
            valid = np.ones(z.shape, bool)

            (stats, info), seconds = timed(lambda: reproject_statistics(
                ref, images[ref.name], points, normals, valid, sources, params, depth=z, device=dev), args.repeats)
            medians[(dev_name, ref.name)] = stats.median
            _, predict_seconds = timed(lambda: predict_view(nets, net_params, ref, images[ref.name], stats, dev,
                                                            predict.scale, predict.precision), args.repeats)
            rows.append({"device": dev_name, "view": ref.name, "seconds": min(seconds),
                         "seconds_max": max(seconds), "predict_seconds": min(predict_seconds),
                         "pixels": info["pixels"], "mean_count": info["mean_count"], "unseen": info["unseen"]})
            print(rows[-1], flush=True)
    agreement = {}
    if len(devices) > 1:
        for ref in refs:
            diff = np.abs(medians[(devices[0], ref.name)] - medians[(devices[1], ref.name)])
            agreement[ref.name] = {"max": float(diff.max()), "share_above_1e-4": float((diff > 1e-4).mean())}
    name = torch.cuda.get_device_name(0) if "cuda" in devices else ""
    meta = {"views": args.views, "candidates": args.views - 1, "size": [args.width, args.height],
            "torch": torch.__version__, "cpu_threads": args.threads, "gpu": name, "platform": platform.platform(),
            "scene_seconds": round(scene_seconds, 1), "goal_seconds_per_640x480_view": 0.15, "devices": devices,
            "predict_scale": predict.scale, "predict_precision": predict.precision,
            "median_max_abs_difference": agreement}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark_material_stats_device.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    lines = [f"# reproject_statistics on a synthetic room: {args.views} views of {args.width}x{args.height}, "
             f"{args.views - 1} candidates, max_views {params.max_views} (GPU: {name or 'none'}; torch "
             f"{torch.__version__}, {args.threads} CPU threads)", "",
             "| device | view | statistics s (best) | statistics s (worst) | mean views per pixel "
             f"| prediction s (best, scale {predict.scale}, {predict.precision}) |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['device']} | {r['view']} | {r['seconds']:.4f} | {r['seconds_max']:.4f} | {r['mean_count']:.1f} "
              f"| {r['predict_seconds']:.4f} |" for r in rows]
    if agreement:
        lines += ["", f"Medians, {devices[0]} against {devices[1]}: largest difference and share of values differing "
                  "by more than 1e-4: " + ", ".join(f"{k} {v['max']:.2e}, {v['share_above_1e-4']:.2%}"
                                                     for k, v in agreement.items())]
    (out / "benchmark_material_stats_device.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
