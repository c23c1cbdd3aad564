"""What accuracy costs in time when rendering the synthetic dataset: samples per pixel x OIDN quality.

Renders two views each of two dataset configurations (the ``dataset`` config section's size and path depth; a training
and an evaluation room) at several spp with the box filter, each without denoising and with OIDN at every
quality, and compares them with a high-spp reference of the same view (PSNR of the radiance scaled so that the
reference's median material luminance is 0.18, as the dataset's exposure key does, clipped to [0, 1]; all
pixels, windows and lights included). Seconds: wall time of the render plus the denoiser on this (shared)
machine, with the load average stated.

Writes ``results/dataset/report/benchmark_dataset.{json,md,png}``.
Usage: ``python benchmarks/dataset_render.py [--quick]``.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from capture_sfm import write_table  # noqa: E402
from hybridscene.core.colour import luminance  # noqa: E402
from hybridscene.core.params import from_mapping  # noqa: E402
from hybridscene.core.threads import set_threads  # noqa: E402
from hybridscene.data.camera_rig import toy_cameras  # noqa: E402
from hybridscene.data.dataset import DatasetParams, make_configuration  # noqa: E402
from hybridscene.data.textures import environment_image  # noqa: E402
from hybridscene.data.toy_scene import build_toy_scene  # noqa: E402
from hybridscene.eval.image_metrics import psnr  # noqa: E402

QUALITIES = ("fast", "balanced", "high")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one view per configuration, reference at 64 spp")
    args = ap.parse_args()
    set_threads(2)
    from hybridscene.render.capture import mesh_view_maps
    from hybridscene.render.scene import denoise, mesh_shape_index, scene_dict, sensor_dict
    from hybridscene.render.variant import use_mitsuba

    mi = use_mitsuba()
    config = yaml.safe_load((REPO / "config/config.yaml").read_text())
    params = from_mapping(DatasetParams, config["dataset"], "dataset")
    spps = [1, 2, 4, 8] if args.quick else [1, 2, 4, 8, 16, 32]
    ref_spp = 64 if args.quick else 512
    rows, load0 = [], os.getloadavg()[0]
    for name in ("train_000", "eval_000"):
        desc = make_configuration(params, name)
        scene = build_toy_scene(desc, desc["dataset"]["seed"])
        env = environment_image(scene.environment) if scene.environment else None
        sc = mi.load_dict(scene_dict(scene.mesh, scene.atlas, params.a_min, lights=scene.lights, environment=env))
        idx = mesh_shape_index(sc)
        integrator = mi.load_dict({"type": "path", "max_depth": params.max_depth, "rr_depth": params.max_depth})
        cams = toy_cameras(desc)
        for cam in cams[:: len(cams) // (1 if args.quick else 2)][: 1 if args.quick else 2]:
            maps = mesh_view_maps(sc, cam, idx)

            def render(spp, seed):
                t0 = time.perf_counter()
                img = np.array(mi.render(sc, sensor=mi.load_dict(sensor_dict(cam, spp, "box")), integrator=integrator,
                                         seed=seed), np.float32)[..., :3]
                return np.nan_to_num(img, nan=0.0, posinf=0.0), time.perf_counter() - t0

            warm, _ = render(1, 0)  # compile the kernel and start the denoiser before timing
            denoise(warm, maps.guide_albedo, maps.guide_normal, "fast")
            ref, _ = render(ref_spp, 12345)
            med = float(np.median(luminance(ref[maps.valid]))) if maps.valid.any() else 1.0
            gain = 0.18 / max(med, 1e-9)
            for spp in spps:
                img, t_render = render(spp, 7)
                rows.append({"configuration": name, "view": cam.name, "spp": spp, "denoise": "off",
                             "psnr": round(psnr(img * gain, ref * gain), 2), "seconds": round(t_render, 3)})
                for q in QUALITIES:
                    t0 = time.perf_counter()
                    out = denoise(img, maps.guide_albedo, maps.guide_normal, q)
                    rows.append({"configuration": name, "view": cam.name, "spp": spp, "denoise": q,
                                 "psnr": round(psnr(out * gain, ref * gain), 2),
                                 "seconds": round(t_render + time.perf_counter() - t0, 3)})
            print(name, cam.name, "done", flush=True)
    load = 0.5 * (load0 + os.getloadavg()[0])
    summary = []
    for spp in spps:
        for q in ("off",) + QUALITIES:
            sel = [r for r in rows if r["spp"] == spp and r["denoise"] == q]
            summary.append({"spp": spp, "denoise": q, "psnr_mean": round(float(np.mean([r["psnr"] for r in sel])), 2),
                            "seconds_mean": round(float(np.mean([r["seconds"] for r in sel])), 3)})
    report = REPO / "results/dataset/report"
    report.mkdir(parents=True, exist_ok=True)
    (report / "benchmark_dataset.json").write_text(json.dumps(
        {"reference_spp": ref_spp, "width": params.width, "height": params.height, "max_depth": params.max_depth,
         "load_average": round(load, 1), "cores": os.cpu_count(), "views": rows, "summary": summary}, indent=1))
    write_table(report / "benchmark_dataset.md", summary, ["spp", "denoise", "psnr_mean", "seconds_mean"],
                f"Dataset views {params.width}x{params.height}: PSNR vs {ref_spp} spp against seconds per view "
                f"(load average {load:.1f} on {os.cpu_count()} cores)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for q in ("off",) + QUALITIES:
        sel = [r for r in summary if r["denoise"] == q]
        ax.plot([r["seconds_mean"] for r in sel], [r["psnr_mean"] for r in sel], "o-", label=f"denoise {q}")
        for r in sel:
            ax.annotate(str(r["spp"]), (r["seconds_mean"], r["psnr_mean"]), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("seconds per view (render + denoise, shared machine)")
    ax.set_ylabel(f"PSNR vs {ref_spp} spp (dB)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(report / "benchmark_dataset.png", dpi=110)


if __name__ == "__main__":
    main()
