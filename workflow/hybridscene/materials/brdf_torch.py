"""The project BRDF in torch, for the material-estimation loss: batched, differentiable, float32-safe.

The same BRDF as the NumPy reference :mod:`hybridscene.core.brdf` and the Mitsuba plugin
:mod:`hybridscene.render.bsdf` (docs/conventions.md, "Materials"; ``tests/test_brdf_torch.py`` compares all
three)::

    f(wi, wo) = diffuse / pi + D(h; a) * G1(wi) * G1(wo) * F(wi . h) / (4 * cos_i * cos_o),   a = max(r**2, a_min)

with Beckmann ``D``, the Walter et al. 2007 rational Smith ``G1`` (``b = 1 / (a tan(theta))``,
``G1 = (3.535 b + 2.181 b^2) / (1 + 2.276 b + 2.577 b^2)`` for ``b < 1.6``, else 1) and Schlick ``F`` with
``F0 = specular``.

Conventions (as :mod:`hybridscene.core.brdf`): ``wi`` points from the surface towards the light, ``wo``
towards the viewer, ``n`` is the shading normal; all three are unit vectors in one frame (world space),
shape ``(..., 3)``, broadcast against each other. ``diffuse`` and ``specular`` (F0) are linear RGB in [0, 1],
``(..., 3)``; ``roughness`` is in [0, 1], shape ``(...)`` (the batch shape, without a channel axis).
Outside the upper hemisphere of ``n`` (``cos_i <= 0`` or ``cos_o <= 0``) ``f = 0``. The dtype of the result
is that of the inputs (float32 or float64); torch is imported inside the functions (package layering).

Float32 safety: the formula is rearranged so that no intermediate over- or underflows where the BRDF is
finite, and the branches that ``torch.where`` discards are finite too (their gradients are multiplied by 0,
and ``0 * inf`` would be NaN). So values and gradients stay finite for roughness 0 (``a = a_min``), grazing
directions (``cos -> 0``), back-facing directions and ``wi = -wo``:

* ``tan^2(theta_h) = |H x n|^2 / (H . n)^2`` with the unnormalised ``H = wi + wo`` (no ``1 - cos^2``
  cancellation, which in float32 would cost 10% of ``D`` at ``a = 1e-3``), and
  ``D = exp(-tan^2 / a^2) (1 + tan^2)^2 / (pi a^2)`` (no division by ``cos_h^4``); ``tan^2`` is capped at
  1e4, where ``D`` is exactly 0 in float32 and float64 for ``a <= 1``;
* ``G1 / cos`` is evaluated directly, ``(3.535 a s + 2.181 c) / (a^2 s^2 + 2.276 a s c + 2.577 c^2)``
  (``c``, ``s``: cosine and sine of the direction), which has a finite limit at grazing angles, so ``f`` has
  no ``1 / (cos_i cos_o)`` factor;
* square roots and divisions take clamped arguments.

Gradients are those of the formula: 0 with respect to roughness where ``r**2 < a_min`` (``a`` is clamped
there), one-sided at the kink of ``G1`` at ``b = 1.6`` and at the hemisphere boundary.
"""

from __future__ import annotations

import math

COS_MIN = 1e-7  # cos_i or cos_o at or below this counts as below the horizon (float32 resolution of a dot product)
_TINY = 1e-30  # smallest argument of a square root or denominator (a normal float32)
_TAN2_MAX = 1e4  # exp(-1e4 / a^2) == 0 in float32 and float64 for a <= 1
_B_MAX = 1.6  # the rational G1 is 1 from b = 1 / (a tan) >= 1.6 on


def _check_vectors(**arrays):
    for name, x in arrays.items():
        if x.shape[-1:] != (3,):
            raise ValueError(f"{name} must have shape (..., 3), got {tuple(x.shape)}")


def _dot(a, b):
    return (a * b).sum(-1)


def _cross_sq(a, b):
    """``|a x b|^2`` (..., ): accurate for nearly parallel vectors, unlike ``|a|^2 |b|^2 - (a . b)^2``."""
    import torch

    a, b = torch.broadcast_tensors(a, b)
    return (torch.linalg.cross(a, b) ** 2).sum(-1)


def beckmann_alpha(roughness, a_min: float):
    """Beckmann ``a = max(roughness**2, a_min)`` (same shape as ``roughness``); ``a_min`` must be > 0."""
    import torch

    if not a_min > 0:
        raise ValueError(f"a_min must be > 0, got {a_min}")
    return torch.clamp(roughness * roughness, min=a_min)


def beckmann_d_tan2(tan2, a):
    """Beckmann ``D`` (1/sr, per projected area) from ``tan^2(theta_h)`` (..., ) and ``a`` (..., ).

    ``D = exp(-tan^2 / a^2) / (pi a^2 cos_h^4)`` written as ``exp(-tan^2 / a^2) (1 + tan^2)^2 / (pi a^2)``;
    ``tan2`` is capped at 1e4 (``D`` is 0 there for ``a <= 1``).
    """
    import torch

    t = torch.clamp(tan2, min=0.0, max=_TAN2_MAX)
    a2 = a * a
    return torch.exp(-t / a2) * (1.0 + t) ** 2 / (math.pi * a2)


def beckmann_d(h, n, a):
    """Beckmann ``D(h)`` (..., ) for half vectors ``h`` (..., 3) (any length > 0) about normals ``n`` (..., 3),
    ``a`` (..., ); 0 where ``h . n <= 0``."""
    import torch

    _check_vectors(h=h, n=n)
    hn = _dot(h, n)
    d = beckmann_d_tan2(_tan2(h, n, hn), a)
    return torch.where(hn > 0, d, torch.zeros_like(d))


def _tan2(h, n, hn):
    """``tan^2`` of the angle between ``h`` (any length) and ``n``, capped at 1e4 with finite gradients."""
    import torch

    hxn2 = _cross_sq(h, n)
    den = torch.clamp(torch.maximum(hn * hn, hxn2 * (1.0 / _TAN2_MAX)), min=_TINY)
    return hxn2 / den


def smith_g1_over_cos(cos, sin2, a):
    """Smith ``G1(w) / cos(w)`` (Walter et al. 2007 rational form) for directions with cosine ``cos`` (..., )
    and squared sine ``sin2`` (..., ) about the normal, ``a`` (..., ). Finite for ``cos -> 0`` (the limit is
    ``3.535 / a``); not masked below the horizon (the callers do that)."""
    import torch

    c = torch.clamp(cos, min=0.0)
    as_ = a * torch.sqrt(torch.clamp(sin2, min=_TINY))
    poly = as_ * _B_MAX > c  # b = c / (a s) < 1.6
    g_poly = (3.535 * as_ + 2.181 * c) / (as_ * as_ + 2.276 * as_ * c + 2.577 * c * c)
    g_one = 1.0 / torch.where(poly, torch.ones_like(c), c)  # c > 0 wherever b >= 1.6
    return torch.where(poly, g_poly, g_one)


def smith_g1(w, n, a):
    """Smith ``G1`` (..., ) in [0, 1] of unit directions ``w`` (..., 3) about unit normals ``n``; 0 where
    ``w . n <= 0``."""
    import torch

    _check_vectors(w=w, n=n)
    c = _dot(w, n)
    g = smith_g1_over_cos(c, _cross_sq(w, n), a) * torch.clamp(c, min=0.0)
    return torch.where(c > 0, g, torch.zeros_like(g))


def fresnel_schlick(specular, cos_d):
    """Schlick ``F = F0 + (1 - F0) (1 - cos_d)^5``: ``specular`` (..., 3) linear RGB F0, ``cos_d`` (..., )
    clamped to [0, 1] -> (..., 3)."""
    import torch

    x = 1.0 - torch.clamp(cos_d, 0.0, 1.0)
    return specular + (1.0 - specular) * (x ** 5)[..., None]


def eval_brdf(wi, wo, n, diffuse, specular, roughness, a_min: float):
    """``f`` (..., 3) in 1/sr of the project BRDF (module doc for shapes, units and directions).

    wi, wo, n: (..., 3) unit vectors (wi towards the light, wo towards the viewer); diffuse, specular:
    (..., 3) linear RGB in [0, 1]; roughness: (...) in [0, 1]; a_min: float > 0 (config). 0 where
    ``cos_i <= 0`` or ``cos_o <= 0``; values and gradients finite for finite inputs.
    """
    import torch

    _check_vectors(wi=wi, wo=wo, n=n, diffuse=diffuse, specular=specular)
    a = beckmann_alpha(roughness, a_min)
    valid = (_dot(wi, n) > COS_MIN) & (_dot(wo, n) > COS_MIN)
    # Lanes outside the hemisphere compute with wi = wo = n, so that the branch torch.where drops is finite in
    # value and gradient (0 * inf would be NaN).
    wi = torch.where(valid[..., None], wi, n)
    wo = torch.where(valid[..., None], wo, n)
    cos_i, cos_o = _dot(wi, n), _dot(wo, n)
    h = wi + wo  # unnormalised half vector; h . n = cos_i + cos_o > 0 where valid
    d = beckmann_d_tan2(_tan2(h, n, _dot(h, n)), a)
    g = smith_g1_over_cos(cos_i, _cross_sq(wi, n), a) * smith_g1_over_cos(cos_o, _cross_sq(wo, n), a)
    cos_d = _dot(wi, h) / torch.sqrt(torch.clamp(_dot(h, h), min=_TINY))
    spec = fresnel_schlick(specular, cos_d) * (0.25 * d * g)[..., None]
    f = diffuse * (1.0 / math.pi) + spec
    return torch.where(valid[..., None], f, torch.zeros_like(f))


def eval_cos_weighted(wi, wo, n, diffuse, specular, roughness, a_min: float):
    """``f * cos_i`` (..., 3), the integrand factor of the rendering equation for light arriving along ``wi``
    (Mitsuba's ``BSDF.eval``). Same arguments as :func:`eval_brdf`."""
    import torch

    cos_i = torch.clamp(_dot(wi, n), min=0.0)
    return eval_brdf(wi, wo, n, diffuse, specular, roughness, a_min) * cos_i[..., None]
