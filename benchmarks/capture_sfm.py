"""What accuracy costs in time, for capture and SfM on the toy scene.

1. Capture: render a few views at several samples per pixel, with and without OIDN denoising, and compare
   each with a high-spp reference of the same view (PSNR of linear radiance clipped to [0, 1]); also the
   "full" light transport setting (max_depth 16, no truncation by the automatic choice) against the
   automatic max_depth, to show what the derived setting costs and changes.
2. SfM: run pycolmap on the toy capture with several feature image sizes and both matchers; camera errors
   after Sim(3) alignment to the truth, against seconds.

Reads the outputs of ``snakemake results/toy/report/sfm.json`` (the scene, its true cameras, the captured
images); writes ``results/toy/report/benchmark_capture.{json,md,png}`` and ``benchmark_sfm.{json,md,png}``.
Usage: ``python benchmarks/capture_sfm.py [--scene toy] [--part capture|sfm|all] [--quick]``.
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

from conftest import load_stage_module  # noqa: E402
from hybridscene.core.cameras import load_cameras, save_cameras  # noqa: E402
from hybridscene.core.image_io import read_ground_truth  # noqa: E402
from hybridscene.data.scenes import read_views  # noqa: E402
from hybridscene.eval.image_metrics import psnr  # noqa: E402
from hybridscene.geometry.align import align_cameras, camera_errors, transform_cameras  # noqa: E402
from hybridscene.geometry.colmap_utils import SfmParams, run_sfm  # noqa: E402


def write_table(path: Path, rows: list[dict], columns: list[str], title: str) -> None:
    lines = [f"# {title}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in columns) + " |")
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def bench_capture(scene_dir: Path, report: Path, quick: bool) -> None:
    render_view = load_stage_module("render_view")
    gt = scene_dir / "capture" / "gt"
    cams = load_cameras(gt / "cameras.json")
    factor = 2  # 320x240: the sweep renders every setting and a 512 spp reference per view
    views = ["view_000", "view_024"][: 1 if quick else 2]
    spps = [4, 16, 64] if quick else [4, 8, 16, 32, 64, 128]
    ref_spp = 128 if quick else 512
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        small = [c.scaled(factor) for c in cams]
        save_cameras(tmp / "cameras.json", small)

        def render(view, **kw):
            out = tmp / f"{view}_{'_'.join(f'{k}{v}' for k, v in kw.items())}"
            params = render_view.Params(**kw)
            render_view.main(str(gt / "mesh.ply"), str(gt / "atlas.exr"), str(tmp / "cameras.json"),
                             str(scene_dir / "capture" / "description.yaml"), str(out) + ".png",
                             str(out) + ".exr", str(out) + ".json", view, params)
            meta = json.loads(Path(str(out) + ".json").read_text())
            return read_ground_truth(str(out) + ".exr").radiance, meta

        for view in views:
            ref, ref_meta = render(view, spp=ref_spp, denoise="off")
            auto_depth = ref_meta["max_depth"]
            for spp in spps:
                for den in ("off", "on"):
                    img, meta = render(view, spp=spp, denoise=den)
                    seconds = meta["render_seconds"] + meta["denoise_seconds"]
                    rows.append({"part": "spp", "view": view, "spp": spp, "denoise": den, "max_depth": auto_depth,
                                 "psnr_db": psnr(img, ref), "seconds": seconds})
            full, full_meta = render(view, spp=ref_spp, denoise="off", max_depth=16)
            rows.append({"part": "full_transport", "view": view, "spp": ref_spp, "denoise": "off", "max_depth": 16,
                         "psnr_db": psnr(ref, full), "seconds": full_meta["render_seconds"]})
            rows.append({"part": "auto_transport", "view": view, "spp": ref_spp, "denoise": "off",
                         "max_depth": auto_depth, "psnr_db": float("inf"), "seconds": ref_meta["render_seconds"]})
    for r in rows:
        if not np.isfinite(r["psnr_db"]):
            r["psnr_db"] = 99.0  # the reference itself (JSON has no inf)
    (report / "benchmark_capture.json").write_text(json.dumps(rows, indent=1))
    write_table(report / "benchmark_capture.md", rows, ["part", "view", "spp", "denoise", "max_depth", "psnr_db",
                                                         "seconds"],
                f"Capture: PSNR against a {ref_spp} spp reference (320x240; full_transport row: PSNR of the "
                f"automatic max_depth against max_depth 16 at {ref_spp} spp)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for den, marker in (("off", "o"), ("on", "s")):
        sel = [r for r in rows if r["part"] == "spp" and r["denoise"] == den]
        for view in views:
            pts = sorted((r["seconds"], r["psnr_db"], r["spp"]) for r in sel if r["view"] == view)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=marker, label=f"{view} denoise {den}")
            for s, p, spp in pts:
                ax.annotate(str(spp), (s, p), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("seconds per view (render + denoise, 320x240)")
    ax.set_ylabel(f"PSNR vs {ref_spp} spp (dB)")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(report / "benchmark_capture.png", dpi=120)


def bench_sfm(scene_dir: Path, report: Path, quick: bool) -> None:
    truth = {c.name: c for c in load_cameras(scene_dir / "capture" / "gt" / "cameras.json")}
    train = read_views(scene_dir / "capture" / "views.json")["train"]
    images = scene_dir / "capture" / "images"
    settings = [(640, "exhaustive"), (320, "exhaustive"), (640, "sequential")]
    if not quick:
        settings += [(480, "exhaustive"), (480, "sequential"), (320, "sequential")]
    rows = []
    for size, matcher in settings:
        params = replace(SfmParams(), max_image_size=size,
                         exhaustive_max_images=len(train) if matcher == "exhaustive" else 2)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_sfm(images, [f"{v}.png" for v in train], Path(tmp), params)
            seconds = time.perf_counter() - t0
        sim = align_cameras(res.cameras, [truth[c.name] for c in res.cameras])
        err = camera_errors(transform_cameras(sim, res.cameras), [truth[c.name] for c in res.cameras])["summary"]
        rows.append({"max_image_size": size, "matcher": matcher, "registered": f"{len(res.cameras)}/{len(train)}",
                     "rot_mean_deg": err["rotation_deg"]["mean"], "rot_max_deg": err["rotation_deg"]["max"],
                     "pos_mean_frac": err["position_fraction"]["mean"], "pos_max_frac": err["position_fraction"]["max"],
                     "focal_rel": err["focal_rel"]["mean"], "reproj_px": res.mean_reprojection_error,
                     "seconds": seconds})
        print(rows[-1], flush=True)
    (report / "benchmark_sfm.json").write_text(json.dumps(rows, indent=1))
    write_table(report / "benchmark_sfm.md", rows, list(rows[0]), "SfM: camera errors after Sim(3) alignment vs time")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for matcher, marker in (("exhaustive", "o"), ("sequential", "s")):
        pts = sorted((r["seconds"], r["rot_mean_deg"], r["max_image_size"]) for r in rows if r["matcher"] == matcher)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=marker, label=matcher)
        for s, e, size in pts:
            ax.annotate(f"{size}px", (s, e), fontsize=7)
    ax.set_xlabel("SfM seconds (extract + match + map + undistort)")
    ax.set_ylabel("mean rotation error (deg)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(report / "benchmark_sfm.png", dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="toy")
    parser.add_argument("--part", choices=("capture", "sfm", "all"), default="all")
    parser.add_argument("--quick", action="store_true", help="fewer settings (a smoke run)")
    args = parser.parse_args()
    scene_dir = REPO / "results" / args.scene
    if not (scene_dir / "capture" / "gt" / "cameras.json").exists():
        sys.exit(f"error: run `snakemake --cores 2 results/{args.scene}/report/sfm.json` first")
    report = scene_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    if args.part in ("capture", "all"):
        bench_capture(scene_dir, report, args.quick)
    if args.part in ("sfm", "all"):
        bench_sfm(scene_dir, report, args.quick)


if __name__ == "__main__":
    main()
