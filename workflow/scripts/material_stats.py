"""Reprojected multi-view statistics of one view (min, median, max colour; normals, depth, count) as EXR."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.appearance.view_statistics import StatsParams as Params
from hybridscene.appearance.view_statistics import view_statistics
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.image_io import read_rgb, write_statistics
from hybridscene.core.mesh_io import read_ply
from hybridscene.core.threads import torch_device

log = logging.getLogger(__name__)


def main(mesh: str, cameras: str, images: str, stats: str, view: str, params: Params) -> None:
    """Statistics of ``view`` on ``mesh`` (PLY, metres, the frame of ``cameras``) from ``images`` (folder of
    linear ``<view>.exr``, R G B, the sizes of ``cameras``; every camera's image must exist) -> ``stats`` EXR:
    ``min.R/G/B``, ``median.R/G/B``, ``max.R/G/B`` (linear, over the pixel and the selected other views),
    ``N.X/N.Y/N.Z`` (world normals facing the camera), ``Z``, ``valid``, ``count`` (other views used)."""
    cams = load_cameras(cameras)
    ref = find_camera(cams, view, cameras)[1]
    m = read_ply(mesh)
    folder = Path(images)
    by_name = {c.name: c for c in cams}

    def load(name: str) -> np.ndarray:
        return read_rgb(folder / f"{name}.exr", by_name[name])  # PipelineError naming the file on NaN / Inf

    log.info("%s: %s mesh %s (%d faces), %s images in %s, device %s", view, params.mesh, mesh,
             0 if m.faces is None else len(m.faces), params.images, images, torch_device())
    result, info = view_statistics(m, cams, view, load, params)
    log.info("%s: %d other views may see it (%s), %d cannot (%s); ray casting %.2f s, statistics %.2f s",
             view, len(info["candidates"]), ", ".join(info["candidates"]) or "-", len(info["skipped"]),
             ", ".join(info["skipped"]) or "-", info["render_seconds"], info["seconds"])
    used = {k: v for k, v in info["selected"].items() if v}
    log.info("%s: %d of %d pixels see the mesh; %d of them no other view (own colour, count 0); mean %.2f of at "
             "most %d views per pixel; pixels per view: %s", view, info["pixels"], ref.width * ref.height,
             info["unseen"], info["mean_count"], params.max_views,
             ", ".join(f"{k} {v}" for k, v in used.items()) or "-")
    write_statistics(stats, result)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "cameras", "images"), outputs=("stats",), extra=("view",))
