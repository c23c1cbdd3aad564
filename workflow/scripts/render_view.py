"""Render one view of the toy scene with Mitsuba: the photo a camera would write, ground-truth maps, metadata.

Outputs: ``image`` 8-bit sRGB PNG = encode_8bit(radiance * 2**exposure_ev * white_balance); ``gt`` EXR with
R,G,B (linear radiance before exposure and white balance), Z, valid, N.X/N.Y/N.Z (world shading normal) and
diffuse.*, specular.*, roughness.Y sampled from the atlas at the hit uv (pixel-centre rays; invalid pixels 0;
pixels that see the light, not the material mesh, are invalid); ``meta`` JSON with the capture and render
settings actually used.
"""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import GroundTruthView, read_atlas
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

log = logging.getLogger(__name__)

# 2 x 2 stratified sub-pixel offsets: the denoiser's albedo / normal guides are box-filtered like the image.
AUX_OFFSETS = ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75))


def main(mesh: str, atlas: str, cameras: str, description: str, image: str, gt: str, meta: str, view: str,
         params: Params) -> None:
    """Render ``view``: photo (PNG), ground truth (EXR) and metadata (JSON)."""
    from hybridscene.render.capture import render_radiance
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import auto_max_depth, mesh_shape_index, sample_atlas, scene_dict
    from hybridscene.render.variant import use_mitsuba

    desc = resolve_description(description, None)
    cams = load_cameras(cameras)
    index, cam = find_camera(cams, view, cameras)
    try:
        render, capture = render_settings(desc), capture_settings(desc)
    except PipelineError as e:
        raise PipelineError(e.problem, description) from None
    spp, do_denoise, denoise_why = sampling_settings(render, params.spp, params.denoise)
    max_depth = params.max_depth or render.max_depth
    a_min = render.a_min

    m = read_ply(mesh)
    if m.faces is None or m.uv is None:
        raise PipelineError("mesh needs faces and s t texture coordinates", mesh)
    atl = read_atlas(atlas).as_dict()

    mi = use_mitsuba()
    base = scene_dict(m, atl, a_min, light=desc.get("light"), ambient=desc.get("ambient"))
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
    log.info("spp %d; denoise %s (%s)", spp, do_denoise, denoise_why)

    def guides():
        """Albedo (diffuse + specular at the hit, 1 on the emitter) and normal, box-filtered like the image."""
        alb, nrm = np.zeros((cam.height, cam.width, 3), np.float32), np.zeros((cam.height, cam.width, 3), np.float32)
        for off in AUX_OFFSETS:
            gs = render_gbuffer(scene, cam, off)
            on_mesh = gs["valid"] & (gs["shape"] == mesh_idx)
            uv = gs["uv"][on_mesh]
            alb[on_mesh] += np.clip(sample_atlas(atl["diffuse"], uv) + sample_atlas(atl["specular"], uv), 0, 1)
            alb[gs["valid"] & ~on_mesh] += 1.0  # the emitter: OIDN keeps its colour
            nrm += gs["normal"]
        return alb / len(AUX_OFFSETS), nrm / len(AUX_OFFSETS)

    integrator = mi.load_dict({"type": "path", "max_depth": max_depth, "rr_depth": rr_depth})
    seed_view = render_seed(capture.seed, index)
    shot = render_radiance(scene, cam, spp, integrator, seed_view, guides if do_denoise else None)

    g = render_gbuffer(scene, cam)
    valid = g["valid"] & (g["shape"] == mesh_idx)
    uv = g["uv"][valid]
    maps = {}
    for key in ("diffuse", "specular", "roughness"):
        vals = sample_atlas(atl[key], uv).reshape(len(uv), -1)
        plane = np.zeros(valid.shape + (vals.shape[1],), np.float32)
        plane[valid] = vals
        maps[key] = plane
    truth = GroundTruthView(shot.radiance, g["depth"], valid, g["normal"], maps["diffuse"], maps["specular"],
                            maps["roughness"][..., 0])
    write_view(image, gt, meta, truth, capture, view, index,
               {"spp": spp, "max_depth": max_depth, "max_depth_reason": why, "rr_depth": rr_depth,
                "denoised": do_denoise, "rfilter": shot.rfilter, "render_seconds": shot.render_seconds,
                "denoise_seconds": shot.denoise_seconds, "render_seed": seed_view, "variant": mi.variant()})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "atlas", "cameras", "description"), outputs=("image", "gt", "meta"),
                  extra=("view",))
