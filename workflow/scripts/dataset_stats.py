"""Reprojected statistics of every view of one dataset configuration (the training inputs of the material networks).

As ``material_stats`` (appearance.view_statistics), with the true geometry of the configuration: each view's
depth and normals come from its ground truth (``capture/gt/{view}.exr``: Z, valid, N), the colours from its
photograph (``capture/images/{view}.png``, 8-bit sRGB decoded to linear as the pipeline's entrance does), so the
networks train on what they see at inference (per-view exposure, 8-bit quantization, clipping). One process per
configuration: its images and depth maps are read once for all its views.
"""

import logging
import time
from pathlib import Path

import numpy as np
from hybridscene.appearance.view_statistics import SourceView, candidate_views, reproject_statistics, surface_points
from hybridscene.appearance.view_statistics import StatsParams as Params
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.colour import decode_8bit
from hybridscene.core.image_io import DepthMap, read_ground_truth, read_photo, write_statistics

log = logging.getLogger(__name__)

TRANSFER = "srgb"  # data.capture writes the dataset's photographs with encode_8bit's default, sRGB


def facing(camera, depth: np.ndarray, valid: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(H, W, 3) world ``normals`` turned to face ``camera`` at the points of ``depth`` (H, W) z (m); 0 where not
    ``valid``."""
    ray = surface_points(camera, depth) - camera.center
    flip = np.einsum("hwc,hwc->hw", ray, normals) > 0
    return np.where(valid[..., None], np.where(flip[..., None], -normals, normals), 0.0).astype(np.float32)


def main(cameras: str, capture: str, stats: str, params: Params) -> None:
    """All views of ``cameras`` (the configuration's true cameras) in the folder ``capture`` -> one statistics
    EXR per view in the folder ``stats`` (``{view}.exr``, the channels of ``material_stats``)."""
    cams = load_cameras(cameras)
    capture, out = Path(capture), Path(stats)
    out.mkdir(parents=True, exist_ok=True)
    surfaces, images = {}, {}
    for c in cams:
        gt = read_ground_truth(capture / "gt" / f"{c.name}.exr", c)
        surfaces[c.name] = DepthMap(gt.depth, gt.valid, facing(c, gt.depth, gt.valid, gt.normals))
        images[c.name] = decode_8bit(read_photo(capture / "images" / f"{c.name}.png"), TRANSFER)
    t0 = time.perf_counter()
    for c in cams:
        s = surfaces[c.name]
        sources = [SourceView(o, surfaces[o.name].z, images[o.name]) for o in candidate_views(c, s, cams, params)]
        result, info = reproject_statistics(c, images[c.name], surface_points(c, s.z), s.normals, s.valid,
                                            sources, params, depth=s.z)
        write_statistics(out / f"{c.name}.exr", result)
        log.info("%s: %d candidate views, %d pixels, %d seen by no other view, mean %.2f views, %.2f s", c.name,
                 len(sources), info["pixels"], info["unseen"], info["mean_count"], info["seconds"])
    log.info("%d views in %.1f s", len(cams), time.perf_counter() - t0)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "capture"), outputs=("stats",))
