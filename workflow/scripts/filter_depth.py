"""Multi-view geometric consistency filter of one view's depth map (against its neighbours' raw maps)."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json
from hybridscene.core.image_io import DEPTH, NORMAL, read_exr, write_exr
from hybridscene.geometry.mvs import FilterParams as Params
from hybridscene.geometry.mvs import geometric_consistency

log = logging.getLogger(__name__)


def _depth(path: Path, cam) -> np.ndarray:
    zv = read_exr(path, DEPTH, cam)
    return np.where(zv[..., 1] > 0.5, zv[..., 0], 0.0)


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
    z = _depth(ref_path, ref)
    normal = read_exr(ref_path, NORMAL)
    cost = read_exr(ref_path, ("cost",))[..., 0]
    names = [n for n in nb[view]["neighbours"] if n in cams][: params.max_neighbours]
    src_depths = [_depth(folder / f"{n}.exr", cams[n]) for n in names]
    count = geometric_consistency(ref, z, [cams[n] for n in names], src_depths, params.max_rel_depth,
                                  params.max_reproj_px)
    keep = (z > 0) & (count >= params.min_consistent)
    log.info("%s: %d of %d valid pixels consistent with >= %d of %d neighbours", view, int(keep.sum()),
             int((z > 0).sum()), params.min_consistent, len(names))
    write_exr(filtered, {"Z": np.where(keep, z, 0.0), "valid": keep.astype(np.float32),
                         "N.X": np.where(keep, normal[..., 0], 0.0), "N.Y": np.where(keep, normal[..., 1], 0.0),
                         "N.Z": np.where(keep, normal[..., 2], 0.0), "cost": np.where(keep, cost, 2.0),
                         "consistent": count.astype(np.float32)})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "neighbours", "depths"), outputs=("filtered",), extra=("view",))
