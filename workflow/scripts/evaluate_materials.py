"""Evaluate the material estimation of one synthetic scene against its truth, with the baselines (issue 11, part 4).

Every view's photograph and statistics go through the networks of ``models`` in this process (``ours`` and the
``no_rp`` ablation by default; ``[ours]`` leaves No RP out everywhere: materials.inference.predict_view); the
per-view maps of each, and the photographs as an all-diffuse material
(``texture``: diffuse = the linear photo, specular 0, roughness 1), are merged onto the true mesh with the given
cameras (geometry.material_merge, the ``merge_materials`` settings), so the Texture baseline is the per-texel
median RGB of the views. Errors (eval.material_metrics): per view on the pixels that the truth, the statistics
and the mesh's G-buffer all call surface (``ours_im``/``no_rp_im``: the per-view maps; ``ours``, ``no_rp``,
``texture``: their atlases looked up through the view; ``constant``: the training set's mean maps), and in the
atlas on the texels some view saw; both on all and on glossy pixels. Then the merge of ours from fewer views
(``view_counts``), seconds per stage, and the re-rendering comparison (eval.material_rerender).

The truth: per view ``<truth>/<view>.exr`` where the view's camera is the true one (dataset configurations),
else (cameras from SfM: the toy pipeline) the true atlas looked up through the view's camera on the true mesh;
the true atlas is ``true_atlas`` or, when none is given, rebuilt from the description (data.toy_scene, the
builder the dataset rendered with; checked against ``mesh``).
"""

import logging
import time
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.colour import decode_8bit, encode_8bit, srgb_to_linear
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.image_io import (
    MaterialAtlas,
    MaterialView,
    read_atlas,
    read_ground_truth,
    read_photo,
    read_rgb,
    read_statistics,
    resize_linear,
    write_photo,
)
from hybridscene.core.mesh_io import read_ply
from hybridscene.core.params import from_mapping
from hybridscene.data.capture import render_settings
from hybridscene.data.scenes import resolve_description
from hybridscene.eval.material_metrics import (
    MAPS,
    Maps,
    MaterialErrors,
    atlas_in_view,
    benchmark_seconds,
    constant_maps,
    covered_texels,
    NETWORK_MODELS,
    evenly_spaced,
    evaluated_methods,
    log_view_seconds,
)
from hybridscene.eval.material_metrics import EvaluateMaterialsParams as Params
from hybridscene.geometry.material_merge import MergeParams, merge_material_views

log = logging.getLogger(__name__)


def same_camera(a, b) -> bool:
    return (a.width, a.height) == (b.width, b.height) and np.allclose(a.K, b.K, atol=1e-6) and \
        np.allclose(a.R, b.R, atol=1e-6) and np.allclose(a.t, b.t, atol=1e-6)


def load_image(folder: Path, cam) -> np.ndarray:
    """(H, W, 3) linear RGB of the view: ``<view>.exr`` (linear) or ``<view>.png`` (8-bit sRGB photo)."""
    exr, png = folder / f"{cam.name}.exr", folder / f"{cam.name}.png"
    if exr.is_file():
        return read_rgb(exr, cam)
    if png.is_file():
        img = decode_8bit(read_photo(png))
        if img.shape != (cam.height, cam.width, 3):
            raise PipelineError(f"expected {cam.width}x{cam.height}, got {img.shape}", png)
        return img
    raise PipelineError(f"no image of view {cam.name} (.exr or .png)", folder)


def true_scene(description: dict, mesh, true_atlas: str):
    """(MaterialAtlas, how) of the scene: ``true_atlas`` when given, else rebuilt from the description."""
    if true_atlas:
        return read_atlas(true_atlas, coverage=False), f"read from {true_atlas}"
    from hybridscene.data.dataset import configuration_info
    from hybridscene.data.toy_scene import build_toy_scene

    built = build_toy_scene(description, int(configuration_info(description)["seed"]))
    if not (np.array_equal(built.mesh.faces, mesh.faces) and np.allclose(built.mesh.vertices, mesh.vertices)
            and mesh.uv is not None and np.allclose(built.mesh.uv, mesh.uv)):
        raise PipelineError("the mesh rebuilt from the description differs from the true mesh (vertices, faces "
                            "or uv): the true atlas cannot be rebuilt")
    a = built.atlas
    return MaterialAtlas(a["diffuse"], a["specular"], a["roughness"]), "rebuilt from the description (data.toy_scene)"


def view_truth(cam, true_cam, truth: Path, atlas_true: MaterialAtlas, gbuffer: dict):
    """(true maps of the view, (H, W) bool valid, source): ``<truth>/<view>.exr`` when ``cam`` is the capture's
    camera ``true_cam``, else (an estimated camera: SfM) the true atlas looked up through ``gbuffer`` (the true
    mesh seen by ``cam``)."""
    if true_cam is not None and same_camera(cam, true_cam):
        gt = read_ground_truth(truth / f"{cam.name}.exr", cam)
        return Maps(gt.diffuse, gt.specular, gt.roughness), gt.valid, "capture ground truth"
    return atlas_in_view(atlas_true, gbuffer), gbuffer["valid"], "true atlas through the view's camera"


def grey(values: np.ndarray) -> np.ndarray:
    """(H, W) values in [0, 1] -> (H, W, 3) linear RGB that displays as that grey level."""
    return np.repeat(srgb_to_linear(np.clip(values, 0, 1))[..., None], 3, axis=-1).astype(np.float32)


def maps_strip(maps, size: tuple[int, int] | None = None) -> np.ndarray:
    """(h, 3 w, 3) linear: diffuse | specular | roughness (grey), each resized to ``size`` (w, h) if given."""
    panels = [np.asarray(maps.diffuse, np.float32), np.asarray(maps.specular, np.float32), grey(maps.roughness)]
    if size is not None:
        panels = [resize_linear(p, *size) for p in panels]
    return np.concatenate(panels, axis=1)


def main(description: str, mesh: str, cameras: str, true_cameras: str, truth: str, images: str, stats: str,
         weights_ours: str, means: str, report: str, preview_atlas: str, preview_views: str,
         preview_rerender: str, params: Params, name: str = "", merge: dict | None = None,
         predict: dict | None = None, true_atlas: str = "", stats_benchmark: str = "", stats_log: str = "",
         weights_no_rp: str = "") -> None:
    """Evaluate the scene ``name`` (see the module docstring).

    Inputs: ``description`` (scene YAML), ``mesh`` (true mesh PLY with s t), ``cameras`` (cameras.json of the
    views evaluated, true frame), ``true_cameras`` (the capture's), ``truth`` (folder of ``<view>.exr``
    GroundTruthView), ``images`` (folder: linear ``.exr`` or 8-bit ``.png``), ``stats`` (folder of
    ``material_stats`` EXRs with geometry), ``weights_ours`` / ``weights_no_rp`` (network files of the networks
    ``params.models``; ``weights_no_rp`` unused, may be empty, without no_rp), ``means`` (JSON
    of the training set's mean maps), optional ``true_atlas`` (EXR), ``stats_benchmark`` / ``stats_log``
    (Snakemake benchmark and log of the statistics, file or folder; read where they exist); ``merge`` and
    ``predict``: the merge_materials and predict_materials settings (of the latter the networks' ``scale`` and
    ``precision``; the models and weights are this stage's).

    Outputs: ``report`` (JSON), ``preview_atlas`` (PNG: rows truth, ours, no_rp, texture; columns D, S, R),
    ``preview_views`` (PNG of the first view: photo row, then truth, ours, ours_im, no_rp, no_rp_im, texture,
    constant), ``preview_rerender`` (PNG: per lighting, the first input and novel view of truth, ours, no_rp,
    texture; a 1-pixel placeholder without re-rendering); the rows and columns of a network not in
    ``params.models`` are left out.
    """
    from hybridscene.core.threads import torch_device
    from hybridscene.materials.inference import PredictParams, predict_view
    from hybridscene.materials.training import load_weights
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    t_start = time.perf_counter()
    name = name or Path(description).stem
    desc = resolve_description(description, None)
    m = read_ply(mesh)
    if m.uv is None:
        raise PipelineError("the true mesh has no texture coordinates (s, t)", mesh)
    cams = load_cameras(cameras)
    if not cams:
        raise PipelineError("no views", cameras)
    true_cams = {c.name: c for c in load_cameras(true_cameras)}
    atlas_true, how = true_scene(desc, m, true_atlas)
    size = (atlas_true.diffuse.shape[1], atlas_true.diffuse.shape[0])
    merge_params = from_mapping(MergeParams, merge or {}, "merge_materials")
    pp = from_mapping(PredictParams, predict or {}, "predict_materials")
    mean_maps = read_json(means)
    log.info("%s: %d views, true atlas %dx%d %s; glossy: specular luminance > %g and roughness < %g", name,
             len(cams), size[0], size[1], how, params.glossy_specular, params.glossy_roughness)

    models = [k for k in NETWORK_MODELS if k in params.models]
    weights = {k: w for k, w in zip(NETWORK_MODELS, (weights_ours, weights_no_rp)) if k in models}
    missing = [k for k, w in weights.items() if not w]
    if missing:
        raise PipelineError(f"evaluate_materials.models names {', '.join(missing)} but no weights file was given")
    log.info("networks evaluated: %s (evaluate_materials.models)", ", ".join(models))
    device = torch_device()
    nets = {k: load_weights(w, device) for k, w in weights.items()}
    scene = mesh_scene(m, uv=True)
    views = {k: {} for k in (*models, "texture")}
    truths, masks, gbufs = {}, {}, {}
    predict_seconds = {k: [] for k in models}
    truth_source = set()
    t_predict = time.perf_counter()
    for i, cam in enumerate(cams):
        st = read_statistics(Path(stats) / f"{cam.name}.exr", cam, geometry=True)
        image = load_image(Path(images), cam)
        for k, (n, net_params, _) in nets.items():
            views[k][cam.name], seconds = predict_view(n, net_params, cam, image, st, device, scale=pp.scale,
                                                       precision=pp.precision)
            predict_seconds[k].append(seconds)
        views["texture"][cam.name] = MaterialView(np.clip(image, 0, 1), np.zeros_like(image),
                                                  np.ones(image.shape[:2], np.float32), st.valid.copy())
        g = render_gbuffer(scene, cam)
        gbufs[cam.name] = {"valid": g["valid"], "uv": g["uv"]}
        truths[cam.name], valid, source = view_truth(cam, true_cams.get(cam.name), Path(truth), atlas_true, g)
        truth_source.add(source)
        masks[cam.name] = valid & st.valid & g["valid"]
        if (i + 1) % 10 == 0 or i + 1 == len(cams):
            log.info("predicted %d / %d views (%s per view)", i + 1, len(cams),
                     ", ".join(f"{k} {np.mean(v):.2f} s" for k, v in predict_seconds.items()))
    t_predict = time.perf_counter() - t_predict
    log.info("per-view truth: %s", ", ".join(sorted(truth_source)))

    merged, merge_seconds = {}, {}
    for k, by_view in views.items():
        res = merge_material_views(m, cams, by_view.__getitem__, size, merge_params, path=mesh)
        merged[k], merge_seconds[k] = res.atlas, res.seconds
        log.info("%s: merged %d views in %.1f s", k, len(cams), res.seconds)

    # Per view: each method on the pixels every source calls surface.
    per_view_errors = MaterialErrors(params)
    per_view = {}
    const = None
    for cam in cams:
        if const is None or const.roughness.shape != (cam.height, cam.width):
            const = constant_maps(mean_maps, (cam.height, cam.width))
        est = {**{k: atlas_in_view(merged[k], gbufs[cam.name]) for k in merged},
               **{f"{k}_im": views[k][cam.name] for k in models}, "constant": const}
        est = {k: est[k] for k in evaluated_methods(models)}
        per_view[cam.name] = per_view_errors.add(est, truths[cam.name], masks[cam.name], f"view {cam.name}")

    # Atlas: the texels every merge saw (one visibility: they are the same texels).
    covered = covered_texels(merged.values())
    atlas_errors = MaterialErrors(params)
    atlas_errors.add({**{k: merged[k] for k in merged},
                      "constant": constant_maps(mean_maps, covered.shape)}, atlas_true, covered, "atlas")

    # Fewer views: the merge's seconds and the atlas error of ours against the view count.
    by_count = []
    for k in sorted({c for c in params.view_counts if c < len(cams)}):
        sub = evenly_spaced(cams, k)
        res = merge_material_views(m, sub, views["ours"].__getitem__, size, merge_params, path=mesh)
        cov = res.atlas.coverage > 0
        e = MaterialErrors(params)
        e.add({"ours": res.atlas}, atlas_true, cov, f"atlas of {k} views")
        by_count.append({"views": k, "seconds": res.seconds, "seconds_per_view": res.seconds / k,
                         "covered_fraction": float(cov.sum() / max(int((merged['ours'].coverage > 0).sum()), 1)),
                         "atlas": {s: v["ours"] for s, v in e.result().items()}})
    by_count.append({"views": len(cams), "seconds": merge_seconds["ours"],
                     "seconds_per_view": merge_seconds["ours"] / len(cams), "covered_fraction": 1.0,
                     "atlas": {s: v["ours"] for s, v in atlas_errors.result().items()}})

    stats_per_view = benchmark_seconds(stats_benchmark) if stats_benchmark else []
    bench = (sum(stats_per_view) / len(cams)) if stats_per_view else None
    log_secs = log_view_seconds(stats_log) if stats_log else []
    pred = {k: float(np.mean(v)) for k, v in predict_seconds.items()}
    seconds = {
        "statistics": {"per_view_benchmark": bench, "per_view_compute": float(np.mean(log_secs)) if log_secs else None,
                       "source": [p for p in (stats_benchmark, stats_log) if p]},
        "prediction": {"per_view": pred, "all_views_wall": t_predict},
        "merge": {k: {"seconds": v, "per_view": v / len(cams)} for k, v in merge_seconds.items()},
        "merge_by_view_count": by_count,
        "pixels_per_view": int(cams[0].width * cams[0].height),
        "device": str(device), "network_scale": pp.scale, "precision": pp.precision,
    }
    stat_s = bench if bench is not None else (seconds["statistics"]["per_view_compute"] or 0.0)
    seconds["ours_per_view"] = {"statistics": stat_s, "prediction": pred["ours"],
                                "merge": merge_seconds["ours"] / len(cams),
                                "total": stat_s + pred["ours"] + merge_seconds["ours"] / len(cams),
                                "statistics_measured": bench is not None or bool(log_secs)}

    out = {"scene": name, "views": len(cams), "view_size": [cams[0].width, cams[0].height], "atlas_size": list(size),
           "true_atlas": how, "per_view_truth": sorted(truth_source),
           "thresholds": {"glossy_specular": params.glossy_specular, "glossy_roughness": params.glossy_roughness},
           "models": models,
           "weights": {k: {"file": w, "step": nets[k][2].get("step"), "total_steps": nets[k][2].get("total_steps")}
                       for k, w in weights.items()},
           "constant": {k: mean_maps[k] for k in (*MAPS, "pixels", "views") if k in mean_maps},
           "view": per_view_errors.result(), "atlas": atlas_errors.result(),
           "atlas_texels": {"covered": int(covered.sum()), "total": int(covered.size)},
           "per_view": per_view, "seconds": seconds}
    for level in ("view", "atlas"):
        r = out[level]["all"]
        log.info("%s MSE (D / S / R): %s", level, "; ".join(
            f"{k} {r[k]['diffuse']:.4f} / {r[k]['specular']:.4f} / {r[k]['roughness']:.4f}" for k in r))

    # Previews.
    pw = (params.preview_texels, params.preview_texels)
    write_photo(preview_atlas, encode_8bit(np.concatenate([maps_strip(a, pw) for a in
                                                           (atlas_true, *(merged[k] for k in models),
                                                            merged["texture"])], axis=0)))
    first = cams[0]
    img = load_image(Path(images), first)
    est0 = [truths[first.name]]
    for k in models:
        est0 += [atlas_in_view(merged[k], gbufs[first.name]), views[k][first.name]]
    est0 += [atlas_in_view(merged["texture"], gbufs[first.name]), constant_maps(mean_maps, img.shape[:2])]
    rows = [np.concatenate([img, np.zeros_like(img), np.zeros_like(img)], axis=1)] + [maps_strip(e) for e in est0]
    write_photo(preview_views, encode_8bit(np.concatenate(rows, axis=0)))

    if params.rerender:
        from hybridscene.eval.material_rerender import rerender_scores
        from hybridscene.render.scene import auto_max_depth

        render = render_settings(desc)
        if render.max_depth == "auto":
            max_depth, _ = auto_max_depth(mi_scene_for_depth(m, atlas_true, render.a_min),
                                          np.array([c.center for c in cams]), atlas_true.as_dict())
        else:
            max_depth = int(render.max_depth)
        rep, prev = rerender_scores(m, atlas_true.as_dict(), {k: merged[k].as_dict() for k in merged}, desc, cams,
                                    render.a_min, max_depth, render.denoise_quality, params)
        out["rerender"] = {"spp": params.rerender_spp, "max_depth": max_depth, **rep}
        strip = [np.concatenate(imgs, axis=1) for lname in prev
                 for imgs in zip(*[prev[lname][k] for k in ("truth", *models, "texture")])]
        # Input and novel views may differ in size (undistorted input cameras): rows padded to the widest.
        width = max(row.shape[1] for row in strip)
        strip = [np.pad(row, ((0, 0), (0, width - row.shape[1]), (0, 0))) for row in strip]
        write_photo(preview_rerender, np.round(np.concatenate(strip, axis=0) * 255).astype(np.uint8))
    else:
        write_photo(preview_rerender, np.zeros((1, 1, 3), np.uint8))
    out["seconds"]["total"] = time.perf_counter() - t_start
    write_json(report, out)


def mi_scene_for_depth(mesh, atlas, a_min):
    """The loaded Mitsuba scene of ``mesh`` with ``atlas`` (for :func:`auto_max_depth`)."""
    from hybridscene.render.scene import scene_dict
    from hybridscene.render.variant import use_mitsuba

    return use_mitsuba().load_dict(scene_dict(mesh, atlas.as_dict(), a_min))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description", "mesh", "cameras", "true_cameras", "truth", "images", "stats",
                                        "weights_ours", "weights_no_rp", "means"),
                  outputs=("report", "preview_atlas", "preview_views", "preview_rerender"),
                  extra=("name", "true_atlas", "stats_benchmark", "stats_log"))
