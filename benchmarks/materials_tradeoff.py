"""Material estimation, accuracy against time: the number of views the statistics select per pixel and the
resolution the networks run at, against the per-view map error and seconds (issue 11, "accuracy against time").

On views of held-out dataset configurations (base rooms never trained on; their ground truth gives the maps):
the statistics of each view are computed as ``dataset_stats`` does (true depth and normals, the photographs
decoded to linear) with ``max_views`` 1, 4 and 12, then the shipped networks predict D, S, R at each inference
scale (a fraction of the dataset's 320x192 views, the training views' pixel scale at 1.0). The error is the MSE
against the true maps pooled over the view pixels the truth and the statistics call surface, as
``evaluate_materials`` pools its per-view errors. Seconds are process CPU seconds per view (the statistics: from
the depth buffers and images in memory; the prediction: ``predict_view``, resampling included). The network width
is fixed by the shipped weights (32): other widths need their own training runs (hours each on 2 cores), not run.

    .venv/bin/python benchmarks/materials_tradeoff.py [--dataset dataset] [--configs eval_000 eval_001] \
        [--views 6] [--selected 1 4 12] [--scales 0.5 0.75 1.0]

Writes ``results/<dataset>/report/benchmark_materials_tradeoff.{json,md,png}``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

import dataset_networks  # noqa: E402
from capture_sfm import write_table  # noqa: E402
from conftest import load_stage_module  # noqa: E402
from hybridscene.appearance.view_statistics import (  # noqa: E402
    SourceView, StatsParams, candidate_views, reproject_statistics, surface_points)
from hybridscene.core.cameras import load_cameras  # noqa: E402
from hybridscene.core.colour import decode_8bit  # noqa: E402
from hybridscene.core.image_io import DepthMap, read_ground_truth, read_photo  # noqa: E402
from hybridscene.core.threads import get_threads  # noqa: E402
from hybridscene.eval.material_metrics import ErrorSums, Maps  # noqa: E402


def config_views(capture: Path, count: int):
    """(cameras, surfaces {name: DepthMap}, images {name: linear}, truths {name: GroundTruthView}, the ``count``
    evenly spaced reference cameras) of one dataset configuration."""
    facing = load_stage_module("dataset_stats").facing
    cams = load_cameras(capture / "gt" / "cameras.json")
    surfaces, images, truths = {}, {}, {}
    for c in cams:
        gt = read_ground_truth(capture / "gt" / f"{c.name}.exr", c)
        surfaces[c.name] = DepthMap(gt.depth, gt.valid, facing(c, gt.depth, gt.valid, gt.normals))
        images[c.name] = decode_8bit(read_photo(capture / "images" / f"{c.name}.png"), "srgb")
        truths[c.name] = gt
    refs = cams[:: max(1, len(cams) // count)][:count]
    return cams, surfaces, images, truths, refs


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    dataset_networks.add_arguments(ap)
    ap.add_argument("--views", type=int, default=6, help="reference views per configuration (evenly spaced)")
    ap.add_argument("--selected", type=int, nargs="+", default=[1, 4, 12], help="statistics: max_views")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.5, 0.75, 1.0], help="inference scales")
    args = ap.parse_args(argv)
    import torch
    from hybridscene.materials.inference import predict_view

    root, report, device, nets, net_params = dataset_networks.open_dataset(args)
    base = StatsParams()
    cells: dict[tuple[int, float], dict] = {}
    stats_cpu: dict[int, list[float]] = {k: [] for k in args.selected}
    size = None
    for config in args.configs:
        cams, surfaces, images, truths, refs = config_views(root / config / "capture", args.views)
        for ref in refs:
            s = surfaces[ref.name]
            sources = [SourceView(o, surfaces[o.name].z, images[o.name]) for o in candidate_views(ref, s, cams, base)]
            gt = truths[ref.name]
            truth = Maps(gt.diffuse, gt.specular, gt.roughness)
            if size is None:  # untimed: the first calls of the torch kernels
                with torch.no_grad():
                    predict_view(nets, net_params, ref, images[ref.name], reproject_statistics(
                        ref, images[ref.name], surface_points(ref, s.z), s.normals, s.valid, sources, base,
                        depth=s.z, device=device)[0], device)
            size = (ref.width, ref.height)
            for k in args.selected:
                c0 = time.process_time()
                stats, _ = reproject_statistics(ref, images[ref.name], surface_points(ref, s.z), s.normals, s.valid,
                                                sources, replace(base, max_views=k), depth=s.z, device=device)
                stats_cpu[k].append(time.process_time() - c0)
                mask = gt.valid & stats.valid
                for scale in args.scales:
                    c0 = time.process_time()
                    with torch.no_grad():
                        est, _ = predict_view(nets, net_params, ref, images[ref.name], stats, device, scale=scale)
                    cell = cells.setdefault((k, scale), {"errors": ErrorSums(), "cpu": []})
                    cell["cpu"].append(time.process_time() - c0)
                    cell["errors"].add(est, truth, mask)
            print(config, ref.name, {k: round(v[-1], 2) for k, v in stats_cpu.items()}, flush=True)
    rows = []
    for (k, scale), cell in sorted(cells.items()):
        e = cell["errors"].result()
        rows.append({"max_views": k, "scale": scale, "stats_cpu_s": float(np.mean(stats_cpu[k])),
                     "predict_cpu_s": float(np.mean(cell["cpu"])), "mse_diffuse": e["diffuse"],
                     "mse_specular": e["specular"], "mse_roughness": e["roughness"], "pixels": e["pixels"]})
    n_views = len(args.configs) * args.views
    meta = {"dataset": args.dataset, "configs": args.configs, "views": n_views, "view_size": size,
            "weights": args.weights, "width": net_params.width, "device": str(device), "threads": get_threads()}
    (report / "benchmark_materials_tradeoff.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    write_table(report / "benchmark_materials_tradeoff.md", rows, list(rows[0]),
                f"Material maps against statistics views and inference scale: {n_views} views of "
                f"{', '.join(args.configs)} ({size[0]}x{size[1]}), shipped networks (width {net_params.width}), "
                f"process CPU seconds per view, {get_threads()} thread(s), device {device}")
    plot(report / "benchmark_materials_tradeoff.png", rows)


def plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    for a, key in zip(ax, ("mse_diffuse", "mse_specular", "mse_roughness")):
        for k in sorted({r["max_views"] for r in rows}):
            sel = [r for r in rows if r["max_views"] == k]
            a.plot([r["stats_cpu_s"] + r["predict_cpu_s"] for r in sel], [r[key] for r in sel], "o-",
                   label=f"{k} views")
            for r in sel:
                a.annotate(f"x{r['scale']:g}", (r["stats_cpu_s"] + r["predict_cpu_s"], r[key]), fontsize=7)
        a.set_xlabel("CPU s per view (statistics + prediction)")
        a.set_ylabel(key.replace("_", " "))
        a.grid(True, alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
