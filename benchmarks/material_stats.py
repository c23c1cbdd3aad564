"""What the reprojected statistics (stage material_stats) cost with 1, 4 and 12 selected views, and how far they
are from the statistics over every view that sees each pixel.

For a few reference views of a scene: ray cast once (the view's depth and normals, a depth buffer of every
other view that may see it), then time :func:`hybridscene.appearance.view_statistics.reproject_statistics`
(statistics only: from the depth and normal buffers and images in memory to the min / median / max arrays) with
``max_views`` 1, 4, 12 and with all candidate views (the reference). The disagreement with the reference is
the mean absolute difference of each statistic over the pixels that other views see, in percent of the
reference's mean. The two stages are timed as jobs too: render_mesh_depth (per view, once) and one
material_stats job (reading the surfaces and images of its candidate views, writing its EXR).

Inputs: the pipeline's own (``mvs/global_mesh.ply``, ``mvs/cameras.json``, ``mvs/images``) when they exist,
else the ground truth of a synthetic scene (``capture/gt/mesh.ply``, ``capture/gt/cameras.json``) with the
captured photos decoded to linear (``--source`` forces one). Writes
``results/<scene>/report/benchmark_material_stats.{json,md,png}``.
Usage: ``python benchmarks/material_stats.py [--scene toy] [--views 3] [--repeats 2] [--source auto|mvs|gt]``.

Measured on the toy scene (true mesh, 3 views of 640x480, 47 candidate views each, CPU, one torch thread, on 2
cores shared with a training run at a load average of 7 to 10), process CPU seconds per view, statistics only: 1.0,
1.2 and 1.5 s for 1, 4 and 12 views, 2.1 s with all 16.6 visible views per pixel; the code before the threshold
selection (commit 75abafb), run just before in the same way: 1.9, 2.0, 2.2 and 2.1 s, with the same statistics (max
abs difference 0 on these views; alternating the two in one process on the same inputs: 0.8-0.9, 1.0-1.1, 1.2-1.3 s
against 1.7-1.8, 1.9-2.0, 2.1 s). Wall time was 4 to 6 times the CPU time on the loaded machine. The median with 12
views is within 4% of the median over all views, with 1 view 13%; render_mesh_depth 3.9-6.4 s per view and a
material_stats job 29-34 s at that load. The issue's goal (0.15 s per 640x480 view) is not reached on this CPU
(7-10x off); CUDA was not available to measure.
"""

import argparse
import json
import os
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
from hybridscene.appearance.view_statistics import (  # noqa: E402
    SourceView, StatsParams, candidate_views, render_surface, reproject_statistics, surface_points)
from hybridscene.core.cameras import load_cameras, save_cameras  # noqa: E402
from hybridscene.core.colour import decode_8bit  # noqa: E402
from hybridscene.core.errors import PipelineError  # noqa: E402
from hybridscene.core.image_io import read_photo, read_rgb, write_rgb  # noqa: E402
from hybridscene.core.mesh_io import read_ply  # noqa: E402
from hybridscene.core.threads import get_threads, set_threads, torch_device  # noqa: E402

SELECTED = (1, 4, 12)


def inputs(scene_dir: Path, source: str):
    """(mesh, cameras with an image, load_image(name), description of the inputs)."""
    mvs, capture = scene_dir / "mvs", scene_dir / "capture"
    if source == "auto":
        source = "mvs" if all((mvs / f).exists() for f in ("global_mesh.ply", "cameras.json", "images")) else "gt"
    if source == "mvs":
        cams = [c for c in load_cameras(mvs / "cameras.json") if (mvs / "images" / f"{c.name}.exr").is_file()]
        by_name = {c.name: c for c in cams}
        return (read_ply(mvs / "global_mesh.ply"), cams,
                lambda name: read_rgb(mvs / "images" / f"{name}.exr", by_name[name]),
                "global MVS mesh, metric cameras, mvs/images")
    images = {}
    for cam in load_cameras(capture / "gt" / "cameras.json"):
        path = capture / "images" / f"{cam.name}.png"
        if path.is_file():
            try:  # the capture may be rendering beside this benchmark: skip what cannot be read
                images[cam.name] = decode_8bit(read_photo(path))
            except PipelineError as e:
                print(f"skipping {cam.name}: {e}")
    cams = [c for c in load_cameras(capture / "gt" / "cameras.json") if c.name in images]
    return (read_ply(capture / "gt" / "mesh.ply"), cams, images.__getitem__,
            "true mesh, true cameras, captured photos decoded to linear (sRGB)")


def disagreement(stats, ref) -> dict:
    """Mean |statistic - reference| over the pixels other views see, in % of the reference's mean."""
    seen = ref.count > 0
    out = {}
    for key in ("min", "median", "max"):
        r, s = getattr(ref, key)[seen], getattr(stats, key)[seen]
        out[f"{key}_diff_pct"] = float(100 * np.abs(s - r).mean() / max(float(np.abs(r).mean()), 1e-12))
    return out


def stage_jobs(cams, load_image, mesh, view: str, params: StatsParams) -> tuple[float, float]:
    """(mean seconds of a render_mesh_depth job, seconds of the material_stats job of ``view``): the stages'
    ``main``, EXR I/O included; the surfaces of every camera are rendered first."""
    from hybridscene.core.mesh_io import write_ply

    render, stats = load_stage_module("render_mesh_depth"), load_stage_module("material_stats")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_ply(tmp / "mesh.ply", mesh)
        save_cameras(tmp / "cameras.json", cams)
        for c in cams:
            write_rgb(tmp / "images" / f"{c.name}.exr", load_image(c.name))
        t0 = time.perf_counter()
        for c in cams:
            render.main(str(tmp / "mesh.ply"), str(tmp / "cameras.json"), str(tmp / "surface" / f"{c.name}.exr"),
                        c.name, render.Params())
        t_render = (time.perf_counter() - t0) / len(cams)
        t0 = time.perf_counter()
        stats.main(str(tmp / "cameras.json"), str(tmp / "surface"), str(tmp / "images"), str(tmp / f"{view}.exr"),
                   view, params)
        return t_render, time.perf_counter() - t0


def plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    x = [r["seconds_per_view"] for r in rows]
    ax[0].plot([r["max_views"] for r in rows], x, "o-")
    ax[0].set_xlabel("max_views (selected views per pixel)")
    ax[0].set_ylabel("seconds per view (statistics only)")
    for key in ("min", "median", "max"):
        ax[1].plot(x, [r[f"{key}_diff_pct"] for r in rows], "o-", label=key)
    for r in rows:
        ax[1].annotate(str(r["max_views"]), (r["seconds_per_view"], r["median_diff_pct"]), fontsize=8)
    ax[1].set_xlabel("seconds per view (statistics only)")
    ax[1].set_ylabel("difference to all views (% of mean)")
    ax[1].legend()
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="toy")
    ap.add_argument("--views", type=int, default=3, help="reference views (evenly spaced)")
    ap.add_argument("--repeats", type=int, default=2, help="timed runs per setting (the fastest counts)")
    ap.add_argument("--source", choices=("auto", "mvs", "gt"), default="auto")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the rule's threads)")
    args = ap.parse_args(argv)
    set_threads(args.threads)
    scene_dir = REPO / "results" / args.scene
    report = scene_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    mesh, cams, load_image, described = inputs(scene_dir, args.source)
    refs = cams[:: max(1, len(cams) // args.views)][: args.views]
    base = StatsParams()
    device = torch_device()
    load_before = os.getloadavg()
    per_setting: dict = {}
    context = []
    from hybridscene.render.gbuffer import render_depth
    from hybridscene.render.scene import mesh_scene

    scene = mesh_scene(mesh)
    for ref in refs:
        t0 = time.perf_counter()
        surface = render_surface(scene, ref)
        sources = [SourceView(c, render_depth(scene, c), load_image(c.name))
                   for c in candidate_views(ref, surface, cams, base)]
        render_seconds = time.perf_counter() - t0
        image, position = load_image(ref.name), surface_points(ref, surface.z)

        def run(k):
            return reproject_statistics(ref, image, position, surface.normals, surface.valid, sources,
                                        replace(base, max_views=k), depth=surface.z, device=device)

        every, _ = run(len(sources))
        for k in SELECTED + (len(sources),):
            seconds, cpu = [], []
            for _ in range(args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                stats, more = run(k)
                seconds.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            label = k if k in SELECTED else "all"
            per_setting.setdefault(label, []).append({"seconds": min(seconds), "cpu_seconds": min(cpu),
                                                      "mean_count": more["mean_count"], **disagreement(stats, every)})
        context.append({"view": ref.name, "pixels": int(surface.valid.sum()), "candidates": len(sources),
                        "render_seconds": render_seconds})
        print(context[-1], {k: v[-1]["seconds"] for k, v in per_setting.items()}, flush=True)
    render_job_seconds, job_seconds = stage_jobs(cams, load_image, mesh, refs[0].name, base)
    rows = []
    for label, runs in per_setting.items():
        row = {"max_views": label, "seconds_per_view": float(np.mean([r["seconds"] for r in runs])),
               "cpu_seconds_per_view": float(np.mean([r["cpu_seconds"] for r in runs]))}
        for key in ("mean_count", "min_diff_pct", "median_diff_pct", "max_diff_pct"):
            row[key] = float(np.mean([r[key] for r in runs]))
        rows.append(row)
    w, h = refs[0].width, refs[0].height
    meta = {"scene": args.scene, "inputs": described, "image_size": [w, h], "device": str(device),
            "torch_threads": get_threads(), "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()], "views": context,
            "mean_candidates": float(np.mean([c["candidates"] for c in context])),
            "ray_cast_seconds_per_view": float(np.mean([c["render_seconds"] for c in context])),
            "render_mesh_depth_job_seconds": render_job_seconds, "material_stats_job_seconds": job_seconds,
            "note": "seconds_per_view (wall) and cpu_seconds_per_view (process CPU time: with one thread the "
                    "wall time of an otherwise idle machine): reproject_statistics only (depth, normals, depth "
                    "buffers, images in memory); ray_cast_seconds_per_view: in one process, the depth and normals of "
                    "the view and the depth buffers of its candidate views (Mitsuba); render_mesh_depth_job_seconds: "
                    "one job of that stage (once per view); material_stats_job_seconds: one job (EXR reads and write "
                    "included)"}
    (report / "benchmark_material_stats.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    write_table(report / "benchmark_material_stats.md", rows, list(rows[0]),
                f"Reprojected statistics of {len(refs)} {w}x{h} views of {args.scene} ({described}; "
                f"{meta['mean_candidates']:.0f} candidate views each; device {device}, {get_threads()} torch "
                f"thread(s), load average {load_before[0]:.1f}): statistics only, against the statistics over all "
                f"candidate views. In one process the ray casting takes {meta['ray_cast_seconds_per_view']:.2f} s per "
                f"view; as jobs: render_mesh_depth {render_job_seconds:.2f} s per view, material_stats "
                f"{job_seconds:.2f} s")
    plot(report / "benchmark_material_stats.png", [r for r in rows if r["max_views"] != "all"])


if __name__ == "__main__":
    main()
