"""Evaluate MVS depth maps and the global mesh against the ground-truth mesh (synthetic scenes)."""

import logging
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import write_json
from hybridscene.core.image_io import read_depth
from hybridscene.core.mesh_io import read_ply
from hybridscene.eval.geometry_metrics import EvaluateMvsParams, evaluate_mvs

log = logging.getLogger(__name__)


def main(cameras: str, depths: str, gt_mesh: str, mesh: str, report: str, params: EvaluateMvsParams) -> None:
    """Write ``report`` (JSON): per-view and summary depth accuracy of ``<depths>/<view>.exr`` (channels
    Z, valid; one per view of ``cameras``, the metric cameras.json) against depth rendered from ``gt_mesh``
    with the same cameras, and precision / recall / F-score of ``mesh`` against ``gt_mesh`` at
    ``fscore_threshold_fraction`` x the scene extent (recall over the GT surface that the cameras see)."""
    cams = load_cameras(cameras)
    if not cams:
        raise PipelineError("no views", cameras)
    gt = read_ply(gt_mesh)
    if gt.faces is None or len(gt.faces) == 0:
        raise PipelineError("ground-truth mesh has no faces", gt_mesh)
    est = read_ply(mesh)
    if est.faces is None or len(est.faces) == 0:
        raise PipelineError("estimated mesh has no faces", mesh)

    def load_depth(cam):
        d = read_depth(Path(depths) / f"{cam.name}.exr", cam)
        return d.z, d.valid

    write_json(report, evaluate_mvs(cams, load_depth, gt, est, params))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, EvaluateMvsParams, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, EvaluateMvsParams, inputs=("cameras", "depths", "gt_mesh", "mesh"), outputs=("report",))
