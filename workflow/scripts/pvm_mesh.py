"""Per-view mesh of one view: its filtered depth map triangulated in the metric frame (IBR, issue 10)."""

import logging

from hybridscene.core import stage
from hybridscene.core.cameras import find_camera, load_cameras
from hybridscene.core.image_io import read_depth
from hybridscene.core.mesh_io import write_ply
from hybridscene.ibr.pvm import PvmMeshParams as Params
from hybridscene.ibr.pvm import depth_mesh

log = logging.getLogger(__name__)


def main(depth: str, cameras: str, mesh: str, vote_mesh: str, view: str, params: Params) -> None:
    """``depth`` (EXR Z, valid of ``view``, metres) seen by ``view`` of ``cameras`` -> ``mesh`` (PLY: vertices in
    metres, faces, s t = the pixel centres in the view's image), discontinuities cut, small pieces dropped, and
    ``vote_mesh``, the same at ``params.vote_stride`` (the hybrid's depth vote)."""
    cam = find_camera(load_cameras(cameras), view, cameras)[1]
    d = read_depth(depth, cam)
    for path, p in ((mesh, params), (vote_mesh, params.vote())):
        m = depth_mesh(d.z, d.valid, cam, p)
        log.info("%s stride %d: %d valid pixels -> %d vertices, %d triangles", view, p.stride, int(d.valid.sum()),
                 len(m.vertices), len(m.faces))
        write_ply(path, m)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("depth", "cameras"), outputs=("mesh", "vote_mesh"), extra=("view",))
