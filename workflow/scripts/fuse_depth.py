"""Fuse the filtered depth maps into one coloured point cloud with normals (pycolmap.stereo_fusion, CPU)."""

import logging
import shutil
import tempfile
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.colour import encode_8bit
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import read_depth, read_photo, read_rgb
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from hybridscene.geometry.colmap_dense import FusionParams as Params
from hybridscene.geometry.colmap_dense import run_fusion, write_workspace

log = logging.getLogger(__name__)


def _colours(folder: Path, cam) -> np.ndarray:
    """(H, W, 3) uint8 sRGB of ``cam`` from ``<folder>/<view>.exr`` (linear) or ``.png`` (8-bit sRGB)."""
    exr, png = folder / f"{cam.name}.exr", folder / f"{cam.name}.png"
    if exr.exists():
        return encode_8bit(read_rgb(exr, cam))
    img = read_photo(png)
    if img.shape[:2] != (cam.height, cam.width):
        raise PipelineError(f"image is {img.shape[1]}x{img.shape[0]}, camera {cam.width}x{cam.height}",
                            png)
    return img


def main(cameras: str, images: str, depths: str, fused: str, params: Params) -> None:
    """``cameras`` (metric), ``images`` (folder of ``<view>.exr`` linear or ``<view>.png`` sRGB colours),
    ``depths`` (folder of filtered ``<view>.exr``: Z, valid, N.X/N.Y/N.Z) -> ``fused`` PLY (x y z metres,
    nx ny nz world normals, red green blue sRGB). Views without a depth file are skipped (logged)."""
    cams = load_cameras(cameras)
    dfolder, ifolder = Path(depths), Path(images)
    used = []
    for c in cams:
        if (dfolder / f"{c.name}.exr").exists():
            used.append(c)
        else:
            log.warning("%s: no depth map %s, skipped", c.name, dfolder / f"{c.name}.exr")
    if len(used) < 2:
        raise PipelineError(f"fusion needs depth maps of >= 2 views, found {len(used)}", depths)

    def load_view(c):  # one view at a time: the workspace is written view by view (write_workspace)
        dm = read_depth(dfolder / f"{c.name}.exr", c, normals=True)
        return _colours(ifolder, c), dm.z, dm.normals

    out = Path(fused)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.stem}.fusion-", dir=out.parent))
    try:
        write_workspace(work / "dense", used, load_view, overlap_samples=params.overlap_samples,
                        overlap_tol=params.max_depth_error, seed=params.seed,
                        overlap_views=params.check_num_images,
                        overlap_points_per_pair=params.overlap_points_per_pair)
        # 1 thread: reproducible (run_fusion)
        run_fusion(work / "dense", work / "fused.ply", params.min_num_pixels, params.max_reproj_error,
                   params.max_depth_error, params.max_normal_error, params.check_num_images, params.cache_gb)
        cloud = read_ply(work / "fused.ply")
        if len(cloud.vertices) == 0:
            raise PipelineError("stereo fusion produced no points (depth maps inconsistent?)", depths)
        finite = np.all(np.isfinite(cloud.vertices), axis=1)
        if cloud.normals is not None:
            finite &= np.all(np.isfinite(cloud.normals), axis=1)
        log.info("fused %d points from %d views (%d non-finite dropped)", int(finite.sum()), len(used),
                 int((~finite).sum()))
        write_ply(fused, Mesh(cloud.vertices[finite], normals=None if cloud.normals is None else cloud.normals[finite],
                              colors_srgb=None if cloud.colors_srgb is None else cloud.colors_srgb[finite]))
    finally:
        shutil.rmtree(work, ignore_errors=True)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "images", "depths"), outputs=("fused",))
