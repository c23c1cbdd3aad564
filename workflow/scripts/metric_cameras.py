"""Bring the SfM cameras (and sparse points) into metres for the dense stages.

Synthetic scenes: the Sim(3) that aligns SfM to the true cameras (from report/sfm.json), so the dense
stages work in the true frame and compare directly with the ground truth. Real scenes: the SfM frame
scaled by a configured number of metres per SfM unit. The log says which.
"""

import logging
import numpy as np

from hybridscene.core import stage
from hybridscene.core.cameras import load_cameras, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from hybridscene.geometry.align import MetricParams as Params
from hybridscene.geometry.align import Sim3, transform_cameras

log = logging.getLogger(__name__)


def main(cameras: str, points: str, metric: str, metric_points: str, transform: str, params: Params,
         alignment: str = "") -> None:
    """Write ``metric`` (cameras.json), ``metric_points`` (PLY) and ``transform`` ({"scale", "R", "t", "source"}).

    ``alignment``: report/sfm.json of a synthetic scene (its "sim3" is used); "" for real scenes.
    """
    if alignment:
        sim3 = read_json(alignment).get("sim3")
        if not sim3:
            raise PipelineError("no 'sim3' in the SfM report", alignment)
        sim = Sim3.from_dict(sim3, alignment)
        source = "ground-truth alignment (Sim3 of report/sfm.json)"
    else:
        if not params.metres_per_unit > 0:
            raise PipelineError(f"metres_per_unit must be > 0, got {params.metres_per_unit}")
        sim = Sim3(float(params.metres_per_unit), np.eye(3), np.zeros(3))
        source = f"configured scale: {params.metres_per_unit} metres per SfM unit"
    log.info("metric frame from %s", source)
    save_cameras(metric, transform_cameras(sim, load_cameras(cameras)))
    pts = read_ply(points)
    write_ply(metric_points, Mesh(sim.apply(pts.vertices).astype(np.float32), colors_srgb=pts.colors_srgb))
    write_json(transform, {**sim.to_dict(), "source": source})


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("cameras", "points", "alignment"),
                  outputs=("metric", "metric_points", "transform"))
