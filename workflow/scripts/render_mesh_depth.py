"""Depth and normals of the mesh in one view (ray cast once per view for the multi-view statistics) as EXR."""

import logging

from hybridscene.appearance.view_statistics import render_surface
from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.image_io import write_depth
from hybridscene.core.mesh_io import read_ply
from hybridscene.core.params import NoParams as Params
from hybridscene.geometry.texturing import check_mesh
from hybridscene.render.scene import mesh_scene

log = logging.getLogger(__name__)


def main(mesh: str, cameras: str, surface: str, view: str, params: Params) -> None:
    """``mesh`` (PLY, metres, the frame of ``cameras``) seen by ``view`` -> ``surface`` EXR: Z (z in metres, 0
    where no surface), valid, N.X N.Y N.Z (world-space face normals facing the camera)."""
    cam = find_camera(load_cameras(cameras), view, cameras)[1]
    m = read_ply(mesh)
    check_mesh(m, mesh)  # faces, finite vertices, indices in range
    result = render_surface(mesh_scene(m), cam)
    log.info("%s: %d of %d pixels see %s", view, int(result.valid.sum()), cam.width * cam.height, mesh)
    write_depth(surface, result)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("mesh", "cameras"), outputs=("surface",), extra=("view",))
