"""NumPy reference of the project's BRDF (docs/conventions.md, "Materials").

Cook-Torrance with a Beckmann microfacet distribution::

    f(wi, wo) = diffuse / pi + D(h; a) * G(wi, wo; a) * F(wi . h) / (4 * cos_i * cos_o)

* ``h = normalize(wi + wo)``, ``cos_i = n . wi``, ``cos_o = n . wo``, ``cos_h = n . h``.
* Beckmann ``D(h; a) = exp(-tan^2(theta_h) / a^2) / (pi * a^2 * cos_h^4)`` with
  ``a = max(roughness**2, a_min)``; ``a_min`` (> 0) is a config value and has no default here.
* ``G = G1(wi) * G1(wo)``: separable Smith shadowing-masking for Beckmann, using the rational
  approximation of Walter et al. 2007 ("Microfacet models for refraction through rough surfaces",
  eq. 27): with ``b = 1 / (a * tan(theta))``,
  ``G1 = (3.535 b + 2.181 b^2) / (1 + 2.276 b + 2.577 b^2)`` for ``b < 1.6`` and 1 otherwise. This is
  the same approximation that Mitsuba's C++ microfacet code uses, and the one the Mitsuba plugin
  (``render/bsdf.py``) and the torch loss implement.
* ``F`` = Schlick: ``F0 + (1 - F0) * (1 - wi . h)^5`` with ``F0 = specular`` (linear RGB).

Direction convention: ``wi`` points from the surface towards the light, ``wo`` towards the viewer, both
unit vectors in world space; the BRDF is symmetric in them. ``diffuse`` and ``specular`` are linear
RGB in [0, 1]. Outside the upper hemisphere of ``n`` (``cos_i <= 0`` or ``cos_o <= 0``) the value is 0.
The result never contains NaN or Inf for finite inputs.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def beckmann_alpha(roughness: np.ndarray, a_min: float) -> np.ndarray:
    """(N,) roughness in [0, 1] -> (N,) Beckmann ``a = max(roughness**2, a_min)``; ``a_min`` must be > 0."""
    if not a_min > 0:
        raise ValueError(f"a_min must be > 0, got {a_min}")
    return np.maximum(np.asarray(roughness, dtype=np.float64) ** 2, a_min)


def beckmann_d(cos_h: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Beckmann normal distribution D (1/sr, per projected area) for (N,) ``cos_h`` and (N,) ``a``.

    0 where ``cos_h <= 0``.
    """
    c2 = np.clip(cos_h, 0.0, 1.0) ** 2
    tan2 = (1.0 - c2) / np.maximum(c2, _EPS)
    with np.errstate(over="ignore", under="ignore"):
        d = np.exp(-tan2 / (a * a)) / (np.pi * a * a * np.maximum(c2 * c2, _EPS))
    return np.where(cos_h > 0, d, 0.0)


def smith_g1(cos_v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Smith G1 for Beckmann, Walter et al. 2007 rational approximation. (N,) cosines -> (N,) in [0, 1]."""
    c = np.clip(cos_v, 0.0, 1.0)
    tan = np.sqrt(np.maximum(1.0 - c * c, 0.0)) / np.maximum(c, _EPS)
    b = 1.0 / np.maximum(a * tan, _EPS)
    g = (3.535 * b + 2.181 * b * b) / (1.0 + 2.276 * b + 2.577 * b * b)
    return np.where(cos_v > 0, np.where(b < 1.6, g, 1.0), 0.0)


def eval_brdf(wi: np.ndarray, wo: np.ndarray, n: np.ndarray, diffuse: np.ndarray, specular: np.ndarray,
              roughness: np.ndarray, a_min: float) -> np.ndarray:
    """Evaluate f (1/sr) of the project BRDF.

    wi, wo, n: (N, 3) unit vectors in world space (wi towards the light, wo towards the viewer, n the
    shading normal); diffuse, specular: (N, 3) linear RGB in [0, 1] (specular = F0); roughness: (N,) in
    [0, 1] (a (N, 1) array is accepted); a_min: float > 0 (config). Returns (N, 3) float64, 0 where
    cos_i <= 0 or cos_o <= 0, never NaN.
    """
    wi, wo, n = (np.atleast_2d(np.asarray(v, dtype=np.float64)) for v in (wi, wo, n))
    diffuse = np.atleast_2d(np.asarray(diffuse, dtype=np.float64))
    specular = np.atleast_2d(np.asarray(specular, dtype=np.float64))
    a = beckmann_alpha(np.asarray(roughness, dtype=np.float64).reshape(-1), a_min)
    cos_i = np.sum(wi * n, axis=1)
    cos_o = np.sum(wo * n, axis=1)
    half = wi + wo
    half = half / np.maximum(np.linalg.norm(half, axis=1, keepdims=True), _EPS)
    cos_h = np.sum(half * n, axis=1)
    cos_d = np.clip(np.sum(wi * half, axis=1), 0.0, 1.0)
    fresnel = specular + (1.0 - specular) * ((1.0 - cos_d) ** 5)[:, None]
    dg = beckmann_d(cos_h, a) * smith_g1(cos_i, a) * smith_g1(cos_o, a)
    valid = (cos_i > 0) & (cos_o > 0)
    denom = 4.0 * np.where(valid, cos_i * cos_o, 1.0)
    spec = fresnel * (dg / denom)[:, None]
    f = diffuse / np.pi + spec
    return np.where(valid[:, None], f, 0.0)


def eval_cos_weighted(wi: np.ndarray, wo: np.ndarray, n: np.ndarray, diffuse: np.ndarray, specular: np.ndarray,
                      roughness: np.ndarray, a_min: float) -> np.ndarray:
    """``f * cos_i`` (N, 3), the integrand factor of the rendering equation for light arriving along ``wi``.

    Same arguments as :func:`eval_brdf`. This is what Mitsuba's ``BSDF.eval`` returns, with Mitsuba's
    ``wo`` (sampled, towards the light) as ``wi`` here.
    """
    wi = np.atleast_2d(np.asarray(wi, dtype=np.float64))
    n = np.atleast_2d(np.asarray(n, dtype=np.float64))
    cos_i = np.maximum(np.sum(wi * n, axis=1), 0.0)
    return eval_brdf(wi, wo, n, diffuse, specular, roughness, a_min) * cos_i[:, None]
