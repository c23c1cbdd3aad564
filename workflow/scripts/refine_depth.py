"""Geometric refinement of one view's depth map: PatchMatch with photometric + reprojection-error cost against
the neighbours' photometric maps (EXR)."""

import logging
import time
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json
from hybridscene.core.image_io import DepthMap, read_depth, read_rgb, write_depth
from hybridscene.geometry.depth_refinement import RefineParams as Params
from hybridscene.geometry.depth_refinement import refine_depth

log = logging.getLogger(__name__)


def main(cameras: str, images: str, neighbours: str, depths: str, view: str, refined: str, params: Params) -> None:
    """``depths``: folder of photometric ``<view>.exr`` maps (estimate_depth); ``images``: folder of linear
    ``<view>.exr`` (R G B); ``neighbours``: select_views JSON -> ``refined`` EXR with the channels of
    estimate_depth (Z, valid, N.X/N.Y/N.Z, cost = photometric 1 - ZNCC of the refined depth)."""
    cams = {c.name: c for c in load_cameras(cameras)}
    nb = read_json(neighbours)
    if view not in nb or view not in cams:
        raise PipelineError(f"view {view!r} missing from the neighbours or the cameras", neighbours)
    ref = cams[view]
    folder, image_dir = Path(depths), Path(images)
    raw = read_depth(folder / f"{view}.exr", ref, normals=True, cost=True)
    names = [n for n in nb[view]["neighbours"] if n in cams][: params.max_neighbours]
    if params.iterations == 0 or not names or not raw.valid.any():
        log.info("%s: photometric map passed on (iterations %d, %d neighbours, %d valid pixels)", view,
                 params.iterations, len(names), int(raw.valid.sum()))
        write_depth(refined, raw)
        return
    start = time.perf_counter()
    src_cams = [cams[n] for n in names]
    r = refine_depth(read_rgb(image_dir / f"{view}.exr", ref), ref,
                     [read_rgb(image_dir / f"{n}.exr", c) for n, c in zip(names, src_cams)], src_cams,
                     [read_depth(folder / f"{n}.exr", c).z for n, c in zip(names, src_cams)], raw.z, raw.valid,
                     float(nb[view]["depth_min"]), float(nb[view]["depth_max"]), params)
    st = r["stats"]
    log.info("%s: refined in %.1f s at %dx%d against %s: %d valid working pixels (photometric %d; %d new with "
             "geometric support, %d new without, left invalid), %d moved",
             view, time.perf_counter() - start, *st["working_size"], ", ".join(names), st["valid"],
             st["valid_before"], st["new"], st["new_rejected"], st["moved"])
    write_depth(refined, DepthMap(r["depth"], r["valid"], r["normal"], r["cost"]))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "images", "neighbours", "depths"), outputs=("refined",),
                  extra=("view",))
