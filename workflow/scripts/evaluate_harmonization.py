"""Evaluate harmonization on a synthetic scene: diffuse and view-dependent errors against the true radiance, mask
precision and recall (against the glossy material pixels and against the true highlights), cross-view spread,
held-out PSNR of the rebaked mesh, time per view."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.appearance.harmonize import vertex_spread
from hybridscene.appearance.view_statistics import StatsParams, view_statistics
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.image_io import read_ground_truth, read_rgb, read_vd
from hybridscene.core.mesh_io import read_ply
from hybridscene.eval.harmonization_metrics import EvaluateHarmonizeParams as Params
from hybridscene.eval.harmonization_metrics import (
    HarmonizationErrors,
    plot_report,
    spread_summary,
    true_highlights,
    truth_in_view,
    write_report_table,
)
from hybridscene.geometry.texturing import TextureParams, gather_samples, vertex_points

log = logging.getLogger(__name__)

METHODS = ("raw", "baseline", "ours")


def view_truth(true_surface, true_scene, true_cams: dict, cam, true_view, params: Params) -> dict:
    """The ground truth of view ``cam`` in its camera (:func:`truth_in_view`'s dict, with ``highlight``): the true
    highlights are the view's true radiance against the median over all true views that see each point.
    ``true_surface``: the true mesh, ``true_scene`` its ``mesh_scene``; ``true_cams``: name -> true camera;
    ``true_view(name)``: the true view's :func:`read_ground_truth` maps."""
    gt = true_view(cam.name)
    stats, _ = view_statistics(true_surface, list(true_cams.values()), cam.name, lambda n: true_view(n).radiance,
                               StatsParams(mesh_source="ground_truth"))
    highlight = true_highlights(gt.radiance, stats.median, gt.valid & (stats.count > 0), params)
    return truth_in_view(true_scene, true_cams[cam.name], cam, gt.radiance, gt.depth, gt.valid, gt.specular,
                         gt.roughness, params.depth_tolerance, highlight)


def main(cameras: str, true_cameras: str, true_mesh: str, textured: str, texture_report: str, rebaked_report: str,
         raw: str, baseline: str, ours: str, masks: str, infos: str, truth: str, report: str, table: str, plot: str,
         rebaked_source: str, params: Params) -> None:
    """Compare the images of ``raw``, ``baseline`` and ``ours`` (folders of linear ``<view>.exr``, the views of
    ``cameras``) with the true radiance of ``truth`` (folder of ``capture/gt/<view>.exr``, cameras
    ``true_cameras``, mesh ``true_mesh``); ``masks``: folder of ours' ``vd`` masks; ``infos``: folder of the
    harmonize_view ``<view>.json``; ``textured``: the textured mesh (cross-view spread at its vertices);
    ``texture_report`` / ``rebaked_report``: evaluate_texture reports of the raw texture and of the texture
    rebaked from ``rebaked_source`` images.

    Writes ``report`` (JSON), ``table`` (Markdown) and ``plot`` (PNG)."""
    from hybridscene.render.scene import mesh_scene

    cams = load_cameras(cameras)
    true_cams = {c.name: c for c in load_cameras(true_cameras)}
    missing = [c.name for c in cams if c.name not in true_cams]
    if missing:
        raise PipelineError(f"views without a true camera: {missing}", true_cameras)
    folders = {"raw": Path(raw), "baseline": Path(baseline), "ours": Path(ours)}
    true_surface = read_ply(true_mesh)
    scene = mesh_scene(true_surface, "gt")
    errors = HarmonizationErrors(list(METHODS), params)
    gts: dict = {}

    def true_view(name):  # every true view, read once (the other views of the highlight statistics too)
        if name not in gts:
            gts[name] = read_ground_truth(Path(truth) / f"{name}.exr", true_cams[name])
        return gts[name]

    n_highlight = 0
    for k, cam in enumerate(cams):
        t = view_truth(true_surface, scene, true_cams, cam, true_view, params)
        n_highlight += int(t["highlight"].sum())
        images = {m: read_rgb(folders[m] / f"{cam.name}.exr", cam) for m in METHODS}
        mask = read_vd(Path(masks) / f"{cam.name}.exr", cam) > 0.5
        errors.add(cam.name, t, images, mask)
        log.info("view %s (%d/%d): %d true pixels", cam.name, k + 1, len(cams), int(t["valid"].sum()))
    out = errors.summary()
    out["highlight_pixels"] = n_highlight
    log.info("mask: precision %.3f, recall %.3f against the view-dependent material pixels; %.3f, %.3f against "
             "the %d true highlight pixels", out["mask"]["precision"], out["mask"]["recall"],
             out["mask_highlights"]["precision"], out["mask_highlights"]["recall"], n_highlight)
    for m, r in out["methods"].items():
        log.info("%s: diffuse RMSE %.4f, median |log ratio| %.4f; view-dependent RMSE %.4f", m,
                 r["diffuse"].get("rmse", 0), r["diffuse"].get("median_abs_log_ratio", 0),
                 r["view_dependent"].get("rmse", 0))
    raw_d = out["methods"]["raw"]["diffuse"]
    out["improvement_over_raw"] = {m: {"rmse": raw_d["rmse"] / max(r["diffuse"]["rmse"], 1e-12),
                                       "median_abs_log_ratio": raw_d["median_abs_log_ratio"]
                                       / max(r["diffuse"]["median_abs_log_ratio"], 1e-12)}
                                   for m, r in out["methods"].items() if r["diffuse"].get("pixels")}
    # Cross-view spread at the textured mesh's vertices, each method's images.
    mesh = read_ply(textured)
    points = vertex_points(mesh)
    by_name = {c.name: c for c in cams}
    out["spread"] = {}
    for m in METHODS:
        samples = gather_samples(mesh, points, cams, lambda n: (read_rgb(folders[m] / f"{n}.exr", by_name[n]), None),
                                 TextureParams())
        mean, std, count = vertex_spread(samples.buffer.colour, samples.buffer.weight)
        out["spread"][m] = spread_summary(mean, std, count)
        log.info("%s: cross-view spread %s", m, out["spread"][m])
    raw_tex, rebaked = read_json(texture_report)["mean"], read_json(rebaked_report)["mean"]
    out["heldout"] = {"raw": raw_tex, rebaked_source: rebaked}
    out["heldout_psnr"] = {"raw": raw_tex.get("psnr"), rebaked_source: rebaked.get("psnr")}
    # Against the true radiance after one gain for the scene: the textures' own colours, without the held-out
    # photos' own exposure and white balance (which psnr pays for and no texture can know).
    out["heldout_psnr_true"] = {"raw": raw_tex.get("psnr_true"), rebaked_source: rebaked.get("psnr_true")}
    infos_all = [read_json(Path(infos) / f"{c.name}.json") for c in cams]
    secs = {k: [i["seconds"][k] for i in infos_all] for k in ("total", "harmonize", "render", "diffuse", "mask",
                                                              "poisson")}
    out["seconds_per_view"] = {f"median_{k}": float(np.median(v)) for k, v in secs.items()}
    out["seconds_per_view"]["max_total"] = float(np.max(secs["total"]))
    cpu = [i["cpu_seconds"]["harmonize"] for i in infos_all if isinstance(i.get("cpu_seconds"), dict)]
    if cpu:  # process CPU seconds of the harmonization alone (G-buffer excluded), one thread
        out["seconds_per_view"]["median_cpu_harmonize"] = float(np.median(cpu))
        out["seconds_per_view"]["median_cpu_render"] = float(np.median(
            [i["cpu_seconds"]["render"] for i in infos_all if isinstance(i.get("cpu_seconds"), dict)]))
    out["clamped_fraction_max"] = float(max(i["clamped_fraction"] for i in infos_all))
    out["vd_fraction_mean"] = float(np.mean([i["vd_fraction"] for i in infos_all]))
    out["views"] = [c.name for c in cams]
    out["params"] = vars(params)
    write_json(report, out)
    write_report_table(table, out)
    plot_report(plot, out)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "true_cameras", "true_mesh", "textured", "texture_report",
                                        "rebaked_report", "raw", "baseline", "ours", "masks", "infos", "truth"),
                  outputs=("report", "table", "plot"), extra=("rebaked_source",))
