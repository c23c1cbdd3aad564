"""Render views of the toy scene with Mitsuba: the photos a camera would write, ground-truth maps, metadata.

One job renders a batch of views (``view``: one name or a list, with matching lists of outputs) in one
process: the scene is loaded, the path depth chosen and the kernels compiled once for all of them.

Outputs per view: ``image`` 8-bit sRGB PNG = encode_8bit(radiance * 2**exposure_ev * white_balance); ``gt`` EXR
with R,G,B (linear radiance before exposure and white balance), Z, valid, N.X/N.Y/N.Z (world shading normal) and
diffuse.*, specular.*, roughness.Y of the atlas at the hit (pixel-centre rays; invalid pixels 0; pixels that see
the light, not the material mesh, are invalid; render.capture.mesh_view_maps); ``meta`` JSON with the capture and
render settings actually used. Each view's result depends on its index and the capture seed only, not on the
batch it is rendered in.
"""

import logging
import time

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import read_atlas
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.capture import ToyRenderParams as Params
from hybridscene.data.capture import (
    capture_settings,
    render_seed,
    render_settings,
    sampling_settings,
    write_view,
)
from hybridscene.data.scenes import resolve_description
from hybridscene.data.toy_scene import scene_lights

log = logging.getLogger(__name__)


def _as_list(value) -> list[str]:
    return [value] if isinstance(value, str) else [str(v) for v in value]


def main(mesh: str, atlas: str, cameras: str, description: str, image, gt, meta, view, params: Params) -> None:
    """Render ``view`` (a name or a list of names): photo (PNG), ground truth (EXR) and metadata (JSON) each, at
    the matching entries of ``image``, ``gt``, ``meta``."""
    from hybridscene.render.capture import mesh_view_maps, render_radiance
    from hybridscene.render.scene import auto_max_depth, mesh_shape_index, scene_dict
    from hybridscene.render.variant import use_mitsuba

    t_start = time.perf_counter()
    views, images, gts, metas = (_as_list(v) for v in (view, image, gt, meta))
    if not views or not len(views) == len(images) == len(gts) == len(metas):
        raise PipelineError(f"render_view: {len(views)} views but {len(images)} images, {len(gts)} gt and "
                            f"{len(metas)} meta outputs")
    desc = resolve_description(description, None)
    cams = load_cameras(cameras)
    chosen = [find_camera(cams, v, cameras) for v in views]
    try:
        render, capture = render_settings(desc), capture_settings(desc)
        lights = scene_lights(desc)  # the toy form "light" and the list "lights"
    except PipelineError as e:
        raise PipelineError(e.problem, description) from None
    spp, do_denoise, denoise_why = sampling_settings(render, params.spp, params.denoise)
    max_depth = params.max_depth or render.max_depth

    m = read_ply(mesh)
    if m.faces is None or m.uv is None:
        raise PipelineError("mesh needs faces and s t texture coordinates", mesh)
    atl = read_atlas(atlas).as_dict()

    mi = use_mitsuba()
    base = scene_dict(m, atl, render.a_min, ambient=desc.get("ambient"), lights=lights)
    scene = mi.load_dict(base)  # geometry, materials, lights; sensor and integrator are passed to render
    mesh_idx = mesh_shape_index(scene)

    if max_depth == "auto":
        # From all camera centres and capture.seed only: every view of the capture gets the same depth.
        max_depth, why = auto_max_depth(scene, np.array([c.center for c in cams]), atl,
                                        tol=params.depth_tolerance, seed=capture.seed)
        log.info("max_depth %d (auto): %s", max_depth, why)
    else:
        try:
            max_depth = int(max_depth)
        except (TypeError, ValueError):
            raise PipelineError(f"render.max_depth must be 'auto' or an integer, got {max_depth!r}",
                                description) from None
        why = "from the description / stage parameters"
        log.info("max_depth %d: %s", max_depth, why)
    rr_depth = params.rr_depth or max_depth
    log.info("rr_depth %d (%s)", rr_depth, "stage parameter" if params.rr_depth else "= max_depth: no Russian roulette")
    log.info("spp %d; denoise %s (%s), OIDN quality %s; %d view(s) in this job", spp, do_denoise, denoise_why,
             render.denoise_quality, len(views))
    integrator = mi.load_dict({"type": "path", "max_depth": max_depth, "rr_depth": rr_depth})
    log.info("set-up (scene, path depth) in %.1f s", time.perf_counter() - t_start)

    for (index, cam), name, image_out, gt_out, meta_out in zip(chosen, views, images, gts, metas):
        t_view = time.perf_counter()
        maps = mesh_view_maps(scene, cam, mesh_idx)
        seed_view = render_seed(capture.seed, index)
        shot = render_radiance(scene, cam, spp, integrator, seed_view,
                               (lambda m=maps: (m.guide_albedo, m.guide_normal)) if do_denoise else None,
                               quality=render.denoise_quality)
        write_view(image_out, gt_out, meta_out, maps.ground_truth(shot.radiance), capture, name, index,
                   {"spp": spp, "max_depth": max_depth, "max_depth_reason": why, "rr_depth": rr_depth,
                    "denoised": do_denoise, "rfilter": shot.rfilter, "render_seconds": shot.render_seconds,
                    "denoise_seconds": shot.denoise_seconds, "render_seed": seed_view, "variant": mi.variant()})
        log.info("%s done in %.1f s", name, time.perf_counter() - t_view)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "atlas", "cameras", "description"), outputs=("image", "gt", "meta"),
                  extra=("view",))
