"""Render every view of one dataset configuration in one process (one scene load, one kernel compile).

Input: the configuration (a scene description written by dataset_config.py). Builds its mesh and atlas
(data.toy_scene), path-traces each view with the project's BSDF at the configuration's spp (box filter,
then OIDN with albedo and normal guides), and writes per view, as a toy capture does (data.capture.write_view):
``{capture}/images/{view}.png`` (8-bit sRGB after the view's exposure and white balance),
``{capture}/gt/{view}.exr`` (radiance before them, Z, valid, N, diffuse, specular, roughness) and
``{capture}/meta/{view}.json``; plus the true mesh (with face properties bsdf_id, material_class), the true
cameras and ``stats`` (seconds, material pixels per kind and class, histograms; eval.dataset_report).

Exposure: with ``dataset.exposure_key`` > 0 the configuration's base exposure maps the median luminance of
the material pixels of all its views to that key (a camera's auto exposure for the room); the per-view
offsets of the capture section come on top.
"""

import logging
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import save_cameras
from hybridscene.core.colour import luminance
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.material_classes import GroundTruthParams as Params
from hybridscene.core.mesh_io import write_ply
from hybridscene.data.camera_rig import toy_cameras
from hybridscene.data.capture import capture_settings, render_seed, render_settings, sampling_settings, write_view
from hybridscene.data.dataset import configuration_info
from hybridscene.data.scenes import resolve_description
from hybridscene.data.textures import environment_image
from hybridscene.data.toy_scene import build_toy_scene, face_material_data, part_material_classes
from hybridscene.eval.dataset_report import ViewTally

log = logging.getLogger(__name__)

ENVIRONMENT_WIDTH = 512  # texels of the latitude-longitude environment image


def main(configuration: str, mesh: str, cameras: str, stats: str, capture: str, params: Params) -> None:
    """Render all views of ``configuration`` into the folder ``capture`` (images/, gt/, meta/)."""
    from hybridscene.render.capture import mesh_view_maps, render_radiance
    from hybridscene.render.scene import auto_max_depth, mesh_shape_index, scene_dict
    from hybridscene.render.variant import use_mitsuba

    t_start, cpu_start, load_start = time.perf_counter(), time.process_time(), os.getloadavg()[0]
    desc = resolve_description(configuration, None)
    try:
        info = configuration_info(desc)
        render, cap = render_settings(desc), capture_settings(desc)
        spp, do_denoise, why = sampling_settings(render)
        cams = toy_cameras(desc)
        scene = build_toy_scene(desc, int(info["seed"]))
    except PipelineError as e:
        raise PipelineError(e.problem, configuration) from None
    classes = part_material_classes(scene, params)
    part_kind = [scene.materials[p].get("library", "toy") for p in scene.parts]
    part_class = [classes[p]["material_class"] for p in scene.parts]
    log.info("%s: base room %s, %d parts, %d faces, %d lights, atlas %d^2 (%.0f px/m), %d views %dx%d, built in "
             "%.1f s", info["configuration"], info["base_room"], len(scene.parts), len(scene.mesh.faces),
             len(scene.lights), scene.atlas["diffuse"].shape[0], scene.texel_density, len(cams), cams[0].width,
             cams[0].height, time.perf_counter() - t_start)
    scene.mesh.face_data = face_material_data(scene, params)
    write_ply(mesh, scene.mesh)
    save_cameras(cameras, cams)

    t_load = time.perf_counter()
    mi = use_mitsuba()
    env = environment_image(scene.environment, ENVIRONMENT_WIDTH) if scene.environment else None
    sc = mi.load_dict(scene_dict(scene.mesh, scene.atlas, render.a_min, lights=scene.lights, environment=env,
                                 ambient=desc.get("ambient")))
    mesh_idx = mesh_shape_index(sc)
    if render.max_depth == "auto":
        max_depth, depth_why = auto_max_depth(sc, np.array([c.center for c in cams]), scene.atlas, seed=cap.seed)
    else:
        max_depth, depth_why = int(render.max_depth), "from the configuration"
    log.info("max_depth %d (%s); spp %d, denoise %s (%s), OIDN quality %s", max_depth, depth_why, spp, do_denoise,
             why, render.denoise_quality)
    integrator = mi.load_dict({"type": "path", "max_depth": max_depth, "rr_depth": max_depth})
    t_load = time.perf_counter() - t_load

    tally = ViewTally()
    shots, per_view = [], {"render": 0.0, "denoise": 0.0, "ground_truth": 0.0, "write": 0.0}
    t_views, cpu_views = time.perf_counter(), time.process_time()
    for index, cam in enumerate(cams):
        seed = render_seed(cap.seed, index)
        t0 = time.perf_counter()
        maps = mesh_view_maps(sc, cam, mesh_idx)
        per_view["ground_truth"] += time.perf_counter() - t0
        shot = render_radiance(sc, cam, spp, integrator, seed,
                               (lambda m=maps: (m.guide_albedo, m.guide_normal)) if do_denoise else None,
                               quality=render.denoise_quality)
        truth = maps.ground_truth(shot.radiance)
        pixel_part = np.where(maps.triangle >= 0, scene.face_part[np.maximum(maps.triangle, 0)], -1)
        tally.add(truth, pixel_part, part_kind, part_class)
        per_view["render"] += shot.render_seconds
        per_view["denoise"] += shot.denoise_seconds
        shots.append((truth, seed, shot))
        if (index + 1) % 10 == 0 or index + 1 == len(cams):
            log.info("rendered %d / %d views (%.2f s per view so far)", index + 1, len(cams),
                     (time.perf_counter() - t_views) / (index + 1))

    base_ev, key = cap.base_exposure_ev, float(info["exposure_key"])
    if key > 0:
        lum = np.concatenate([luminance(t.radiance[t.valid]) for t, _, _ in shots])
        median = float(np.median(lum)) if lum.size else 0.0
        auto = math.log2(key / median) if median > 1e-9 else 0.0
        base_ev += float(np.clip(auto, -16, 16))
        log.info("exposure: median material luminance %.4g -> base exposure %+.2f EV (key %.3f)", median, base_ev, key)
    cap_exposed = replace(cap, base_exposure_ev=base_ev)
    t0 = time.perf_counter()
    out = Path(capture)
    for index, (cam, (truth, seed, shot)) in enumerate(zip(cams, shots)):
        write_view(str(out / "images" / f"{cam.name}.png"), str(out / "gt" / f"{cam.name}.exr"),
                   str(out / "meta" / f"{cam.name}.json"), truth, cap_exposed, cam.name, index,
                   {"configuration": info["configuration"], "spp": spp, "max_depth": max_depth,
                    "denoised": do_denoise, "denoise_quality": render.denoise_quality, "rfilter": shot.rfilter,
                    "render_seconds": shot.render_seconds, "denoise_seconds": shot.denoise_seconds,
                    "render_seed": seed, "variant": mi.variant()})
    per_view["write"] = time.perf_counter() - t0
    t_views, cpu_views = time.perf_counter() - t_views, time.process_time() - cpu_views
    n = len(cams)
    total, cpu_total = time.perf_counter() - t_start, time.process_time() - cpu_start
    load = 0.5 * (load_start + os.getloadavg()[0])
    log.info("%d views in %.1f s (%.2f views/s; %.2f views/s with build and set-up; %.2f CPU s per view; "
             "load average %.1f on %d cores)", n, t_views, n / t_views, n / total, cpu_views / n, load,
             os.cpu_count())
    write_json(stats, {"configuration": info["configuration"], "split": info["split"],
                       "base_room": info["base_room"], "views": n, "width": cams[0].width,
                       "height": cams[0].height, "spp": spp, "max_depth": max_depth, "base_exposure_ev": base_ev,
                       "seconds": {"total": total, "build_and_setup": total - t_views, "scene_load": t_load,
                                   "views": t_views, "per_view": {k: v / n for k, v in per_view.items()}},
                       # CPU time of all threads (the machine is shared: wall time depends on the other jobs).
                       "cpu_seconds": {"total": cpu_total, "views": cpu_views}, "load_average": load,
                       "cores": os.cpu_count(),
                       "variant": mi.variant(), "tally": tally.as_dict()})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("configuration",), outputs=("mesh", "cameras", "stats"), extra=("capture",))
