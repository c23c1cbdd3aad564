"""PVM tiles: the per-view meshes of all registered views sliced by a two-level voxel grid (IBR, issue 10)."""

import logging
from pathlib import Path

import numpy as np
from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.files import write_json
from hybridscene.core.mesh_io import read_ply
from hybridscene.ibr.pvm import TileParams as Params
from hybridscene.ibr.pvm import build_tiles, write_tiles

log = logging.getLogger(__name__)


def main(cameras: str, meshes: str, index: str, grid: str, params: Params) -> None:
    """``<meshes>/<view>.ply`` and the vote's coarser ``<meshes>/vote/<view>.ply`` of every view of ``cameras`` ->
    ``index`` (NPZ :class:`TileIndex` with its vote level) and ``grid`` (JSON: bounds, resolutions, tiles and
    triangles per view)."""
    names = [c.name for c in load_cameras(cameras)]
    tiles = build_tiles({n: read_ply(Path(meshes) / f"{n}.ply") for n in names}, params,
                        {n: read_ply(Path(meshes) / "vote" / f"{n}.ply") for n in names})
    g = tiles.grid
    per_view = {n: int((tiles.view == i).sum()) for i, n in enumerate(tiles.views)}
    log.info("grid origin %s extent %s m, %d^3 coarse / %d^3 fine voxels: %d tiles in %d fine voxels",
             g.origin.round(3), g.extent.round(3), g.coarse, g.fine, len(tiles.view), len(np.unique(tiles.voxel)))
    log.info("vote level: %d tiles of %d triangles (%d at full detail)", len(tiles.vote.view),
             int(tiles.vote.count.sum()), int(tiles.count.sum()))
    write_tiles(index, tiles)
    write_json(grid, {"origin": g.origin.tolist(), "extent": g.extent.tolist(), "coarse": g.coarse, "fine": g.fine,
                      "tiles": len(tiles.view), "fine_voxels": len(np.unique(tiles.voxel)),
                      "tiles_per_view": per_view, "vote_tiles": len(tiles.vote.view),
                      "triangles": int(tiles.count.sum()), "vote_triangles": int(tiles.vote.count.sum())})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "meshes"), outputs=("index", "grid"))
