"""Plane-sweep depth (ZNCC, top-k of the neighbours) of one view: Z, valid, normals, cost (EXR)."""

import logging
import time
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json
from hybridscene.core.image_io import DepthMap, read_rgb, write_depth
from hybridscene.core.threads import torch_device
from hybridscene.geometry.plane_sweep import DepthParams as Params
from hybridscene.geometry.plane_sweep import estimate_depth

log = logging.getLogger(__name__)


def main(cameras: str, images: str, neighbours: str, depth: str, view: str, params: Params) -> None:
    """Depth of ``view`` from ``images`` (folder of linear ``<view>.exr``, R G B, sizes of ``cameras``), the
    ``neighbours`` JSON of select_views and the metric ``cameras`` -> ``depth`` EXR with channels Z (z in
    metres, 0 = invalid), valid, N.X N.Y N.Z (world-space normals facing the camera) and cost (1 - ZNCC)."""
    cams = load_cameras(cameras)
    nb = read_json(neighbours)
    if view not in nb:
        raise PipelineError(f"no entry for view {view!r}", neighbours)
    entry = nb[view]
    ref = find_camera(cams, view, cameras)[1]
    names = entry["neighbours"][: params.max_neighbours]
    if not names:
        raise PipelineError(f"view {view!r} has no neighbours", neighbours)
    folder = Path(images)
    src_cams = [find_camera(cams, n, cameras)[1] for n in names]
    log.info("%s: sources %s, depth [%.3f, %.3f] m, device %s", view, ", ".join(names), entry["depth_min"],
             entry["depth_max"], torch_device())
    start = time.perf_counter()
    ref_image = read_rgb(folder / f"{view}.exr", ref)
    src_images = [read_rgb(folder / f"{c.name}.exr", c) for c in src_cams]
    r = estimate_depth(ref_image, ref, src_images, src_cams,
                       float(entry["depth_min"]), float(entry["depth_max"]), params)
    st = r["stats"]
    log.info("%s: sweep %.1f s at %dx%d; %d of %d working pixels valid (%d textureless, %d high cost, "
             "%d at a range bound)", view, time.perf_counter() - start, *st["working_size"], st["valid"],
             st["pixels"], st["textureless"], st["high_cost"], st["at_bound"])
    write_depth(depth, DepthMap(r["depth"], r["valid"], r["normal"], r["cost"]))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "images", "neighbours"), outputs=("depth",), extra=("view",))
