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
