"""Global mesh from fused MVS points: screened Poisson, trimming, component cleaning, decimation.

Steps of :func:`mesh_from_points` (all vectorized; pymeshlab for Poisson and decimation):

1. Statistical outlier removal of the input points: a point whose mean distance to its ``outlier_neighbors``
   nearest neighbours exceeds the median of that statistic by ``outlier_std_ratio`` robust standard
   deviations (1.4826 x MAD) is dropped.
2. Screened Poisson reconstruction (pymeshlab ``generate_surface_reconstruction_screened_poisson``) with the
   oriented normals of the points. Poisson closes every hole (a closed room has no boundary), so:
3. Trimming: vertices farther than ``trim_distance_factor`` x the local point spacing from the nearest
   input point are removed with their faces (local spacing of a point: mean distance to its
   ``trim_spacing_neighbors`` nearest neighbours, at least the median nearest-neighbour distance of all).
   Optionally also vertices whose Poisson density (the vertex quality MeshLab writes) is below the
   ``density_quantile`` quantile.
4. Connected components (sharing a vertex) with fewer faces than ``min_component_fraction`` x the faces of
   the largest are removed.
5. Quadric edge collapse decimation to at most ``face_budget`` faces, then removal of duplicate and
   zero-area faces and unreferenced vertices, and area-weighted vertex normals.

Units: metres in and out. Colours are not transferred (texturing is a later stage).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from ..core.errors import PipelineError
from ..core.mesh_geometry import face_areas, vertex_normals
from ..core.mesh_io import Mesh
from ..core.params import param

log = logging.getLogger(__name__)


@dataclass
class MeshingParams:
    """Parameters of :func:`mesh_from_points` (config section ``meshing``)."""

    # Octree depth of screened Poisson: cell ~ 1.1 x bounding-box size / 2**depth (toy room, depth 9: ~1.2 cm).
    # Toy, 200k GT-derived points: depth 9 Poisson 34 s, depth 10 131 s; same F-score after decimation to 200k.
    depth: int = param(9, "Poisson octree depth")
    # Poisson: minimum number of points per octree node (higher = smoother, for noisy points).
    samples_per_node: float = param(1.5, "Poisson samples per node")
    # Screening weight of the point interpolation (0 = classic unscreened Poisson).
    point_weight: float = param(4.0, "Poisson point (screening) weight")
    # Neighbours of the statistical outlier filter on the input points (0 disables the filter).
    outlier_neighbors: int = param(16, "k of the point outlier filter, 0 = off")
    # Points whose mean k-NN distance exceeds median + ratio x robust std of that statistic are dropped.
    outlier_std_ratio: float = param(3.0, "outlier threshold in robust std")
    # Remove mesh vertices farther than this x the local point spacing from the nearest input point (0 disables).
    trim_distance_factor: float = param(4.0, "trim distance in point spacings, 0 = off")
    # Local point spacing = mean distance of a point to this many nearest neighbours (at least the global
    # median nearest-neighbour distance), so sparse far surfaces are not trimmed away.
    trim_spacing_neighbors: int = param(4, "neighbours of the local spacing")
    # Remove vertices whose Poisson density is below this quantile of all vertex densities (0 disables).
    density_quantile: float = param(0.0, "Poisson density trim quantile, 0 = off")
    # Remove connected components with fewer faces than this fraction of the largest component.
    min_component_fraction: float = param(0.01, "min component size / largest")
    # Target maximum number of faces after quadric decimation (0 = no decimation). Measured on the toy scene
    # (benchmarks/mvs_mesh.py): F-score 0.960 at 12.5k, 50k and 200k faces, held-out PSNR 28.39 / 28.75 /
    # 28.81 dB, texturing 57 / 87 / 242 s: 50k keeps the accuracy at a third of the texturing time.
    face_budget: int = param(50_000, "max faces after decimation, 0 = off")
    # Fewer input points than this (after outlier removal) is an error.
    min_points: int = param(100, "minimum number of input points")
    # The Poisson solver runs on one thread (POISSON_THREADS: reproducible, and faster on a shared machine).


@dataclass
class MeshingResult:
    mesh: Mesh
    point_spacing: float  # median nearest-neighbour distance of the kept input points, metres
    stats: dict  # counts after each step and timings (s), for the log / report


def point_spacing(points: np.ndarray) -> float:
    """Median distance (m) of each of the (N, 3) points to its nearest other point."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(points).query(points, k=2)
    return float(np.median(d[:, 1]))


def remove_outliers(points: np.ndarray, k: int, std_ratio: float) -> np.ndarray:
    """(N,) bool keep-mask of the statistical outlier filter (see the module docstring)."""
    from scipy.spatial import cKDTree

    n = len(points)
    if k <= 0 or n <= k + 1:
        return np.ones(n, bool)
    d, _ = cKDTree(points).query(points, k=k + 1)
    mean_d = d[:, 1:].mean(axis=1)
    med = np.median(mean_d)
    mad = 1.4826 * np.median(np.abs(mean_d - med))
    return mean_d <= med + std_ratio * max(mad, 1e-12 * max(med, 1e-12))


def face_components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(F,) int component label of each face of an (F, 3) triangle array (faces sharing a vertex connect)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(faces) == 0:
        return np.zeros(0, np.int64)
    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    g = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n_vertices, n_vertices))
    _, labels = connected_components(g, directed=False)
    return labels[faces[:, 0]]


def _compact(vertices: np.ndarray, faces: np.ndarray, keep_vertex: np.ndarray | None = None,
             extra: np.ndarray | None = None):
    """Drop faces that touch a removed vertex, then unreferenced vertices; reindex. Returns (v, f, extra)."""
    if keep_vertex is not None:
        faces = faces[keep_vertex[faces].all(axis=1)]
    used = np.zeros(len(vertices), bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces].astype(np.int32), (None if extra is None else extra[used])


def remove_small_components(vertices: np.ndarray, faces: np.ndarray, min_fraction: float):
    """Keep components with >= ``min_fraction`` x the face count of the largest. Returns (v, f, n_removed)."""
    labels = face_components(faces, len(vertices))
    if len(labels) == 0:
        return vertices, faces, 0
    counts = np.bincount(labels)
    big = counts >= min_fraction * counts.max()
    keep_face = big[labels]
    v, f, _ = _compact(vertices, faces[keep_face])
    return v, f, int(np.count_nonzero(counts) - np.count_nonzero(big))


def clean_faces(vertices: np.ndarray, faces: np.ndarray, rel_area_eps: float = 1e-12):
    """Remove degenerate (repeated index or ~zero area) and duplicate faces (same vertex set), then
    unreferenced vertices. ``rel_area_eps``: area threshold relative to the squared bounding-box diagonal."""
    f = np.asarray(faces, np.int64)
    v = np.asarray(vertices, np.float64)
    if len(f) == 0:
        return vertices[:0], faces[:0].astype(np.int32)
    distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    area2 = 2.0 * face_areas(v, f)
    diag2 = float(np.sum((v.max(0) - v.min(0)) ** 2)) if len(v) else 0.0
    ok = distinct & (area2 > rel_area_eps * max(diag2, 1e-30))
    f = f[ok]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    v2, f2, _ = _compact(np.asarray(vertices), f)
    return v2, f2


# Screened Poisson runs on one thread whatever the job's threads: with 2 (OpenMP) the vertex positions differ
# from run to run (measured, 172k points, depth 9, fresh processes: 1 thread gave the same mesh 3 times; 2
# threads the same 600,616 faces but other vertices each time, so the decimation stopped at 50,000 instead of
# 49,999 faces, on other vertices), and on a shared 2-core machine 2 threads ran 9x slower than 1.
POISSON_THREADS = 1


def _poisson(points: np.ndarray, normals: np.ndarray, params: MeshingParams):
    """Screened Poisson via pymeshlab -> (vertices (V, 3) float64, faces (F, 3) int32, density (V,))."""
    import pymeshlab as ml

    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=np.asarray(points, np.float64),
                        v_normals_matrix=np.asarray(normals, np.float64)))
    ms.generate_surface_reconstruction_screened_poisson(
        depth=int(params.depth), samplespernode=float(params.samples_per_node),
        pointweight=float(params.point_weight), threads=POISSON_THREADS, preclean=True)
    m = ms.current_mesh()
    v, f = m.vertex_matrix(), m.face_matrix().astype(np.int32)
    density = m.vertex_scalar_array() if m.has_vertex_scalar() else np.zeros(len(v))
    return v, f, np.asarray(density, np.float64)


def decimate(vertices: np.ndarray, faces: np.ndarray, face_budget: int):
    """Quadric edge collapse (pymeshlab) to at most ``face_budget`` faces; (v, f) returned unchanged if
    already within the budget."""
    if face_budget <= 0 or len(faces) <= face_budget:
        return vertices, faces
    import pymeshlab as ml

    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=np.asarray(vertices, np.float64), face_matrix=np.asarray(faces, np.int32)))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(face_budget), qualitythr=0.3,
                                                preservenormal=True, preservetopology=False,
                                                optimalplacement=True, planarquadric=True, autoclean=True)
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_remove_unreferenced_vertices()
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix().astype(np.int32)


def mesh_from_points(points: np.ndarray, normals: np.ndarray, params: MeshingParams,
                     source: str | None = None) -> MeshingResult:
    """Triangle mesh of the surface sampled by (N, 3) ``points`` (metres) with (N, 3) oriented ``normals``.

    ``source`` (a file name) goes into error messages. Raises :class:`PipelineError` when there are fewer
    than ``params.min_points`` usable points or when a cleaning step leaves no faces (naming the step).
    Returns a mesh with float32 vertices, int32 faces and unit vertex normals, no degenerate or duplicate
    faces, at most ``params.face_budget`` faces (when > 0).
    """
    t0 = time.perf_counter()
    stats: dict = {}
    points = np.asarray(points, np.float64).reshape(-1, 3)
    normals = np.asarray(normals, np.float64).reshape(-1, 3)
    nlen = np.linalg.norm(normals, axis=1)
    finite = np.all(np.isfinite(points), axis=1) & np.all(np.isfinite(normals), axis=1) & (nlen > 1e-6)
    points, normals = points[finite], normals[finite] / nlen[finite, None]
    stats["points_in"] = int(finite.size)
    stats["points_finite_with_normal"] = int(finite.sum())
    if len(points) < params.min_points:
        raise PipelineError(f"too few points with finite positions and normals ({len(points)} < "
                            f"{params.min_points}) to mesh", source)
    keep = remove_outliers(points, params.outlier_neighbors, params.outlier_std_ratio)
    points, normals = points[keep], normals[keep]
    stats["points_after_outlier_filter"] = len(points)
    if len(points) < params.min_points:
        raise PipelineError(f"too few points after outlier removal ({len(points)} < {params.min_points})", source)
    spacing = point_spacing(points)
    log.info("%d points (%d dropped as outliers), point spacing %.4f m", len(points), int((~keep).sum()), spacing)

    t = time.perf_counter()
    v, f, density = _poisson(points, normals, params)
    stats["time_poisson_s"] = time.perf_counter() - t
    stats["poisson_faces"] = len(f)
    log.info("screened Poisson depth %d: %d vertices, %d faces (%.1f s)", params.depth, len(v), len(f),
             stats["time_poisson_s"])
    if len(f) == 0:
        raise PipelineError("empty mesh after Poisson reconstruction", source)

    keep_v = np.ones(len(v), bool)
    if params.trim_distance_factor > 0:
        from scipy.spatial import cKDTree

        tree = cKDTree(points)
        k = max(1, min(int(params.trim_spacing_neighbors), len(points) - 1))
        nd, _ = tree.query(points, k=k + 1)
        local = np.maximum(nd[:, 1:].reshape(len(points), k).mean(axis=1), spacing)
        dist, nearest = tree.query(v, k=1)
        keep_v &= dist <= params.trim_distance_factor * local[nearest]
        log.info("trim: %d of %d vertices farther than %.1f x the local spacing (median %.4f m) from any point",
                 int((~keep_v).sum()), len(v), params.trim_distance_factor, float(np.median(local)))
    if params.density_quantile > 0 and np.ptp(density) > 0:
        thr = np.quantile(density, params.density_quantile)
        low = density < thr
        keep_v &= ~low
        log.info("trim: %d vertices below the %.3f density quantile (%.3g)", int(low.sum()),
                 params.density_quantile, thr)
    v, f, _ = _compact(v, f, keep_v)
    stats["faces_after_trim"] = len(f)
    if len(f) == 0:
        raise PipelineError("empty mesh after trimming (trim_distance_factor / density_quantile too strict?)",
                            source)

    v, f, n_small = remove_small_components(v, f, params.min_component_fraction)
    stats["components_removed"] = n_small
    stats["faces_after_components"] = len(f)
    log.info("removed %d components smaller than %.3g x the largest; %d faces left", n_small,
             params.min_component_fraction, len(f))
    if len(f) == 0:
        raise PipelineError("empty mesh after removing small components", source)

    t = time.perf_counter()
    v, f = decimate(v, f, params.face_budget)
    stats["time_decimate_s"] = time.perf_counter() - t
    v, f = clean_faces(v, f)
    if len(f) == 0:
        raise PipelineError("empty mesh after decimation and cleaning", source)
    if params.face_budget > 0 and len(f) > params.face_budget:
        # Quadric collapse can stop a few faces short of the target; drop nothing silently, say so.
        log.warning("decimation left %d faces, above the budget %d", len(f), params.face_budget)
    stats["faces_out"] = len(f)
    stats["vertices_out"] = len(v)
    stats["time_total_s"] = time.perf_counter() - t0
    log.info("final mesh: %d vertices, %d faces (%.1f s total)", len(v), len(f), stats["time_total_s"])
    mesh = Mesh(np.asarray(v, np.float32), np.asarray(f, np.int32), vertex_normals(v, f))
    return MeshingResult(mesh, spacing, stats)
