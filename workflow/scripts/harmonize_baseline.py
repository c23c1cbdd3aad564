"""Baseline harmonization of one view (after Huang et al. 2017): a per-channel tone curve fitted to the texture."""

import logging

import numpy as np
from hybridscene.appearance.harmonize import BaselineParams as Params
from hybridscene.appearance.harmonize import tone_curve_harmonize
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_rgb, read_texture, write_harmonized, write_preview
from hybridscene.core.mesh_io import read_ply
from hybridscene.eval.image_metrics import render_textured

log = logging.getLogger(__name__)


def main(image: str, textured: str, texture: str, cameras: str, harmonized: str, preview: str, info: str,
         view: str, params: Params) -> None:
    """Fit ``out = a * I^b`` per channel of ``image`` (linear R, G, B of ``view``) to ``textured`` +
    ``texture`` rendered into the view (observed texels only) and apply it to the whole image.

    Writes ``harmonized`` (EXR linear R, G, B), ``preview`` (PNG: original | rendered texture | harmonized) and
    ``info`` (JSON: a, b and the fitted pixel count per channel)."""
    from hybridscene.render.scene import mesh_scene

    cam = find_camera(load_cameras(cameras), view, cameras)[1]
    img = read_rgb(image, cam)
    mesh = read_ply(textured)
    if mesh.uv is None or mesh.faces is None:
        raise PipelineError("textured mesh needs faces and s t texture coordinates", textured)
    tex = read_texture(texture)
    rendered, covered = render_textured(mesh_scene(mesh, uv=True), cam, tex.channels())
    valid = covered & (rendered[..., 3] >= 0.5) if tex.seen is not None else covered
    out, fit = tone_curve_harmonize(img, rendered[..., :3], valid, params)
    write_harmonized(harmonized, out)
    write_preview(preview, np.concatenate([img, rendered[..., :3], out], axis=1))
    log.info("%s: tone curve a %s, b %s over %s pixels", view, np.round(fit["a"], 3).tolist(),
             np.round(fit["b"], 3).tolist(), fit["pixels"])
    write_json(info, {"view": view, **fit})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("image", "textured", "texture", "cameras"),
                  outputs=("harmonized", "preview", "info"), extra=("view",))
