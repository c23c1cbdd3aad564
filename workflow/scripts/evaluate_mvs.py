"""Evaluate MVS depth maps and the global mesh against the ground-truth mesh (synthetic scenes)."""

import logging
import time
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import DEPTH, read_exr
from hybridscene.core.mesh_io import read_ply
from hybridscene.eval.geometry_metrics import (
    EvaluateMvsParams,
    depth_accuracy,
    fscore_from_distances,
    gt_depth_for_camera,
    gt_scene,
    mesh_distances,
    scene_extent,
    visible_from_cameras,
)

log = logging.getLogger(__name__)


def _summary(per_view: dict) -> dict:
    """Pixel-weighted totals over all views plus the mean over views of the main fractions."""
    n_cmp = sum(v["n_compared"] for v in per_view.values())
    n_gt = sum(v["n_gt_valid"] for v in per_view.values())
    out = {"n_views": len(per_view), "n_compared": n_cmp, "n_gt_valid": n_gt,
           "n_est_valid": sum(v["n_est_valid"] for v in per_view.values())}
    for key in ("within_1pct", "within_5pct", "mean_abs_rel"):
        out[key] = sum(v[key] * v["n_compared"] for v in per_view.values()) / n_cmp if n_cmp else 0.0
    for key in ("complete_within_1pct", "complete_within_5pct", "completeness"):
        out[key] = sum(v[key] * v["n_gt_valid"] for v in per_view.values()) / n_gt if n_gt else 0.0
    for key in ("within_1pct", "within_5pct", "completeness", "median_abs_rel"):
        out[f"view_mean_{key}"] = float(np.mean([v[key] for v in per_view.values()])) if per_view else 0.0
    return out


def main(cameras: str, depths: str, gt_mesh: str, mesh: str, report: str, params: EvaluateMvsParams) -> None:
    """Write ``report`` (JSON): per-view and summary depth accuracy of ``<depths>/<view>.exr`` (channels
    Z, valid; one per view of ``cameras``, the metric cameras.json) against depth rendered from ``gt_mesh``
    with the same cameras, and precision / recall / F-score of ``mesh`` against ``gt_mesh`` at
    ``fscore_threshold_fraction`` x the scene extent (recall over the GT surface that the cameras see)."""
    cams = load_cameras(cameras)
    if not cams:
        raise PipelineError("no views", cameras)
    gt = read_ply(gt_mesh)
    if gt.faces is None or len(gt.faces) == 0:
        raise PipelineError("ground-truth mesh has no faces", gt_mesh)
    est = read_ply(mesh)
    if est.faces is None or len(est.faces) == 0:
        raise PipelineError("estimated mesh has no faces", mesh)
    extent = scene_extent(gt)
    t0 = time.perf_counter()
    scene = gt_scene(gt)
    per_view, gt_depths, gt_valids = {}, [], []
    for cam in cams:
        path = Path(depths) / f"{cam.name}.exr"
        d = read_exr(path, DEPTH, cam)
        gd, gv = gt_depth_for_camera(scene, cam)
        gt_depths.append(gd)
        gt_valids.append(gv)
        per_view[cam.name] = depth_accuracy(d[..., 0], d[..., 1] > 0.5, gd, gv)
        log.info("%s: within 1%% %.3f, 5%% %.3f, completeness %.3f", cam.name, per_view[cam.name]["within_1pct"],
                 per_view[cam.name]["within_5pct"], per_view[cam.name]["completeness"])
    t_depth = time.perf_counter() - t0

    t0 = time.perf_counter()
    visible = None
    if params.recall_visible_only:
        def visible(p):
            return visible_from_cameras(p, cams, gt_depths, gt_valids, params.visibility_rel_tol)
    fractions = sorted(set(params.extra_threshold_fractions) | {params.fscore_threshold_fraction})
    if params.max_distance_fraction <= fractions[-1]:
        raise PipelineError(f"max_distance_fraction {params.max_distance_fraction} must exceed the largest "
                            f"threshold fraction {fractions[-1]}")
    dist = mesh_distances(est, gt, params.n_samples, params.seed, visible, params.max_distance_fraction * extent)
    thr = params.fscore_threshold_fraction * extent
    main_score = fscore_from_distances(dist, thr)
    curve = [{"fraction": fr, **fscore_from_distances(dist, fr * extent)} for fr in fractions]
    vis = dist["gt_visible"]
    t_mesh = time.perf_counter() - t0
    log.info("mesh: precision %.4f recall %.4f F %.4f at %.4f m (1%% of extent %.3f m); %.1f%% of the GT surface "
             "visible", main_score["precision"], main_score["recall"], main_score["fscore"], thr, extent,
             100 * vis.mean() if len(vis) else 0.0)
    write_json(report, {
        "scene_extent_m": extent,
        "scene_extent_definition": "diagonal of the axis-aligned bounding box of the GT mesh vertices",
        "depth": {"summary": _summary(per_view), "views": per_view,
                  "definition": "within_Xpct: fraction of pixels valid in both maps with |d - gt| / gt < X; "
                                "completeness: fraction of GT-valid pixels with a valid estimate; GT depth "
                                "ray-cast from the GT mesh with the evaluated cameras"},
        "mesh": {**main_score, "threshold_fraction": params.fscore_threshold_fraction, "curve": curve,
                 "recall_over": "GT surface visible from >= 1 camera" if params.recall_visible_only else "all GT",
                 "n_samples": params.n_samples, "seed": params.seed,
                 "n_gt_samples_visible": int(vis.sum()), "gt_visible_fraction": float(vis.mean()) if len(vis) else 0.0,
                 "gt_sample_spacing_m": dist["gt_sample_spacing_m"], "est_area_m2": dist["est_area_m2"],
                 "gt_area_m2": dist["gt_area_m2"],
                 "est_to_gt_median_m": float(np.median(dist["d_est"])) if len(dist["d_est"]) else 0.0,
                 "max_distance_m": params.max_distance_fraction * extent,
                 "est_faces": len(est.faces), "est_vertices": len(est.vertices),
                 "gt_faces": len(gt.faces)},
        "timing_s": {"depth": t_depth, "mesh": t_mesh},
    })


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, EvaluateMvsParams, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, EvaluateMvsParams, inputs=("cameras", "depths", "gt_mesh", "mesh"), outputs=("report",))
