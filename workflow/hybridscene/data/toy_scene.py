"""The toy scene: a closed, textured room with a few objects, generated in NumPy from a YAML description.

:func:`build_toy_scene` returns ONE triangle mesh of every surface (room + objects) with per-vertex
normals and UVs, and the true material atlas (docs/conventions.md, "Materials"):

* ``diffuse`` (H, W, 3) and ``specular`` (H, W, 3) linear RGB in [0, 1], ``roughness`` (H, W), float32.

Units and frames: metres, right-handed, +Y up; the room spans x in [-X/2, X/2], y in [0, Y],
z in [-Z/2, Z/2] (``room.size`` = [X, Y, Z]). All normals face the air (into the room, out of objects),
and the triangle winding agrees with them (face normal = cross(v1 - v0, v2 - v0)).

Atlas layout: every planar face, sphere or cylinder side/cap is its own chart, a rectangle of texels in the
atlas with ``atlas.padding_px`` texels of edge-replicated border, so bilinear lookups (and a few mip levels)
never mix two charts. Charts get texels in proportion to their metric size (texel density ``s`` px/m,
times ``atlas.object_density`` for objects); ``s`` is the largest that lets a shelf packer fit everything.
A chart-local coordinate (a, b) in [0, 1]^2 (a along atlas columns, b along atlas rows, top to bottom)
maps to atlas pixel coordinates ``x = x0 + a * w``, ``y = y0 + b * h`` (pixel centres at +0.5) and to
texture coordinates ``s = x / W``, ``t = 1 - y / H`` (t up, as in PLY; :mod:`hybridscene.render.scene` is the
one place that flips t for Mitsuba).

Textures are procedural and seeded: 3D fractal value noise evaluated at the world position of each texel
(continuous across chart seams) mapped through a colour palette, a fine grain layer, then random
anti-aliased blobs and line segments drawn per chart, so SIFT finds features at many scales.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core.cameras import Camera, intrinsics_from_fov, look_at
from ..core.errors import PipelineError
from ..core.mesh_io import Mesh

ROOM_SURFACES = ("floor", "ceiling", "wall_back", "wall_front", "wall_left", "wall_right")


# ----------------------------------------------------------------------------------------------- views

def _rig(description: dict) -> dict:
    rig = description.get("camera_rig")
    if not isinstance(rig, dict):
        raise PipelineError("scene description has no 'camera_rig' section")
    return rig


def view_names(description: dict) -> tuple[list[str], list[str]]:
    """(train, held-out) view names ``view_000``...; every ``heldout_every``-th view (indices k-1, 2k-1, ...)
    is held out; ``heldout_every`` 0 holds out none."""
    rig = _rig(description)
    n = int(rig.get("n_views", 48))
    k = int(rig.get("heldout_every", 8))
    if n < 1:
        raise PipelineError(f"camera_rig.n_views must be >= 1, got {n}")
    names = [f"view_{i:03d}" for i in range(n)]
    held = [nm for i, nm in enumerate(names) if k > 0 and i % k == k - 1]
    return [nm for nm in names if nm not in held], held


def toy_cameras(description: dict) -> list[Camera]:
    """True cameras of all views, sorted by name (docs/conventions.md).

    Camera centres lie on an ellipse (``radii`` [rx, rz] m, around ``target``'s x, z) at heights
    ``height_mid + height_amp * sin(height_cycles * phi)``; each looks at ``target`` plus a seeded jitter
    of up to ``target_jitter`` m, with image-up = world +Y. Consecutive views are 360/n degrees apart.
    """
    rig = _rig(description)
    n = int(rig.get("n_views", 48))
    w, h = int(rig.get("width", 640)), int(rig.get("height", 480))
    K = intrinsics_from_fov(w, h, float(rig.get("fov_x_deg", 70.0)))
    target = np.asarray(rig.get("target", [0.0, 0.45, 0.0]), dtype=np.float64)
    rx, rz = (float(r) for r in rig.get("radii", [1.9, 1.5]))
    h_mid, h_amp = float(rig.get("height_mid", 1.4)), float(rig.get("height_amp", 0.4))
    cycles = float(rig.get("height_cycles", 2.0))
    jitter = float(rig.get("target_jitter", 0.1))
    phase = math.radians(float(rig.get("start_angle_deg", 0.0)))
    rng = np.random.default_rng(int(rig.get("seed", 0)))
    offsets = rng.uniform(-jitter, jitter, size=(n, 3))
    cams = []
    for i in range(n):
        phi = phase + 2 * math.pi * i / n
        eye = np.array([target[0] + rx * math.cos(phi), h_mid + h_amp * math.sin(cycles * phi),
                        target[2] + rz * math.sin(phi)])
        R, t = look_at(eye, target + offsets[i])
        cams.append(Camera(f"view_{i:03d}", w, h, K, R, t))
    return cams


def capture_variation(description: dict, seed: int, view_index: int) -> tuple[float, np.ndarray]:
    """(exposure in EV, (3,) white-balance gains) of one simulated capture, seeded by (seed, view index) only,
    so it does not depend on job order: ``base_exposure_ev + U(-exposure_ev, exposure_ev)`` and per channel
    ``1 + U(-white_balance, white_balance)`` (``capture`` section). The photo is
    ``encode_8bit(radiance * 2**ev * wb)``."""
    cap = description.get("capture", {})
    rng = np.random.default_rng([int(seed), int(view_index), 7])
    spread = float(cap.get("exposure_ev", 0.5))
    ev = float(cap.get("base_exposure_ev", 0.0)) + float(rng.uniform(-spread, spread))
    wb_spread = float(cap.get("white_balance", 0.04))
    return ev, 1.0 + rng.uniform(-wb_spread, wb_spread, size=3)


# ----------------------------------------------------------------------------------------------- noise

_M1 = np.uint64(0xFF51AFD7ED558CCD)
_M2 = np.uint64(0xC4CEB9FE1A85EC53)
_P = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))


def _hash01(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray, seed: int) -> np.ndarray:
    """Integer lattice points (int64 arrays) -> pseudo-random float64 in [0, 1), a 64-bit mix per point."""
    with np.errstate(over="ignore"):
        h = (ix.astype(np.uint64) * _P[0]) ^ (iy.astype(np.uint64) * _P[1]) ^ (iz.astype(np.uint64) * _P[2])
        h ^= np.uint64(seed & 0xFFFFFFFF) * _M2
        h ^= h >> np.uint64(33)
        h *= _M1
        h ^= h >> np.uint64(33)
        h *= _M2
        h ^= h >> np.uint64(33)
    return (h >> np.uint64(11)).astype(np.float64) / float(2 ** 53)


def value_noise3(p: np.ndarray, seed: int) -> np.ndarray:
    """(N, 3) points (lattice units) -> (N,) smooth value noise in [0, 1] (trilinear, smoothstep weights)."""
    i = np.floor(p)
    f = p - i
    w = f * f * (3.0 - 2.0 * f)
    i = i.astype(np.int64)
    out = np.zeros(len(p))
    for dx in (0, 1):
        wx = w[:, 0] if dx else 1.0 - w[:, 0]
        for dy in (0, 1):
            wy = w[:, 1] if dy else 1.0 - w[:, 1]
            for dz in (0, 1):
                wz = w[:, 2] if dz else 1.0 - w[:, 2]
                out += wx * wy * wz * _hash01(i[:, 0] + dx, i[:, 1] + dy, i[:, 2] + dz, seed)
    return out


def fbm3(p: np.ndarray, octaves: int, seed: int, gain: float = 0.5) -> np.ndarray:
    """Fractal sum of ``octaves`` value-noise octaves (frequency x2, amplitude x ``gain``), in [0, 1]."""
    total, norm, amp = np.zeros(len(p)), 0.0, 1.0
    for o in range(octaves):
        total += amp * value_noise3(p * (2.0 ** o) + 17.31 * o, seed + 101 * o)
        norm += amp
        amp *= gain
    return total / norm


def _palette_ramp(x: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """(N,) values in [0, 1] -> (N, 3) colours, piecewise linear through the (P, 3) ``palette``."""
    pos = np.clip(x, 0, 1) * (len(palette) - 1)
    lo = np.minimum(np.floor(pos).astype(int), len(palette) - 2) if len(palette) > 1 else np.zeros(len(x), int)
    if len(palette) == 1:
        return np.repeat(palette[:1], len(x), axis=0)
    fr = (pos - lo)[:, None]
    return palette[lo] * (1 - fr) + palette[lo + 1] * fr


# ----------------------------------------------------------------------------------------------- charts

@dataclass
class Chart:
    """One atlas chart and its part of the mesh.

    ``size_m``: metric (width, height) of the parameter rectangle; ``position(a, b)``: (N,) chart coords in
    [0, 1] -> (N, 3) world points (used to evaluate solid textures at texel centres). Mesh part:
    ``vertices``/``normals`` (V, 3), ``ab`` (V, 2) chart coords, ``faces`` (F, 3) local indices.
    """

    name: str
    part: str
    size_m: tuple[float, float]
    position: Callable[[np.ndarray, np.ndarray], np.ndarray]
    vertices: np.ndarray
    normals: np.ndarray
    ab: np.ndarray
    faces: np.ndarray
    density: float = 1.0
    rect: tuple[int, int, int, int] = (0, 0, 0, 0)  # interior (x0, y0, w, h) in atlas pixels, after packing


def _grid_faces(na: int, nb: int) -> np.ndarray:
    """Two triangles per cell of an (nb + 1) x (na + 1) vertex grid (row-major, a fastest)."""
    j, i = np.meshgrid(np.arange(nb), np.arange(na), indexing="ij")
    v00 = (j * (na + 1) + i).ravel()
    v10, v01, v11 = v00 + 1, v00 + na + 1, v00 + na + 2
    return np.concatenate([np.stack([v00, v10, v11], 1), np.stack([v00, v11, v01], 1)]).astype(np.int64)


def _orient_and_clean(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Drop degenerate triangles and flip those whose winding disagrees with the vertex normals."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    fn = np.cross(b - a, c - a)
    area2 = np.linalg.norm(fn, axis=1)
    keep = area2 > 1e-12 * max(1.0, float(np.max(area2, initial=0.0)))
    faces, fn = faces[keep], fn[keep]
    nsum = normals[faces].sum(axis=1)
    flip = np.einsum("ij,ij->i", fn, nsum) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces


def _quad_chart(name, part, origin, u_vec, v_vec, normal, density=1.0) -> Chart:
    """Planar rectangle ``origin + a * u_vec + b * v_vec``; ``normal`` is the side facing the air."""
    o, U, V, n = (np.asarray(x, dtype=np.float64) for x in (origin, u_vec, v_vec, normal))
    n = n / np.linalg.norm(n)
    ab = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=np.float64)
    verts = o + ab[:, :1] * U + ab[:, 1:] * V
    normals = np.repeat(n[None], 4, axis=0)
    faces = _orient_and_clean(verts, normals, _grid_faces(1, 1))
    return Chart(name, part, (float(np.linalg.norm(U)), float(np.linalg.norm(V))),
                 lambda a, b: o + a[:, None] * U + b[:, None] * V, verts, normals, ab, faces, density)


def room_charts(size) -> list[Chart]:
    """Floor, ceiling and four walls of the room [-X/2, X/2] x [0, Y] x [-Z/2, Z/2], normals inwards."""
    X, Y, Z = (float(s) for s in size)
    x0, x1, z0, z1 = -X / 2, X / 2, -Z / 2, Z / 2
    return [
        _quad_chart("floor", "floor", (x0, 0, z0), (X, 0, 0), (0, 0, Z), (0, 1, 0)),
        _quad_chart("ceiling", "ceiling", (x0, Y, z0), (X, 0, 0), (0, 0, Z), (0, -1, 0)),
        _quad_chart("wall_back", "wall_back", (x0, Y, z0), (X, 0, 0), (0, -Y, 0), (0, 0, 1)),
        _quad_chart("wall_front", "wall_front", (x1, Y, z1), (-X, 0, 0), (0, -Y, 0), (0, 0, -1)),
        _quad_chart("wall_left", "wall_left", (x0, Y, z1), (0, 0, -Z), (0, -Y, 0), (1, 0, 0)),
        _quad_chart("wall_right", "wall_right", (x1, Y, z0), (0, 0, Z), (0, -Y, 0), (-1, 0, 0)),
    ]


def _yaw(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def box_charts(part, center, size, yaw_deg=0.0, density=1.0) -> list[Chart]:
    """Six outward-facing faces of a box (``size`` (sx, sy, sz) m) rotated by ``yaw_deg`` about +Y."""
    c, half, Rm = np.asarray(center, float), np.asarray(size, float) / 2, _yaw(yaw_deg)
    charts = []
    for k, axis in enumerate("xyz"):
        for sign in (1, -1):
            u_ax, v_ax = [(1, 2), (0, 2), (0, 1)][k]
            n_local = np.zeros(3)
            n_local[k] = sign
            corner = -half.copy()
            corner[k] = sign * half[k]
            U, V = np.zeros(3), np.zeros(3)
            U[u_ax], V[v_ax] = 2 * half[u_ax], 2 * half[v_ax]
            charts.append(_quad_chart(f"{part}_{'+' if sign > 0 else '-'}{axis}", part, c + Rm @ corner,
                                      Rm @ U, Rm @ V, Rm @ n_local, density))
    return charts


def sphere_chart(part, center, radius, n_lon=64, n_lat=32, density=1.0) -> Chart:
    """Latitude-longitude sphere: a = longitude / 2 pi, b = polar angle / pi (north pole at b = 0).

    A seam column of duplicated vertices at a = 1; pole triangles that collapse are dropped.
    Faces: 2 * n_lon * (n_lat - 1). Smooth (radial) vertex normals.
    """
    c, r = np.asarray(center, float), float(radius)

    def pos(a, b):
        phi, theta = 2 * np.pi * a, np.pi * np.clip(b, 0, 1)
        return c + r * np.stack([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)], 1)

    b, a = np.meshgrid(np.linspace(0, 1, n_lat + 1), np.linspace(0, 1, n_lon + 1), indexing="ij")
    ab = np.stack([a.ravel(), b.ravel()], 1)
    verts = pos(ab[:, 0], ab[:, 1])
    normals = (verts - c) / r
    faces = _orient_and_clean(verts, normals, _grid_faces(n_lon, n_lat))
    return Chart(part, part, (2 * np.pi * r, np.pi * r), pos, verts, normals, ab, faces, density)


def cylinder_charts(part, center, radius, height, n_seg=48, density=1.0) -> list[Chart]:
    """Upright cylinder (axis +Y through ``center``, the middle of the axis): side chart (smooth radial
    normals, a = angle / 2 pi, b from top to bottom) and two flat disc caps on square planar charts."""
    c, r, hh = np.asarray(center, float), float(radius), float(height) / 2

    def side(a, b):
        phi = 2 * np.pi * a
        return c + np.stack([r * np.cos(phi), hh - 2 * hh * np.clip(b, 0, 1), r * np.sin(phi)], 1)

    b, a = np.meshgrid([0.0, 1.0], np.linspace(0, 1, n_seg + 1), indexing="ij")
    ab = np.stack([a.ravel(), b.ravel()], 1)
    verts = side(ab[:, 0], ab[:, 1])
    normals = verts - c
    normals[:, 1] = 0
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    charts = [Chart(f"{part}_side", part, (2 * np.pi * r, 2 * hh), side, verts, normals, ab,
                    _orient_and_clean(verts, normals, _grid_faces(n_seg, 1)), density)]
    for name, y, ny in ((f"{part}_top", hh, 1.0), (f"{part}_bottom", -hh, -1.0)):
        def cap(a, b, y=y):
            return c + np.stack([-r + 2 * r * a, np.full(len(a), y), -r + 2 * r * b], 1)

        phi = 2 * np.pi * np.arange(n_seg) / n_seg
        ring_ab = np.stack([0.5 + 0.5 * np.cos(phi), 0.5 + 0.5 * np.sin(phi)], 1)
        cab = np.concatenate([[[0.5, 0.5]], ring_ab])
        cverts = cap(cab[:, 0], cab[:, 1])
        cnorm = np.repeat([[0.0, ny, 0.0]], len(cab), axis=0)
        fan = np.stack([np.zeros(n_seg, int), 1 + np.arange(n_seg), 1 + (np.arange(n_seg) + 1) % n_seg], 1)
        charts.append(Chart(name, part, (2 * r, 2 * r), cap, cverts, cnorm, cab,
                            _orient_and_clean(cverts, cnorm, fan), density))
    return charts


# ----------------------------------------------------------------------------------------------- packing

def _chart_px(chart: Chart, scale: float) -> tuple[int, int]:
    return (max(4, int(math.ceil(chart.size_m[0] * scale * chart.density))),
            max(4, int(math.ceil(chart.size_m[1] * scale * chart.density))))


def _shelf_pack(sizes: list[tuple[int, int]], width: int, height: int, pad: int):
    """Place rectangles (w, h) + ``pad`` on every side in shelves, tallest first, each on the first shelf
    with room left (first fit). Returns interior origins [(x0, y0)] or None when they do not fit."""
    order = sorted(range(len(sizes)), key=lambda i: (-sizes[i][1], -sizes[i][0]))
    origins: list = [None] * len(sizes)
    shelves: list[list[int]] = []  # [y, shelf height, x used]
    for i in order:
        w, h = sizes[i][0] + 2 * pad, sizes[i][1] + 2 * pad
        if w > width:
            return None
        shelf = next((s for s in shelves if s[1] >= h and s[2] + w <= width), None)
        if shelf is None:
            y = shelves[-1][0] + shelves[-1][1] if shelves else 0
            if y + h > height:
                return None
            shelf = [y, h, 0]
            shelves.append(shelf)
        origins[i] = (shelf[2] + pad, shelf[0] + pad)
        shelf[2] += w
    return origins


def pack_charts(charts: list[Chart], resolution: int, pad: int) -> float:
    """Set ``chart.rect`` for all charts in a square ``resolution`` atlas; returns the texel density (px/m)
    of density-1 charts, the largest (bisection, 1% steps) that fits."""
    lo, hi = 1.0, float(resolution)
    if _shelf_pack([_chart_px(c, lo) for c in charts], resolution, resolution, pad) is None:
        raise PipelineError(f"atlas of {resolution}^2 texels cannot hold {len(charts)} charts")
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        if _shelf_pack([_chart_px(c, mid) for c in charts], resolution, resolution, pad) is None:
            hi = mid
        else:
            lo = mid
    sizes = [_chart_px(c, lo) for c in charts]
    for c, (x0, y0), (w, h) in zip(charts, _shelf_pack(sizes, resolution, resolution, pad), sizes):
        c.rect = (x0, y0, w, h)
    return lo


# ----------------------------------------------------------------------------------------------- materials

def _rgb(value, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.size == 1:
        v = np.repeat(v, 3)
    if v.size != 3 or np.any(v < 0) or np.any(v > 1):
        raise PipelineError(f"scene description: {what} must be a number or [r, g, b] in [0, 1], got {value}")
    return v


def _texture_image(spec: dict, chart: Chart, seed: int) -> np.ndarray:
    """Procedural diffuse colour of ``chart``'s interior texels -> (h, w, 3) float64 linear RGB in [0, 1].

    ``spec`` keys (all optional): ``palette`` (P, 3) colour ramp, ``scale_m`` noise feature size (m),
    ``octaves``, ``contrast``, ``grain`` (relative strength of a fine brightness noise at
    ``grain_scale_m``), ``blobs_per_m2`` + ``blob_radius_m`` [lo, hi], ``lines_per_m2`` +
    ``line_length_m`` + ``line_width_m`` [lo, hi], ``accents`` (colours of blobs and lines), ``tint``.
    """
    x0, y0, w, h = chart.rect
    palette = np.asarray(spec.get("palette", [[0.5, 0.5, 0.5]]), dtype=np.float64).reshape(-1, 3)
    accents = np.asarray(spec.get("accents", palette.tolist()), dtype=np.float64).reshape(-1, 3)
    # Texel centres in chart coordinates and world space.
    b, a = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    p = chart.position(a.ravel(), b.ravel())
    scale = float(spec.get("scale_m", 0.5))
    n = fbm3(p / scale, int(spec.get("octaves", 5)), seed)
    n = 0.5 + float(spec.get("contrast", 1.5)) * (n - 0.5)
    col = _palette_ramp(n, palette)
    grain = float(spec.get("grain", 0.0))
    if grain > 0:
        g = fbm3(p / float(spec.get("grain_scale_m", 0.01)), 2, seed + 7)
        col *= (1.0 + grain * 2.0 * (g - 0.5))[:, None]
    img = col.reshape(h, w, 3)
    # Blobs and line segments, in chart pixel coordinates, sized in metres.
    rng = np.random.default_rng([seed, 12345])
    px_per_m = np.array([w / chart.size_m[0], h / chart.size_m[1]])
    area = chart.size_m[0] * chart.size_m[1]
    n_blobs = rng.poisson(float(spec.get("blobs_per_m2", 0.0)) * area)
    r_lo, r_hi = spec.get("blob_radius_m", [0.01, 0.06])
    for _ in range(n_blobs):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        r_m = math.exp(rng.uniform(math.log(r_lo), math.log(r_hi)))
        rx, ry = r_m * px_per_m
        colour = np.clip(accents[rng.integers(len(accents))] * rng.uniform(0.7, 1.3), 0, 1)
        opacity = rng.uniform(0.6, 1.0)
        xs = slice(max(0, int(cx - rx - 2)), min(w, int(cx + rx + 3)))
        ys = slice(max(0, int(cy - ry - 2)), min(h, int(cy + ry + 3)))
        yy, xx = np.mgrid[ys, xs] + 0.5
        d = np.sqrt(((xx - cx) / max(rx, 1e-6)) ** 2 + ((yy - cy) / max(ry, 1e-6)) ** 2)
        alpha = opacity * np.clip((1.0 - d) * min(rx, ry) + 0.5, 0, 1)[..., None]
        img[ys, xs] = img[ys, xs] * (1 - alpha) + colour * alpha
    n_lines = rng.poisson(float(spec.get("lines_per_m2", 0.0)) * area)
    l_lo, l_hi = spec.get("line_length_m", [0.05, 0.3])
    w_lo, w_hi = spec.get("line_width_m", [0.003, 0.01])
    for _ in range(n_lines):
        p0 = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        ang = rng.uniform(0, 2 * np.pi)
        p1 = p0 + rng.uniform(l_lo, l_hi) * px_per_m * np.array([math.cos(ang), math.sin(ang)])
        half_w = 0.5 * rng.uniform(w_lo, w_hi) * px_per_m.mean()
        colour = np.clip(accents[rng.integers(len(accents))] * rng.uniform(0.3, 1.0), 0, 1)
        lo_xy, hi_xy = np.minimum(p0, p1) - half_w - 2, np.maximum(p0, p1) + half_w + 3
        xs = slice(max(0, int(lo_xy[0])), min(w, int(hi_xy[0])))
        ys = slice(max(0, int(lo_xy[1])), min(h, int(hi_xy[1])))
        if xs.start >= xs.stop or ys.start >= ys.stop:
            continue
        yy, xx = np.mgrid[ys, xs] + 0.5
        q = np.stack([xx - p0[0], yy - p0[1]], -1)
        seg = p1 - p0
        tt = np.clip((q @ seg) / max(seg @ seg, 1e-9), 0, 1)
        d = np.linalg.norm(q - tt[..., None] * seg, axis=-1)
        alpha = np.clip(half_w - d + 0.5, 0, 1)[..., None]
        img[ys, xs] = img[ys, xs] * (1 - alpha) + colour * alpha
    if "tint" in spec:
        img = img * _rgb(spec["tint"], "texture tint")
    return np.clip(img, 0.0, 1.0)


def _material_of(description: dict, part: str) -> dict:
    for obj in description.get("objects", []):
        if obj.get("name") == part:
            return obj.get("material", {})
    room = description.get("room", {})
    mats = room.get("materials", {})
    if part in mats:
        return mats[part]
    key = "walls" if part.startswith("wall_") else part
    if key in mats:
        return mats[key]
    raise PipelineError(f"scene description: no material for surface {part!r} (room.materials.{key})")


def _resolve_texture(description: dict, value) -> dict:
    """``{"texture": name, ...}`` -> the named texture spec from ``textures`` merged with extra keys."""
    spec = dict(value)
    name = spec.pop("texture")
    textures = description.get("textures", {})
    if name not in textures:
        raise PipelineError(f"scene description: unknown texture {name!r}; known: {sorted(textures)}")
    return {**textures[name], **spec}


# ----------------------------------------------------------------------------------------------- scene

@dataclass
class ToyScene:
    """Output of :func:`build_toy_scene`.

    ``mesh``: all surfaces, vertices (V, 3) float32 m, faces (F, 3) int32, normals (V, 3), uv (V, 2) (s, t up);
    ``atlas``: {"diffuse": (H, W, 3), "specular": (H, W, 3), "roughness": (H, W)} float32 linear;
    ``face_part`` (F,) int32 index into ``parts`` (surface / object name of each face);
    ``charts``: per chart {"name", "part", "rect": [x0, y0, w, h] (interior, atlas pixels)};
    ``light``: {"center", "size", "radiance"}; ``texel_density``: px/m of room charts.
    """

    mesh: Mesh
    atlas: dict[str, np.ndarray]
    face_part: np.ndarray
    parts: list[str]
    charts: list[dict]
    light: dict
    texel_density: float
    materials: dict = field(default_factory=dict)


def _all_charts(description: dict, obj_density: float) -> list[Chart]:
    room = description.get("room")
    if not isinstance(room, dict) or "size" not in room:
        raise PipelineError("scene description: 'room.size' [X, Y, Z] (m) is required")
    charts = room_charts(room["size"])
    for obj in description.get("objects", []):
        kind, name = obj.get("type"), obj.get("name")
        if not name:
            raise PipelineError(f"scene description: object without a name: {obj}")
        try:
            if kind == "box":
                charts += box_charts(name, obj["center"], obj["size"], float(obj.get("yaw_deg", 0.0)), obj_density)
            elif kind == "sphere":
                charts.append(sphere_chart(name, obj["center"], obj["radius"], int(obj.get("n_lon", 64)),
                                           int(obj.get("n_lat", 32)), obj_density))
            elif kind == "cylinder":
                charts += cylinder_charts(name, obj["center"], obj["radius"], obj["height"],
                                          int(obj.get("n_seg", 48)), obj_density)
            else:
                raise PipelineError(f"scene description: object {name!r} has unknown type {kind!r} "
                                    "(box, sphere, cylinder)")
        except KeyError as e:
            raise PipelineError(f"scene description: object {name!r} lacks {e}") from None
    return charts


def build_toy_scene(description: dict, seed: int) -> ToyScene:
    """Mesh + true material atlas of the described room (see the module docstring). Deterministic in
    (``description``, ``seed``); the seed drives all texture randomness."""
    atlas_cfg = description.get("atlas", {})
    res = int(atlas_cfg.get("resolution", 2048))
    pad = int(atlas_cfg.get("padding_px", 8))
    charts = _all_charts(description, float(atlas_cfg.get("object_density", 2.0)))
    density = pack_charts(charts, res, pad)
    parts = list(dict.fromkeys(c.part for c in charts))

    diffuse = np.zeros((res, res, 3), np.float32)
    specular = np.zeros((res, res, 3), np.float32)
    roughness = np.zeros((res, res), np.float32)
    materials = {}
    for ci, chart in enumerate(charts):
        mat = _material_of(description, chart.part)
        pi = parts.index(chart.part)
        x0, y0, w, h = chart.rect
        d = mat.get("diffuse", 0.5)
        if isinstance(d, dict):
            img = _texture_image(_resolve_texture(description, d), chart, seed * 1009 + 31 * pi + ci)
        else:
            img = np.broadcast_to(_rgb(d, f"{chart.part} diffuse"), (h, w, 3))
        spec = _rgb(mat.get("specular", 0.0), f"{chart.part} specular")
        rough = float(mat.get("roughness", 1.0))
        if not 0 <= rough <= 1:
            raise PipelineError(f"scene description: {chart.part} roughness must be in [0, 1], got {rough}")
        materials[chart.part] = {"specular": spec.tolist(), "roughness": rough,
                                 "diffuse": None if isinstance(d, dict) else _rgb(d, "").tolist()}
        # Interior plus edge-replicated padding.
        ys, xs = slice(y0 - pad, y0 + h + pad), slice(x0 - pad, x0 + w + pad)
        diffuse[ys, xs] = np.pad(np.asarray(img, np.float32), ((pad, pad), (pad, pad), (0, 0)), mode="edge")
        specular[ys, xs] = spec
        roughness[ys, xs] = rough

    verts, norms, uvs, faces, fpart = [], [], [], [], []
    offset = 0
    for chart in charts:
        x0, y0, w, h = chart.rect
        s = (x0 + chart.ab[:, 0] * w) / res
        t = 1.0 - (y0 + chart.ab[:, 1] * h) / res
        verts.append(chart.vertices)
        norms.append(chart.normals)
        uvs.append(np.stack([s, t], 1))
        faces.append(chart.faces + offset)
        fpart.append(np.full(len(chart.faces), parts.index(chart.part)))
        offset += len(chart.vertices)
    faces_all = np.concatenate(faces)
    # Drop vertices no triangle uses (e.g. sphere pole copies whose triangles were degenerate).
    used = np.zeros(offset, bool)
    used[faces_all.ravel()] = True
    remap = np.cumsum(used) - 1
    mesh = Mesh(np.concatenate(verts)[used].astype(np.float32), remap[faces_all].astype(np.int32),
                np.concatenate(norms)[used].astype(np.float32), None, np.concatenate(uvs)[used].astype(np.float32))

    light = description.get("light")
    if not isinstance(light, dict) or not {"center", "size", "radiance"} <= set(light):
        raise PipelineError("scene description: 'light' needs center [x, y, z], size [sx, sz] and radiance [r, g, b]")
    return ToyScene(mesh=mesh, atlas={"diffuse": diffuse, "specular": specular, "roughness": roughness},
                    face_part=np.concatenate(fpart).astype(np.int32), parts=parts,
                    charts=[{"name": c.name, "part": c.part, "rect": list(c.rect)} for c in charts],
                    light={k: light[k] for k in ("center", "size", "radiance")}, texel_density=density,
                    materials=materials)
