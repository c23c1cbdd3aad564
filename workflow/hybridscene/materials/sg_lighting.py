"""Lighting for the material-estimation loss: spherical-Gaussian (SG) lights in closed form, and point lights.

Spherical Gaussian: ``G(v; axis, sharpness, amplitude) = amplitude * exp(sharpness * (v . axis - 1))`` for unit
``v`` (the value at ``v = axis`` is ``amplitude``). An SG light's amplitude is radiance in linear RGB (..., 3).

:func:`shade_sg` shades the project BRDF (:mod:`.brdf_torch`, docs/conventions.md "Materials") under a sum
of SG lights after Wang et al. 2009 ("All-frequency rendering of dynamic, spatially-varying reflectance"):

* the Beckmann NDF as one SG about the normal, sharpness ``2 / a^2``; one SG loses energy for rough
  materials (``int D cos_h`` over the hemisphere is 0.875 at ``a = 0.5`` with amplitude ``1 / (pi a^2)``),
  so the amplitude is renormalised to ``lambda^2 / (2 pi (lambda - 1 + exp(-lambda)))``, for which that
  integral is 1 (it tends to ``1 / (pi a^2)`` for small ``a``);
* the spherical warp of the NDF to the light domain: axis ``reflect(wo, n) = 2 (wo . n) n - wo``, sharpness
  divided by ``4 (wo . n)``, amplitude kept;
* Fresnel (Schlick) and the Smith shadowing ``G1(wi) G1(wo) / (4 cos_i cos_o)`` evaluated at the warped axis
  (where ``h = n``, so ``wi . h = cos_i = cos_o``) and taken out of the integral;
* the clamped cosine ``max(n . wi, 0)`` as one SG about ``n`` of sharpness 2.133 (the fit of Wang et al.),
  multiplied into the product lobe; its amplitude is not Wang's constant 1.170 but the one that makes it exact
  at the axis ``p`` of the product lobe, ``max(p . n, 0) / exp(2.133 (p . n - 1))``. With 1.170 a sharp lobe
  is off by the fit's pointwise error (+17% at normal incidence, -12% at 45 degrees). Measured against
  numerical integration (512 random configurations of ``tests/test_sg_lighting.py``, seed 0), Wang's
  amplitude -> this one: median error 10.7% -> 9.0% overall, 9.4% -> 4.3% for roughness < 0.3 (specular
  part alone 16% -> 2.3%), diffuse part 6.1% -> 6.6% (90th percentile 14% -> 13%);
* products of SGs and their integrals in closed form (:func:`sg_product`, :func:`sg_integral`), with the
  exponents written so that they do not cancel in float32 at sharpness ~1e6 (``a = a_min = 1e-3``).

The diffuse part is ``diffuse / pi * int L(wi) max(n . wi, 0) dwi`` with the same cosine lobe. The accuracy
against numerical integration of the exact BRDF under the same light is measured and bounded in
``tests/test_sg_lighting.py``: a few percent for smooth materials, up to a factor of about 2 for rough
materials seen at grazing angles, where one isotropic lobe with the shadowing taken at its axis is a poor
fit (and for roughness near 1, where the renormalised lobe's peak is 1.76 times Beckmann's).

:func:`point_light_directions` and :func:`shade_point` are the other lighting of the loss: a directional
("point") light at the mirror direction of a random view over the hemisphere, shifted at random so that the
highlight is not always centred on the mirror direction.

Directions follow :mod:`.brdf_torch`: unit vectors in one (world) frame, ``wi`` towards the light, ``wo``
towards the viewer, ``n`` the shading normal, shape ``(..., 3)``. torch is imported inside the functions.
"""

from __future__ import annotations

import math

from .brdf_torch import COS_MIN, _check_vectors, _cross_sq, _dot, beckmann_alpha, eval_cos_weighted, \
    fresnel_schlick, smith_g1_over_cos

COSINE_SHARPNESS = 2.133  # the clamped cosine as one SG (Wang et al. 2009; amplitude 1.170 there, see shade_sg)
_TINY = 1e-30


def _normalize(v):
    import torch

    return v / torch.sqrt(torch.clamp(_dot(v, v), min=_TINY))[..., None]


def sg_eval(v, axis, sharpness, amplitude):
    """Value of the SG at unit directions ``v`` (..., 3): ``amplitude * exp(sharpness (v . axis - 1))``.

    axis: (..., 3) unit; sharpness: (...) >= 0; amplitude: (..., C) -> (..., C).
    """
    import torch

    return amplitude * torch.exp(sharpness * (_dot(v, axis) - 1.0))[..., None]


def sg_product(axis1, sharpness1, axis2, sharpness2):
    """Product of two SGs of amplitude 1: ``(axis, sharpness, log_scale)``, the product being
    ``exp(log_scale) * G(v; axis, sharpness, 1)``.

    axis1, axis2: (..., 3) unit; sharpness1, sharpness2: (...) > 0. ``sharpness = |s1 a1 + s2 a2|``;
    ``log_scale = sharpness - s1 - s2 = -2 s1 s2 (1 - a1 . a2) / (sharpness + s1 + s2) <= 0``, with
    ``1 - a1 . a2 = |a1 - a2|^2 / 2`` (no cancellation for large sharpness).
    """
    import torch

    s1, s2 = sharpness1[..., None], sharpness2[..., None]
    v = s1 * axis1 + s2 * axis2
    sharpness = torch.sqrt(torch.clamp(_dot(v, v), min=_TINY))
    axis = v / sharpness[..., None]
    diff = axis1 - axis2
    log_scale = -sharpness1 * sharpness2 * _dot(diff, diff) / (sharpness + sharpness1 + sharpness2)
    return axis, sharpness, log_scale


def sg_integral(sharpness):
    """Integral over the sphere of an SG of amplitude 1: ``2 pi (1 - exp(-2 s)) / s`` (...), ``4 pi`` at
    ``s = 0``; sharpness (...) >= 0."""
    import torch

    s = torch.clamp(sharpness, min=1e-6)
    return -2.0 * math.pi * torch.expm1(-2.0 * s) / s


def beckmann_sg(roughness, a_min: float):
    """The Beckmann NDF as one SG about the normal: ``(sharpness, amplitude)`` (...), sharpness ``2 / a^2``,
    amplitude renormalised so that ``int D(h) cos_h dh`` over the hemisphere is 1 (module doc)."""
    import torch

    a = beckmann_alpha(roughness, a_min)
    lam = 2.0 / (a * a)
    return lam, lam * lam / (2.0 * math.pi * (lam + torch.expm1(-lam)))


def shade_sg(n, wo, diffuse, specular, roughness, a_min: float, light_axis, light_sharpness, light_amplitude):
    """Outgoing radiance (..., 3), linear RGB, of the project BRDF under a sum of K SG lights (module doc).

    n, wo: (..., 3) unit normal and direction towards the viewer; diffuse, specular: (..., 3) linear RGB;
    roughness: (...); a_min: float > 0. Lights: light_axis (..., K, 3) unit directions towards the light,
    light_sharpness (..., K) >= 0, light_amplitude (..., K, 3) radiance at the axis (linear RGB); the batch
    dimensions broadcast against those of the surface. 0 where ``wo . n <= COS_MIN`` (back-facing view).
    Differentiable, finite values and gradients in float32 (roughness 0, grazing and back-facing views).
    """
    import torch

    _check_vectors(n=n, wo=wo, diffuse=diffuse, specular=specular, light_axis=light_axis,
                   light_amplitude=light_amplitude)
    cos_o = _dot(wo, n)
    valid = cos_o > COS_MIN
    wo = torch.where(valid[..., None], wo, n)  # finite branch on back-facing lanes (see brdf_torch)
    cos_o = _dot(wo, n)
    lam_d, mu_d = beckmann_sg(roughness, a_min)
    a = beckmann_alpha(roughness, a_min)
    # Specular: the warped NDF lobe, Fresnel and shadowing at its axis (h = n there, wi . h = cos_o).
    axis_w = 2.0 * cos_o[..., None] * n - wo
    lam_w = lam_d / (4.0 * cos_o)
    g1c = smith_g1_over_cos(cos_o, _cross_sq(wo, n), a)
    spec_weight = fresnel_schlick(specular, cos_o) * (0.25 * g1c * g1c * mu_d)[..., None]  # (..., 3)
    n_k = n.unsqueeze(-2)
    p1, s1, log1 = sg_product(axis_w.unsqueeze(-2), lam_w.unsqueeze(-1), light_axis, light_sharpness)
    spec = (torch.exp(log1) * _times_cosine_integral(p1, s1, n_k))[..., None] * light_amplitude  # (..., K, 3)
    # Diffuse: the light against the cosine lobe.
    irr = _times_cosine_integral(light_axis, light_sharpness, n_k)[..., None] * light_amplitude
    out = spec_weight * spec.sum(-2) + diffuse * irr.sum(-2) * (1.0 / math.pi)
    return torch.where(valid[..., None], out, torch.zeros_like(out))


def _times_cosine_integral(axis, sharpness, n):
    """``int G(v; axis, sharpness, 1) max(v . n, 0) dv`` (...) with the clamped cosine as the SG of sharpness
    2.133 about ``n``, rescaled to the exact cosine at the axis ``p`` of the product lobe:
    ``int G * C(v) dv * max(p . n, 0) / C(p)``, ``C(v) = exp(2.133 (v . n - 1))`` (module doc)."""
    import torch

    p, s, log_scale = sg_product(axis, sharpness, n, torch.full_like(sharpness, COSINE_SHARPNESS))
    cos_p = _dot(p, n)
    return torch.exp(log_scale + COSINE_SHARPNESS * (1.0 - cos_p)) * sg_integral(s) * torch.clamp(cos_p, min=0.0)


def _tangent_frame(n):
    """Two unit tangents (..., 3) completing unit ``n`` (..., 3) to a right-handed orthonormal frame
    (Duff et al. 2017, branchless)."""
    import torch

    x, y, z = n.unbind(-1)
    sign = torch.where(z >= 0, torch.ones_like(z), -torch.ones_like(z))
    a = -1.0 / (sign + z)
    b = x * y * a
    t1 = torch.stack([1.0 + sign * x * x * a, sign * b, -sign * x], -1)
    t2 = torch.stack([b, sign + y * y * a, -y], -1)
    return t1, t2


def point_light_directions(n, generator, shift: float = 0.1, max_view_deg: float = 80.0):
    """Random ``(wi, wo)`` (..., 3) per normal ``n`` (..., 3) for point-light shading in the loss.

    ``wo`` is uniform over the solid angle of the cap of half-angle ``max_view_deg`` about ``n``; the light
    ``wi`` is the mirror direction ``2 (wo . n) n - wo`` shifted by ``shift`` (radians, standard deviation of
    an isotropic Gaussian offset in the plane normal to the mirror direction) and brought back above the
    horizon (the offset's component along ``-n`` is reflected). Draws come from the seeded ``generator``
    (``torch.Generator`` on the device of ``n``), dtype of ``n``.
    """
    import torch

    _check_vectors(n=n)
    if not 0.0 < max_view_deg <= 90.0:
        raise ValueError(f"max_view_deg must be in (0, 90], got {max_view_deg}")
    shape, kw = n.shape[:-1], dict(generator=generator, device=n.device, dtype=n.dtype)
    u = torch.rand(shape + (2,), **kw)
    cos_t = 1.0 - u[..., 0] * (1.0 - math.cos(math.radians(max_view_deg)))
    sin_t = torch.sqrt(torch.clamp(1.0 - cos_t * cos_t, min=0.0))
    phi = 2.0 * math.pi * u[..., 1]
    t1, t2 = _tangent_frame(n)
    wo = (sin_t * torch.cos(phi))[..., None] * t1 + (sin_t * torch.sin(phi))[..., None] * t2 + cos_t[..., None] * n
    mirror = 2.0 * _dot(wo, n)[..., None] * n - wo
    g = torch.randn(shape + (2,), **kw) * shift
    m1, m2 = _tangent_frame(mirror)
    wi = _normalize(mirror + g[..., :1] * m1 + g[..., 1:] * m2)
    wi = wi - 2.0 * torch.clamp(_dot(wi, n), max=0.0)[..., None] * n
    return wi, wo


def shade_point(wi, wo, n, diffuse, specular, roughness, a_min: float, irradiance):
    """Outgoing radiance (..., 3), linear RGB, under one directional light from ``wi``: ``f * cos_i * E``.

    ``irradiance`` E (..., 3) or a float: linear RGB irradiance on a surface facing the light (a point light of
    intensity I at distance d gives ``I / d^2``). Other arguments as :func:`.brdf_torch.eval_brdf`.
    """
    return eval_cos_weighted(wi, wo, n, diffuse, specular, roughness, a_min) * irradiance
