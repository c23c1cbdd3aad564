"""What accuracy costs in time, for depth estimation, meshing and texturing on a synthetic scene.

1. Depth: estimate photometric depth maps for a subset of the registered views with PatchMatch propagation
   iterations, slanted plane families or not, numbers of depth planes, one or two scales and working
   resolutions (``DEPTH_SETTINGS``); accuracy against depth ray-cast from the true mesh for the same cameras
   (fraction within 1% / 5%, completeness) against seconds per view; then the pipeline's own maps of those
   views after each depth stage (photometric, geometric refinement, consistency filter).
2. Mesh: mesh the pipeline's fused points with several face budgets; F-score at 1% of the scene extent
   (recall over the GT surface the cameras see), then texture each mesh and measure the held-out PSNR.

Reads the outputs of ``snakemake results/<scene>/report/texture.json``; writes
``results/<scene>/report/benchmark_mvs.{json,md,png}``, ``benchmark_mvs_stages.md`` and
``benchmark_mesh.{json,md,png}``.
Usage: ``python benchmarks/mvs_mesh.py [--scene toy] [--part depth|mesh|all] [--quick]``.
"""

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

from capture_sfm import write_table  # noqa: E402
from conftest import load_stage_module  # noqa: E402
from hybridscene.core.cameras import load_cameras  # noqa: E402
from hybridscene.core.image_io import read_depth  # noqa: E402
from hybridscene.core.mesh_io import read_ply  # noqa: E402
from hybridscene.eval.geometry_metrics import (  # noqa: E402
    depth_accuracy, fscore_from_distances, gt_depth_for_camera, mesh_distances, scene_extent, visible_from_cameras)
from hybridscene.render.scene import mesh_scene  # noqa: E402


def _plot(path: Path, rows: list[dict], x: str, ys: list[str], label: str, xlabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(ys), figsize=(5 * len(ys), 4))
    for ax, y in zip(np.atleast_1d(axes), ys):
        ax.scatter([r[x] for r in rows], [r[y] for r in rows])
        for r in rows:
            ax.annotate(r[label], (r[x], r[y]), fontsize=7)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(y)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _depth_row(label: str, maps: dict, truth: dict, seconds: list[float] | None) -> dict:
    """Mean accuracy of {view: DepthMap} against {view: (gt depth, gt valid)}."""
    accs = [depth_accuracy(d.z, d.valid, *truth[name]) for name, d in maps.items()]
    row = {"setting": label, "views": len(accs)}
    for k in ("within_1pct", "within_5pct", "completeness", "complete_within_1pct"):
        row[k] = float(np.mean([a[k] for a in accs]))
    row["seconds_per_view"] = float(np.mean(seconds)) if seconds else float("nan")
    return row


# (label, change of the estimate_depth parameters): the axes of issue 7 part 4 around the defaults.
DEPTH_SETTINGS = [
    ("default", {}),
    ("sweep only (no propagation)", {"propagation_iterations": 0}),
    ("propagation x1", {"propagation_iterations": 1}),
    ("propagation x6", {"propagation_iterations": 6}),
    ("slanted families 20 deg", {"slant_deg": 20.0}),
    ("slanted 20 deg, no propagation", {"slant_deg": 20.0, "propagation_iterations": 0}),
    ("planes=32", {"num_planes": 32}),
    ("planes=128", {"num_planes": 128}),
    ("one scale (coarse_factor=1)", {"coarse_factor": 1}),
    ("downscale=1", {"downscale": 1}),
]


def bench_depth(scene_dir: Path, report: Path, quick: bool) -> None:
    """Photometric depth (estimate_depth) of a subset of views per setting, then the pipeline's own maps of the
    same views after each depth stage (depth_raw -> depth_geom -> depth), all against GT-mesh depth."""
    estimate = load_stage_module("estimate_depth")
    mvs = scene_dir / "mvs"
    cams = load_cameras(mvs / "cameras.json")
    subset = cams[:: max(1, len(cams) // (3 if quick else 6))]
    gt = mesh_scene(read_ply(scene_dir / "capture" / "gt" / "mesh.ply"), "gt")
    truth = {c.name: gt_depth_for_camera(gt, c) for c in subset}
    base = estimate.Params()
    settings = DEPTH_SETTINGS[:3] if quick else DEPTH_SETTINGS
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, change in settings:
            params = replace(base, **change)
            seconds, maps = [], {}
            for cam in subset:
                out = Path(tmp) / f"{len(rows)}_{cam.name}.exr"
                t0 = time.perf_counter()
                estimate.main(str(mvs / "cameras.json"), str(mvs / "images"), str(mvs / "neighbours.json"),
                              str(out), cam.name, params)
                seconds.append(time.perf_counter() - t0)
                maps[cam.name] = read_depth(out)
            rows.append(_depth_row(label, maps, truth, seconds))
            print(rows[-1], flush=True)
    stages = []
    for kind, label in (("depth_raw", "estimate_depth (photometric)"), ("depth_geom", "refine_depth (geometric)"),
                        ("depth", "filter_depth (consistent)")):
        if all((mvs / kind / f"{c.name}.exr").exists() for c in subset):
            stages.append(_depth_row(label, {c.name: read_depth(mvs / kind / f"{c.name}.exr") for c in subset},
                                     truth, None))
    (report / "benchmark_mvs.json").write_text(json.dumps({"settings": rows, "stages": stages}, indent=1))
    write_table(report / "benchmark_mvs.md", rows, list(rows[0]),
                f"{scene_dir.name}: photometric depth maps (estimate_depth) of {len(subset)} views vs GT-mesh depth")
    if stages:
        write_table(report / "benchmark_mvs_stages.md", stages, list(stages[0]),
                    f"{scene_dir.name}: the pipeline's depth maps of the same views after each stage")
    _plot(report / "benchmark_mvs.png", rows, "seconds_per_view", ["within_1pct", "completeness"], "setting",
          "seconds per view")


def bench_mesh(scene_dir: Path, report: Path, quick: bool) -> None:
    mesh_points = load_stage_module("mesh_points")
    texture_mesh = load_stage_module("texture_mesh")
    evaluate_texture = load_stage_module("evaluate_texture")
    mvs, capture = scene_dir / "mvs", scene_dir / "capture"
    gt_mesh = read_ply(capture / "gt" / "mesh.ply")
    extent = scene_extent(gt_mesh)
    cams = load_cameras(mvs / "cameras.json")
    gt = mesh_scene(gt_mesh, "gt")
    depths = [gt_depth_for_camera(gt, c) for c in cams]

    def visible(p):
        return visible_from_cameras(p, cams, [d for d, _ in depths], [v for _, v in depths], 0.02)

    budgets = [25_000, 200_000] if quick else [12_500, 50_000, 200_000]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for budget in budgets:
            mesh = tmp / f"mesh_{budget}.ply"
            t0 = time.perf_counter()
            mesh_points.main(str(mvs / "fused.ply"), str(mesh), replace(mesh_points.MeshingParams(),
                                                                         face_budget=budget), str(tmp / "s.json"))
            t_mesh = time.perf_counter() - t0
            est = read_ply(mesh)
            dist = mesh_distances(est, gt_mesh, 300_000, 0, visible, 0.1 * extent)
            score = fscore_from_distances(dist, 0.01 * extent)
            t0 = time.perf_counter()
            tex_dir = tmp / f"tex_{budget}"
            texture_mesh.main(str(mesh), str(mvs / "cameras.json"), str(mvs / "images"),
                              str(tex_dir / "textured.ply"), str(tex_dir / "texture.exr"),
                              str(tex_dir / "textured.obj"), texture_mesh.Params())
            t_tex = time.perf_counter() - t0
            evaluate_texture.main(str(tex_dir / "textured.ply"), str(tex_dir / "texture.exr"),
                                  str(capture / "gt" / "cameras.json"), str(capture / "views.json"),
                                  str(capture / "linear"), str(tex_dir / "report.json"), str(tex_dir / "previews"),
                                  evaluate_texture.Params())
            tex = json.loads((tex_dir / "report.json").read_text())["mean"]
            rows.append({"face_budget": budget, "faces": len(est.faces), "fscore_1pct": score["fscore"],
                         "precision": score["precision"], "recall": score["recall"],
                         "psnr_db": tex["psnr"], "psnr_gain_db": tex["psnr_gain"],
                         "mesh_seconds": t_mesh, "texture_seconds": t_tex})
            print(rows[-1], flush=True)
    (report / "benchmark_mesh.json").write_text(json.dumps(rows, indent=1))
    write_table(report / "benchmark_mesh.md", rows, list(rows[0]),
                "Global mesh face budget: F-score at 1% of the extent and held-out PSNR of the textured mesh")
    for r in rows:
        r["label"] = f"{r['face_budget'] // 1000}k"
    _plot(report / "benchmark_mesh.png", rows, "mesh_seconds", ["fscore_1pct", "psnr_gain_db"], "label",
          "meshing seconds (Poisson + cleaning + decimation)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="toy")
    parser.add_argument("--part", choices=("depth", "mesh", "all"), default="all")
    parser.add_argument("--quick", action="store_true", help="fewer settings (a smoke run)")
    args = parser.parse_args()
    scene_dir = REPO / "results" / args.scene
    if not (scene_dir / "mvs" / "fused.ply").exists():
        sys.exit(f"error: run `snakemake --cores 2 results/{args.scene}/report/texture.json` first")
    report = scene_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    if args.part in ("depth", "all"):
        bench_depth(scene_dir, report, args.quick)
    if args.part in ("mesh", "all"):
        bench_mesh(scene_dir, report, args.quick)


if __name__ == "__main__":
    main()
