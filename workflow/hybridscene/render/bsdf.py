"""The project's Cook-Torrance / Beckmann BRDF as a Mitsuba 3 Python plugin ``"cook_torrance"``.

Same formula as the NumPy reference :mod:`hybridscene.core.brdf` (docs/conventions.md, "Materials")::

    f = diffuse / pi + D(h; a) * G1(wi) * G1(wo) * F(wo . h) / (4 cos_i cos_o),   a = max(roughness**2, a_min)

with Beckmann D, the Walter et al. 2007 rational Smith G1 and Schlick F with F0 = ``specular``.

Plugin parameters (``mi.load_dict({"type": "cook_torrance", ...})``):

* ``diffuse``: texture or float/RGB, linear RGB albedo in [0, 1] (default 0.5).
* ``specular``: texture or float/RGB, linear RGB normal-incidence Fresnel reflectance F0 (default 0.04).
* ``roughness``: texture or float in [0, 1] (default 0.5). A bitmap may have one channel or three; the mean
  of the evaluated RGB is used (equal to the value for one channel). Load roughness bitmaps with
  ``raw=True`` so that no sRGB decoding is applied.
* ``a_min``: float > 0, the minimum Beckmann ``a``; required, it comes from the config (no default).

Mitsuba's conventions: directions are in the local shading frame (normal +z); ``si.wi`` points towards
the viewer, ``wo`` towards the light (``wi`` of the NumPy reference). ``eval`` returns ``f * cos(wo)``.
Only the front side reflects; the back side and directions below the horizon give 0.

Sampling: with probability ``p_spec`` a Beckmann normal ``h`` visible from ``wi`` is drawn (Mitsuba's
``MicrofacetDistribution``, distribution of visible normals) and ``wi`` is reflected about it, otherwise ``wo``
is drawn cosine-weighted. ``p_spec = s / (s + d)`` with
``s = mean(Schlick F(cos_i))`` and ``d = mean(diffuse)``, clamped to [0.05, 0.95] (``p_spec = 1`` where
``d = 0``: a lobe that is exactly zero is not sampled); the pdf is the
mixture ``(1 - p_spec) cos_o / pi + p_spec G1x(wi) D(h) / (4 cos_i)``, where ``G1x`` is the exact Smith G1 of
Beckmann (erf form), which normalises the visible-normal density (the rational G1 used in ``f`` is within
0.35% of it). Mitsuba's sampler clamps ``a`` to 1e-4; the pdf uses the same clamped value, so it stays
exact for smaller ``a_min`` (only the sampling is then slightly wider than ``f``).

Works in the ``scalar_*`` and ``*_ad_*`` RGB variants. Call :func:`register_bsdf` after the variant is set
(it sets one with :func:`hybridscene.render.variant.use_mitsuba` when none is).
"""

from __future__ import annotations

import importlib
import math

from .variant import use_mitsuba

PLUGIN_NAME = "cook_torrance"
P_SPEC_RANGE = (0.05, 0.95)
A_SAMPLE_MIN = 1e-4  # Mitsuba's MicrofacetDistribution clamps alpha to this

_registered: set[str] = set()


def _make_class(variant: str):
    """Build the ``mi.BSDF`` subclass bound to the types of ``variant``."""
    import drjit as dr
    import mitsuba as mi

    v = importlib.import_module(f"mitsuba.{variant}")
    flags = mi.BSDFFlags
    inv_pi = 1.0 / math.pi

    def g1(w, a):
        """Smith G1 (Walter et al. 2007 rational approximation) for a local-frame direction ``w`` above the
        horizon. ``b = cot(theta) / a``, with sin(theta) from x and y (no cancellation near the normal)."""
        b = dr.minimum(w.z / dr.maximum(a * dr.sqrt(w.x * w.x + w.y * w.y), 1e-20), 1.6)
        g = (3.535 * b + 2.181 * b * b) / (1.0 + 2.276 * b + 2.577 * b * b)
        return dr.select(b < 1.6, g, 1.0)

    def g1_exact(w, a):
        """Exact Smith G1 of Beckmann, 1 / (1 + Lambda), Lambda = (erf(b) - 1) / 2 + exp(-b^2) / (2 b sqrt(pi))."""
        b = dr.maximum(w.z / dr.maximum(a * dr.sqrt(w.x * w.x + w.y * w.y), 1e-20), 1e-6)
        lam = 0.5 * (dr.erf(b) - 1.0) + dr.exp(-b * b) / (2.0 * math.sqrt(math.pi) * b)
        return 1.0 / (1.0 + dr.maximum(lam, 0.0))

    def beckmann_d(h, a):
        """Beckmann D(h) (1/sr) for a local-frame unit half vector ``h`` with h.z > 0.

        tan^2(theta_h) is computed as (h.x^2 + h.y^2) / h.z^2: accurate in float32 for tiny ``a``."""
        c2 = dr.maximum(h.z * h.z, 1e-12)
        a2 = a * a
        return dr.exp(-(h.x * h.x + h.y * h.y) / (c2 * a2)) / (math.pi * a2 * c2 * c2)

    class CookTorranceBSDF(v.BSDF):
        def __init__(self, props):
            v.BSDF.__init__(self, props)
            if "a_min" not in props:
                raise ValueError("cook_torrance: parameter 'a_min' (minimum Beckmann a, from the config) is required")
            self.m_a_min = float(props["a_min"])
            if not self.m_a_min > 0:
                raise ValueError(f"cook_torrance: a_min must be > 0, got {self.m_a_min}")
            self.m_diffuse = props.get_texture("diffuse", 0.5)
            self.m_specular = props.get_texture("specular", 0.04)
            self.m_roughness = props.get_texture("roughness", 0.5)
            diffuse_flags = flags.DiffuseReflection | flags.FrontSide
            glossy_flags = flags.GlossyReflection | flags.FrontSide
            self.m_components = [diffuse_flags, glossy_flags]
            self.m_flags = diffuse_flags | glossy_flags

        def _params(self, si, active):
            """(diffuse Color3f, specular Color3f, Beckmann a Float) at ``si``."""
            rough = self.m_roughness.eval(si, active)
            r = (rough[0] + rough[1] + rough[2]) * (1.0 / 3.0)
            a = dr.maximum(r * r, self.m_a_min)
            return self.m_diffuse.eval(si, active), self.m_specular.eval(si, active), a

        def _p_spec(self, ctx, cos_i, diffuse, specular):
            has_d = ctx.is_enabled(flags.DiffuseReflection, 0)
            has_s = ctx.is_enabled(flags.GlossyReflection, 1)
            if not (has_d and has_s):
                return v.Float(1.0 if has_s else 0.0)
            fres = specular + (1.0 - specular) * dr.power(1.0 - dr.clip(cos_i, 0.0, 1.0), 5)
            s = (fres[0] + fres[1] + fres[2]) * (1.0 / 3.0)
            d = (diffuse[0] + diffuse[1] + diffuse[2]) * (1.0 / 3.0)
            p = dr.clip(s / dr.maximum(s + d, 1e-12), *P_SPEC_RANGE)
            # No diffuse albedo: the diffuse lobe is exactly 0, so it is not sampled (its samples would all have
            # weight 0; Mitsuba's chi2 BSDFAdapter counts weight-0 samples as lost, and they waste 5% of the paths).
            return dr.select(d > 0, p, 1.0)

        def _eval_pdf(self, ctx, si, wo, active):
            """(f * cos_o as Color3f, mixture pdf Float) for local ``wo``; zero outside the front hemisphere."""
            cos_i = v.Frame3f.cos_theta(si.wi)
            cos_o = v.Frame3f.cos_theta(wo)
            active = active & (cos_i > 0) & (cos_o > 0)
            diffuse, specular, a = self._params(si, active)
            h = dr.normalize(si.wi + wo)
            cos_d = dr.clip(dr.dot(wo, h), 1e-6, 1.0)
            d = beckmann_d(h, a)
            value = v.Color3f(0.0)
            if ctx.is_enabled(flags.DiffuseReflection, 0):
                value += diffuse * (inv_pi * cos_o)
            if ctx.is_enabled(flags.GlossyReflection, 1):
                fres = specular + (1.0 - specular) * dr.power(1.0 - cos_d, 5)
                value += fres * (d * g1(si.wi, a) * g1(wo, a) / (4.0 * dr.maximum(cos_i, 1e-12)))
            p_spec = self._p_spec(ctx, cos_i, diffuse, specular)
            a_s = dr.maximum(a, A_SAMPLE_MIN)
            pdf_spec = g1_exact(si.wi, a_s) * beckmann_d(h, a_s) / (4.0 * dr.maximum(cos_i, 1e-12))
            pdf = (1.0 - p_spec) * (cos_o * inv_pi) + p_spec * pdf_spec
            return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

        def eval(self, ctx, si, wo, active=True):
            return self._eval_pdf(ctx, si, wo, active)[0]

        def pdf(self, ctx, si, wo, active=True):
            return self._eval_pdf(ctx, si, wo, active)[1]

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._eval_pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            cos_i = v.Frame3f.cos_theta(si.wi)
            front = active & (cos_i > 0)
            active = front
            diffuse, specular, a = self._params(si, active)
            choose_spec = sample1 < self._p_spec(ctx, cos_i, diffuse, specular)
            distr = v.MicrofacetDistribution(mi.MicrofacetType.Beckmann, dr.maximum(a, A_SAMPLE_MIN), True)
            h = distr.sample(si.wi, sample2)[0]
            wo_spec = 2.0 * dr.dot(si.wi, h) * h - si.wi
            wo_diff = v.warp.square_to_cosine_hemisphere(sample2)
            wo = dr.select(choose_spec, wo_spec, wo_diff)
            value, pdf = self._eval_pdf(ctx, si, wo, active)
            active = active & (pdf > 0)
            bs = dr.zeros(v.BSDFSample3f)
            # The visible-normal sampler returns NaN for back-facing wi: keep wo finite on inactive lanes.
            bs.wo = dr.select(front, wo, v.Vector3f(0.0, 0.0, 1.0))
            bs.pdf = dr.select(active, pdf, 0.0)
            bs.eta = 1.0
            bs.sampled_component = dr.select(choose_spec, v.UInt32(1), v.UInt32(0))
            bs.sampled_type = dr.select(choose_spec, v.UInt32(+flags.GlossyReflection),
                                        v.UInt32(+flags.DiffuseReflection))
            weight = value / dr.maximum(pdf, 1e-20)
            return bs, dr.select(active, weight, 0.0)

        def traverse(self, callback):
            callback.put("diffuse", self.m_diffuse, mi.ParamFlags.Differentiable)
            callback.put("specular", self.m_specular, mi.ParamFlags.Differentiable)
            callback.put("roughness", self.m_roughness, mi.ParamFlags.Differentiable)

        def parameters_changed(self, keys):
            pass

        def to_string(self):
            return (f"CookTorranceBSDF[\n  diffuse = {self.m_diffuse},\n  specular = {self.m_specular},\n"
                    f"  roughness = {self.m_roughness},\n  a_min = {self.m_a_min}\n]")

    return CookTorranceBSDF


def register_bsdf() -> str:
    """Register the plugin ``"cook_torrance"`` for the current Mitsuba variant (idempotent); returns its name."""
    mi = use_mitsuba()
    variant = mi.variant()
    if variant not in _registered:
        cls = _make_class(variant)
        importlib.import_module(f"mitsuba.{variant}").register_bsdf(PLUGIN_NAME, lambda props: cls(props))
        _registered.add(variant)
    return PLUGIN_NAME
