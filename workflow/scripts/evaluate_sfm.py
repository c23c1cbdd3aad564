"""Evaluate SfM cameras against the true cameras of a toy scene; cameras of all views in the true frame."""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.data.scenes import read_views
from hybridscene.geometry.align import EvalSfmParams, align_cameras, camera_errors, transform_cameras

log = logging.getLogger(__name__)


def main(cameras: str, truth: str, views: str, report: str, aligned: str, params: EvalSfmParams,
         model: str | None = None, attempts: str | None = None) -> None:
    """Align the estimated ``cameras`` to ``truth`` (Sim3 on the centres of the registered views).

    Writes ``report`` (errors, the Sim3 with scale = metres per SfM unit, reprojection error when the
    COLMAP ``model`` folder is given, SfM's feature-ladder steps and chosen SIFT setting when its
    ``attempts`` JSON is given) and ``aligned``: the aligned estimated cameras of the registered
    views and the true cameras of the held-out views, all in the true (metric) frame.
    """
    split = read_views(views)
    est = load_cameras(cameras)
    gt = {c.name: c for c in load_cameras(truth)}
    missing = sorted(n for n in split["train"] + split["heldout"] if n not in gt)
    if missing:
        raise PipelineError(f"true cameras missing for views {missing}", truth)
    unknown = sorted(c.name for c in est if c.name not in split["train"])
    if unknown:
        raise PipelineError(f"estimated cameras for views that are not train views: {unknown}", cameras)
    try:
        sim = align_cameras(est, [gt[n] for n in split["train"]])
    except ValueError as e:
        raise PipelineError(f"cannot align to the truth: {e}", cameras) from None
    log.info("Sim3 from %d registered views: %.6g metres per SfM unit", len(est), sim.s)
    moved = transform_cameras(sim, est)
    errors = camera_errors(moved, [gt[n] for n in split["train"] + split["heldout"]],
                           extent=params.extent or None)
    summary = errors["summary"]
    log.info("rotation error deg: mean %.3f median %.3f max %.3f; position error / extent: mean %.4f max %.4f",
             summary["rotation_deg"]["mean"], summary["rotation_deg"]["median"], summary["rotation_deg"]["max"],
             summary["position_fraction"]["mean"], summary["position_fraction"]["max"])
    registered = {c.name for c in est}
    unregistered = sorted(n for n in split["train"] if n not in registered)
    if unregistered:
        log.warning("train views without an estimate (left out of %s): %s", aligned, unregistered)
    reprojection = None
    if model:
        from hybridscene.geometry.colmap_utils import model_summary

        reprojection = model_summary(Path(model))["mean_reprojection_error"]
    else:
        log.warning("no COLMAP model given: reprojection error not reported")
    ladder = read_json(attempts) if attempts else None
    if ladder is not None and not (isinstance(ladder, dict) and {"attempts", "chosen"} <= set(ladder)):
        raise PipelineError('expected {"attempts": [...], "chosen": {...}}', attempts)
    write_json(report, {
        "registered": len(est), "total": len(split["train"]), "unregistered": unregistered,
        "rotation_error_deg": summary["rotation_deg"], "position_error_m": summary["position_m"],
        "position_error_fraction": summary["position_fraction"], "focal_error_rel": summary["focal_rel"],
        "scene_extent_m": errors["extent"], "reprojection_error_px": reprojection,
        "sim3": sim.to_dict(), "metres_per_sfm_unit": sim.s,
        "metric_scale_source": "ground-truth alignment",
        "sift_setting": ladder["chosen"] if ladder else None, "sift_attempts": ladder["attempts"] if ladder else None,
        "per_view": errors["per_view"],
    })
    save_cameras(aligned, moved + [gt[n] for n in split["heldout"]])


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, EvalSfmParams, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, EvalSfmParams, inputs=("cameras", "truth", "views", "model", "attempts"),
                  outputs=("report", "aligned"))
