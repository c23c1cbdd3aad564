"""Multi-view geometric consistency filter of one view's depth map (against its neighbours' raw maps)."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json
from hybridscene.core.image_io import DepthMap, read_depth, write_depth
from hybridscene.geometry.depth_filter import FilterParams as Params
from hybridscene.geometry.depth_filter import geometric_consistency

log = logging.getLogger(__name__)


def main(cameras: str, neighbours: str, depths: str, view: str, filtered: str, params: Params) -> None:
    """``depths``: folder of raw ``<view>.exr`` maps (estimate_depth) -> ``filtered`` EXR: the same channels
    (Z, valid, N.X/N.Y/N.Z, cost) with pixels consistent with fewer than ``min_consistent`` neighbours
    invalidated, plus ``consistent`` (number of agreeing neighbours)."""
    cams = {c.name: c for c in load_cameras(cameras)}
    nb = read_json(neighbours)
    if view not in nb or view not in cams:
        raise PipelineError(f"view {view!r} missing from the neighbours or the cameras", neighbours)
    folder = Path(depths)
    ref = cams[view]
    ref_path = folder / f"{view}.exr"
    raw = read_depth(ref_path, ref, normals=True, cost=True)
    z = raw.z
    names = [n for n in nb[view]["neighbours"] if n in cams][: params.max_neighbours]
    src_depths = [read_depth(folder / f"{n}.exr", cams[n]).z for n in names]
    count = geometric_consistency(ref, z, [cams[n] for n in names], src_depths, params.max_rel_depth,
                                  params.max_reproj_px)
    keep = (z > 0) & (count >= params.min_consistent)
    log.info("%s: %d of %d valid pixels consistent with >= %d of %d neighbours", view, int(keep.sum()),
             int((z > 0).sum()), params.min_consistent, len(names))
    write_depth(filtered, DepthMap(z, keep, raw.normals, np.where(keep, raw.cost, 2.0), count))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "neighbours", "depths"), outputs=("filtered",), extra=("view",))
