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

    def to_dict(self) -> dict:
        return {"step": self.step, "peak_threshold": self.peak_threshold,
                "max_num_features": self.max_num_features, "registered": self.registered,
                "observations_per_mpx": round(self.observations_per_mpx, 1),
                "total": self.total, "seconds": round(self.seconds, 3), "error": self.error}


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
