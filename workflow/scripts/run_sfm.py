"""Structure from motion (pycolmap, CPU) on the training views: cameras, sparse points, COLMAP model."""

import logging
import os
import shutil
import tempfile
import uuid
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import save_cameras
from hybridscene.core.files import write_json
from hybridscene.core.mesh_io import Mesh, write_ply
from hybridscene.data.scenes import read_views
from hybridscene.geometry.colmap_utils import SfmParams, run_sfm

log = logging.getLogger(__name__)


def main(images: str, views: str, cameras: str, points: str, model: str, params: SfmParams,
         attempts: str | None = None) -> None:
    """SfM on the "train" views of ``views`` (files ``<images>/<name>.png``).

    Writes ``cameras`` (cameras.json of the undistorted images, SfM frame), ``points`` (sparse PLY with
    sRGB colours), ``model`` (folder: COLMAP cameras.bin, images.bin, points3D.bin of the undistorted
    images, and those images in ``model/images/``, whose size may differ from the input by the crop of
    the undistortion) and ``attempts`` (JSON: the feature-ladder steps that ran, each with its SIFT
    setting, registered count and seconds, and the ``chosen`` one). Nothing is written to the final
    paths when SfM fails.
    """
    train = read_views(views)["train"]
    log.info("SfM on %d train views of %s", len(train), views)
    model = Path(model)
    model.parent.mkdir(parents=True, exist_ok=True)
    for kind in ("work", "tmp"):  # the folders of a killed run (kill -9: its finally never ran)
        for stale in model.parent.glob(f".{model.name}.{kind}-*"):
            shutil.rmtree(stale, ignore_errors=True)
    work = Path(tempfile.mkdtemp(prefix=f".{model.name}.work-", dir=model.parent))
    staging = model.with_name(f".{model.name}.tmp-{uuid.uuid4().hex[:8]}")
    try:
        result = run_sfm(Path(images), [f"{n}.png" for n in train], work / "colmap", params)
        log.info("registered %d of %d views (unregistered: %s; duplicates: %s), %d points, "
                 "mean reprojection error %.3f px, mean track length %.2f", len(result.cameras), len(train),
                 result.unregistered or "none", result.duplicates or "none", len(result.points),
                 result.mean_reprojection_error, result.track_lengths.mean() if len(result.points) else 0.0)
        log.info("timing (s): %s", ", ".join(f"{k} {v:.1f}" for k, v in result.timing.items()))
        won = result.attempts[result.chosen]
        log.info("SIFT setting used: feature ladder step %d (%d tried), peak_threshold %.4g, max_num_features %d",
                 won.step, len(result.attempts), won.peak_threshold, won.max_num_features)
        staging.mkdir()
        result.reconstruction.write_binary(str(staging))
        shutil.copytree(work / "colmap" / "undistorted" / "images", staging / "images")
        write_ply(points, Mesh(result.points.astype("float32"), colors_srgb=result.colors))
        save_cameras(cameras, result.cameras)
        if attempts:
            write_json(attempts, {"attempts": [a.to_dict() for a in result.attempts],
                                  "chosen": won.to_dict(), "target_fraction": params.adapt_min_registered_fraction})
        if model.exists():
            shutil.rmtree(model)
        os.replace(staging, model)
    finally:
        shutil.rmtree(work, ignore_errors=True)
        shutil.rmtree(staging, ignore_errors=True)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, SfmParams, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, SfmParams, inputs=("images", "views"), outputs=("cameras", "points", "model", "attempts"))
