"""Reprojected multi-view statistics of one view (min, median, max colour; normals, depth, count) as EXR."""

import logging
from pathlib import Path

from hybridscene.appearance.view_statistics import StatsParams as Params
from hybridscene.appearance.view_statistics import SourceView, candidate_views, reproject_statistics, surface_points
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.image_io import read_depth, read_rgb, write_statistics
from hybridscene.core.threads import torch_device

log = logging.getLogger(__name__)


def main(cameras: str, surfaces: str, images: str, stats: str, view: str, params: Params) -> None:
    """Statistics of ``view`` from ``surfaces`` (folder of ``<view>.exr`` of render_mesh_depth: Z, valid,
    N.X/N.Y/N.Z of the mesh in each camera of ``cameras``) and ``images`` (folder of linear ``<view>.exr``,
    R G B, the sizes of ``cameras``) -> ``stats`` EXR: ``min.R/G/B``, ``median.R/G/B``, ``max.R/G/B`` (linear,
    over the pixel and the selected other views), ``N.X/N.Y/N.Z`` (world normals facing the camera), ``Z``,
    ``valid``, ``count`` (other views used). Only the views that may see the view's surface are read, at most
    ``max_candidates`` of them (:func:`candidate_views`)."""
    cams = load_cameras(cameras)
    ref = find_camera(cams, view, cameras)[1]
    surfaces, images = Path(surfaces), Path(images)
    own = read_depth(surfaces / f"{view}.exr", ref, normals=True)
    candidates = candidate_views(ref, own, cams, params)
    log.info("%s: %s mesh, %s images in %s, device %s; %d of %d other views read (those that may see its %d "
             "surface pixels, at most max_candidates %d): %s", view, params.mesh_source, params.image_source, images,
             torch_device(), len(candidates), len(cams) - 1, int(own.valid.sum()), params.max_candidates,
             ", ".join(c.name for c in candidates) or "-")
    # read_rgb / read_depth: a PipelineError naming the file for NaN or Inf, a missing channel or a wrong size
    sources = [SourceView(c, read_depth(surfaces / f"{c.name}.exr", c).z, read_rgb(images / f"{c.name}.exr", c))
               for c in candidates]
    result, info = reproject_statistics(ref, read_rgb(images / f"{view}.exr", ref), surface_points(ref, own.z),
                                        own.normals, own.valid, sources, params, depth=own.z)
    used = {k: v for k, v in info["selected"].items() if v}
    log.info("%s: statistics %.2f s; %d pixels see the mesh, %d of them no other view (own colour, count 0); "
             "mean %.2f of at most %d views per pixel; pixels per view: %s", view, info["seconds"], info["pixels"],
             info["unseen"], info["mean_count"], params.max_views,
             ", ".join(f"{k} {v}" for k, v in used.items()) or "-")
    write_statistics(stats, result)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "surfaces", "images"), outputs=("stats",), extra=("view",))
