"""Context for the hybrid IBR's frame time (issue 10): how long Mitsuba needs to path trace the same held-out view
of the true scene, with OIDN, to the hybrid's PSNR.

For each held-out view given: a reference at ``--reference-spp`` (no denoiser), then ``--spp`` samples per pixel
each with OIDN (the capture's settings otherwise: ``render_view`` with the scene's description, path depth and
``box`` filter), PSNR of linear radiance clipped to [0, 1] against the reference; the hybrid's PSNR after gain
against the held-out photo is read from ``report/ibr.json`` (harmonized inputs) and its frame time from the same
report. Full resolution (640x480 on the toy). Writes ``results/<scene>/report/benchmark_ibr_path_tracing.{json,md}``.

Reads the outputs of ``snakemake results/<scene>/report/ibr.json``. Usage:
``python benchmarks/ibr_path_tracing.py [--scene toy] [--views view_007] [--reference-spp 256] [--spp 1 2 4 8 16]``.
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

from capture_sfm import write_table  # noqa: E402
from conftest import load_stage_module  # noqa: E402
from hybridscene.core.image_io import read_ground_truth  # noqa: E402
from hybridscene.eval.image_metrics import psnr  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="toy")
    ap.add_argument("--views", nargs="+", default=["view_007"])
    ap.add_argument("--reference-spp", type=int, default=256)
    ap.add_argument("--spp", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    args = ap.parse_args()
    scene_dir = REPO / "results" / args.scene
    report = scene_dir / "report"
    ibr = json.loads((report / "ibr.json").read_text())["inputs"]["harmonized"]
    render_view = load_stage_module("render_view")
    gt = scene_dir / "capture" / "gt"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        def render(view, **kw):
            out = Path(tmp) / f"{view}_{'_'.join(f'{k}{v}' for k, v in kw.items())}"
            render_view.main(str(gt / "mesh.ply"), str(gt / "atlas.exr"), str(gt / "cameras.json"),
                             str(scene_dir / "capture" / "description.yaml"), f"{out}.png", f"{out}.exr",
                             f"{out}.json", view, render_view.Params(**kw))
            meta = json.loads(Path(f"{out}.json").read_text())
            return read_ground_truth(f"{out}.exr").radiance, meta["render_seconds"] + meta["denoise_seconds"]

        for view in args.views:
            hybrid = ibr["views"][view]["hybrid"]["psnr_gain"]
            ref, ref_seconds = render(view, spp=args.reference_spp, denoise="off")
            for spp in args.spp:
                img, seconds = render(view, spp=spp, denoise="on")
                rows.append({"view": view, "spp": spp, "psnr_db": psnr(img, ref), "seconds": seconds,
                             "hybrid_psnr_db": hybrid, "reference_seconds": ref_seconds})
                print(rows[-1], flush=True)
    hybrid_seconds = ibr["time"]["hybrid"]["total"]
    summary = {}
    for view in args.views:
        mine = [r for r in rows if r["view"] == view]
        reach = [r for r in mine if r["psnr_db"] >= mine[0]["hybrid_psnr_db"]]
        summary[view] = {"hybrid_psnr_db": mine[0]["hybrid_psnr_db"], "hybrid_seconds_mean_frame": hybrid_seconds,
                         "path_tracing_spp_to_reach": reach[0]["spp"] if reach else None,
                         "path_tracing_seconds_to_reach": reach[0]["seconds"] if reach else None}
    (report / "benchmark_ibr_path_tracing.json").write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    write_table(report / "benchmark_ibr_path_tracing.md", rows, list(rows[0]),
                f"Path tracing + OIDN against a {args.reference_spp} spp reference, at the hybrid's held-out views "
                f"(hybrid: {hybrid_seconds:.2f} s per frame, mean)")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
