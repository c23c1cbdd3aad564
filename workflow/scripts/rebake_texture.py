"""Rebake the textured mesh's atlas (same mesh, same uv) from other images, e.g. the harmonized ones."""

import logging
import shutil
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import atomic_path
from hybridscene.core.image_io import Texture, exr_size, read_rgb, write_preview, write_texture
from hybridscene.core.mesh_io import read_ply
from hybridscene.geometry.texturing import TextureParams as Params
from hybridscene.geometry.texturing import bake, check_mesh, rasterize_atlas

log = logging.getLogger(__name__)


def main(textured: str, texture: str, cameras: str, images: str, rebaked_mesh: str, rebaked: str, png: str,
         params: Params) -> None:
    """Bake ``<images>/<view>.exr`` (linear R, G, B, the size of each camera in ``cameras``) onto ``textured``
    (PLY with s t) at the size of ``texture`` with the bake of ``texture_mesh`` (weighted median).

    Writes ``rebaked_mesh`` (a copy of ``textured``: the same uv), ``rebaked`` (EXR R, G, B linear, ``seen``)
    and ``png`` (sRGB preview of the atlas)."""
    mesh = read_ply(textured)
    check_mesh(mesh, textured)
    if mesh.uv is None:
        raise PipelineError("textured mesh has no s t texture coordinates", textured)
    cams = load_cameras(cameras)
    folder = Path(images)
    for cam in cams:
        if not (folder / f"{cam.name}.exr").is_file():
            raise PipelineError(f"image of view {cam.name} not found", folder / f"{cam.name}.exr")
    by_name = {c.name: c for c in cams}
    w, h = exr_size(texture)
    log.info("rebaking %s at %dx%d from %d views of %s", textured, w, h, len(cams), folder)
    result = bake(mesh, rasterize_atlas(mesh, w, h, params.chunk_texels), cams,
                  lambda n: read_rgb(folder / f"{n}.exr", by_name[n]), params)
    write_texture(rebaked, Texture(result.rgb, result.seen))
    write_preview(png, result.rgb)
    with atomic_path(rebaked_mesh) as tmp:
        shutil.copyfile(textured, tmp)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("textured", "texture", "cameras", "images"),
                  outputs=("rebaked_mesh", "rebaked", "png"))
