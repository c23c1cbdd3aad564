"""Binary little-endian PLY meshes and point clouds (CONVENTIONS.md), through plyfile."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement

from .errors import PipelineError
from .files import atomic_path


@dataclass
class Mesh:
    """Triangle mesh or point cloud.

    vertices (V, 3) float32 metres; faces (F, 3) int32 or None; normals (V, 3) float32 or None;
    colors_srgb (V, 3) uint8 or None; uv (V, 2) float32 (s, t) or None, t up (OpenGL style).
    """

    vertices: np.ndarray
    faces: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors_srgb: np.ndarray | None = None
    uv: np.ndarray | None = None


def write_ply(path: str | Path, mesh: Mesh) -> None:
    v = np.asarray(mesh.vertices, dtype=np.float32)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"write_ply {path}: vertices contain NaN or Inf")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    cols = [v[:, 0], v[:, 1], v[:, 2]]
    if mesh.normals is not None:
        n = np.asarray(mesh.normals, dtype=np.float32)
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        cols += [n[:, 0], n[:, 1], n[:, 2]]
    if mesh.colors_srgb is not None:
        c = np.asarray(mesh.colors_srgb)
        if c.dtype != np.uint8:
            raise ValueError(f"colors_srgb must be uint8, got {c.dtype}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        cols += [c[:, 0], c[:, 1], c[:, 2]]
    if mesh.uv is not None:
        uv = np.asarray(mesh.uv, dtype=np.float32)
        fields += [("s", "<f4"), ("t", "<f4")]
        cols += [uv[:, 0], uv[:, 1]]
    vert = np.empty(len(v), dtype=fields)
    for (name, _), col in zip(fields, cols):
        vert[name] = col
    elements = [PlyElement.describe(vert, "vertex")]
    if mesh.faces is not None:
        f = np.asarray(mesh.faces, dtype=np.int32)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"write_ply {path}: face index out of range")
        face = np.empty(len(f), dtype=[("vertex_indices", "i4", (3,))])
        face["vertex_indices"] = f
        elements.append(PlyElement.describe(face, "face", len_types={"vertex_indices": "u1"},
                                            val_types={"vertex_indices": "i4"}))
    with atomic_path(path) as tmp:
        PlyData(elements, text=False, byte_order="<").write(str(tmp))


def read_ply(path: str | Path) -> Mesh:
    path = Path(path)
    if not path.is_file():
        raise PipelineError("file not found", path)
    try:
        ply = PlyData.read(str(path))
        vert = ply["vertex"].data
    except Exception as e:  # plyfile raises several types for malformed files
        raise PipelineError(f"not a readable PLY ({e})", path) from None
    names = vert.dtype.names

    def stack(*keys, dtype):
        return np.stack([vert[k] for k in keys], axis=1).astype(dtype) if all(k in names for k in keys) else None

    v = stack("x", "y", "z", dtype=np.float32)
    if v is None:
        raise PipelineError("PLY vertex element lacks x, y, z", path)
    faces = None
    if "face" in ply:
        fd = ply["face"].data
        key = "vertex_indices" if "vertex_indices" in fd.dtype.names else fd.dtype.names[0]
        faces = np.stack(fd[key]).astype(np.int32) if len(fd) else np.zeros((0, 3), np.int32)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise PipelineError("only triangle faces are supported", path)
    return Mesh(v, faces, stack("nx", "ny", "nz", dtype=np.float32),
                stack("red", "green", "blue", dtype=np.uint8), stack("s", "t", dtype=np.float32))
