"""Held-out evaluation of the IBR renderers (issue 10): report/ibr.json, ibr.md (tables), ibr.png (plots)."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.image_io import read_ground_truth, read_rgb
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.scenes import read_views
from hybridscene.eval.ibr_metrics import EvaluateIbrParams as Params
from hybridscene.eval.ibr_metrics import frame_scores, goals, heldout_regions, markdown_table, mean_over_views
from hybridscene.eval.ibr_metrics import plot as plot_summary

log = logging.getLogger(__name__)
METHODS = ("tm", "ulr", "pvm_h", "pvm", "hybrid")


def main(true_cameras: str, views: str, textured: str, report: str, table: str, plot: str, folder: str, images: str,
         truth: str, params: Params, registration: str = "") -> None:
    """Score, for each input set of ``params.inputs``, ``<folder>/<inputs>/<method>/<view>.exr`` of every held-out
    view of ``views`` against
    ``<images>/<view>.exr`` (linear photos) over the pixels with a true surface (``<truth>/<view>.exr``), also inside
    the true view-dependent region and where the global mesh ``textured`` is off the true depth; time per frame from
    ``<folder>/<inputs>/info/<view>.json``, the camera path from ``<folder>/<inputs>/path.json``.

    A photo scene (``truth`` ""): ``true_cameras`` are its held-out views registered into the SfM model (metric
    frame; ``registration``: register_heldout's report, whose unregistered views are named and left out),
    ``<images>/<view>.exr`` those photos undistorted and linear, scored over the pixels the global mesh covers; the
    regions that need synthetic truth are left out."""
    from hybridscene.render.gbuffer import render_depth
    from hybridscene.render.scene import mesh_scene

    cams = {c.name: c for c in load_cameras(true_cameras)}
    heldout = read_views(views)["heldout"]
    photo_scene = not truth
    extra = {}
    if photo_scene:
        left_out = read_json(registration)["not_registered"] if registration else []
        if left_out:
            log.warning("held-out views not registered into the SfM model, left out: %s", left_out)
        heldout = [v for v in heldout if v in cams]
        extra = {"scene_kind": "photos", "not_registered": left_out,
                 "scored_pixels": "where the global textured mesh has a surface (no true surface in a photo scene)",
                 "regions_left_out": "view_dependent and geometry_hard need the synthetic truth (true materials "
                                     "and depth), which a photo scene does not have",
                 "photos": "held-out photos registered into the SfM model (register_heldout), undistorted like the "
                           "train views and decoded to linear"}
        log.info("photo scene: %d registered held-out views; scores over the global mesh's pixels; regions that "
                 "need synthetic truth left out", len(heldout))
    missing = [v for v in heldout if v not in cams]
    if missing:
        raise PipelineError(f"held-out views without a camera: {missing}", true_cameras)
    scene = mesh_scene(read_ply(textured))
    regions = {}
    for v in heldout:
        if photo_scene:
            regions[v] = (render_depth(scene, cams[v]) > 0, {})
            continue
        regions[v] = heldout_regions(read_ground_truth(Path(truth) / f"{v}.exr", cams[v]),
                                     render_depth(scene, cams[v]), params)
    summary, per_inputs = {}, {}
    for inp in params.inputs:
        per_view = {}
        for v in heldout:
            photo = read_rgb(Path(images) / f"{v}.exr", cams[v])
            mask, reg = regions[v]
            per_view[v] = {m: frame_scores(read_rgb(Path(folder) / inp / m / f"{v}.exr", cams[v]), photo, mask, reg)
                           for m in METHODS}
            log.info("%s %s: PSNR after gain %s", inp, v,
                     {m: round(s["psnr_gain"], 2) for m, s in per_view[v].items()})
        infos = [read_json(Path(folder) / inp / "info" / f"{v}.json") for v in heldout]
        time = {m: {k: float(np.mean([i["methods"][m]["seconds"].get(k, 0.0) for i in infos]))
                    for k in sorted({k for i in infos for k in i["methods"][m]["seconds"]})} for m in METHODS}
        share = {k: float(np.mean([i["methods"]["hybrid"]["share"][k] for i in infos]))
                 for k in infos[0]["methods"]["hybrid"]["share"]} if infos else {}
        holes = {m: int(sum(i["methods"][m]["holes"] for i in infos)) for m in METHODS}
        path_file = Path(folder) / inp / "path.json"
        path = read_json(path_file) if path_file.exists() else None
        hyb, pvm = time["hybrid"].get("total", 0.0), time["pvm"].get("total", 0.0)
        summary[inp] = {"mean": mean_over_views(per_view) if per_view else {}, "time": time}
        per_inputs[inp] = {"views": per_view, "mean": summary[inp]["mean"], "time": time, "hybrid_share": share,
                           "holes": holes, "goals": {**goals(per_view, params.pvm_margin_db),
                                                     "hybrid_over_pvm_time": hyb / pvm if pvm > 0 else None,
                                                     "hybrid_seconds": hyb, "hybrid_le_half_pvm": hyb <= 0.5 * pvm,
                                                     "hybrid_le_1s": hyb <= 1.0},
                           "path": None if path is None else {k: path[k] for k in ("frames", "video", "mean_seconds")}}
        log.info("%s: mean %s; goals %s", inp, {m: round(s["psnr_gain"], 2) for m, s in summary[inp]["mean"].items()},
                 per_inputs[inp]["goals"])
    write_json(report, {"heldout": heldout, **extra, "inputs": per_inputs,
                        "method_table_3_3_synthetic_attic_psnr": {"tm": 25.29, "ulr": 26.38, "inside_out": 27.90,
                                                                   "deep_blending": 28.24, "hybrid": 26.85}})
    Path(table).write_text(markdown_table(summary))
    plot_summary(summary, plot)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("true_cameras", "views", "textured"), outputs=("report", "table", "plot"),
                  extra=("folder", "images", "truth"))  # a photo scene: --truth "" (its registration report unread)
