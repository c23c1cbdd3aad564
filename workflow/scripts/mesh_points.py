"""Global mesh from the fused MVS point cloud: screened Poisson, trimming, cleaning, decimation."""

import logging

import numpy as np
from hybridscene.core import stage
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.mesh_io import read_ply, write_ply
from hybridscene.geometry.meshing import MeshingParams, mesh_from_points

log = logging.getLogger(__name__)


def main(fused: str, mesh: str, params: MeshingParams, stats: str | None = None) -> None:
    """Mesh ``fused`` (binary PLY points x y z with oriented normals nx ny nz, metres) into ``mesh``
    (binary PLY triangle mesh with vertex normals, same frame). ``stats`` (optional JSON): the counts and
    timings of each step."""
    points = read_ply(fused)
    if points.normals is None:
        raise PipelineError("point cloud has no normals (nx, ny, nz); screened Poisson needs oriented normals",
                            fused)
    result = mesh_from_points(points.vertices, points.normals, params, source=fused)
    write_ply(mesh, result.mesh)
    log.info("wrote %s: %d vertices, %d faces", mesh, len(result.mesh.vertices), len(result.mesh.faces))
    if stats:
        write_json(stats, {"point_spacing_m": float(result.point_spacing), **result.stats,
                           "bbox_min": np.asarray(result.mesh.vertices.min(0)),
                           "bbox_max": np.asarray(result.mesh.vertices.max(0))})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, MeshingParams, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, MeshingParams, inputs=("fused",), outputs=("mesh", "stats"))
