"""Render one view of a Mitsuba XML scene: the photo a camera would write, ground-truth maps, metadata.

Same outputs as render_view.py (toy scenes); the material maps come from the scene's own BSDFs
(hybridscene.render.materials), with a ``known`` channel (1 where the BSDF maps onto the project's BRDF).
"""

import logging
import time

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.params import NoParams as Params
from hybridscene.data.capture import (
    capture_settings,
    capture_variation,
    render_seed,
    render_settings,
    sampling_settings,
    write_capture,
)
from hybridscene.data.scenes import resolve_description

log = logging.getLogger(__name__)


def main(description: str, cameras: str, image: str, gt: str, meta: str, view: str, params: Params) -> None:
    """Render ``view`` of the scene's ``mitsuba_xml`` with the description's render and capture settings."""
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.materials import material_maps
    from hybridscene.render.scene import denoise, load_scene_file, sensor_dict
    from hybridscene.render.variant import use_mitsuba

    desc = resolve_description(description, None)
    index, cam = find_camera(load_cameras(cameras), view, cameras)
    try:
        r, capture = render_settings(desc), capture_settings(desc)
    except PipelineError as e:
        raise PipelineError(e.problem, description) from None
    spp, do_denoise, denoise_why = sampling_settings(r)
    if not desc.get("mitsuba_xml"):
        raise PipelineError("scene description has no 'mitsuba_xml'", description)
    scene = load_scene_file(desc["mitsuba_xml"])
    mi = use_mitsuba()
    max_depth = r.max_depth
    if max_depth == "auto":
        integrator = scene.integrator()
        log.info("max_depth auto: the scene file's integrator (%s)", str(integrator).splitlines()[0])
    else:
        integrator = mi.load_dict({"type": "path", "max_depth": int(max_depth)})
        log.info("max_depth %d from the description", int(max_depth))
    rfilter = "box" if do_denoise else "gaussian"
    log.info("spp %d, denoise %s (%s), reconstruction filter %s", spp, do_denoise, denoise_why, rfilter)
    seed_view = render_seed(capture.seed, index)
    t0 = time.perf_counter()
    rgb = np.array(mi.render(scene, sensor=mi.load_dict(sensor_dict(cam, spp, rfilter)), integrator=integrator,
                             seed=seed_view), dtype=np.float32)[..., :3]
    t_render = time.perf_counter() - t0
    rgb = np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0)
    g = render_gbuffer(scene, cam)
    maps = material_maps(scene, cam, g["shape"])
    if do_denoise:
        albedo = np.clip(maps["diffuse"] + maps["specular"], 0, 1)
        albedo[~maps["known"]] = 1.0
        rgb = denoise(rgb, albedo, g["normal"])
    ev, wb = capture_variation(capture, index)
    log.info("rendered %s in %.2f s; exposure %+.3f EV, white balance %s", view, t_render, ev, np.round(wb, 4))
    write_capture(image, gt, rgb, ev, wb, g["valid"], g["depth"], g["normal"], maps,
                  extra={"known": (maps["known"] & g["valid"]).astype(np.float32)})
    write_json(meta, {"view": view, "view_index": index, "exposure_ev": ev, "white_balance": wb, "spp": spp,
                      "denoised": do_denoise, "rfilter": rfilter, "render_seconds": t_render,
                      "capture_seed": capture.seed, "render_seed": seed_view, "variant": mi.variant(),
                      "unknown_bsdfs": maps["unknown_bsdfs"], "width": cam.width, "height": cam.height})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description", "cameras"), outputs=("image", "gt", "meta"), extra=("view",))
