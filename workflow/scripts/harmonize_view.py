"""Harmonize one view: diffuse gains towards the textured mesh, view-dependent mask, Poisson re-injection."""

import logging
import time

import numpy as np
from hybridscene.appearance.harmonize import HarmonizeParams as Params
from hybridscene.appearance.harmonize import harmonize_image, interpolate_vertex_values
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_rgb, read_texture, write_harmonized, write_preview, write_vd
from hybridscene.core.mesh_io import read_ply
from hybridscene.eval.image_metrics import render_textured

log = logging.getLogger(__name__)

STD = ("std_r", "std_g", "std_b")


def reference_in_view(scene, mesh, tex, std: np.ndarray, cam):
    """The textured mesh seen from ``cam``: ``scene`` (its :func:`~hybridscene.render.scene.mesh_scene` with uv),
    ``mesh`` (faces), ``tex`` (:class:`~hybridscene.core.image_io.Texture`), ``std`` (V, 3) per-vertex colour spread.
    Returns ((H, W, C) rendered texture, linear RGB (+ seen), (H, W) bool valid: on the mesh and, where the texture
    has ``seen``, seen; (H, W) spread: the largest channel of the interpolated ``std``)."""
    from hybridscene.render.gbuffer import render_gbuffer

    g = render_gbuffer(scene, cam)
    rendered, covered = render_textured(None, cam, tex.channels(), gbuffer=g)
    valid = covered & (rendered[..., 3] >= 0.5) if tex.seen is not None else covered
    spread = interpolate_vertex_values(std, mesh.faces, g["triangle"], g["barycentric"]).max(axis=-1)
    return rendered, valid, spread


def main(image: str, textured: str, texture: str, variance: str, cameras: str, harmonized: str, mask: str,
         preview: str, info: str, view: str, params: Params) -> None:
    """Harmonize ``image`` (linear R, G, B of ``view``, the size of its camera in ``cameras``) towards
    ``textured`` (PLY with s t) + ``texture`` (EXR R, G, B, seen) rendered into the view, leaving out the pixels
    of high colour spread in ``variance`` (the variance mesh: the same vertices with ``std_r/g/b``; "": none).

    Writes ``harmonized`` (EXR linear R, G, B), ``mask`` (EXR ``vd``: 1 view-dependent, 0 diffuse), ``preview``
    (PNG: original | rendered texture | harmonized | mask) and ``info`` (JSON: global gain, clamped, used and
    view-dependent fractions, seconds per step)."""
    t0 = time.perf_counter()
    cam = find_camera(load_cameras(cameras), view, cameras)[1]
    img = read_rgb(image, cam)
    mesh = read_ply(textured)
    if mesh.uv is None or mesh.faces is None:
        raise PipelineError("textured mesh needs faces and s t texture coordinates", textured)
    std = np.zeros((len(mesh.vertices), 3), np.float32)
    if variance:
        var = read_ply(variance)
        if len(var.vertices) != len(mesh.vertices) or not all(k in (var.vertex_data or {}) for k in STD):
            raise PipelineError(f"variance mesh must have the {len(mesh.vertices)} vertices of {textured} and the "
                                f"vertex properties {', '.join(STD)}", variance)
        std = np.stack([var.vertex_data[k] for k in STD], axis=1)
    tex = read_texture(texture)
    from hybridscene.render.scene import mesh_scene

    t1, c1 = time.perf_counter(), time.process_time()
    rendered, valid, spread = reference_in_view(mesh_scene(mesh, uv=True), mesh, tex, std, cam)
    t2, c2 = time.perf_counter(), time.process_time()
    out, vd, summary = harmonize_image(img, rendered[..., :3], valid, spread, params)
    t3 = time.perf_counter()
    write_harmonized(harmonized, out)
    write_vd(mask, vd.astype(np.float32))
    grey = np.repeat(vd.astype(np.float32)[..., None], 3, axis=-1)
    write_preview(preview, np.concatenate([img, rendered[..., :3], out, grey], axis=1))
    summary["seconds"].update({"load": t1 - t0, "render": t2 - t1, "harmonize": t3 - t2,
                               "total": time.perf_counter() - t0})
    summary["cpu_seconds"] = {"render": c2 - c1, "harmonize": summary["cpu_seconds"]}
    summary.update({"view": view, "width": cam.width, "height": cam.height,
                    "valid_fraction": float(valid.mean())})
    log.info("%s: global gain %s, %.1f%% of the pixels used, %.2f%% gains clamped, %.2f%% view-dependent; "
             "render %.2f s, harmonize %.2f s (diffuse %.2f, mask %.2f, Poisson %.2f)", view,
             np.round(summary["global_gain"], 3).tolist(), 100 * summary["used_fraction"],
             100 * summary["clamped_fraction"], 100 * summary["vd_fraction"], t2 - t1, t3 - t2,
             summary["seconds"]["diffuse"], summary["seconds"]["mask"], summary["seconds"]["poisson"])
    write_json(info, summary)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("image", "textured", "texture", "variance", "cameras"),
                  outputs=("harmonized", "mask", "preview", "info"), extra=("view",))
