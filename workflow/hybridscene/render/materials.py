"""Ground-truth material maps of any Mitsuba scene, in the project's BRDF parameters.

Mitsuba BSDFs that map onto (diffuse, specular F0, roughness) of the project's Cook-Torrance/Beckmann BRDF:

- ``diffuse``: diffuse = reflectance, specular 0.
- ``plastic`` / ``roughplastic``: diffuse = diffuse_reflectance, F0 = ((eta - 1) / (eta + 1))^2 (grey),
  roughness = sqrt(alpha) (smooth: 0). Approximate: Mitsuba's plastic also models internal scattering.
- ``conductor`` / ``roughconductor``: diffuse 0, F0 = ((n - 1)^2 + k^2) / ((n + 1)^2 + k^2) per channel times
  specular_reflectance, roughness = sqrt(alpha) (anisotropic: mean of alpha_u, alpha_v).
- the project's ``cook_torrance``: its own textures.
- ``twosided`` wrapping one of the above: the wrapped BSDF.

Others (dielectrics, principled, blends, ...) are "unknown": their pixels get ``known`` = 0 and a warning
names them. Textured diffuse reflectance is evaluated per pixel; other textured parameters use their mean.
"""

from __future__ import annotations

import logging
import re

import numpy as np

from ..core.cameras import Camera
from ..core.pixels import pixel_grid
from .variant import use_mitsuba

log = logging.getLogger(__name__)

KNOWN = ("SmoothDiffuse", "SmoothPlastic", "RoughPlastic", "SmoothConductor", "RoughConductor", "cook_torrance")


def bsdf_kind(bsdf) -> tuple[str, str]:
    """(kind, traverse prefix): the class name of ``bsdf`` or of the BSDF a ``twosided`` wraps."""
    name = bsdf.class_name()
    if name == "BSDF" and hasattr(bsdf, "m_diffuse"):
        return "cook_torrance", ""
    if name in ("TwoSided", "TwoSidedBRDF"):
        m = re.search(r"brdf\[0\] = (\w+)\[", str(bsdf))
        return (m.group(1) if m else name), "brdf_0."
    return name, ""


def _value(params, key: str, default) -> np.ndarray:
    """Mean value of a traversed parameter (uniform value, or a bitmap's data) as a float array."""
    for k in (key, key + ".value", key + ".data"):
        if k in params:
            v = np.asarray(params[k], dtype=np.float64)
            if k.endswith(".data"):  # a bitmap tensor (H, W, C): its mean colour
                return v.reshape(-1, v.shape[-1]).mean(axis=0)
            return v.reshape(-1)  # uniform value: 1 or 3 numbers (JIT variants give (3, 1), scalar (1, 3))
    return np.atleast_1d(np.asarray(default, dtype=np.float64))


def _rgb(v: np.ndarray) -> np.ndarray:
    return np.broadcast_to(v.reshape(-1)[:3] if v.size >= 3 else v.reshape(-1)[:1], (3,)).astype(np.float64)


def spatially_uniform_parameters(bsdf) -> dict | None:
    """{"specular": (3,), "roughness": float, "diffuse_zero": bool} of a known BSDF; None if unknown."""
    mi = use_mitsuba()
    kind, pre = bsdf_kind(bsdf)
    p = mi.traverse(bsdf)
    if kind == "SmoothDiffuse":
        return {"specular": np.zeros(3), "roughness": 1.0, "diffuse_zero": False}
    if kind in ("SmoothPlastic", "RoughPlastic"):
        eta = float(_value(p, pre + "eta", 1.49)[0])
        alpha = float(_value(p, pre + "alpha", 0.0)[0]) if kind == "RoughPlastic" else 0.0
        return {"specular": np.full(3, ((eta - 1) / (eta + 1)) ** 2), "roughness": float(np.sqrt(alpha)),
                "diffuse_zero": False}
    if kind in ("SmoothConductor", "RoughConductor"):
        n, k = _rgb(_value(p, pre + "eta", 0.0)), _rgb(_value(p, pre + "k", 1.0))
        scale = _rgb(_value(p, pre + "specular_reflectance", 1.0))
        f0 = np.clip(((n - 1) ** 2 + k ** 2) / ((n + 1) ** 2 + k ** 2) * scale, 0, 1)
        if kind == "RoughConductor":
            alpha = float(np.mean([_value(p, pre + a, 0.1)[0] for a in ("alpha_u", "alpha_v")]
                                  if pre + "alpha_u.value" in p else _value(p, pre + "alpha", 0.1)[0]))
        else:
            alpha = 0.0
        return {"specular": f0, "roughness": float(np.sqrt(alpha)), "diffuse_zero": True}
    if kind == "cook_torrance":
        return {"specular": _rgb(_value(p, pre + "specular", 0.04)),
                "roughness": float(_value(p, pre + "roughness", 0.5).mean()), "diffuse_zero": False}
    return None


def material_maps(scene, camera: Camera, shape_index: np.ndarray) -> dict:
    """Per-pixel material maps of ``scene`` seen from ``camera`` (pixel-centre rays).

    ``shape_index``: (H, W) int32 from :func:`render.gbuffer.render_gbuffer` (-1: no hit).
    Returns "diffuse" (H, W, 3), "specular" (H, W, 3), "roughness" (H, W) linear float32, "known" (H, W)
    bool and "unknown_bsdfs": sorted names of the BSDFs that do not map (a warning is logged for each).
    """
    mi = use_mitsuba()
    h, w = shape_index.shape
    out = {"diffuse": np.zeros((h, w, 3), np.float32), "specular": np.zeros((h, w, 3), np.float32),
           "roughness": np.zeros((h, w), np.float32), "known": np.zeros((h, w), bool)}
    pixels = pixel_grid(w, h)
    unknown = set()
    for k, shape in enumerate(scene.shapes()):
        mask = shape_index.ravel() == k
        if not mask.any() or shape.is_emitter() and shape.bsdf() is None:
            continue
        bsdf = shape.bsdf()
        params = spatially_uniform_parameters(bsdf)
        if params is None:
            unknown.add(bsdf_kind(bsdf)[0])
            continue
        idx = np.flatnonzero(mask)
        d = camera.pixel_rays(pixels[idx]).astype(np.float32)
        o = np.broadcast_to(camera.center.astype(np.float32), d.shape)
        ray = mi.Ray3f(mi.Point3f(*o.T.copy()), mi.Vector3f(*d.T.copy()))
        si = scene.ray_intersect(ray)
        if params["diffuse_zero"]:
            diffuse = np.zeros((len(idx), 3))
        elif bsdf_kind(bsdf)[0] == "cook_torrance":
            diffuse = np.array(bsdf.m_diffuse.eval(si)).reshape(3, -1).T
        else:
            diffuse = np.array(bsdf.eval_diffuse_reflectance(si)).reshape(3, -1).T
        rows, cols = idx // w, idx % w
        out["diffuse"][rows, cols] = np.clip(diffuse, 0, 1)
        out["specular"][rows, cols] = params["specular"]
        out["roughness"][rows, cols] = np.clip(params["roughness"], 0, 1)
        out["known"][rows, cols] = True
    for name in sorted(unknown):
        log.warning("BSDF %s does not map onto the project's parameters: its pixels are marked unknown", name)
    out["unknown_bsdfs"] = sorted(unknown)
    return out


CONDUCTORS = ("SmoothConductor", "RoughConductor")
DIELECTRICS = ("SmoothDielectric", "RoughDielectric", "ThinDielectric")


def diffuse_texture_samples(bsdf, n: int = 64) -> np.ndarray:
    """(n * n, 3) diffuse reflectance of ``bsdf`` at an n x n grid of uv in [0, 1]^2 (texel centres), seen from
    above the surface (wi = +z); for :func:`hybridscene.core.material_classes.texture_contrast`."""
    mi = use_mitsuba()
    g = (np.arange(n) + 0.5) / n
    u, v = (a.ravel().astype(np.float32) for a in np.meshgrid(g, g))
    cook = bsdf_kind(bsdf)[0] == "cook_torrance"

    def evaluate(si):
        return bsdf.m_diffuse.eval(si) if cook else bsdf.eval_diffuse_reflectance(si)

    if mi.variant().startswith("scalar"):
        out = []
        for a, b in zip(u, v):
            si = mi.SurfaceInteraction3f()
            si.uv, si.wi = mi.Point2f(float(a), float(b)), mi.Vector3f(0, 0, 1)
            out.append(np.asarray(evaluate(si), np.float64).reshape(-1)[:3])
        return np.broadcast_to(np.array(out).reshape(len(u), -1), (len(u), 3)).copy()
    si = mi.SurfaceInteraction3f()
    si.uv = mi.Point2f(u, v)
    si.wi = mi.Vector3f(np.zeros_like(u), np.zeros_like(u), np.ones_like(u))
    rgb = np.asarray(evaluate(si), np.float64)
    rgb = rgb.reshape(len(rgb), -1) if rgb.ndim > 1 else rgb.reshape(-1, 1)  # (channels, N or 1: uniform)
    return np.broadcast_to(rgb[:3].T if len(rgb) >= 3 else rgb[:1].T, (len(u), 3)).copy()


def bsdf_material_class(bsdf, params) -> tuple[str, float | None]:
    """(class, diffuse texture contrast or None) of a Mitsuba BSDF (classes and contrast:
    :mod:`hybridscene.core.material_classes`; ``params``: its ``GroundTruthParams``). Conductors are
    "metal", dielectrics "glossy", BSDFs that do not map onto the project's parameters "other"."""
    from ..core.material_classes import classify_material, texture_contrast

    kind = bsdf_kind(bsdf)[0]
    if kind in CONDUCTORS:
        return "metal", None
    if kind in DIELECTRICS:
        return "glossy", None
    uniform = spatially_uniform_parameters(bsdf)
    if uniform is None:
        return "other", None
    contrast = 0.0 if uniform["diffuse_zero"] else texture_contrast(diffuse_texture_samples(bsdf))
    return classify_material(uniform["specular"], uniform["roughness"], contrast, params), contrast
