"""World-space triangles of the shapes of a loaded Mitsuba scene (the ground-truth mesh of ``mitsuba`` scenes).

* Meshes (``obj``, ``ply``, ``serialized``, and ``rectangle`` / ``cube``, which Mitsuba 3 turns into meshes):
  their vertex and face buffers, which Mitsuba stores in world space (``to_world`` applied at load).
* Analytic shapes, tessellated from their ``to_world`` so that no point of a triangle is farther than
  ``max_error`` (m) from the true surface (triangle corners lie on it):

  - ``sphere``: the unit sphere (Mitsuba: centre and radius folded into ``to_world``), a latitude-longitude
    grid with angular step ``d <= sqrt(2) * acos(1 - max_error / r)`` (the half-diagonal of an equatorial
    cell; cells shrink towards the poles);
  - ``disk``: the unit disk in z = 0, a fan of ``n`` segments with ``r (1 - cos(pi / n)) <= max_error``;
  - ``cylinder``: Mitsuba's unit cylinder (radius 1, z from 0 to 1, open), ``n`` segments as for the disk;
  - ``rectangle`` (older Mitsuba versions, where it is not a mesh): [-1, 1]^2 in z = 0, two triangles.

``r`` is the largest scale of ``to_world`` (its largest singular value).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import PipelineError
from .variant import use_mitsuba


def _to_world(shape) -> np.ndarray | None:
    mi = use_mitsuba()
    params = mi.traverse(shape)
    if "to_world" not in params:
        return None
    return np.asarray(params["to_world"].matrix, np.float64).reshape(4, 4)


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    return v @ m[:3, :3].T + m[:3, 3]


def _scale(m: np.ndarray) -> float:
    return float(np.linalg.svd(m[:3, :3], compute_uv=False).max())


def _segments(radius: float, max_error: float, minimum: int = 8) -> int:
    """Segments of a circle of ``radius`` whose chords stay within ``max_error`` of it."""
    c = 1.0 - min(max_error / max(radius, 1e-12), 1.0)
    return max(minimum, int(np.ceil(np.pi / np.arccos(c))))


def unit_sphere(n_lat: int, n_lon: int) -> tuple[np.ndarray, np.ndarray]:
    """Latitude-longitude unit sphere: ((V, 3) float64 vertices, (F, 3) int64 faces, outward winding)."""
    th = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
    j = np.arange(n_lon)
    j2 = (j + 1) % n_lon
    faces = [np.stack([np.zeros(n_lon, np.int64), 1 + j, 1 + j2], 1)]
    for i in range(n_lat - 2):
        a, b = 1 + i * n_lon + j, 1 + i * n_lon + j2
        c, d = a + n_lon, b + n_lon
        faces += [np.stack([a, c, d], 1), np.stack([a, d, b], 1)]
    base, last = 1 + (n_lat - 2) * n_lon, len(v) - 1
    faces.append(np.stack([base + j, np.full(n_lon, last), base + j2], 1))
    return v, np.concatenate(faces).astype(np.int64)


def _disk(n: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    v = np.vstack([[0.0, 0.0, 0.0], np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1)])
    j = np.arange(n)
    return v, np.stack([np.zeros(n, np.int64), 1 + j, 1 + (j + 1) % n], 1)


def _cylinder(n: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], 1)
    v = np.vstack([np.column_stack([ring, np.zeros(n)]), np.column_stack([ring, np.ones(n)])])
    j = np.arange(n)
    j2 = (j + 1) % n
    return v, np.concatenate([np.stack([j, j2, n + j2], 1), np.stack([j, n + j2, n + j], 1)])


def shape_triangles(shape, max_error: float) -> tuple[np.ndarray, np.ndarray]:
    """World-space ((V, 3) float64 vertices, (F, 3) int64 faces) of one Mitsuba shape (module docstring).

    Raises :class:`PipelineError` for a shape type that is neither a mesh nor one of the analytic shapes."""
    if shape.is_mesh() and shape.face_count() > 0:
        v = np.asarray(shape.vertex_positions_buffer(), np.float64).reshape(-1, 3)
        f = np.asarray(shape.faces_buffer(), np.int64).reshape(-1, 3)
        return v, f
    kind = shape.class_name()
    m = _to_world(shape)
    if kind == "Sphere":
        if m is None:  # centre and radius from the bounding box
            bb = shape.bbox()
            lo, hi = np.asarray(bb.min, np.float64).ravel(), np.asarray(bb.max, np.float64).ravel()
            m = np.eye(4)
            m[:3, :3] *= (hi - lo).max() / 2
            m[:3, 3] = (hi + lo) / 2
        r = _scale(m)
        step = np.sqrt(2.0) * np.arccos(1.0 - min(max_error / r, 1.0))
        n_lat = max(8, int(np.ceil(np.pi / step)))
        v, f = unit_sphere(n_lat, 2 * n_lat)
    elif kind == "Disk" and m is not None:
        v, f = _disk(_segments(_scale(m), max_error))
    elif kind == "Cylinder" and m is not None:
        v, f = _cylinder(_segments(_scale(m), max_error))
    elif kind == "Rectangle" and m is not None:
        v = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
        f = np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    else:
        raise PipelineError(f"shape {shape.id()!r} of type {kind} cannot be turned into triangles "
                            "(meshes, sphere, disk, cylinder, rectangle)")
    return _apply(m, v), f
