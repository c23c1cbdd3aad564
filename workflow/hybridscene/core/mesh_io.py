"""Binary little-endian PLY meshes and point clouds (docs/conventions.md), through plyfile."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement, PlyElementParseError

from .errors import PipelineError
from .files import atomic_path


@dataclass
class Mesh:
    """Triangle mesh or point cloud.

    vertices (V, 3) float32 metres; faces (F, 3) int32 or None; normals (V, 3) float32 or None;
    colors_srgb (V, 3) uint8 or None; uv (V, 2) float32 (s, t) or None, t up (OpenGL style);
    face_data: {name: (F,) integer array} of per-face integer properties (e.g. ``bsdf_id``, ``material_class``
    of a ground-truth mesh), stored as int32 face properties in the PLY; None or {} when there are none;
    vertex_data: {name: (V,) float array} of other per-vertex properties (e.g. ``std_r`` of the variance mesh),
    stored as float32 vertex properties; None or {} when there are none.
    """

    vertices: np.ndarray
    faces: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors_srgb: np.ndarray | None = None
    uv: np.ndarray | None = None
    face_data: dict[str, np.ndarray] | None = None
    vertex_data: dict[str, np.ndarray] | None = None


_VERTEX_NAMES = ("x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "s", "t")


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
    for name, col in (mesh.vertex_data or {}).items():
        if name in _VERTEX_NAMES or np.shape(col) != (len(v),):
            raise ValueError(f"write_ply {path}: vertex property {name!r} must be ({len(v)},), got {np.shape(col)}")
        fields.append((name, "<f4"))
        cols.append(np.asarray(col, np.float32))
    vert = np.empty(len(v), dtype=fields)
    for (name, _), col in zip(fields, cols):
        vert[name] = col
    elements = [PlyElement.describe(vert, "vertex")]
    if mesh.faces is not None:
        f = np.asarray(mesh.faces, dtype=np.int32)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"write_ply {path}: face index out of range")
        extra = dict(mesh.face_data or {})
        for name, col in extra.items():
            if name == "vertex_indices" or np.shape(col) != (len(f),):
                raise ValueError(f"write_ply {path}: face property {name!r} must be ({len(f)},), got {np.shape(col)}")
        face = np.empty(len(f), dtype=[("vertex_indices", "i4", (3,))] + [(n, "<i4") for n in extra])
        face["vertex_indices"] = f
        for name, col in extra.items():
            face[name] = np.asarray(col).astype(np.int32)
        elements.append(PlyElement.describe(face, "face", len_types={"vertex_indices": "u1"},
                                            val_types={"vertex_indices": "i4"}))
    with atomic_path(path) as tmp:
        PlyData(elements, text=False, byte_order="<").write(str(tmp))


# Triangle lists read as fixed-length arrays: one numpy read (plyfile's general reader loops over the faces in
# Python, 0.72 s for a per-view mesh of 109k faces against 0.001 s, measured).
_TRIANGLES = {"face": {"vertex_indices": 3, "vertex_index": 3}}


def _read_plydata(path: Path) -> PlyData:
    """The PLY at ``path``: triangle faces by the fast fixed-length read, other files by plyfile's general one."""
    try:
        return PlyData.read(str(path), known_list_len=_TRIANGLES)
    except PlyElementParseError:  # e.g. a list of another length (quads): read as it is, then refused below
        return PlyData.read(str(path))


def read_ply(path: str | Path) -> Mesh:
    path = Path(path)
    if not path.is_file():
        raise PipelineError("file not found", path)
    try:
        ply = _read_plydata(path)
        vert = ply["vertex"].data
    except Exception as e:  # plyfile raises several types for malformed files
        raise PipelineError(f"not a readable PLY ({e})", path) from None
    names = vert.dtype.names

    def stack(*keys, dtype):
        return np.stack([vert[k] for k in keys], axis=1).astype(dtype) if all(k in names for k in keys) else None

    v = stack("x", "y", "z", dtype=np.float32)
    if v is None:
        raise PipelineError("PLY vertex element lacks x, y, z", path)
    if not np.all(np.isfinite(v)):
        raise PipelineError(f"vertex coordinates contain NaN or Inf ({int(np.sum(~np.isfinite(v).all(1)))} vertices)",
                            path)
    faces = None
    if "face" in ply:
        fd = ply["face"].data
        key = "vertex_indices" if "vertex_indices" in fd.dtype.names else fd.dtype.names[0]
        faces = np.asarray(fd[key])
        if faces.dtype == object:  # the general reader's lists: not all of them triangles, or no face at all
            sizes = sorted({len(f) for f in faces})
            if sizes and sizes != [3]:
                raise PipelineError(f"only triangle faces are supported (faces of {sizes} corners)", path)
            faces = np.stack(faces) if len(faces) else np.zeros((0, 3))
        faces = faces.astype(np.int32)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise PipelineError("only triangle faces are supported", path)
        if faces.size and (faces.min() < 0 or faces.max() >= len(v)):
            raise PipelineError(f"face vertex index out of range: {faces.min()}..{faces.max()} for {len(v)} vertices",
                                path)
        face_data = {n: np.asarray(fd[n]).astype(np.int32) for n in fd.dtype.names
                     if n != key and np.issubdtype(fd.dtype[n], np.integer) and fd.dtype[n].shape == ()} or None
    else:
        face_data = None
    vertex_data = {n: np.asarray(vert[n]).astype(np.float32) for n in names
                   if n not in _VERTEX_NAMES and vert.dtype[n].shape == ()} or None
    return Mesh(v, faces, stack("nx", "ny", "nz", dtype=np.float32),
                stack("red", "green", "blue", dtype=np.uint8), stack("s", "t", dtype=np.float32), face_data,
                vertex_data)


def write_obj(path: str | Path, mesh: Mesh, texture_png_name: str) -> None:
    """Wavefront OBJ of a textured mesh plus its MTL (``<stem>.mtl`` beside ``path``), both atomically.

    ``mesh`` needs faces and uv (s, t up, as OBJ's ``vt``); normals are written as ``vn`` when present.
    Faces are ``f v/vt/vn`` (or ``v/vt``) with 1-based indices, all with the same vertex index for v, vt
    and vn (vertices are already split at seams). The MTL has one material whose ``map_Kd`` is
    ``texture_png_name`` (a file name relative to the OBJ, e.g. an sRGB PNG written beside it).
    """
    path = Path(path)
    if mesh.faces is None or mesh.uv is None:
        raise ValueError(f"write_obj {path}: mesh needs faces and uv")
    v = np.asarray(mesh.vertices, np.float64)
    uv = np.asarray(mesh.uv, np.float64)
    f = np.asarray(mesh.faces, np.int64) + 1
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(uv))):
        raise ValueError(f"write_obj {path}: vertices or uv contain NaN or Inf")
    mtl_name = path.with_suffix(".mtl").name
    lines = [f"# hybridscene textured mesh: {len(v)} vertices, {len(f)} faces", f"mtllib {mtl_name}"]
    lines += [f"v {a:.7g} {b:.7g} {c:.7g}" for a, b, c in v]
    lines += [f"vt {a:.7g} {b:.7g}" for a, b in uv]
    if mesh.normals is not None:
        n = np.nan_to_num(np.asarray(mesh.normals, np.float64))
        lines += [f"vn {a:.6g} {b:.6g} {c:.6g}" for a, b, c in n]
        lines += ["usemtl material0"] + [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in f]
    else:
        lines += ["usemtl material0"] + [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in f]
    mtl = ["newmtl material0", "Ka 1 1 1", "Kd 1 1 1", "Ks 0 0 0", "d 1", "illum 1", f"map_Kd {texture_png_name}"]
    with atomic_path(path.with_suffix(".mtl")) as tmp:
        tmp.write_text("\n".join(mtl) + "\n")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
