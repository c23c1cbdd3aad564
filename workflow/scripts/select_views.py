"""Choose source views and a depth range per view for multi-view stereo (from the sparse SfM points)."""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.mesh_io import read_ply
from hybridscene.geometry.align import Sim3
from hybridscene.geometry.view_selection import SelectParams as Params
from hybridscene.geometry.view_selection import select_neighbours

log = logging.getLogger(__name__)


def main(cameras: str, points: str, transform: str, neighbours: str, params: Params) -> None:
    """``cameras`` (metric cameras.json of the registered views), ``points`` (sparse PLY, SfM frame) mapped
    into the metric frame by ``transform`` (JSON {"scale", "R", "t"}: x_metric = scale * R @ x + t; "" for
    identity) -> ``neighbours`` JSON ``{view: {"neighbours": [...], "scores", "depth_min", "depth_max",
    "num_points"}}`` (depths z in metres)."""
    cams = load_cameras(cameras)
    pts = read_ply(points).vertices.astype(np.float64)
    if len(pts) == 0:
        raise PipelineError("no sparse points", points)
    sim = Sim3.from_dict(read_json(transform), transform) if transform else Sim3.identity()
    pts = sim.apply(pts)
    result = select_neighbours(cams, pts, params)
    for name, r in result.items():
        log.info("%s: %d points, depth [%.3f, %.3f] m, neighbours %s", name, r["num_points"], r["depth_min"],
                 r["depth_max"], ", ".join(r["neighbours"]) or "none")
    write_json(neighbours, result)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "points", "transform"), outputs=("neighbours",))
