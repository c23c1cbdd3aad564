"""Render one view of a Mitsuba XML scene: the photo a camera would write, ground-truth maps, metadata.

Same outputs as render_view.py (toy scenes); the material maps come from the scene's own BSDFs
(hybridscene.render.materials), with a ``known`` channel (1 where the BSDF maps onto the project's BRDF).
"""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import GroundTruthView
from hybridscene.core.params import NoParams as Params
from hybridscene.data.capture import (
    capture_settings,
    render_seed,
    render_settings,
    sampling_settings,
    write_view,
)
from hybridscene.data.scenes import resolve_description

log = logging.getLogger(__name__)


def main(description: str, cameras: str, image: str, gt: str, meta: str, view: str, params: Params) -> None:
    """Render ``view`` of the scene's ``mitsuba_xml`` with the description's render and capture settings."""
    from hybridscene.render.capture import render_radiance
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.materials import material_maps
    from hybridscene.render.scene import load_scene_file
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
    log.info("spp %d, denoise %s (%s)", spp, do_denoise, denoise_why)
    g = render_gbuffer(scene, cam)
    maps = material_maps(scene, cam, g["shape"])

    def guides():
        """Albedo (diffuse + specular; 1 where the BSDF is not the project's) and the normal of the G-buffer."""
        albedo = np.clip(maps["diffuse"] + maps["specular"], 0, 1)
        albedo[~maps["known"]] = 1.0
        return albedo, g["normal"]

    seed_view = render_seed(capture.seed, index)
    shot = render_radiance(scene, cam, spp, integrator, seed_view, guides if do_denoise else None)
    truth = GroundTruthView(shot.radiance, g["depth"], g["valid"], g["normal"], maps["diffuse"], maps["specular"],
                            maps["roughness"], known=maps["known"])
    write_view(image, gt, meta, truth, capture, view, index,
               {"spp": spp, "max_depth": max_depth, "denoised": do_denoise, "rfilter": shot.rfilter,
                "render_seconds": shot.render_seconds, "denoise_seconds": shot.denoise_seconds,
                "render_seed": seed_view, "variant": mi.variant(), "unknown_bsdfs": maps["unknown_bsdfs"]})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description", "cameras"), outputs=("image", "gt", "meta"), extra=("view",))
