"""G-buffers by Mitsuba ray casting: one vectorized ``ray_intersect`` of all pixel rays of a camera.

Works for any loaded Mitsuba scene made of shapes (meshes, analytic shapes); triangle ids and
barycentrics are meaningful for meshes. Used for ground-truth maps, visibility and texture baking.
"""

from __future__ import annotations

import numpy as np

from ..core.cameras import Camera
from ..core.pixels import pixel_grid
from .variant import use_vectorized_mitsuba


def cast_rays(scene, origins: np.ndarray, directions: np.ndarray) -> dict:
    """Intersect (N, 3) rays (world origins, unit directions) with a Mitsuba ``scene``.

    Returns arrays over the N rays: ``valid`` bool, ``t`` (ray length, m; 0 when no hit), ``triangle``
    int32 primitive index within its shape (-1 none), ``barycentric`` (N, 2) (Mitsuba's ``prim_uv``: weights
    of vertices 1 and 2 of the triangle; vertex 0 gets 1 - b1 - b2), ``shape`` int32 index into
    ``scene.shapes()`` (-1 none), ``position`` (N, 3), ``normal`` (N, 3) world shading normal, ``geo_normal``
    (N, 3) world geometric normal, ``uv`` (N, 2) in the project's (s, t up) convention. Misses are 0.
    """
    mi = use_vectorized_mitsuba()
    import drjit as dr

    o = np.ascontiguousarray(np.asarray(origins, np.float32).reshape(-1, 3))
    d = np.ascontiguousarray(np.asarray(directions, np.float32).reshape(-1, 3))
    n = len(d)
    if len(o) == 1 and n > 1:
        o = np.repeat(o, n, axis=0)
    ray = mi.Ray3f(mi.Point3f(o[:, 0], o[:, 1], o[:, 2]), mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))
    pi = scene.ray_intersect_preliminary(ray, coherent=True)
    si = pi.compute_surface_interaction(ray, mi.RayFlags.All)
    # One kernel for every output: each conversion to numpy below would otherwise evaluate its own variable,
    # tracing the intersection again.
    hits = [pi.shape == mi.ShapePtr(shape) for shape in scene.shapes()]
    valid_mask = si.is_valid()
    dr.eval(valid_mask, si.t, si.uv, si.p, si.sh_frame.n, si.n, pi.prim_index, pi.prim_uv, *hits)
    valid = np.array(valid_mask, dtype=bool).reshape(n)

    shape_idx = np.full(n, -1, np.int32)
    for k, hit in enumerate(hits):
        shape_idx[np.array(hit, dtype=bool).reshape(n) & valid] = k  # a Bool mask (Dr.Jit >= 1.0)

    def vec(x, dims):
        return np.stack([np.array(x[i], dtype=np.float32).reshape(n) for i in range(dims)], axis=1)

    t = np.where(valid, np.array(si.t, dtype=np.float32).reshape(n), 0.0).astype(np.float32)
    uv = vec(si.uv, 2)
    uv[:, 1] = 1.0 - uv[:, 1]  # Mitsuba v (down) -> t (up); see render.scene
    out = {
        "valid": valid,
        "t": t,
        "triangle": np.where(valid, np.array(pi.prim_index, dtype=np.int64).reshape(n), -1).astype(np.int32),
        "barycentric": vec(pi.prim_uv, 2),
        "shape": shape_idx,
        "position": vec(si.p, 3),
        "normal": vec(si.sh_frame.n, 3),
        "geo_normal": vec(si.n, 3),
        "uv": uv,
    }
    for key in ("barycentric", "position", "normal", "geo_normal", "uv"):
        out[key][~valid] = 0.0
        out[key] = np.nan_to_num(out[key], nan=0.0, posinf=0.0, neginf=0.0)
    return out


def render_gbuffer(scene, camera: Camera, offset=(0.5, 0.5)) -> dict:
    """G-buffer of ``camera`` (rays through pixel (x, y) + ``offset``; default pixel centres) -> dict of
    (H, W, ...) arrays:

    ``depth`` float32 z along the camera axis (m, 0 where no hit), ``valid`` bool, ``triangle`` int32
    (-1 none), ``barycentric`` (H, W, 2) float32, ``shape`` int32 index into ``scene.shapes()`` (-1 none),
    ``normal`` (H, W, 3) world shading normal, ``uv`` (H, W, 2) (s, t up), ``position`` (H, W, 3) world.
    """
    w, h = int(camera.width), int(camera.height)
    dirs = camera.pixel_rays(pixel_grid(w, h, offset))
    hits = cast_rays(scene, camera.center[None], dirs)
    # z = ray length * cos(angle to the optical axis), computed in float64 from the exact directions.
    depth = (hits["t"].astype(np.float64) * (dirs @ camera.forward)).astype(np.float32)
    out = {"depth": np.where(hits["valid"], depth, 0.0).astype(np.float32)}
    for key in ("valid", "triangle", "barycentric", "shape", "normal", "uv", "position"):
        v = hits[key]
        out[key] = v.reshape((h, w) + v.shape[1:])
    out["depth"] = out["depth"].reshape(h, w)
    return out


def render_depth(scene, camera: Camera) -> np.ndarray:
    """(H, W) float32 depth of ``camera`` through its pixel centres: z along the camera axis (m) of the first
    surface, 0 where no hit. The ``depth`` of :func:`render_gbuffer` from a preliminary intersection only
    (no surface interaction, no per-shape lookup): measured about 4x faster at 640x480."""
    mi = use_vectorized_mitsuba()
    import drjit as dr

    w, h = int(camera.width), int(camera.height)
    dirs = camera.pixel_rays(pixel_grid(w, h))
    d = np.ascontiguousarray(dirs, np.float32)
    o = [float(c) for c in camera.center]
    pi = scene.ray_intersect_preliminary(mi.Ray3f(mi.Point3f(*o), mi.Vector3f(d[:, 0], d[:, 1], d[:, 2])),
                                         coherent=True)
    hit = pi.is_valid()
    dr.eval(hit, pi.t)  # one kernel for both (see cast_rays)
    valid = np.array(hit, dtype=bool).reshape(-1)
    t = np.array(pi.t, dtype=np.float64).reshape(-1)
    depth = np.where(valid, np.nan_to_num(t, posinf=0.0) * (dirs @ camera.forward), 0.0)
    return depth.astype(np.float32).reshape(h, w)
