"""Procedural library of everyday indoor materials with spatially varying diffuse, specular and roughness.

A library material is a mapping (a part's ``material`` in a scene description) with ``library: <kind>`` and
the parameters :func:`sample_material` draws for that kind; :func:`material_maps` fills one atlas chart
(:class:`hybridscene.data.primitives.Chart`) with its maps. All values are the project's BRDF parameters
(docs/conventions.md, "Materials"): diffuse and specular (F0) linear RGB in [0, 1], roughness in [0, 1].

Every kind mixes two parameter sets by two pattern fields in [0, 1] evaluated per texel:

* ``c``: the colour field, ``diffuse = lerp(palette[0], palette[1], c)`` (a ramp through the palette);
* ``g``: the gloss field, ``specular = lerp(specular[0], specular[1], g)``,
  ``roughness = lerp(roughness[0], roughness[1], g)``.

The kinds differ in their pattern (``KINDS``): solid 3D noise at world positions (continuous across chart
seams) for paint, plastic, rubber, leather, metal (brushed: noise stretched along an axis), marble (veins)
and wood (growth rings around an axis); chart-local metric coordinates for ceramic tiles (grout lines) and
fabric (weave and stripes), whose patterns follow the surface.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import PipelineError
from .textures import fbm3, palette_ramp

KINDS = ("painted_wall", "wood", "plastic", "rubber", "leather", "metal", "marble", "fabric", "ceramic")

# Normal-incidence reflectance F0 (linear RGB) of common metals (approximate, from their optical constants).
METALS = {"aluminium": (0.91, 0.92, 0.92), "steel": (0.56, 0.57, 0.58), "copper": (0.95, 0.64, 0.54),
          "gold": (1.0, 0.78, 0.34), "brass": (0.91, 0.78, 0.42), "chrome": (0.55, 0.56, 0.55)}


def _hue(rng: np.random.Generator, sat: tuple[float, float], val: tuple[float, float]) -> list[float]:
    """A random linear RGB colour of saturation in ``sat`` and value in ``val`` (HSV, hue uniform)."""
    h, s, v = rng.uniform(0, 1), rng.uniform(*sat), rng.uniform(*val)
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    rgb = v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return [round(float(x), 4) for x in rgb]


def _shade(colour, factor: float) -> list[float]:
    return [round(float(np.clip(c * factor, 0, 1)), 4) for c in colour]


def sample_material(kind: str, rng: np.random.Generator) -> dict:
    """Random parameters of one material of ``kind`` (see ``KINDS``) as a plain mapping (YAML-ready)."""
    if kind not in KINDS:
        raise PipelineError(f"unknown library material {kind!r}; known: {', '.join(KINDS)}")
    u = rng.uniform
    axis = rng.normal(size=3)
    axis = [round(float(x), 4) for x in axis / np.linalg.norm(axis)]
    m: dict = {"library": kind, "seed": int(rng.integers(0, 2**31 - 1))}
    if kind == "painted_wall":
        base = _hue(rng, (0.0, 0.35), (0.45, 0.9))
        r = u(0.55, 0.9)
        m.update(palette=[_shade(base, 0.93), _shade(base, 1.05)], scale_m=round(u(0.2, 0.6), 3),
                 specular=[0.03, round(u(0.03, 0.06), 4)], roughness=[round(r, 3), round(min(1.0, r + 0.1), 3)])
    elif kind == "wood":
        base = [round(x, 4) for x in np.array([0.42, 0.25, 0.12]) * u(0.5, 1.3)]
        r = u(0.25, 0.7)
        m.update(palette=[base, _shade(base, u(0.45, 0.7))], ring_m=round(u(0.006, 0.025), 4), axis=axis,
                 scale_m=round(u(0.05, 0.15), 3), specular=[0.04, 0.04],
                 roughness=[round(r, 3), round(min(1.0, r + u(0.05, 0.25)), 3)])
    elif kind == "plastic":
        base = _hue(rng, (0.3, 0.9), (0.1, 0.8))
        r = u(0.08, 0.45)
        m.update(palette=[base, _shade(base, 0.9)], scale_m=round(u(0.05, 0.3), 3),
                 specular=[0.045, 0.05], roughness=[round(r, 3), round(min(1.0, r + u(0.05, 0.2)), 3)])
    elif kind == "rubber":
        base = _hue(rng, (0.0, 0.5), (0.02, 0.15))
        m.update(palette=[base, _shade(base, 1.8)], scale_m=round(u(0.003, 0.01), 4),
                 specular=[0.03, 0.035], roughness=[round(u(0.7, 0.85), 3), round(u(0.88, 1.0), 3)])
    elif kind == "leather":
        base = _hue(rng, (0.3, 0.8), (0.04, 0.35))
        r = u(0.35, 0.6)
        m.update(palette=[base, _shade(base, 0.6)], scale_m=round(u(0.006, 0.02), 4),
                 specular=[0.04, 0.03], roughness=[round(r, 3), round(min(1.0, r + u(0.15, 0.3)), 3)])
    elif kind == "metal":
        name = sorted(METALS)[int(rng.integers(len(METALS)))]
        f0 = METALS[name]
        r = u(0.08, 0.45)
        m.update(metal=name, palette=[[0.0, 0.0, 0.0], [0.02, 0.02, 0.02]], axis=axis,
                 scale_m=round(u(0.02, 0.1), 3), specular=[_shade(f0, 0.85), list(f0)],
                 roughness=[round(min(1.0, r + u(0.05, 0.2)), 3), round(r, 3)])
    elif kind == "marble":
        base = _hue(rng, (0.0, 0.15), (0.7, 0.9))
        vein = _hue(rng, (0.0, 0.3), (0.05, 0.4))
        r = u(0.05, 0.2)
        m.update(palette=[base, vein], axis=axis, scale_m=round(u(0.1, 0.4), 3), sharpness=round(u(4, 12), 2),
                 specular=[0.045, 0.04], roughness=[round(r, 3), round(min(1.0, r + 0.1), 3)])
    elif kind == "fabric":
        a, b = _hue(rng, (0.2, 0.8), (0.1, 0.7)), _hue(rng, (0.2, 0.8), (0.1, 0.7))
        m.update(palette=[a, b], pitch_m=round(u(0.004, 0.012), 4), stripe_m=round(u(0.03, 0.2), 3),
                 specular=[0.02, 0.025], roughness=[round(u(0.8, 0.9), 3), round(u(0.9, 1.0), 3)])
    elif kind == "ceramic":
        base = _hue(rng, (0.0, 0.7), (0.3, 0.9))
        grout = _hue(rng, (0.0, 0.1), (0.2, 0.6))
        m.update(palette=[base, grout], tile_m=round(u(0.08, 0.4), 3), grout_m=round(u(0.003, 0.008), 4),
                 scale_m=round(u(0.1, 0.4), 3), specular=[0.05, 0.03],
                 roughness=[round(u(0.04, 0.2), 3), round(u(0.8, 0.95), 3)])
    return m


def _pair(value, what: str, rgb: bool) -> np.ndarray:
    """A [lo, hi] pair of numbers (or of RGB triples when ``rgb``) -> (2, 3) or (2,) float64 in [0, 1]."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.array([arr, arr])
    if rgb:
        arr = np.broadcast_to(arr.reshape(2, -1), (2, 3)) if arr.size in (2, 6) else arr
    if arr.shape != ((2, 3) if rgb else (2,)) or np.any(arr < 0) or np.any(arr > 1) or not np.all(np.isfinite(arr)):
        raise PipelineError(f"library material: {what} must be [lo, hi] in [0, 1]"
                            f"{' (numbers or RGB triples)' if rgb else ''}, got {value}")
    return arr


def _fields(kind: str, spec: dict, p: np.ndarray, uv_m: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(c, g) pattern fields in [0, 1] at world points ``p`` (N, 3) / chart-local metric coords ``uv_m`` (N, 2)."""
    scale = float(spec.get("scale_m", 0.2))
    if kind in ("painted_wall", "plastic"):
        c = fbm3(p / scale, 4, seed)
        g = fbm3(p / (0.1 * scale), 3, seed + 1)
        return np.clip(0.5 + 1.5 * (c - 0.5), 0, 1), g
    if kind == "rubber":  # fine speckle
        s = fbm3(p / scale, 2, seed)
        return (s > 0.62).astype(np.float64), fbm3(p / (5 * scale), 3, seed + 1)
    if kind == "leather":  # creases: ridges of noise, darker and rougher
        ridge = 1.0 - np.abs(2.0 * fbm3(p / scale, 4, seed) - 1.0)
        crease = np.clip((ridge - 0.75) / 0.25, 0, 1)
        return np.clip(crease + 0.3 * fbm3(p / (8 * scale), 3, seed + 1), 0, 1), crease
    if kind == "metal":  # brushed: noise stretched along the axis; scratches change roughness
        axis = np.asarray(spec.get("axis", [1.0, 0.0, 0.0]), float)
        axis = axis / max(np.linalg.norm(axis), 1e-9)
        along = p @ axis
        q = (p - along[:, None] * axis) / (0.05 * scale) + along[:, None] * axis / (2.0 * scale)
        g = np.clip(0.5 + 2.0 * (fbm3(q, 3, seed) - 0.5), 0, 1)
        return fbm3(p / scale, 3, seed + 1), g
    if kind == "marble":  # veins: |sin| of a turbulent coordinate along the axis
        axis = np.asarray(spec.get("axis", [1.0, 0.0, 0.0]), float)
        axis = axis / max(np.linalg.norm(axis), 1e-9)
        t = (p @ axis) / scale + 4.0 * fbm3(p / scale, 5, seed)
        vein = (1.0 - np.abs(np.sin(np.pi * t))) ** float(spec.get("sharpness", 8.0))
        return np.clip(vein, 0, 1), np.clip(vein * 2.0, 0, 1)
    if kind == "wood":  # growth rings around an axis through the origin, warped by noise
        axis = np.asarray(spec.get("axis", [1.0, 0.0, 0.0]), float)
        axis = axis / max(np.linalg.norm(axis), 1e-9)
        radial = np.linalg.norm(p - (p @ axis)[:, None] * axis, axis=1)
        phase = radial / float(spec.get("ring_m", 0.01)) + 3.0 * fbm3(p / scale, 4, seed)
        ring = np.clip(np.abs(np.sin(np.pi * phase)) ** 0.6, 0, 1)
        grain = fbm3(p / (0.1 * scale), 2, seed + 1)
        c = np.clip(0.75 * ring + 0.25 * grain, 0, 1)
        return c, c
    if kind == "fabric":  # weave in chart coordinates, plus wide stripes of the second colour
        pitch = float(spec.get("pitch_m", 0.008))
        weave = 0.5 + 0.5 * np.sin(2 * np.pi * uv_m[:, 0] / pitch) * np.sin(2 * np.pi * uv_m[:, 1] / pitch)
        stripe = (np.sin(2 * np.pi * uv_m[:, 0] / float(spec.get("stripe_m", 0.1))) > 0.6).astype(np.float64)
        slub = fbm3(p / 0.05, 3, seed)  # uneven yarn
        c = 0.7 * stripe + 0.2 * weave + 0.2 * (slub - 0.5)
        return np.clip(c, 0, 1), np.clip(0.8 * weave + 0.4 * (slub - 0.5), 0, 1)
    if kind == "ceramic":  # square tiles in chart coordinates; grout lines darker and rough
        tile, grout = float(spec.get("tile_m", 0.2)), float(spec.get("grout_m", 0.005))
        f = np.mod(uv_m, tile)
        d = np.minimum(f, tile - f).min(axis=1)
        line = np.clip((0.5 * grout - d) / (0.25 * grout) + 0.5, 0, 1)
        cells = np.floor(uv_m / tile)
        tint = fbm3(np.c_[cells * 7.31, np.zeros(len(p))], 1, seed)  # one shade per tile
        c = np.clip(0.15 * tint + 0.1 * fbm3(p / scale, 3, seed + 1), 0, 1)
        glaze = 0.08 * fbm3(p / (0.5 * scale), 3, seed + 2)  # uneven glaze: a little rougher in places
        return np.maximum(c, line), np.maximum(line, glaze)
    raise PipelineError(f"unknown library material {kind!r}; known: {', '.join(KINDS)}")


def material_maps(spec: dict, chart, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maps of the library material ``spec`` over ``chart``'s interior texels -> (diffuse (h, w, 3),
    specular (h, w, 3), roughness (h, w)) float64 in [0, 1]; deterministic in (``spec``, chart, ``seed``)
    (``seed`` is combined with the material's own ``seed``)."""
    kind = spec.get("library")
    if kind not in KINDS:
        raise PipelineError(f"unknown library material {kind!r}; known: {', '.join(KINDS)}")
    x0, y0, w, h = chart.rect
    b, a = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    a, b = a.ravel(), b.ravel()
    p = chart.position(a, b)
    uv_m = np.stack([a * chart.size_m[0], b * chart.size_m[1]], 1)
    c, g = _fields(kind, spec, p, uv_m, int(spec.get("seed", 0)) * 7919 + seed)
    palette = np.asarray(spec.get("palette", [[0.5, 0.5, 0.5]]), dtype=np.float64).reshape(-1, 3)
    if np.any(palette < 0) or np.any(palette > 1):
        raise PipelineError(f"library material {kind}: palette colours must be in [0, 1], got {spec.get('palette')}")
    spec_pair = _pair(spec.get("specular", 0.04), "specular", rgb=True)
    rough_pair = _pair(spec.get("roughness", 0.5), "roughness", rgb=False)
    diffuse = palette_ramp(c, palette)
    specular = spec_pair[0] * (1 - g[:, None]) + spec_pair[1] * g[:, None]
    roughness = rough_pair[0] * (1 - g) + rough_pair[1] * g
    return (np.clip(diffuse, 0, 1).reshape(h, w, 3), np.clip(specular, 0, 1).reshape(h, w, 3),
            np.clip(roughness, 0, 1).reshape(h, w))
