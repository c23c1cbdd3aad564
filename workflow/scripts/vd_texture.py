"""View-dependent texture: per texel of the textured mesh's atlas, the weighted mean of the views' vd masks."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.image_io import exr_size, read_vd, write_grey_preview, write_vd
from hybridscene.core.mesh_io import read_ply
from hybridscene.geometry.texturing import TextureParams as Params
from hybridscene.geometry.texturing import check_mesh, fill_unseen, gather_samples, rasterize_atlas

log = logging.getLogger(__name__)


def main(textured: str, texture: str, cameras: str, masks: str, vd_texture: str, preview: str,
         params: Params) -> None:
    """Bake ``<masks>/<view>.exr`` (``vd`` in [0, 1] of each view of ``cameras``) onto ``textured`` (PLY with
    s t) at the size of ``texture`` (its atlas), with texture baking's visibility and weights
    (cos / z^2, the ``max_samples`` of highest weight).

    Writes ``vd_texture`` (EXR ``vd``: per texel the weighted mean of the masks of the views that see it; texels
    no view sees take the nearest seen texel's value) and ``preview`` (grey PNG, white = view-dependent)."""
    mesh = read_ply(textured)
    check_mesh(mesh, textured)
    if mesh.uv is None:
        raise ValueError(f"{textured}: the textured mesh has no s t texture coordinates")
    w, h = exr_size(texture)
    cams = load_cameras(cameras)
    by_name = {c.name: c for c in cams}
    texels = rasterize_atlas(mesh, w, h, params.chunk_texels)
    folder = Path(masks)

    def load(name: str):
        return read_vd(folder / f"{name}.exr", by_name[name])[..., None], None

    samples = gather_samples(mesh, texels, cams, load, params, channels=1)
    seen = samples.to_atlas(samples.buffer.seen, False)
    vd = fill_unseen(samples.to_atlas(samples.buffer.weighted_mean())[..., :1], seen)[..., 0]
    vd = np.clip(np.nan_to_num(vd), 0.0, 1.0)
    log.info("%dx%d atlas: %d texels seen, mean vd %.4f, %.2f%% of the seen texels above 0.5", w, h,
             int(seen.sum()), float(vd[seen].mean()) if seen.any() else 0.0,
             100.0 * float((vd[seen] > 0.5).mean()) if seen.any() else 0.0)
    write_vd(vd_texture, vd)
    write_grey_preview(preview, vd)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("textured", "texture", "cameras", "masks"), outputs=("vd_texture", "preview"))
