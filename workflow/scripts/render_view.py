"""Render one view of the toy scene with Mitsuba: the photo a camera would write, ground-truth maps, metadata.

Outputs: ``image`` 8-bit sRGB PNG = encode_8bit(radiance * 2**exposure_ev * white_balance); ``gt`` EXR with
R,G,B (linear radiance before exposure and white balance), Z, valid, N.X/N.Y/N.Z (world shading normal) and
diffuse.*, specular.*, roughness.Y sampled from the atlas at the hit uv (pixel-centre rays; invalid pixels 0;
pixels that see the light, not the material mesh, are invalid); ``meta`` JSON with the capture and render
settings actually used.
"""

import logging
import time

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_atlas
from hybridscene.core.mesh_io import read_ply
from hybridscene.data.capture import ToyRenderParams as Params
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

# 2 x 2 stratified sub-pixel offsets: the denoiser's albedo / normal guides are box-filtered like the image.
AUX_OFFSETS = ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75))


def main(mesh: str, atlas: str, cameras: str, description: str, image: str, gt: str, meta: str, view: str,
         params: Params) -> None:
    """Render ``view``: photo (PNG), ground truth (EXR) and metadata (JSON)."""
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import auto_max_depth, mesh_shape_index, sample_atlas, scene_dict, sensor_dict
    from hybridscene.render.scene import denoise as oidn_denoise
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
    seed_view = render_seed(capture.seed, index)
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
    rfilter = "box" if do_denoise else "gaussian"
    log.info("reconstruction filter %s (%s)", rfilter,
             "uncorrelated pixel noise for the denoiser" if do_denoise else "Mitsuba's default, no denoiser")

    integrator = mi.load_dict({"type": "path", "max_depth": max_depth, "rr_depth": rr_depth})
    sensor = mi.load_dict(sensor_dict(cam, spp, rfilter))
    t0 = time.perf_counter()
    rgb = np.array(mi.render(scene, sensor=sensor, integrator=integrator, seed=seed_view), dtype=np.float32)[..., :3]
    t_render = time.perf_counter() - t0
    if not np.all(np.isfinite(rgb)):
        bad = int(np.sum(~np.isfinite(rgb)))
        log.warning("%d non-finite radiance values set to 0", bad)
        rgb = np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0)
    log.info("rendered %s %dx%d at %d spp in %.2f s (%s)", view, cam.width, cam.height, spp, t_render, mi.variant())

    g = render_gbuffer(scene, cam)
    valid = g["valid"] & (g["shape"] == mesh_idx)
    t_denoise = 0.0
    if do_denoise:
        t1 = time.perf_counter()
        alb, nrm = np.zeros_like(rgb), np.zeros_like(rgb)
        for off in AUX_OFFSETS:
            gs = render_gbuffer(scene, cam, off)
            on_mesh = gs["valid"] & (gs["shape"] == mesh_idx)
            uv = gs["uv"][on_mesh]
            alb[on_mesh] += np.clip(sample_atlas(atl["diffuse"], uv) + sample_atlas(atl["specular"], uv), 0, 1)
            alb[gs["valid"] & ~on_mesh] += 1.0  # the emitter: OIDN keeps its colour
            nrm += gs["normal"]
        rgb = oidn_denoise(rgb, alb / len(AUX_OFFSETS), nrm / len(AUX_OFFSETS))
        t_denoise = time.perf_counter() - t1
        log.info("denoised (OIDN, albedo + normal guides from %d sub-pixel G-buffers) in %.2f s",
                 len(AUX_OFFSETS), t_denoise)

    ev, wb = capture_variation(capture, index)
    log.info("capture: exposure %+.3f EV, white balance %s", ev, np.round(wb, 4).tolist())
    uv = g["uv"][valid]
    maps = {}
    for key in ("diffuse", "specular", "roughness"):
        vals = sample_atlas(atl[key], uv).reshape(len(uv), -1)
        plane = np.zeros(valid.shape + (vals.shape[1],), np.float32)
        plane[valid] = vals
        maps[key] = plane
    write_capture(image, gt, rgb, ev, wb, valid, g["depth"], g["normal"], maps)
    write_json(meta, {"view": view, "view_index": index, "exposure_ev": ev, "white_balance": wb,
                      "spp": spp, "max_depth": max_depth, "max_depth_reason": why, "rr_depth": rr_depth,
                      "denoised": do_denoise, "rfilter": rfilter, "render_seconds": t_render,
                      "denoise_seconds": t_denoise, "capture_seed": capture.seed, "render_seed": seed_view,
                      "variant": mi.variant(), "width": cam.width, "height": cam.height})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "atlas", "cameras", "description"), outputs=("image", "gt", "meta"),
                  extra=("view",))
