"""View-dependent texture: per texel of the textured mesh's atlas, how much the harmonized colours of the views that
see it disagree (their relative spread)."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.appearance.harmonize import vertex_spread
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.colour import luminance
from hybridscene.core.image_io import exr_size, read_rgb, write_grey_preview, write_vd
from hybridscene.core.mesh_io import read_ply
from hybridscene.geometry.texturing import VdTextureParams as Params
from hybridscene.geometry.texturing import check_mesh, fill_unseen, gather_samples, rasterize_atlas

log = logging.getLogger(__name__)


def relative_spread(colours: np.ndarray, weights: np.ndarray, luminance_floor: float) -> np.ndarray:
    """(N,) float32 per texel of the samples ``colours`` (N, K, 3) linear RGB with ``weights`` (N, K) (0 = empty
    slot, :class:`~hybridscene.geometry.texturing.SampleBuffer`): the per-channel standard deviation of the samples
    over their mean, both weighted to luminance (Rec. 709), ``Y(std) / max(Y(mean), luminance_floor)``, clipped to
    [0, 1]; 0 with fewer than 2 samples."""
    mean, std, count = vertex_spread(colours, weights)
    rel = np.where(count >= 2, luminance(std) / np.maximum(luminance(mean), luminance_floor), 0.0)
    return np.clip(np.nan_to_num(rel), 0.0, 1.0).astype(np.float32)


def main(textured: str, texture: str, cameras: str, images: str, vd_texture: str, preview: str,
         params: Params) -> None:
    """Sample ``<images>/<view>.exr`` (the harmonized linear RGB of each view of ``cameras``: exposure and white
    balance made consistent, so what still differs between the views is view dependence or error) at the texels of
    ``textured`` (PLY with s t) at the size of ``texture`` (its atlas), with texture baking's visibility and weights
    (cos / z^2, the ``max_samples`` of highest weight).

    Writes ``vd_texture`` (EXR ``vd``: per texel :func:`relative_spread` of its samples; texels no view sees take the
    nearest seen texel's value) and ``preview`` (grey PNG, white = 0.2 or more). Measured on the toy's six held-out
    views (harmonized inputs): inside the true glossy region the spread averages 0.084, elsewhere 0.052; the mean of
    the harmonization's view-dependent masks, which this replaced, 0.034 and 0.001 (precise, but above 0.03 on a
    tenth of the glossy pixels only). With ULR where the spread is above 0.06 and the hybrid's frames elsewhere the
    mean PSNR after gain is 33.38 dB (ULR 32.88, the hybrid with the masks' texture 30.61)."""
    mesh = read_ply(textured)
    check_mesh(mesh, textured)
    if mesh.uv is None:
        raise ValueError(f"{textured}: the textured mesh has no s t texture coordinates")
    w, h = exr_size(texture)
    cams = load_cameras(cameras)
    by_name = {c.name: c for c in cams}
    texels = rasterize_atlas(mesh, w, h, params.chunk_texels)
    folder = Path(images)

    def load(name: str):
        return read_rgb(folder / f"{name}.exr", by_name[name]), None

    samples = gather_samples(mesh, texels, cams, load, params, channels=3)
    buf = samples.buffer
    spread = np.zeros(len(buf.weight), np.float32)
    step = max(1, params.chunk_texels // buf.weight.shape[1])
    for a in range(0, len(spread), step):  # float64 inside: chunks bound the memory
        spread[a:a + step] = relative_spread(buf.colour[a:a + step], buf.weight[a:a + step], params.luminance_floor)
    seen = samples.to_atlas(buf.seen, False)
    vd = fill_unseen(samples.to_atlas(spread[:, None]), seen)[..., 0]
    quartiles = np.percentile(vd[seen], [25, 50, 75]) if seen.any() else np.zeros(3)
    log.info("%dx%d atlas: %d texels seen, spread quartiles %.4f / %.4f / %.4f", w, h, int(seen.sum()), *quartiles)
    write_vd(vd_texture, vd)
    write_grey_preview(preview, np.clip(vd / 0.2, 0.0, 1.0))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("textured", "texture", "cameras", "images"), outputs=("vd_texture", "preview"))
