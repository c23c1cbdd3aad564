"""Structure from motion with pycolmap: the only module of the package that imports pycolmap.

:func:`run_sfm` extracts SIFT features on the CPU, matches them (exhaustive or sequential), runs
COLMAP's incremental mapper, keeps the largest model, undistorts the images and returns project
:class:`~hybridscene.core.cameras.Camera` objects of the *undistorted* images.

Feature ladder: faint, low-contrast scenes give SIFT's default peak threshold too few features to
register most views. When the configured setting (``sift_peak_threshold``, ``max_num_features``)
registers fewer than ``adapt_min_registered_fraction`` of the images, SfM is redone from extraction
with each further step of ``adapt_peak_thresholds`` / ``adapt_max_num_features`` (lower threshold, more
features) in a fresh database, until a step reaches the target. Registering is not enough: a step must also
tie its images to the scene densely, with at least ``adapt_min_observations_per_mpx`` observations (2D
features with a 3D point) per registered image and megapixel; on the faint ``toy_lowtex`` scene the step that
first registers every view has a tenth of the observations of the next one and ten times its camera error.
When no step reaches the target, the step that registered the most images wins, the denser on equal counts.
:func:`run_ladder` is that logic alone; every step is logged and returned in :attr:`SfmResult.attempts`.

Conventions (checked in tests/test_sfm.py): COLMAP's ``cam_from_world`` maps world to camera, like our
``R, t``; its camera axes are x right, y down, z forward; its image coordinates put the centre of the
top-left pixel at (0.5, 0.5) (its SIFT adds 0.5 to the keypoints of the detector), as ours do, so ``K``
is copied without any offset.

Exact duplicates (identical decoded pixels) are found by hashing the pixels before SfM. Only the first
of each group (in name order) goes through COLMAP; the others get a copy of its camera (the same pose,
which is the truth for identical photographs) and of its undistorted image, and a warning names them.
Feeding them to COLMAP instead would give zero-baseline pairs with the most matches, which the mapper
may waste its initialisation trials on.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.image_io import read_photo
from ..core.params import param
from ..core.threads import get_threads

log = logging.getLogger(__name__)


@dataclass
class SfmParams:
    """Parameters of :func:`run_sfm` (the ``sfm`` config section)."""

    camera_model: str = param("SIMPLE_RADIAL", "COLMAP camera model estimated for the photographs",
                              choices=("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV"))
    single_camera: bool = param(True, "all photographs come from one camera (shared intrinsics)")
    max_image_size: int = param(1600, "SIFT runs on images downscaled to this longest side (pixels)", minimum=64)
    max_num_features: int = param(8192, "most SIFT features kept per image", minimum=64)
    sift_peak_threshold: float = param(0.02 / 3, "SIFT contrast threshold (COLMAP's default); lower finds more "
                                       "features", exclusive_minimum=0)
    exhaustive_max_images: int = param(50, "match all pairs up to this many images, else sequentially", minimum=2)
    sequential_overlap: int = param(10, "sequential matching: each image is matched with this many next ones",
                                    minimum=1)
    seed: int = param(0, "seed of COLMAP's random number generators (RANSAC, mapper)")
    mapper_threads: int = param(
        1, "threads of COLMAP's incremental mapper (its bundle adjustments; extraction and matching use the job's "
        "threads): 1 for the same cameras bit for bit run after run; two runs of the tiny toy at 2 threads gave "
        "cameras 1e-7 apart, enough to change 15% of the depth maps' pixels downstream", minimum=1)
    max_unregistered_fraction: float = param(0.1, "error when more images than this fraction stay unregistered",
                                             minimum=0, maximum=1)
    min_registered: int = param(3, "error when fewer images than this are registered", minimum=2)
    adapt_min_registered_fraction: float = param(
        0.9, "feature ladder: a step that registers at least this fraction of the images ends the ladder; below "
        "it SfM is redone from extraction with the next adapt_* step (lower SIFT threshold, more features)",
        minimum=0, maximum=1)
    adapt_min_observations_per_mpx: float = param(
        1500.0, "feature ladder: a step also needs this many observations (features with a 3D point) per "
        "registered image and megapixel to end the ladder (measured at 640x480: toy 4900; faint toy_lowtex 490 "
        "at threshold 0.002, where the cameras are 10x worse, 6100 at 0.001)", minimum=0)
    adapt_peak_thresholds: list[float] = param(
        [0.004, 0.002, 0.001], "feature ladder: SIFT peak thresholds of the retries after sift_peak_threshold, "
        "in order ([]: no retries, the first setting's failure is final)", items={"exclusive_minimum": 0})
    adapt_max_num_features: list[int] = param(
        [8192, 16384, 16384], "feature ladder: max_num_features of each retry (one per adapt_peak_thresholds "
        "entry)", items={"minimum": 64})


@dataclass
class SfmAttempt:
    """One step of the feature ladder: its SIFT setting and what it registered."""

    step: int  # 0: the configured setting, k: the k-th adapt_* retry
    peak_threshold: float
    max_num_features: int
    registered: int = 0  # distinct images in the largest model (0 when none could be built)
    observations_per_mpx: float = 0.0  # mean observations per registered image, per megapixel of the images
    total: int = 0  # distinct images given to COLMAP
    seconds: float = 0.0  # extraction, matching and mapping of this step
    error: str = ""  # why no model was built, when none was
    # camera_record of each (distorted) camera of the model, set on the chosen step only: register_heldout gives
    # a held-out photo the train camera (the model kept after run_sfm is of the undistorted images)
    cameras: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        out = {"step": self.step, "peak_threshold": self.peak_threshold,
               "max_num_features": self.max_num_features, "registered": self.registered,
               "observations_per_mpx": round(self.observations_per_mpx, 1),
               "total": self.total, "seconds": round(self.seconds, 3), "error": self.error}
        if self.cameras:
            out["cameras"] = self.cameras
        return out


@dataclass
class SfmResult:
    """What :func:`run_sfm` found. Points are in the SfM frame (arbitrary scale)."""

    cameras: list[Camera]  # undistorted pinhole cameras, sorted by name (image stem)
    reconstruction: object  # pycolmap.Reconstruction of the undistorted images (PINHOLE cameras)
    points: np.ndarray  # (N, 3) float64 sparse points
    colors: np.ndarray  # (N, 3) uint8 sRGB colours of the points
    track_lengths: np.ndarray  # (N,) int number of images observing each point
    mean_reprojection_error: float  # pixels, over all observations of the model
    unregistered: list[str]  # stems of the images that the model does not contain
    duplicates: dict[str, str] = field(default_factory=dict)  # duplicate stem -> stem of its original
    matcher: str = ""  # "exhaustive" or "sequential"
    timing: dict[str, float] = field(default_factory=dict)  # seconds per step and "total"
    attempts: list[SfmAttempt] = field(default_factory=list)  # the feature ladder's steps that ran, in order
    chosen: int = 0  # index in ``attempts`` of the step whose model this is


def find_duplicates(image_dir: Path, image_names: list[str]) -> dict[str, str]:
    """Images whose decoded pixels are identical to an earlier one (by name): {duplicate: original}."""
    seen: dict[str, str] = {}
    dups: dict[str, str] = {}
    for name in sorted(image_names):
        pixels = read_photo(Path(image_dir) / name)
        key = hashlib.sha256(np.ascontiguousarray(pixels).tobytes() + str(pixels.shape).encode()).hexdigest()
        if key in seen:
            dups[name] = seen[key]
        else:
            seen[key] = name
    return dups


def _stem(name: str) -> str:
    return Path(name).stem


def _pinhole_camera(name: str, cam, image) -> Camera:
    """Project camera from an undistorted pycolmap camera (PINHOLE or SIMPLE_PINHOLE) and image."""
    if cam.model_name not in ("PINHOLE", "SIMPLE_PINHOLE"):
        raise PipelineError(f"expected an undistorted pinhole camera for {name}, got {cam.model_name}")
    K = np.asarray(cam.calibration_matrix(), dtype=np.float64)
    pose = image.cam_from_world()  # world-to-camera, as ours
    m = np.asarray(pose.matrix(), dtype=np.float64)
    return Camera(name, int(cam.width), int(cam.height), K, m[:, :3], m[:, 3])


def ladder_steps(params: SfmParams) -> list[tuple[float, int]]:
    """(peak_threshold, max_num_features) of each ladder step: the configured setting, then the retries."""
    thresholds, features = list(params.adapt_peak_thresholds), list(params.adapt_max_num_features)
    if len(thresholds) != len(features):
        raise PipelineError(f"sfm.adapt_peak_thresholds ({len(thresholds)} values) and "
                            f"sfm.adapt_max_num_features ({len(features)} values) must have the same length")
    steps = [(float(params.sift_peak_threshold), int(params.max_num_features))]
    steps += [(float(t), int(n)) for t, n in zip(thresholds, features)]
    for t, n in steps:
        if not t > 0 or n < 1:
            raise PipelineError(f"sfm feature ladder: peak threshold must be > 0 and max features >= 1, got {t}, {n}")
    return steps


def run_ladder(steps: list[tuple[float, int]], attempt, total: int, target_fraction: float,
               min_observations_per_mpx: float = 0.0, discard=None) -> tuple[int | None, object, list[SfmAttempt]]:
    """Try ``steps`` in order until one registers at least ``target_fraction`` of ``total`` images with at
    least ``min_observations_per_mpx`` observations per registered image and megapixel.

    ``attempt(k, peak_threshold, max_num_features)`` runs step ``k`` from scratch and returns
    ``(registered, observations_per_mpx, payload)``, or raises :class:`PipelineError` when it builds no model
    (logged, counted as 0 registered). Returns ``(chosen, payload, attempts)``: the index of the step that
    reached the target, else of the one that registered the most images (the denser on equal counts, then the
    earlier; ``None`` with payload ``None`` when no step built a model), its payload and one
    :class:`SfmAttempt` per step that ran. ``discard(payload)`` is called on every payload not kept.
    """
    need = target_fraction * total
    attempts: list[SfmAttempt] = []
    chosen, kept = None, None

    def reached(a: SfmAttempt) -> bool:
        return a.registered >= need and a.observations_per_mpx >= min_observations_per_mpx

    def rank(a: SfmAttempt) -> tuple:
        return reached(a), a.registered, a.observations_per_mpx

    for k, (peak, features) in enumerate(steps):
        t0 = time.perf_counter()
        try:
            registered, density, payload = attempt(k, peak, features)
            error = ""
        except PipelineError as e:
            registered, density, payload, error = 0, 0.0, None, str(e)
        a = SfmAttempt(k, peak, features, int(registered), float(density), total, time.perf_counter() - t0, error)
        attempts.append(a)
        log.info("feature ladder step %d (%s): peak_threshold %.4g, max_num_features %d: %d of %d images "
                 "registered, %.0f observations per image and megapixel, in %.1f s%s", k,
                 f"retry {k} of {len(steps) - 1}" if k else "configured setting", peak, features, a.registered,
                 total, a.observations_per_mpx, a.seconds, f" ({error})" if error else "")
        if payload is not None and (chosen is None or rank(a) > rank(attempts[chosen])):
            if kept is not None and discard:
                discard(kept)
            chosen, kept = k, payload
        elif payload is not None and discard:
            discard(payload)
        if chosen is not None and reached(attempts[chosen]):
            break
    if chosen is None:
        log.warning("feature ladder: no step built a model")
    elif not reached(attempts[chosen]):
        log.warning("feature ladder: no step registered %.0f%% of the %d images with %.0f observations per "
                    "image and megapixel; keeping step %d (peak_threshold %.4g, max_num_features %d, %d "
                    "registered, %.0f observations per image and megapixel)", 100 * target_fraction, total,
                    min_observations_per_mpx, chosen, attempts[chosen].peak_threshold,
                    attempts[chosen].max_num_features, attempts[chosen].registered,
                    attempts[chosen].observations_per_mpx)
    elif chosen > 0:
        log.info("feature ladder: step %d (peak_threshold %.4g, max_num_features %d) reached the target",
                 chosen, attempts[chosen].peak_threshold, attempts[chosen].max_num_features)
    return chosen, kept, attempts


def observations_per_mpx(model) -> float:
    """Mean number of observations (features with a 3D point) per registered image of a pycolmap
    Reconstruction, per megapixel of the images (so that it does not depend on their resolution)."""
    ids = list(model.reg_image_ids())
    if not ids:
        return 0.0
    pixels = np.mean([model.camera(model.image(i).camera_id).width * model.camera(model.image(i).camera_id).height
                      for i in ids])
    return float(model.compute_mean_observations_per_reg_image()) / (pixels / 1e6)


def _matcher_choice(n_images: int, params: SfmParams) -> str:
    # A vocabulary-tree matcher would suit large unordered sets, but it needs a vocabulary file that is
    # downloaded from the internet, which the pipeline cannot do: above the exhaustive limit the photos
    # are assumed to be taken in order (a walk through the scene) and matched sequentially.
    if n_images <= params.exhaustive_max_images:
        log.info("matcher: exhaustive (%d images <= exhaustive_max_images %d)", n_images,
                 params.exhaustive_max_images)
        return "exhaustive"
    log.info("matcher: sequential, overlap %d (%d images > exhaustive_max_images %d; no vocabulary "
             "tree offline)", params.sequential_overlap, n_images, params.exhaustive_max_images)
    return "sequential"


def _reconstruct(image_dir: Path, unique: list[str], step_dir: Path, params: SfmParams, peak_threshold: float,
                 max_num_features: int, matcher: str) -> tuple[dict, dict[str, float]]:
    """Extraction, matching and mapping in a fresh ``step_dir`` (own database): COLMAP's models by id."""
    import pycolmap

    step_dir.mkdir(parents=True)
    database = step_dir / "database.db"
    pycolmap.set_random_seed(params.seed)
    timing: dict[str, float] = {}

    t0 = time.perf_counter()
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = params.camera_model
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = params.max_image_size
    extraction.num_threads = get_threads()  # the job's threads (core/threads.py)
    extraction.use_gpu = False
    extraction.sift.max_num_features = max_num_features
    extraction.sift.peak_threshold = peak_threshold
    camera_mode = pycolmap.CameraMode.SINGLE if params.single_camera else pycolmap.CameraMode.PER_IMAGE
    # Import first, in name order: extraction alone numbers the images in the order its threads finish,
    # which makes sequential matching meaningless and runs irreproducible.
    pycolmap.Database.open(database).close()
    pycolmap.import_images(database, image_dir, camera_mode, unique, reader)
    pycolmap.extract_features(database, image_dir, image_names=unique, camera_mode=camera_mode,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
    timing["extract"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = get_threads()
    matching.use_gpu = False
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = params.seed
    if matcher == "exhaustive":
        pycolmap.match_exhaustive(database, matching_options=matching, verification_options=verification,
                                  device=pycolmap.Device.cpu)
    else:
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = params.sequential_overlap
        pairing.quadratic_overlap = False  # quadratic pairs image i with i + 2**k (k < overlap) instead
        pycolmap.match_sequential(database, matching_options=matching, pairing_options=pairing,
                                  verification_options=verification, device=pycolmap.Device.cpu)
    timing["match"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.num_threads = params.mapper_threads  # see SfmParams.mapper_threads: reproducible cameras
    mapping.random_seed = params.seed
    mapping.min_model_size = max(1, params.min_registered)  # default 10 would drop small scenes
    sparse_root = step_dir / "sparse"
    sparse_root.mkdir()
    models = pycolmap.incremental_mapping(database, image_dir, sparse_root, options=mapping)
    timing["map"] = time.perf_counter() - t0
    return models, timing


def run_sfm(image_dir: Path, image_names: list[str], work_dir: Path, params: SfmParams) -> SfmResult:
    """Reconstruct cameras and sparse points of ``image_names`` (files in ``image_dir``).

    ``work_dir`` (deleted first if it exists) receives ``step<k>/`` (``database.db`` and ``sparse/<i>``,
    COLMAP's models, of the feature-ladder step that was kept; the others are deleted) and
    ``undistorted/`` (``images/`` and ``sparse/`` of its largest model). Raises :class:`PipelineError`
    when fewer than 3 (distinct) images are given, when no ladder step builds a model, when fewer than
    ``params.min_registered`` register or when the unregistered fraction exceeds
    ``params.max_unregistered_fraction`` (the message names them). Thread count does not change results.
    """
    import pycolmap

    image_dir, work_dir = Path(image_dir), Path(work_dir)
    names = sorted(set(image_names))
    if len(names) < 3:
        raise PipelineError(f"structure from motion needs at least 3 images, got {len(names)}: {names}", image_dir)
    missing = [n for n in names if not (image_dir / n).is_file()]
    if missing:
        raise PipelineError(f"image(s) not found: {missing}", image_dir)
    timing: dict[str, float] = {}
    start = t0 = time.perf_counter()

    duplicates = find_duplicates(image_dir, names)
    if duplicates:
        log.warning("exact duplicate images (same pixels) get the pose of their original: %s",
                    ", ".join(f"{d} = {o}" for d, o in duplicates.items()))
    unique = [n for n in names if n not in duplicates]
    if len(unique) < 3:
        raise PipelineError(f"structure from motion needs at least 3 distinct images, got {len(unique)} "
                            f"(duplicates: {sorted(duplicates)})", image_dir)
    timing["hash"] = time.perf_counter() - t0

    steps = ladder_steps(params)
    if work_dir.exists():
        shutil.rmtree(work_dir)
    work_dir.mkdir(parents=True)
    matcher = _matcher_choice(len(unique), params)

    def attempt(k: int, peak_threshold: float, max_num_features: int):
        step_dir = work_dir / f"step{k}"
        models, step_timing = _reconstruct(image_dir, unique, step_dir, params, peak_threshold,
                                           max_num_features, matcher)
        if not models:
            raise PipelineError(f"COLMAP could not initialise a reconstruction from {len(unique)} images "
                                "(too few features or matches?)", image_dir)
        best_id = max(models, key=lambda i: (models[i].num_reg_images(), -i))
        model = models[best_id]
        log.info("step %d: kept model %d of %d: %d of %d images registered", k, best_id, len(models),
                 model.num_reg_images(), len(unique))
        return model.num_reg_images(), observations_per_mpx(model), (step_dir, best_id, model, step_timing)

    chosen, payload, attempts = run_ladder(steps, attempt, len(unique), params.adapt_min_registered_fraction,
                                           params.adapt_min_observations_per_mpx,
                                           discard=lambda pl: shutil.rmtree(pl[0], ignore_errors=True))
    if payload is None:
        tried = ", ".join(f"{a.peak_threshold:g}/{a.max_num_features}" for a in attempts)
        raise PipelineError(f"COLMAP could not initialise a reconstruction from {len(unique)} images with any "
                            f"SIFT setting tried (peak threshold/max features: {tried}; too few features or "
                            "matches?)", image_dir)
    step_dir, best_id, best, step_timing = payload
    attempts[chosen].cameras = [camera_record(best.camera(i)) for i in sorted(best.cameras)]
    for key, value in step_timing.items():
        timing[key] = value
    timing["ladder"] = sum(a.seconds for a in attempts)

    registered = {best.image(i).name for i in best.reg_image_ids()}
    unregistered = sorted(_stem(n) for n in unique if n not in registered)
    unregistered += sorted(_stem(d) for d, o in duplicates.items() if o not in registered)
    n_registered = len(names) - len(unregistered)
    tried = (f"; best of {len(attempts)} SIFT settings (peak threshold/max features/registered: "
             + ", ".join(f"{a.peak_threshold:g}/{a.max_num_features}/{a.registered}" for a in attempts) + ")")
    if n_registered < params.min_registered:
        raise PipelineError(f"only {n_registered} of {len(names)} images registered (min_registered "
                            f"{params.min_registered}); unregistered: {sorted(unregistered)}{tried}", image_dir)
    if len(unregistered) > params.max_unregistered_fraction * len(names):
        raise PipelineError(f"{len(unregistered)} of {len(names)} images not registered (more than "
                            f"max_unregistered_fraction {params.max_unregistered_fraction}): "
                            f"{sorted(unregistered)}{tried}", image_dir)

    t0 = time.perf_counter()
    undistorted = work_dir / "undistorted"
    pycolmap.undistort_images(undistorted, step_dir / "sparse" / str(best_id), image_dir, output_type="COLMAP",
                              num_threads=get_threads())
    recon = pycolmap.Reconstruction(undistorted / "sparse")
    for dup, orig in duplicates.items():
        if orig in registered:
            shutil.copyfile(undistorted / "images" / orig, undistorted / "images" / dup)
    timing["undistort"] = time.perf_counter() - t0

    cameras = []
    for image_id in recon.reg_image_ids():
        image = recon.image(image_id)
        cameras.append(_pinhole_camera(_stem(image.name), recon.camera(image.camera_id), image))
    by_name = {c.name: c for c in cameras}
    for dup, orig in duplicates.items():
        if _stem(orig) in by_name:
            c = by_name[_stem(orig)]
            cameras.append(Camera(_stem(dup), c.width, c.height, c.K, c.R, c.t))
    cameras.sort(key=lambda c: c.name)

    ids = sorted(recon.points3D)
    pts = [recon.points3D[i] for i in ids]
    points = np.array([p.xyz for p in pts], dtype=np.float64).reshape(-1, 3)
    colors = np.array([p.color for p in pts], dtype=np.uint8).reshape(-1, 3)
    tracks = np.array([p.track.length() for p in pts], dtype=np.int64)
    timing["total"] = time.perf_counter() - start
    return SfmResult(cameras, recon, points, colors, tracks, float(recon.compute_mean_reprojection_error()),
                     unregistered, duplicates={_stem(d): _stem(o) for d, o in duplicates.items()},
                     matcher=matcher, timing=timing, attempts=attempts, chosen=chosen)


def model_summary(model_dir: Path) -> dict:
    """Statistics of a COLMAP model folder (cameras.bin, images.bin, points3D.bin)."""
    import pycolmap

    model_dir = Path(model_dir)
    if not (model_dir / "images.bin").is_file():
        raise PipelineError("not a COLMAP model folder (no images.bin)", model_dir)
    recon = pycolmap.Reconstruction(model_dir)
    return {"num_registered": int(recon.num_reg_images()), "num_points": int(recon.num_points3D()),
            "mean_reprojection_error": float(recon.compute_mean_reprojection_error()),
            "mean_track_length": float(recon.compute_mean_track_length())}


# ---- Held-out views: absolute pose against the finished model ---------------------------------------------------
@dataclass
class RegisterParams:
    """Registration of held-out photos into the finished SfM model (the ``register_heldout`` config section).

    Features and matching follow ``sfm`` (the chosen feature-ladder step's SIFT setting, ``sfm.max_image_size``,
    the same matcher and two-view verification); these are the limits of the pose estimate."""

    ransac_max_error: float = param(4.0, "absolute pose RANSAC: inlier threshold (pixels of the held-out photo)",
                                    exclusive_minimum=0)
    association_radius: float = param(
        1.0, "a feature re-extracted on an undistorted train image takes the 3D point of the model's nearest "
        "observation within this distance (pixels; the model keeps no descriptors)", exclusive_minimum=0)
    min_inliers: int = param(30, "fewest 2D-3D RANSAC inliers for a held-out view to count as registered",
                             minimum=4)
    min_inlier_ratio: float = param(0.2, "fewest RANSAC inliers as a fraction of the 2D-3D correspondences",
                                    minimum=0, maximum=1)
    max_reprojection_error: float = param(2.0, "largest mean reprojection error of the inliers after refinement "
                                          "(pixels) for a registered view", exclusive_minimum=0)
    seed: int = param(0, "seed of the RANSAC of matching and of the absolute pose")


def camera_record(cam) -> dict:
    """A pycolmap Camera as JSON: {"model", "width", "height", "params"} (COLMAP's parameter order)."""
    return {"model": cam.model_name, "width": int(cam.width), "height": int(cam.height),
            "params": [float(p) for p in cam.params]}


def _camera_from_record(rec: dict):
    import pycolmap

    return pycolmap.Camera(model=rec["model"], width=int(rec["width"]), height=int(rec["height"]),
                           params=[float(p) for p in rec["params"]])


def distorted_camera_guess(pinhole: Camera, width: int, height: int, camera_model: str):
    """A ``camera_model`` pycolmap Camera of a ``width`` x ``height`` photo from an undistorted train camera
    ``pinhole`` (COLMAP's undistortion keeps the focal length; the mapper keeps the principal point at the image
    centre), distortion zero, for when the model's distorted camera was not kept: its focal length is scaled by
    the photo's size against the undistorted size's, and the caller refines the distortion (and focal length)."""
    import pycolmap

    scale = max(width, height) / max(pinhole.width, pinhole.height)
    fx, fy = pinhole.K[0, 0] * scale, pinhole.K[1, 1] * scale
    cx, cy = width / 2.0, height / 2.0
    params = {"SIMPLE_PINHOLE": [0.5 * (fx + fy), cx, cy], "PINHOLE": [fx, fy, cx, cy],
              "SIMPLE_RADIAL": [0.5 * (fx + fy), cx, cy, 0.0], "RADIAL": [0.5 * (fx + fy), cx, cy, 0.0, 0.0],
              "OPENCV": [fx, fy, cx, cy, 0.0, 0.0, 0.0, 0.0]}
    if camera_model not in params:
        raise PipelineError(f"register_heldout: camera model {camera_model} not supported")
    return pycolmap.Camera(model=camera_model, width=int(width), height=int(height), params=params[camera_model])


@dataclass
class Registration:
    """One held-out view registered into the model (or not: ``camera`` None and ``reason``)."""

    name: str  # image stem
    camera: Camera | None = None  # undistorted pinhole camera in the SfM frame
    image: np.ndarray | None = None  # (H, W, 3) uint8 sRGB: the photo undistorted to ``camera``
    distorted: dict = field(default_factory=dict)  # camera_record of the camera the pose was estimated with
    intrinsics: str = ""  # "train camera" (kept fixed) or "refined from a guess"
    matched_train_images: int = 0  # train images with verified matches
    correspondences: int = 0  # 2D-3D correspondences given to RANSAC
    inliers: int = 0
    reprojection_error: float | None = None  # mean over the inliers after refinement, pixels
    reason: str = ""  # why it is not registered ("" when it is)

    def to_dict(self) -> dict:
        return {"registered": self.camera is not None, "reason": self.reason, "inliers": self.inliers,
                "correspondences": self.correspondences,
                "inlier_ratio": self.inliers / self.correspondences if self.correspondences else 0.0,
                "mean_reprojection_error_px": self.reprojection_error,
                "matched_train_images": self.matched_train_images, "intrinsics": self.intrinsics,
                "distorted_camera": self.distorted}


def _extract(database: Path, image_dir: Path, names: list[str], max_image_size: int, peak_threshold: float,
             max_num_features: int) -> None:
    import pycolmap

    reader = pycolmap.ImageReaderOptions()
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = max_image_size
    extraction.num_threads = get_threads()
    extraction.use_gpu = False
    extraction.sift.max_num_features = max_num_features
    extraction.sift.peak_threshold = peak_threshold
    pycolmap.Database.open(database).close()
    pycolmap.import_images(database, image_dir, pycolmap.CameraMode.PER_IMAGE, names, reader)
    pycolmap.extract_features(database, image_dir, image_names=names, camera_mode=pycolmap.CameraMode.PER_IMAGE,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)


def model_observations(recon, image_id: int) -> tuple[np.ndarray, np.ndarray]:
    """The observations of a registered image of a pycolmap Reconstruction: ((N, 2) pixel xy, (N,) point3D ids)."""
    pts = [p for p in recon.image(image_id).points2D if p.has_point3D()]
    xy = np.array([p.xy for p in pts], dtype=np.float64).reshape(-1, 2)
    return xy, np.array([p.point3D_id for p in pts], dtype=np.int64)


def associate(keypoints: np.ndarray, observed_xy: np.ndarray, observed_ids: np.ndarray,
              radius: float) -> np.ndarray:
    """(K,) point3D id of each of ``keypoints`` (K, 2) pixel xy: that of the nearest of ``observed_xy`` (N, 2)
    within ``radius`` pixels, -1 where none is."""
    out = np.full(len(keypoints), -1, dtype=np.int64)
    if len(keypoints) == 0 or len(observed_xy) == 0:
        return out
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(observed_xy).query(np.asarray(keypoints, dtype=np.float64)[:, :2], k=1,
                                           distance_upper_bound=radius)
    ok = np.isfinite(dist)
    out[ok] = observed_ids[idx[ok]]
    return out


def register_images(model_dir: Path, queries: dict[str, Path], work_dir: Path, sfm: SfmParams,
                    params: RegisterParams, peak_threshold: float, max_num_features: int,
                    train_cameras: list[dict] | None = None) -> list[Registration]:
    """Register the photos ``queries`` ({stem: path of the original, distorted photo}) into the finished COLMAP
    model ``model_dir`` (undistorted PINHOLE cameras, its images in ``model_dir/images``) without changing it.

    SIFT (``peak_threshold``, ``max_num_features``, ``sfm.max_image_size``) is extracted on the query photos and
    re-extracted on the model's undistorted train images, whose features take the 3D point of the model's
    observation within ``params.association_radius`` pixels; each query is matched against every registered
    train image (the matcher and two-view verification of SfM), giving 2D-3D correspondences (query keypoints in
    its distorted pixels). The pose comes from pycolmap's ``estimate_and_refine_absolute_pose`` with the query's
    distorted camera: ``train_cameras`` (camera_record dicts of SfM's distorted cameras, the chosen ladder step's)
    with ``sfm.single_camera`` and a photo of the train camera's size: that camera, fixed; otherwise a guess from
    the undistorted camera (:func:`distorted_camera_guess`) whose focal length and distortion are refined. The
    photo is then undistorted to a pinhole camera by COLMAP's undistorter with the options of SfM's undistortion
    (so the train camera gives the train views' pinhole camera). ``work_dir`` (created, left for the caller to
    delete) holds the temporary database. A query that fails a limit of ``params`` comes back with its reason.
    """
    import pycolmap

    model_dir, work_dir = Path(model_dir), Path(work_dir)
    recon = pycolmap.Reconstruction(model_dir)
    train_ids = sorted(recon.reg_image_ids())
    if not train_ids:
        raise PipelineError("the SfM model has no registered image", model_dir)
    image_dir = work_dir / "images"
    (image_dir / "train").mkdir(parents=True)
    (image_dir / "query").mkdir()
    train_names = {}
    for i in train_ids:
        name = recon.image(i).name
        src = model_dir / "images" / name
        if not src.is_file():
            raise PipelineError(f"undistorted image of {name} missing from the model", model_dir / "images")
        (image_dir / "train" / name).symlink_to(src.resolve())
        train_names[i] = f"train/{name}"
    query_names = {}
    for stem, path in sorted(queries.items()):
        path = Path(path)
        if not path.is_file():
            raise PipelineError("held-out photo not found", path)
        (image_dir / "query" / f"{stem}{path.suffix}").symlink_to(path.resolve())
        query_names[stem] = f"query/{stem}{path.suffix}"
    database = work_dir / "database.db"
    _extract(database, image_dir, list(train_names.values()) + list(query_names.values()), sfm.max_image_size,
             peak_threshold, max_num_features)
    pairs = work_dir / "pairs.txt"
    pairs.write_text("".join(f"{q} {t}\n" for q in query_names.values() for t in train_names.values()))
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = get_threads()
    matching.use_gpu = False
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = params.seed
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = str(pairs)
    pycolmap.match_image_pairs(database, matching_options=matching, pairing_options=pairing,
                               verification_options=verification, device=pycolmap.Device.cpu)

    db = pycolmap.Database.open(database)
    try:
        db_id = {im.name: im.image_id for im in db.read_all_images()}
        point_of = {}  # train db id -> (K,) point3D id of each re-extracted keypoint
        for i, name in train_names.items():
            xy, ids = model_observations(recon, i)
            point_of[db_id[name]] = associate(db.read_keypoints(db_id[name]), xy, ids, params.association_radius)
        n_assoc = [int((p >= 0).sum()) for p in point_of.values()]
        log.info("re-extracted train features tied to the model's 3D points: %d per image on average (model: %.0f "
                 "observations per image)", int(np.mean(n_assoc)),
                 np.mean([recon.image(i).num_points3D for i in train_ids]))
        pinhole = {i: _pinhole_camera(recon.image(i).name, recon.camera(recon.image(i).camera_id), recon.image(i))
                   for i in train_ids}
        results = []
        for stem, qname in query_names.items():
            qid = db_id[qname]
            keypoints = db.read_keypoints(qid)[:, :2].astype(np.float64)
            pairs2d3d = set()
            matched = 0
            for tid in point_of:
                geometry = db.read_two_view_geometry(qid, tid)
                inl = np.asarray(geometry.inlier_matches).reshape(-1, 2)
                if len(inl) == 0:
                    continue
                matched += 1
                p3 = point_of[tid][inl[:, 1]]
                pairs2d3d.update((int(k), int(p)) for k, p in zip(inl[:, 0], p3) if p >= 0)
            results.append(_estimate_pose(stem, queries[stem], keypoints, sorted(pairs2d3d), matched, recon,
                                          pinhole, sfm, params, train_cameras))
    finally:
        db.close()
    return results


def _estimate_pose(stem: str, path: Path, keypoints: np.ndarray, pairs: list[tuple[int, int]], matched: int,
                   recon, pinhole: dict, sfm: SfmParams, params: RegisterParams,
                   train_cameras: list[dict] | None) -> Registration:
    import pycolmap

    reg = Registration(stem, matched_train_images=matched, correspondences=len(pairs))
    bitmap = pycolmap.Bitmap.read(str(path), as_rgb=True)
    width, height = int(bitmap.width), int(bitmap.height)
    fixed = None
    if train_cameras and sfm.single_camera:
        same = [c for c in train_cameras if int(c["width"]) == width and int(c["height"]) == height]
        fixed = same[0] if same else None
    if fixed is not None:
        camera = _camera_from_record(fixed)
        reg.intrinsics = "train camera"
    else:
        camera = distorted_camera_guess(next(iter(pinhole.values())), width, height, sfm.camera_model)
        reg.intrinsics = "refined from a guess"
    if len(pairs) < max(4, params.min_inliers):
        reg.reason = (f"{len(pairs)} 2D-3D correspondences from {matched} matched train images, fewer than "
                      f"min_inliers {params.min_inliers}")
        return reg
    pts2 = keypoints[[k for k, _ in pairs]]
    pts3 = np.array([recon.points3D[p].xyz for _, p in pairs], dtype=np.float64)
    estimation = pycolmap.AbsolutePoseEstimationOptions()
    estimation.ransac.max_error = params.ransac_max_error
    estimation.ransac.random_seed = params.seed
    refinement = pycolmap.AbsolutePoseRefinementOptions()
    refinement.refine_focal_length = fixed is None
    refinement.refine_extra_params = fixed is None and camera.model_name not in ("SIMPLE_PINHOLE", "PINHOLE")
    answer = pycolmap.estimate_and_refine_absolute_pose(pts2, pts3, camera, estimation, refinement)
    if answer is None:
        reg.reason = f"absolute pose estimation failed on {len(pairs)} 2D-3D correspondences"
        return reg
    mask = np.asarray(answer["inlier_mask"], dtype=bool)
    pose = answer["cam_from_world"]
    reg.inliers = int(mask.sum())
    reg.distorted = camera_record(camera)
    if reg.inliers:
        proj = np.asarray(camera.img_from_cam(np.asarray(pose * pts3[mask]).reshape(-1, 3)), dtype=np.float64)
        reg.reprojection_error = float(np.linalg.norm(proj[:, :2] - pts2[mask], axis=1).mean())
    ratio = reg.inliers / len(pairs)
    if reg.inliers < params.min_inliers:
        reg.reason = f"{reg.inliers} RANSAC inliers of {len(pairs)}, fewer than min_inliers {params.min_inliers}"
    elif ratio < params.min_inlier_ratio:
        reg.reason = f"inlier ratio {ratio:.2f} below min_inlier_ratio {params.min_inlier_ratio}"
    elif reg.reprojection_error is None or reg.reprojection_error > params.max_reprojection_error:
        reg.reason = (f"mean reprojection error {reg.reprojection_error:.2f} px above max_reprojection_error "
                      f"{params.max_reprojection_error}")
    if reg.reason:
        return reg
    undistorted, ucam = pycolmap.undistort_image(pycolmap.UndistortCameraOptions(), bitmap, camera)
    pixels = np.asarray(undistorted.to_array(), dtype=np.uint8)
    reg.image = pixels.reshape(int(ucam.height), int(ucam.width), -1)[..., :3]
    m = np.asarray(pose.matrix(), dtype=np.float64)
    reg.camera = Camera(stem, int(ucam.width), int(ucam.height), np.asarray(ucam.calibration_matrix()), m[:, :3],
                        m[:, 3])
    return reg
