"""Register the held-out views into the finished SfM model (absolute pose against its 3D points), for evaluation.

The model, its points and every dense input stay as they are: the held-out photos only get cameras (SfM frame and,
through mvs/transform.json, metric) and undistorted images, for the IBR evaluation at those views.
"""

import logging
import os
import shutil
import tempfile
from pathlib import Path

from hybridscene.core import stage
from hybridscene.core.cameras import save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.image_io import write_photo
from hybridscene.core.stage import params_from_dict
from hybridscene.data.scenes import read_views
from hybridscene.geometry.align import Sim3, transform_cameras
from hybridscene.geometry.colmap_utils import RegisterParams as Params
from hybridscene.geometry.colmap_utils import SfmParams, register_images

log = logging.getLogger(__name__)


def main(model: str, attempts: str, views: str, transform: str, cameras: str, images: str, metric: str, report: str,
         photos: str, params: Params, sfm: dict | None = None) -> None:
    """Register every "heldout" view of ``views`` (photo ``<photos>/<view>.png``, as captured) into ``model``.

    SIFT with the setting of the chosen feature-ladder step of ``attempts`` (and its distorted train camera when
    SfM recorded it), ``sfm``: the sfm config section. Writes ``cameras`` (cameras.json, SfM frame, undistorted
    pinhole cameras of the registered views), ``images`` (folder: ``<view>.png``, each photo undistorted to its
    camera, 8-bit sRGB like sfm/model/images), ``metric`` (the same cameras through the Sim(3) of ``transform``)
    and ``report`` (JSON per view: registered, reason, inliers, correspondences, mean reprojection error, the
    distorted camera used). A view that does not register is named in the log and the report and left out; none
    registering is an error.
    """
    heldout = read_views(views)["heldout"]
    if not heldout:
        raise PipelineError("the scene has no held-out views to register", views)
    sfm_params = params_from_dict(SfmParams, sfm or {})
    chosen = read_json(attempts).get("chosen")
    if not chosen:
        raise PipelineError("no 'chosen' feature-ladder step", attempts)
    train_cameras = chosen.get("cameras")
    log.info("registering %d held-out views with SIFT peak_threshold %.4g, max_num_features %d (feature ladder step "
             "%d); intrinsics: %s", len(heldout), chosen["peak_threshold"], chosen["max_num_features"],
             chosen["step"], "the train camera, fixed" if train_cameras and sfm_params.single_camera else
             "refined from the undistorted camera (SfM's distorted camera not recorded in attempts.json or "
             "single_camera off)")
    sim = Sim3.from_dict(read_json(transform), transform)
    out_images = Path(images)
    out_images.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".register-", dir=out_images.parent))
    staging = work / "images"
    try:
        results = register_images(Path(model), {v: Path(photos) / f"{v}.png" for v in heldout}, work / "colmap",
                                  sfm_params, params, float(chosen["peak_threshold"]),
                                  int(chosen["max_num_features"]), train_cameras)
        staging.mkdir()
        for r in results:
            d = r.to_dict()
            if r.camera is None:
                log.warning("held-out view %s NOT registered (left out of the evaluation): %s", r.name, r.reason)
            else:
                log.info("held-out view %s registered: %d inliers of %d correspondences from %d train images, mean "
                         "reprojection error %.3f px, intrinsics %s", r.name, d["inliers"], d["correspondences"],
                         d["matched_train_images"], d["mean_reprojection_error_px"], r.intrinsics)
                write_photo(staging / f"{r.name}.png", r.image)
        done = [r.camera for r in results if r.camera is not None]
        if not done:
            raise PipelineError("no held-out view could be registered into the SfM model: "
                                + "; ".join(f"{r.name}: {r.reason}" for r in results), model)
        save_cameras(cameras, done)
        save_cameras(metric, transform_cameras(sim, done))
        write_json(report, {"views": {r.name: r.to_dict() for r in results},
                            "registered": [r.name for r in results if r.camera is not None],
                            "not_registered": [r.name for r in results if r.camera is None],
                            "sift": {k: chosen[k] for k in ("step", "peak_threshold", "max_num_features")},
                            "undistortion": "COLMAP's undistorter (pycolmap.undistort_image, default options as "
                                            "SfM's undistort_images) from the distorted camera of each view",
                            "params": {k: getattr(params, k) for k in params.__dataclass_fields__}})
        if out_images.exists():
            shutil.rmtree(out_images)
        os.replace(staging, out_images)
    finally:
        shutil.rmtree(work, ignore_errors=True)


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("model", "attempts", "views", "transform"),
                  outputs=("cameras", "images", "metric", "report"), extra=("photos",))
