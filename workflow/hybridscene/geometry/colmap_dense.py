"""COLMAP's dense workspace format and ``pycolmap.stereo_fusion`` (CPU).

Layout written by :func:`write_workspace` (what COLMAP's ``image_undistorter`` + ``patch_match_stereo`` leave)::

    <workspace>/images/<view>.png                       8-bit sRGB colours (fusion reads point colours here)
    <workspace>/sparse/{cameras,images,points3D}.txt     PINHOLE cameras and poses (text model)
    <workspace>/stereo/depth_maps/<view>.png.geometric.bin
    <workspace>/stereo/normal_maps/<view>.png.geometric.bin
    <workspace>/stereo/patch-match.cfg                  per reference view: its name, then its sources
    <workspace>/stereo/fusion.cfg                       the views to fuse, one name a line

Array files (COLMAP ``mvs::Mat<float>``): an ASCII header ``"<width>&<height>&<channels>&"`` followed by
little-endian float32 data stored plane by plane, each plane row-major: ``data[c, row, col]``, i.e. a
``(channels, height, width)`` C-order array (equivalently ``(width, height, channels)`` in Fortran order, as
COLMAP's ``read_write_dense.py`` reads it). Depth maps: 1 channel, z along the camera axis, <= 0 = no value.
Normal maps: 3 channels, unit normals in the *camera* frame (fusion rotates them by R^T).

Pixel convention: COLMAP's fusion back-projects pixel ``(row, col)`` as the image point ``(col, row)``,
i.e. it puts pixel centres at integer coordinates, whereas the project puts them at +0.5
(docs/conventions.md). :func:`write_workspace` therefore writes ``cx - 0.5, cy - 0.5`` into the sparse model so
that fused points land where the project's cameras put them.

Fusion also needs to know which views overlap: COLMAP derives that from shared sparse points
(``Model::GetMaxOverlappingImages``). The workspace's ``points3D.txt`` holds two-view points sampled from the
depth maps themselves, as many per view pair as ranks the pairs by how much their depth maps agree
(:func:`overlap_tracks`).

``pycolmap.patch_match_stereo`` (COLMAP's PatchMatch) needs a CUDA build of pycolmap (the PyPI wheels are
CPU-only; :func:`patch_match_available` says whether this one has it) and processes all views of a workspace
in one call, so it does not fit the one-job-per-view stages; with CUDA, :func:`write_workspace` writes the
workspace it expects (``images/``, ``sparse/``, ``stereo/patch-match.cfg``) and the ``.geometric.bin`` maps it
leaves are read by :func:`read_colmap_array`. The pipeline uses the plane sweep of
:mod:`.plane_sweep`, which runs everywhere (torch on CUDA when available, else CPU).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import param

log = logging.getLogger(__name__)


def write_colmap_array(path: str | Path, array: np.ndarray) -> None:
    """Write an (H, W) or (H, W, C) float array in COLMAP's ``.bin`` array format (see module doc)."""
    a = np.asarray(array, dtype=np.float32)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3:
        raise ValueError(f"write_colmap_array {path}: expected (H, W) or (H, W, C), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"write_colmap_array {path}: NaN or Inf")
    h, w, c = a.shape
    with open(path, "wb") as f:
        f.write(f"{w}&{h}&{c}&".encode("ascii"))
        f.write(np.ascontiguousarray(a.transpose(2, 0, 1)).astype("<f4").tobytes())


def read_colmap_array(path: str | Path) -> np.ndarray:
    """Read a COLMAP ``.bin`` array -> (H, W, C) float32 (C = 1 for depth maps)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise PipelineError("file not found", path) from None
    pos, fields = 0, []
    for _ in range(3):
        end = raw.find(b"&", pos)
        if end < 0 or end - pos > 12:
            raise PipelineError("not a COLMAP array file (header 'width&height&channels&' missing)", path)
        try:
            fields.append(int(raw[pos:end]))
        except ValueError:
            raise PipelineError("not a COLMAP array file (bad header)", path) from None
        pos = end + 1
    w, h, c = fields
    data = np.frombuffer(raw, dtype="<f4", offset=pos)
    if data.size != w * h * c:
        raise PipelineError(f"COLMAP array holds {data.size} values, header says {w}x{h}x{c}", path)
    return data.reshape(c, h, w).transpose(1, 2, 0).astype(np.float32)


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> unit quaternion (w, x, y, z), w >= 0 (COLMAP's images.txt order)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


def overlap_tracks(cameras: list[Camera], depth_of: Callable[[int], np.ndarray], samples: int = 300,
                   rel_tol: float = 0.01, seed: int = 0, max_views: int = 50,
                   points_per_pair: int = 10) -> tuple[np.ndarray, list[list[tuple[int, float, float]]]]:
    """Sparse points that tell COLMAP's fusion which views overlap, as few as that needs.

    ``depth_of(i)``: the (H, W) depth map (z, m; 0 = none) of view ``i``, asked for twice per view and never
    kept, so one map is in memory at a time. For each view, ``samples`` seeded random valid pixels become
    world points; view ``j`` sees such a point when it is in front, inside the image, with a depth map value
    within ``rel_tol`` (relative) of its own depth. The overlap of view ``i`` with ``j`` is the fraction
    ``f`` of ``i``'s points that ``j`` sees; for each view's ``max_views`` most overlapping others
    (COLMAP's fusion checks that many, ``check_num_images``) this writes ``max(1, round(f *
    points_per_pair))`` two-view points of ``i`` seen by ``j``, so COLMAP, which ranks views by shared
    points, ranks them by overlap. (One point per sample with every view that sees it would make the model,
    and COLMAP's pair counting, grow with views squared: 9 million observations at 175 views.)

    Returns ((P, 3) world points, per point its two (view index, x, y) observations in the project's pixel
    convention, the sampling view first).
    """
    rng = np.random.default_rng(seed)
    n = len(cameras)
    worlds, owners, pxs = [], [], []
    for i, cam in enumerate(cameras):
        d = depth_of(i)
        ys, xs = np.nonzero(d > 0)
        if len(ys) == 0:
            continue
        pick = rng.choice(len(ys), size=min(samples, len(ys)), replace=False)
        px = np.stack([xs[pick] + 0.5, ys[pick] + 0.5], axis=1)
        worlds.append(cam.unproject(px, d[ys[pick], xs[pick]].astype(np.float64)))
        owners.append(np.full(len(px), i))
        pxs.append(px)
    if not worlds:
        return np.zeros((0, 3)), []
    world, owner, px = np.concatenate(worlds), np.concatenate(owners), np.concatenate(pxs)
    sampled = np.bincount(owner, minlength=n)
    seen = np.zeros((n, n), np.int64)  # seen[i, j]: points of view i that view j sees
    first: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}  # (i, j) -> first points, their uv in j
    for j, cj in enumerate(cameras):
        dj = depth_of(j)
        uv, zj = cj.project(world)
        col, row = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
        inside = (owner != j) & (zj > 0) & (col >= 0) & (row >= 0) & (col < dj.shape[1]) & (row < dj.shape[0])
        dval = np.zeros(len(world))
        dval[inside] = dj[row[inside], col[inside]]
        ok = np.nonzero(inside & (dval > 0) & (np.abs(dval - zj) <= rel_tol * np.maximum(zj, 1e-9)))[0]
        seen[:, j] = np.bincount(owner[ok], minlength=n)
        starts = np.searchsorted(owner[ok], np.arange(n))  # owner is sorted: view i's points are one run of ok
        for i in np.nonzero(seen[:, j])[0]:
            k = ok[starts[i]:starts[i] + min(points_per_pair, seen[i, j])]
            first[(int(i), j)] = (k, uv[k])
    points, tracks = [], []
    for i in range(n):
        others = [j for j in np.argsort(-seen[i], kind="stable")[:max_views] if seen[i, j] > 0]
        for j in others:
            k, uv = first[(i, int(j))]
            m = max(1, int(round(seen[i, j] / sampled[i] * points_per_pair)))
            for kk, (x, y) in zip(k[:m], uv[:m]):
                points.append(world[kk])
                tracks.append([(i, float(px[kk, 0]), float(px[kk, 1])), (int(j), float(x), float(y))])
    return np.array(points, np.float64).reshape(-1, 3), tracks


def write_sparse_text(folder: Path, cameras: list[Camera], points: np.ndarray,
                      tracks: list[list[tuple[int, float, float]]]) -> None:
    """COLMAP text model (cameras.txt, images.txt, points3D.txt) of PINHOLE ``cameras`` with the
    principal point shifted by -0.5 px (COLMAP MVS puts pixel centres at integers, see module doc)."""
    folder.mkdir(parents=True, exist_ok=True)
    obs_per_image: list[list[tuple[float, float, int]]] = [[] for _ in cameras]
    point_lines = []
    for pid, (xyz, track) in enumerate(zip(points, tracks), start=1):
        elems = []
        for view, x, y in track:
            elems.append(f"{view + 1} {len(obs_per_image[view])}")
            obs_per_image[view].append((x - 0.5, y - 0.5, pid))
        point_lines.append(f"{pid} {xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g} 128 128 128 0 " + " ".join(elems))
    cam_lines, img_lines = [], []
    for i, c in enumerate(cameras, start=1):
        fx, fy, cx, cy = c.K[0, 0], c.K[1, 1], c.K[0, 2] - 0.5, c.K[1, 2] - 0.5
        cam_lines.append(f"{i} PINHOLE {c.width} {c.height} {fx:.12g} {fy:.12g} {cx:.12g} {cy:.12g}")
        q = _quat_wxyz(c.R)
        img_lines.append(f"{i} {q[0]:.15g} {q[1]:.15g} {q[2]:.15g} {q[3]:.15g} "
                         f"{c.t[0]:.15g} {c.t[1]:.15g} {c.t[2]:.15g} {i} {c.name}.png")
        img_lines.append(" ".join(f"{x:.6f} {y:.6f} {p}" for x, y, p in obs_per_image[i - 1]))
    (folder / "cameras.txt").write_text("\n".join(cam_lines) + "\n")
    (folder / "images.txt").write_text("\n".join(img_lines) + "\n")
    (folder / "points3D.txt").write_text("\n".join(point_lines) + ("\n" if point_lines else ""))


def write_workspace(workspace: str | Path, cameras: list[Camera],
                    load_view: Callable[[Camera], tuple[np.ndarray, np.ndarray, np.ndarray]],
                    neighbours: dict[str, list[str]] | None = None, overlap_samples: int = 300,
                    overlap_tol: float = 0.01, seed: int = 0, overlap_views: int = 50,
                    overlap_points_per_pair: int = 10) -> None:
    """Write a COLMAP dense workspace (module doc) for ``cameras`` (the metric frame), one view at a time.

    ``load_view(camera)`` -> (image, depth, normals) of that view: (H, W, 3) uint8 sRGB, (H, W) z in metres
    (0 = invalid) of the camera size, (H, W, 3) unit world-space normals (rotated into the camera frame
    here). Each view is loaded once and written out before the next, and the overlap points are found from
    the written depth maps (:func:`overlap_tracks`): one view's maps in memory at a time, plus the overlap
    samples (``overlap_samples`` points per view) and an (N, N) table of counts.
    ``neighbours``: sources per view for ``patch-match.cfg`` (default: COLMAP's ``__auto__, 20``);
    ``overlap_*`` and ``seed``: :func:`overlap_tracks`'s ``samples``, ``rel_tol``, ``max_views``,
    ``points_per_pair`` and ``seed``.
    """
    from ..core.image_io import write_photo

    ws = Path(workspace)
    for sub in ("images", "sparse", "stereo/depth_maps", "stereo/normal_maps"):
        (ws / sub).mkdir(parents=True, exist_ok=True)
    depth_files = [ws / "stereo/depth_maps" / f"{cam.name}.png.geometric.bin" for cam in cameras]
    for cam, depth_file in zip(cameras, depth_files):
        img, d, n = load_view(cam)
        if d.shape != (cam.height, cam.width) or img.shape[:2] != d.shape or n.shape[:2] != d.shape:
            raise ValueError(f"view {cam.name}: image {img.shape}, depth {d.shape}, normal {n.shape} do not "
                             f"match the camera {cam.width}x{cam.height}")
        write_photo(ws / "images" / f"{cam.name}.png", img)
        valid = d > 0
        write_colmap_array(depth_file, np.where(valid, d, 0.0))
        n_cam = (n.reshape(-1, 3) @ cam.R.T).reshape(n.shape)
        write_colmap_array(ws / "stereo/normal_maps" / f"{cam.name}.png.geometric.bin",
                           np.where(valid[..., None], n_cam, 0.0))
    points, tracks = overlap_tracks(cameras, lambda i: read_colmap_array(depth_files[i])[..., 0], overlap_samples,
                                    overlap_tol, seed, overlap_views, overlap_points_per_pair)
    log.info("fusion workspace %s: %d views, %d overlap points", ws, len(cameras), len(points))
    write_sparse_text(ws / "sparse", cameras, points, tracks)
    pm = []
    for cam in cameras:
        pm.append(f"{cam.name}.png")
        srcs = (neighbours or {}).get(cam.name)
        pm.append(", ".join(f"{s}.png" for s in srcs) if srcs else "__auto__, 20")
    (ws / "stereo/patch-match.cfg").write_text("\n".join(pm) + "\n")
    (ws / "stereo/fusion.cfg").write_text("\n".join(f"{c.name}.png" for c in cameras) + "\n")


def run_fusion(workspace: str | Path, output_ply: str | Path, min_num_pixels: int = 3,
               max_reproj_error: float = 2.0, max_depth_error: float = 0.01, max_normal_error: float = 10.0,
               check_num_images: int = 50, cache_gb: float = 0.5, num_threads: int = 1) -> None:
    """``pycolmap.stereo_fusion`` (CPU) on a workspace from :func:`write_workspace` -> PLY at ``output_ply``
    (COLMAP's PLY: x y z nx ny nz red green blue, plus a ``.vis`` file next to it).

    ``cache_gb``: fusion reads each view's image, depth and normal map when it first needs them and keeps at
    most this many GB of them (COLMAP's ``use_cache``), instead of loading every view up front; the fused
    cloud is the same. Memory is bounded by it, but a cache smaller than the set of views that overlap makes
    fusion reread maps (4.7x slower at 0.15 GB for 175 views of 320x240, measured).

    ``num_threads`` is 1 whatever the job's threads, for reproducibility: with more, COLMAP's fusion threads
    race for the pixels they fuse and every run gives another cloud (measured, 8 views of 320 x 240, fresh
    processes: 1 thread 23,966 points every time; 2 threads 23,577 to 23,775, 4 threads 23,651 and 23,677,
    each run different), which changed the toy scene's global mesh between two identical runs (49,997 vs
    49,992 faces). One thread costs little here (0.77 s against 0.64 s for 2 threads)."""
    import pycolmap

    opts = pycolmap.StereoFusionOptions()
    opts.min_num_pixels = int(min_num_pixels)
    opts.max_reproj_error = float(max_reproj_error)
    opts.max_depth_error = float(max_depth_error)
    opts.max_normal_error = float(max_normal_error)
    opts.num_threads = int(num_threads)
    opts.check_num_images = int(check_num_images)
    opts.use_cache = True
    opts.cache_size = float(cache_gb)
    pycolmap.stereo_fusion(str(output_ply), str(workspace), workspace_format="COLMAP", input_type="geometric",
                           options=opts, output_type="PLY")
    if not Path(output_ply).exists():
        raise PipelineError("pycolmap.stereo_fusion wrote no point cloud", output_ply)


def patch_match_available() -> bool:
    """True when pycolmap was built with CUDA (then ``pycolmap.patch_match_stereo`` can run)."""
    try:
        import pycolmap

        return bool(getattr(pycolmap, "has_cuda", False))
    except ImportError:
        return False


@dataclass
class FusionParams:
    """Parameters of the ``fuse_depth`` stage (``pycolmap.stereo_fusion`` options and workspace set-up)."""

    min_num_pixels: int = param(3, "a fused point needs this many agreeing pixels (over all views)", minimum=1)
    max_reproj_error: float = param(2.0, "pixels: reprojection tolerance when collecting pixels of one point")
    max_depth_error: float = param(0.01, "relative depth tolerance (also for the overlap graph)")
    max_normal_error: float = param(10.0, "degrees between the normals of pixels of one point")
    check_num_images: int = param(50, "overlapping views fusion checks for each view's pixels (the most "
                                      "overlapping, as the workspace's sparse points rank them)", minimum=1)
    overlap_samples: int = param(300, "pixels sampled per view to tell fusion which views overlap", minimum=1)
    overlap_points_per_pair: int = param(10, "sparse points written for a fully overlapping view pair (fewer "
                                             "for less overlap): the resolution of fusion's overlap ranking",
                                         minimum=1)
    seed: int = param(0, "seed of the overlap sampling")
    cache_gb: float = param(0.5, "GB of views (image, depth, normals) fusion keeps in memory, reading the "
                                 "others when it needs them; smaller than the overlapping views: slower",
                            exclusive_minimum=0)
