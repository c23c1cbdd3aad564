"""Material classes of ground-truth surfaces, for per-class geometry metrics (issue 7).

Every triangle of a synthetic scene's ground-truth mesh (``capture/gt/mesh.ply``, face property
``material_class``: an index into :data:`MATERIAL_CLASSES`) has one class:

* ``diffuse_textured``: a diffuse (or rough, non-metal) surface whose diffuse texture has enough contrast:
  :func:`texture_contrast` >= ``texture_contrast_threshold``;
* ``diffuse_weak``: the same with a constant or faint texture (what MVS finds hard to match);
* ``glossy``: a dielectric-like specular lobe (F0 > 0, max over RGB, below ``metal_min_specular``) with
  roughness <= ``glossy_max_roughness``, and every dielectric (glass);
* ``metal``: F0 (max over RGB) >= ``metal_min_specular``, or a Mitsuba conductor;
* ``other``: BSDFs that map onto none of these (Mitsuba's principled, blends, ...).

Texture contrast: the standard deviation of the texture's Rec. 709 luminance divided by its mean, over the
texture's texels (the toy scene: the texels of the part's atlas charts; Mitsuba scenes: the texture evaluated
on a 64 x 64 grid of uv in [0, 1]^2). A constant colour has contrast 0; the cbox checkerboard 0.45.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .colour import luminance
from .params import param

MATERIAL_CLASSES = ("diffuse_textured", "diffuse_weak", "glossy", "metal", "other")


@dataclass
class GroundTruthParams:
    """How ground-truth surfaces get their material class and, for Mitsuba scenes, how analytic shapes are
    tessellated (config section ``ground_truth``; read by build_toy_scene and prepare_mitsuba_scene)."""

    # Diffuse textures with luminance std / mean at least this are "diffuse_textured", below "diffuse_weak".
    texture_contrast_threshold: float = param(0.1, "texture contrast (luminance std / mean) of textured diffuse",
                                              minimum=0)
    # Specular surfaces (F0 > 0, not metal) with roughness up to this are "glossy".
    glossy_max_roughness: float = param(0.5, "largest roughness of a glossy surface", minimum=0, maximum=1)
    # F0 (max over RGB) from which a surface counts as metal.
    metal_min_specular: float = param(0.5, "smallest F0 (max over RGB) of a metal", exclusive_minimum=0,
                                      maximum=1)
    # Analytic Mitsuba shapes (sphere, disk, cylinder) are tessellated with at most this distance (m) between the
    # true surface and the triangles.
    tessellation_max_error_m: float = param(0.0002, "tessellation error of analytic shapes (m)",
                                            exclusive_minimum=0)


def texture_contrast(rgb: np.ndarray) -> float:
    """Luminance std / mean of (..., 3) linear RGB texels (0 for an empty or black texture)."""
    y = luminance(np.asarray(rgb, np.float64).reshape(-1, 3))
    mean = float(y.mean()) if y.size else 0.0
    return float(y.std() / mean) if mean > 1e-12 else 0.0


def classify_material(specular, roughness: float, contrast: float, params: GroundTruthParams,
                      metal: bool = False, dielectric: bool = False) -> str:
    """The class (see the module docstring) of a surface with F0 ``specular`` (number or RGB), ``roughness``
    in [0, 1] and diffuse :func:`texture_contrast` ``contrast``. ``metal`` / ``dielectric``: the BSDF is a
    conductor / a dielectric whatever its parameters."""
    f0 = float(np.max(np.atleast_1d(np.asarray(specular, np.float64))))
    if metal or f0 >= params.metal_min_specular:
        return "metal"
    if dielectric or (f0 > 0 and roughness <= params.glossy_max_roughness):
        return "glossy"
    return "diffuse_textured" if contrast >= params.texture_contrast_threshold else "diffuse_weak"


def class_index(name: str) -> int:
    """Index of a class name in :data:`MATERIAL_CLASSES` (ValueError for an unknown name)."""
    return MATERIAL_CLASSES.index(name)
