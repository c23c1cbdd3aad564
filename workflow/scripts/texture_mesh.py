"""Texture the global mesh: xatlas unwrap, multi-view weighted-median bake of the linear train images."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import Texture, read_rgb, write_preview, write_texture
from hybridscene.core.mesh_io import read_ply, write_obj, write_ply
from hybridscene.geometry.texturing import TextureParams, bake_texture, check_mesh

log = logging.getLogger(__name__)

Params = TextureParams


def main(mesh: str, cameras: str, images: str, textured: str, texture: str, obj: str, params: Params) -> None:
    """Bake ``<images>/<view>.exr`` (linear R, G, B, the size of each camera in ``cameras``, metric frame)
    onto ``mesh`` (PLY, metres).

    Writes ``textured`` (PLY with per-vertex s t, vertices split at seams, normals), ``texture`` (EXR:
    R, G, B linear weighted median; ``seen`` 1 = observed by a view, 0 = filled from the nearest observed
    texel) and ``obj`` (Wavefront OBJ + ``<stem>.mtl`` + ``<stem>.png``, the sRGB texture, beside it).
    """
    m = read_ply(mesh)
    check_mesh(m, mesh)
    cams = load_cameras(cameras)
    if not cams:
        raise PipelineError("no views", cameras)
    folder = Path(images)
    for cam in cams:
        if not (folder / f"{cam.name}.exr").is_file():
            raise PipelineError(f"image of view {cam.name} not found", folder / f"{cam.name}.exr")
    log.info("texturing %s (%d vertices, %d faces) from %d views of %s", mesh, len(m.vertices), len(m.faces),
             len(cams), cameras)
    by_name = {c.name: c for c in cams}

    def load(name: str) -> np.ndarray:
        return read_rgb(folder / f"{name}.exr", by_name[name])

    out_mesh, result = bake_texture(m, cams, load, params)
    unused = [n for n, c in result.contributions.items() if c == 0]
    if unused:
        log.info("views that contributed no texel: %s", unused)
    rgb = result.rgb
    write_texture(texture, Texture(rgb, result.seen))
    write_ply(textured, out_mesh)
    obj_path = Path(obj)
    png_name = obj_path.with_suffix(".png").name
    write_preview(obj_path.with_suffix(".png"), rgb)
    write_obj(obj_path, out_mesh, png_name)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "cameras", "images"), outputs=("textured", "texture", "obj"))
