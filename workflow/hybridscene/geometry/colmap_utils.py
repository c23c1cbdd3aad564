"""Structure from motion with pycolmap: the only module of the package that imports pycolmap.

:func:`run_sfm` extracts SIFT features on the CPU, matches them (exhaustive or sequential), runs
COLMAP's incremental mapper, keeps the largest model, undistorts the images and returns project
:class:`~hybridscene.core.cameras.Camera` objects of the *undistorted* images.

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
    num_threads: int = param(2, "CPU threads for extraction, matching and mapping", minimum=1)
    seed: int = param(0, "seed of COLMAP's random number generators (RANSAC, mapper)")
    max_unregistered_fraction: float = param(0.1, "error when more images than this fraction stay unregistered",
                                             minimum=0, maximum=1)
    min_registered: int = param(3, "error when fewer images than this are registered", minimum=2)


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


def run_sfm(image_dir: Path, image_names: list[str], work_dir: Path, params: SfmParams) -> SfmResult:
    """Reconstruct cameras and sparse points of ``image_names`` (files in ``image_dir``).

    ``work_dir`` (deleted first if it exists) receives ``database.db``, ``sparse/<k>`` (COLMAP's models)
    and ``undistorted/`` (``images/`` and ``sparse/`` of the largest model). Raises
    :class:`PipelineError` when fewer than 3 (distinct) images are given, when fewer than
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

    if work_dir.exists():
        shutil.rmtree(work_dir)
    work_dir.mkdir(parents=True)
    database = work_dir / "database.db"
    pycolmap.set_random_seed(params.seed)

    t0 = time.perf_counter()
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = params.camera_model
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = params.max_image_size
    extraction.num_threads = params.num_threads
    extraction.use_gpu = False
    extraction.sift.max_num_features = params.max_num_features
    extraction.sift.peak_threshold = params.sift_peak_threshold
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
    matching.num_threads = params.num_threads
    matching.use_gpu = False
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = params.seed
    # A vocabulary-tree matcher would suit large unordered sets, but it needs a vocabulary file that is
    # downloaded from the internet, which the pipeline cannot do: above the exhaustive limit the photos
    # are assumed to be taken in order (a walk through the scene) and matched sequentially.
    if len(unique) <= params.exhaustive_max_images:
        matcher = "exhaustive"
        log.info("matcher: exhaustive (%d images <= exhaustive_max_images %d)", len(unique),
                 params.exhaustive_max_images)
        pycolmap.match_exhaustive(database, matching_options=matching, verification_options=verification,
                                  device=pycolmap.Device.cpu)
    else:
        matcher = "sequential"
        log.info("matcher: sequential, overlap %d (%d images > exhaustive_max_images %d; no vocabulary "
                 "tree offline)", params.sequential_overlap, len(unique), params.exhaustive_max_images)
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = params.sequential_overlap
        pairing.quadratic_overlap = False  # quadratic pairs image i with i + 2**k (k < overlap) instead
        pycolmap.match_sequential(database, matching_options=matching, pairing_options=pairing,
                                  verification_options=verification, device=pycolmap.Device.cpu)
    timing["match"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.num_threads = params.num_threads
    mapping.random_seed = params.seed
    mapping.min_model_size = max(1, params.min_registered)  # default 10 would drop small scenes
    sparse_root = work_dir / "sparse"
    sparse_root.mkdir()
    models = pycolmap.incremental_mapping(database, image_dir, sparse_root, options=mapping)
    timing["map"] = time.perf_counter() - t0
    if not models:
        raise PipelineError(f"COLMAP could not initialise a reconstruction from {len(unique)} images "
                            "(too few features or matches?)", image_dir)
    best_id = max(models, key=lambda k: (models[k].num_reg_images(), -k))
    best = models[best_id]
    log.info("kept model %d of %d: %d of %d images registered", best_id, len(models), best.num_reg_images(),
             len(unique))

    registered = {best.image(i).name for i in best.reg_image_ids()}
    unregistered = sorted(_stem(n) for n in unique if n not in registered)
    unregistered += sorted(_stem(d) for d, o in duplicates.items() if o not in registered)
    n_registered = len(names) - len(unregistered)
    if n_registered < params.min_registered:
        raise PipelineError(f"only {n_registered} of {len(names)} images registered (min_registered "
                            f"{params.min_registered}); unregistered: {sorted(unregistered)}", image_dir)
    if len(unregistered) > params.max_unregistered_fraction * len(names):
        raise PipelineError(f"{len(unregistered)} of {len(names)} images not registered (more than "
                            f"max_unregistered_fraction {params.max_unregistered_fraction}): "
                            f"{sorted(unregistered)}", image_dir)

    t0 = time.perf_counter()
    undistorted = work_dir / "undistorted"
    pycolmap.undistort_images(undistorted, sparse_root / str(best_id), image_dir, output_type="COLMAP",
                              num_threads=params.num_threads)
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
                     matcher=matcher, timing=timing)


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
