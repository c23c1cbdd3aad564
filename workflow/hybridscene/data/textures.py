"""Procedural, seeded textures of the synthetic scenes (solid noise, palettes, blobs and line segments).

3D fractal value noise evaluated at the world position of each texel (continuous across chart seams) mapped
through a colour palette, a fine grain layer, then random anti-aliased blobs and line segments drawn per
chart, so SIFT finds features at many scales. A texture spec is a mapping (a ``textures`` entry of a scene
description); :func:`texture_image` fills one chart (:class:`hybridscene.data.primitives.Chart`) with it.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import PipelineError

_M1 = np.uint64(0xFF51AFD7ED558CCD)
_M2 = np.uint64(0xC4CEB9FE1A85EC53)
_P = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))


def _hash01(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray, seed: int) -> np.ndarray:
    """Integer lattice points (int64 arrays) -> pseudo-random float64 in [0, 1), a 64-bit mix per point."""
    with np.errstate(over="ignore"):
        h = (ix.astype(np.uint64) * _P[0]) ^ (iy.astype(np.uint64) * _P[1]) ^ (iz.astype(np.uint64) * _P[2])
    return _mix01(h, seed)


def _mix01(h: np.ndarray, seed: int) -> np.ndarray:
    """The 64-bit mix of :func:`_hash01` on a combined lattice hash (uint64) -> float64 in [0, 1)."""
    with np.errstate(over="ignore"):
        h = h ^ (np.uint64(seed & 0xFFFFFFFF) * _M2)
        h ^= h >> np.uint64(33)
        h *= _M1
        h ^= h >> np.uint64(33)
        h *= _M2
        h ^= h >> np.uint64(33)
    return (h >> np.uint64(11)).astype(np.float64) / float(2 ** 53)


def value_noise3(p: np.ndarray, seed: int) -> np.ndarray:
    """(N, 3) points (lattice units) -> (N,) smooth value noise in [0, 1] (trilinear, smoothstep weights).

    Equal to summing ``_hash01`` at the 8 lattice corners (the per-axis products are computed once)."""
    i = np.floor(p)
    f = p - i
    w = f * f * (3.0 - 2.0 * f)
    i = i.astype(np.int64)
    with np.errstate(over="ignore"):
        axes = [[(i[:, k] + d).astype(np.uint64) * _P[k] for d in (0, 1)] for k in range(3)]
    out = np.zeros(len(p))
    for dx in (0, 1):
        wx = w[:, 0] if dx else 1.0 - w[:, 0]
        for dy in (0, 1):
            wy = w[:, 1] if dy else 1.0 - w[:, 1]
            hxy = axes[0][dx] ^ axes[1][dy]
            for dz in (0, 1):
                wz = w[:, 2] if dz else 1.0 - w[:, 2]
                out += wx * wy * wz * _mix01(hxy ^ axes[2][dz], seed)
    return out


def fbm3(p: np.ndarray, octaves: int, seed: int, gain: float = 0.5) -> np.ndarray:
    """Fractal sum of ``octaves`` value-noise octaves (frequency x2, amplitude x ``gain``), in [0, 1]."""
    total, norm, amp = np.zeros(len(p)), 0.0, 1.0
    for o in range(octaves):
        total += amp * value_noise3(p * (2.0 ** o) + 17.31 * o, seed + 101 * o)
        norm += amp
        amp *= gain
    return total / norm


def palette_ramp(x: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """(N,) values in [0, 1] -> (N, 3) colours, piecewise linear through the (P, 3) ``palette``."""
    pos = np.clip(x, 0, 1) * (len(palette) - 1)
    lo = np.minimum(np.floor(pos).astype(int), len(palette) - 2) if len(palette) > 1 else np.zeros(len(x), int)
    if len(palette) == 1:
        return np.repeat(palette[:1], len(x), axis=0)
    fr = (pos - lo)[:, None]
    return palette[lo] * (1 - fr) + palette[lo + 1] * fr


def rgb_value(value, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.size == 1:
        v = np.repeat(v, 3)
    if v.size != 3 or np.any(v < 0) or np.any(v > 1):
        raise PipelineError(f"scene description: {what} must be a number or [r, g, b] in [0, 1], got {value}")
    return v


def texture_image(spec: dict, chart, seed: int) -> np.ndarray:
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
    col = palette_ramp(n, palette)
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
        img = img * rgb_value(spec["tint"], "texture tint")
    return np.clip(img, 0.0, 1.0)


def environment_image(spec: dict, width: int = 512) -> np.ndarray:
    """Procedural outdoor environment (seen through windows and doors) -> (width / 2, width, 3) float32 linear
    RGB radiance, latitude-longitude: row 0 is the zenith (+Y), the middle row the horizon; column j is at
    azimuth ``phi = 2 pi (j + 0.5) / width`` about +Y, direction ``(sin(phi) sin(theta), cos(theta),
    -cos(phi) sin(theta))`` (Mitsuba's ``envmap`` convention; ``theta`` from the zenith).

    ``spec`` keys: ``zenith``, ``horizon`` (sky colours), ``ground`` (colour below the horizon), ``sun_direction``
    (unit vector towards the sun, world), ``sun_radiance`` (RGB), ``sun_radius_deg``, ``clouds`` (cover in
    [0, 1]), ``skyline`` (height of a band of dark buildings/trees above the horizon, degrees), ``seed``.
    """
    h = width // 2
    theta = (np.arange(h) + 0.5) / h * np.pi
    phi = (np.arange(width) + 0.5) / width * 2 * np.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(ph) * np.sin(th), np.cos(th), -np.cos(ph) * np.sin(th)], -1).reshape(-1, 3)
    seed = int(spec.get("seed", 0))
    zen, hor, gnd = (np.asarray(spec.get(k, v), np.float64) for k, v in
                     (("zenith", [0.25, 0.45, 0.9]), ("horizon", [0.8, 0.85, 0.9]), ("ground", [0.2, 0.18, 0.15])))
    up = d[:, 1]
    t = np.clip(up, 0, 1) ** 0.5
    sky = hor * (1 - t[:, None]) + zen * t[:, None]
    cover = float(spec.get("clouds", 0.3))
    if cover > 0:  # clouds: noise on the sky dome, projected from a plane above the viewer
        q = d / np.maximum(up[:, None], 0.05) * 2.0
        cl = np.clip((fbm3(q, 5, seed) - (1.0 - cover)) * 4.0, 0, 1) * (up > 0)
        sky = sky * (1 - cl[:, None]) + np.mean(hor) * 1.2 * cl[:, None]
    ground = gnd * (0.6 + 0.8 * fbm3(d * 8.0, 4, seed + 1))[:, None]
    img = np.where((up > 0)[:, None], sky, ground)
    band = np.radians(float(spec.get("skyline", 0.0)))
    if band > 0:  # a band of dark silhouettes (buildings, trees) of random height above the horizon
        az = np.arctan2(d[:, 0], -d[:, 2])
        ring = np.stack([np.cos(az), np.sin(az), np.zeros_like(az)], 1) * 3.0
        top = band * (0.3 + 0.7 * fbm3(ring, 4, seed + 2))
        elev = np.arcsin(np.clip(up, -1, 1))
        sil = (elev > 0) & (elev < top)
        img[sil] = gnd * 0.5
    sun = spec.get("sun_direction")
    if sun is not None:
        s = np.asarray(sun, np.float64)
        s = s / np.linalg.norm(s)
        radius = np.radians(float(spec.get("sun_radius_deg", 2.0)))
        ang = np.arccos(np.clip(d @ s, -1, 1))
        disc = np.clip((radius - ang) / (0.2 * radius) + 0.5, 0, 1) * (up > 0)
        img = img + disc[:, None] * np.asarray(spec.get("sun_radiance", [50.0, 45.0, 40.0]), np.float64)
    return np.maximum(img, 0).reshape(h, width, 3).astype(np.float32)
