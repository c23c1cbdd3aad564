"""Differential quantities of triangle meshes: face normals and areas, vertex normals.

``vertices`` (V, 3) in metres, ``faces`` (F, 3) vertex indices; normals follow the winding order
(counter-clockwise seen from the side they point to).
"""

from __future__ import annotations

import numpy as np


def _face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) float64 ``(v1 - v0) x (v2 - v0)``: twice the area, along the winding normal."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((F, 3) float64 unit normals by the winding, zero for degenerate faces; (F,) float64 areas m^2)."""
    c = _face_cross(vertices, faces)
    norm = np.linalg.norm(c, axis=1)
    ok = norm > 1e-20
    n = np.zeros_like(c)
    n[ok] = c[ok] / norm[ok, None]
    return n, 0.5 * norm


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) float64 triangle areas (m^2); 0 for degenerate triangles and non-finite vertices."""
    if len(np.asarray(faces).reshape(-1, 3)) == 0:
        return np.zeros(0)
    a = 0.5 * np.linalg.norm(_face_cross(vertices, faces), axis=1)
    return np.where(np.isfinite(a), a, 0.0)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float32 unit vertex normals: the sum of the adjacent faces' area-weighted normals (winding
    order); +z for vertices of no face or only degenerate ones."""
    fn = _face_cross(vertices, faces)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    n = np.zeros((len(vertices), 3))
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 0, n / np.maximum(length, 1e-30), np.array([0.0, 0.0, 1.0]))
    return n.astype(np.float32)
