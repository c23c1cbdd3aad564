"""The torch BRDF (materials/brdf_torch.py) against the NumPy reference and the Mitsuba plugin; its gradients,
float32 safety and energy; and the sampling of the Mitsuba plugin (chi-square tests against Mitsuba's own
rough plugins as controls).

Directions: the reference's ``wi`` (towards the light) is Mitsuba's ``wo``, the reference's ``wo`` (viewer)
Mitsuba's ``si.wi`` (tests/test_brdf.py); Mitsuba's ``eval`` is ``f * cos_i`` (``eval_cos_weighted``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hybridscene.core import brdf as ref_brdf
from hybridscene.materials import brdf_torch
from test_brdf import _make_bsdf, _mi_eval_pdf, _random_dirs, _random_params, _rotation

A_MIN = 1e-3  # the config's default (data/capture.py RenderSettings.a_min)


def _t(x, dtype=torch.float64):
    return torch.as_tensor(np.asarray(x), dtype=dtype)


def _cases(rng, n_cases):
    """``n_cases`` random (wi, wo, n, diffuse, specular, roughness) as in tests/test_brdf.py: 5% of the
    directions below the horizon, a quarter of the lights near the mirror direction, a random frame."""
    d, s, r = _random_params(rng, n_cases)
    wo = _random_dirs(rng, n_cases, below=0.05)
    wi = _random_dirs(rng, n_cases, below=0.05)
    k = n_cases // 4
    mirror = wo[:k] * np.array([-1, -1, 1]) + 0.05 * rng.normal(size=(k, 3))
    wi[:k] = mirror / np.linalg.norm(mirror, axis=1, keepdims=True)
    return wi, wo, d, s, r


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """Small tensors: one intra-op thread (the pipeline's default, core.threads); with two on a loaded 2-core
    machine each elementwise op waits ~10 ms for the other thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def mi_vectorized():
    """Mitsuba with the pipeline's variant and the plugin registered; skipped where it is scalar."""
    from hybridscene.render.bsdf import register_bsdf
    from hybridscene.render.variant import use_mitsuba

    mi = use_mitsuba()
    if mi.variant().startswith("scalar"):
        pytest.skip(f"variant {mi.variant()}: the chi-square test needs a vectorized variant")
    register_bsdf()
    return mi


# ------------------------------------------------------------------------------------------- agreement
def test_torch_matches_numpy_float64():
    """Same formula: float64 torch equals the NumPy reference to 1e-9 relative on 1000 random cases
    (measured 2.2e-10, the reference's own cancellation in 1 - cos^2 at roughness ~0)."""
    rng = np.random.default_rng(10)
    wi, wo, d, s, r = _cases(rng, 1000)
    r[:50] = 0.0  # a = a_min
    q = _rotation(rng)
    wi, wo, normal = wi @ q.T, wo @ q.T, np.tile(q[:, 2], (1000, 1))
    ref = ref_brdf.eval_brdf(wi, wo, normal, d, s, r, A_MIN)
    out = brdf_torch.eval_brdf(*(_t(x) for x in (wi, wo, normal, d, s, r)), A_MIN).numpy()
    assert out.shape == (1000, 3) and out.dtype == np.float64
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=0)
    cw = brdf_torch.eval_cos_weighted(*(_t(x) for x in (wi, wo, normal, d, s, r)), A_MIN).numpy()
    np.testing.assert_allclose(cw, ref_brdf.eval_cos_weighted(wi, wo, normal, d, s, r, A_MIN), rtol=1e-9, atol=0)
    # Reciprocity, and 0 below the horizon.
    swapped = brdf_torch.eval_brdf(*(_t(x) for x in (wo, wi, normal, d, s, r)), A_MIN).numpy()
    np.testing.assert_allclose(out, swapped, rtol=1e-12)
    below = (np.sum(wi * normal, 1) <= 0) | (np.sum(wo * normal, 1) <= 0)
    assert below.sum() > 50 and np.all(out[below] == 0)


def test_torch_numpy_mitsuba_agree_float32():
    """torch (float32, world frame), NumPy (float64) and the Mitsuba plugin (float32, local frame) agree to
    1e-4 relative (|x - ref| / (|ref| + 1e-6), as tests/test_brdf.py) on 1000 random cases."""
    from hybridscene.render.bsdf import register_bsdf
    from hybridscene.render.variant import use_mitsuba

    mi = use_mitsuba()
    register_bsdf()
    rng = np.random.default_rng(11)
    n_cases = 1000
    wi, wo, d, s, r = _cases(rng, n_cases)
    wi, wo = wi.astype(np.float32), wo.astype(np.float32)
    mi_value, _ = _mi_eval_pdf(mi, _make_bsdf(mi, d, s, r), wo, wi)  # Mitsuba: si.wi = viewer, wo = light
    q = _rotation(rng)
    world = [(x.astype(np.float64) @ q.T) for x in (wi, wo)]
    normal = np.tile(q[:, 2], (n_cases, 1))
    ref = ref_brdf.eval_cos_weighted(world[0], world[1], normal, d, s, r, A_MIN)
    out = brdf_torch.eval_cos_weighted(*(_t(x, torch.float32) for x in (*world, normal, d, s, r)), A_MIN)
    assert out.dtype == torch.float32
    out = out.double().numpy()

    def rel(x, y):
        return np.abs(x - y) / (np.abs(y) + 1e-6)

    assert rel(out, ref).max() < 1e-4, rel(out, ref).max()
    assert rel(mi_value, ref).max() < 1e-4, rel(mi_value, ref).max()
    assert rel(out, mi_value).max() < 1e-4, rel(out, mi_value).max()
    assert np.all(out[(wi[:, 2] <= 0) | (wo[:, 2] <= 0)] == 0)


def test_components_match_reference():
    rng = np.random.default_rng(12)
    a = np.concatenate([[A_MIN, 0.01, 0.25, 1.0], rng.uniform(A_MIN, 1, 60)])
    w = _random_dirs(rng, len(a))
    w[:4] = [[0, 0, 1], [0.6, 0, 0.8], [1, 0, 1e-3], [0, 0, 1]]
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    n = np.tile([0.0, 0.0, 1.0], (len(a), 1))
    np.testing.assert_allclose(brdf_torch.smith_g1(_t(w), _t(n), _t(a)).numpy(), ref_brdf.smith_g1(w[:, 2], a),
                               rtol=1e-12)
    np.testing.assert_allclose(brdf_torch.beckmann_d(_t(w), _t(n), _t(a)).numpy(), ref_brdf.beckmann_d(w[:, 2], a),
                               rtol=1e-9)
    np.testing.assert_allclose(brdf_torch.beckmann_alpha(_t([0.0, 0.01, 0.5, 1.0]), A_MIN).numpy(),
                               [A_MIN, A_MIN, 0.25, 1.0])
    with pytest.raises(ValueError, match="a_min"):
        brdf_torch.beckmann_alpha(_t([0.5]), 0.0)
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        brdf_torch.eval_brdf(torch.zeros(4, 2), torch.zeros(4, 3), torch.zeros(4, 3), torch.zeros(4, 3),
                             torch.zeros(4, 3), torch.zeros(4), A_MIN)


def test_batched_shapes_broadcast():
    """Image-shaped batches (H, W, 3) with one normal and one view for all pixels."""
    rng = np.random.default_rng(13)
    wi = _t(_random_dirs(rng, 6).reshape(2, 3, 3))
    wo, n = _t([0.0, 0.6, 0.8]), _t([0.0, 0.0, 1.0])
    d, s, r = _t(rng.random((2, 3, 3))), _t(rng.random((2, 3, 3))), _t(rng.random((2, 3)))
    out = brdf_torch.eval_brdf(wi, wo, n, d, s, r, A_MIN)
    assert out.shape == (2, 3, 3)
    flat = brdf_torch.eval_brdf(wi.reshape(6, 3), wo.expand(6, 3), n.expand(6, 3), d.reshape(6, 3), s.reshape(6, 3),
                                r.reshape(6), A_MIN)
    np.testing.assert_array_equal(out.reshape(6, 3).numpy(), flat.numpy())


# ---------------------------------------------------------------------------------- gradients, float32
def test_gradcheck_float64():
    """Analytic gradients w.r.t. every input (directions, normal, colours, roughness) match finite
    differences, at generic points (roughness above sqrt(a_min), directions away from the horizon)."""
    rng = np.random.default_rng(14)
    m = 6
    wi, wo = _random_dirs(rng, m), _random_dirs(rng, m)
    wi[:, 2] += 0.3
    wo[:, 2] += 0.3
    wi[0] = -wo[0] * np.array([1, 1, -1]) + 0.05  # near the mirror direction
    n = _random_dirs(rng, m) * 0.1 + np.array([0, 0, 1.0])
    inputs = [_t(x / np.linalg.norm(x, axis=-1, keepdims=True)).requires_grad_() for x in (wi, wo, n)]
    inputs += [_t(rng.uniform(0.1, 0.9, (m, 3))).requires_grad_() for _ in range(2)]
    inputs.append(_t(rng.uniform(0.2, 0.9, m)).requires_grad_())
    assert torch.autograd.gradcheck(lambda *x: brdf_torch.eval_cos_weighted(*x, A_MIN), inputs, eps=1e-7,
                                    atol=1e-6, rtol=1e-5)


def _degenerate_directions():
    """(wi, wo) pairs: grazing (exactly, and 1e-30 .. 1e-2 above or below the horizon), mirror, retro,
    back-facing, wi = -wo, wi = wo = n."""
    pairs = []
    for e in (0.0, 1e-30, 1e-12, 1e-7, 1.2e-7, 1e-6, 1e-4, 1e-2):
        pairs += [([1, 0, e], [-1, 0, e]), ([1, 0, e], [1, 0, e]), ([1, 0, e], [0, 0, 1]), ([1, 0, e], [0.6, 0, 0.8]),
                  ([1, 0, e], [0, 1, e]), ([1, 0, -e], [-1, 0, e]), ([1, 0, e], [-1, 0, -e]),
                  ([1, 0, e], [-1, 1e-3, e]), ([1, 0, e], [-1, 0.01, e])]
    pairs += [([0, 0, 1], [0, 0, 1]), ([0, 0, 1], [0, 0, -1]), ([0.6, 0, 0.8], [-0.6, 0, -0.8]),
              ([0.6, 0, 0.8], [-0.6, 0, 0.8]), ([0.6, 0, 0.8], [-0.6, 1e-3, 0.8]), ([0, 0, -1], [0, 0, -1])]
    wi, wo = (np.array([p[i] for p in pairs], np.float64) for i in (0, 1))
    return wi / np.linalg.norm(wi, axis=1, keepdims=True), wo / np.linalg.norm(wo, axis=1, keepdims=True)


@pytest.mark.parametrize("roughness,a_min", [(0.0, 1e-3), (0.0, 1e-4), (0.02, 1e-3), (0.5, 1e-3), (1.0, 1e-3)])
def test_float32_degenerate_cases_finite_values_and_gradients(roughness, a_min):
    """Roughness 0 (a = a_min, down to 1e-4; at 1e-6 the true gradients exceed float32's range), grazing,
    back-facing: finite values and gradients in float32, in a rotated frame (below COS_MIN = 1e-7 a cosine
    counts as below the horizon)."""
    wi, wo = _degenerate_directions()
    q = _rotation(np.random.default_rng(15))
    m = len(wi)
    world = [_t(x @ q.T, torch.float32).requires_grad_() for x in (wi, wo)]
    n = _t(np.tile(q[:, 2], (m, 1)), torch.float32).requires_grad_()
    d = torch.full((m, 3), 0.5, requires_grad=True)
    s = torch.full((m, 3), 0.9, requires_grad=True)
    r = torch.full((m,), roughness, requires_grad=True)
    for fn in (brdf_torch.eval_brdf, brdf_torch.eval_cos_weighted):
        out = fn(*world, n, d, s, r, a_min)
        (out * torch.linspace(0.5, 1.5, 3)).sum().backward()
        for name, t in (("value", out), ("d/dwi", world[0].grad), ("d/dwo", world[1].grad), ("d/dn", n.grad),
                        ("d/ddiffuse", d.grad), ("d/dspecular", s.grad), ("d/droughness", r.grad)):
            assert torch.isfinite(t).all(), (fn.__name__, name, torch.nonzero(~torch.isfinite(t))[:5])
        for t in (*world, n, d, s, r):
            t.grad = None
    # Values: 0 outside the hemisphere; the reference's (on the exact float64 directions: with the float32 ones,
    # whose normal is 6e-8 off unit length, its 1 - cos^2 is off by 1e-7 and D at a = 1e-3 by 5%) where both
    # cosines are far from 0 (near grazing the float32 rounding of the directions moves D by up to 100%).
    args = [x @ q.T for x in (wi, wo)] + [np.tile(q[:, 2], (m, 1))]
    ref = ref_brdf.eval_cos_weighted(*args, d.detach().double().numpy(), s.detach().double().numpy(),
                                     np.full(m, roughness), a_min)
    out = brdf_torch.eval_cos_weighted(*world, n, d, s, r, a_min).detach().double().numpy()
    cos_i, cos_o = (np.sum(x * args[2], 1) for x in args[:2])
    inside = (cos_i > 0.5) & (cos_o > 0.5)
    assert inside.sum() == 3  # wi = wo = n, the mirror pair and its near neighbour
    np.testing.assert_allclose(out[inside], ref[inside], rtol=1e-4, atol=1e-6)
    assert np.all(out[(cos_i <= 0) | (cos_o <= 0)] == 0) and np.all(out >= 0)


# ------------------------------------------------------------------------------------------- energy
@pytest.mark.parametrize("roughness", [0.05, 0.2, 0.5, 0.8, 1.0])
def test_white_furnace(roughness):
    """Directional albedo ``int f cos_i dwi`` <= 1 within Monte Carlo error, for specular = 1 (F = 1, the
    most reflective) at several view angles, estimated with Beckmann half-vector importance sampling (the
    estimator's pdf computed here, independently of the implementation); diffuse = 1 alone gives 1."""
    gen = torch.Generator().manual_seed(16)
    m = 1 << 17
    a = max(roughness ** 2, A_MIN)
    n = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    for cos_o in (1.0, 0.7, 0.3, 0.1):
        wo = torch.tensor([math.sqrt(1 - cos_o ** 2), 0.0, cos_o], dtype=torch.float64)
        u = torch.rand(m, 2, generator=gen, dtype=torch.float64)
        tan2 = -a * a * torch.log1p(-u[:, 0])
        cos_h = 1.0 / torch.sqrt(1.0 + tan2)
        sin_h = torch.sqrt(1.0 - cos_h ** 2)
        phi = 2 * math.pi * u[:, 1]
        h = torch.stack([sin_h * torch.cos(phi), sin_h * torch.sin(phi), cos_h], -1)
        wo_h = h @ wo
        wi = 2 * wo_h[:, None] * h - wo
        d_h = torch.exp(-tan2 / a ** 2) / (math.pi * a * a * cos_h ** 4)
        pdf = d_h * cos_h / (4 * wo_h.abs().clamp(min=1e-300))
        zeros, ones = torch.zeros(m, 3, dtype=torch.float64), torch.ones(m, 3, dtype=torch.float64)
        value = brdf_torch.eval_cos_weighted(wi, wo.expand(m, 3), n.expand(m, 3), zeros, ones,
                                             torch.full((m,), float(roughness), dtype=torch.float64), A_MIN)[:, 0]
        x = torch.where(wo_h > 0, value / pdf, torch.zeros_like(value))
        albedo, err = x.mean().item(), x.std().item() / math.sqrt(m)
        assert albedo <= 1.0 + 4 * err + 1e-3, (cos_o, albedo, err)
        assert albedo > 0.3, (cos_o, albedo)  # not vacuous: most of the energy is reflected
    # The diffuse part alone (F0 = 0 still reflects at grazing angles, so it is the difference of two
    # evaluations): int diffuse cos / pi = diffuse; the weight f cos / pdf of cosine-weighted samples is 1.
    u = torch.rand(4096, 2, generator=gen, dtype=torch.float64)
    wi = torch.stack([torch.sqrt(u[:, 0]) * torch.cos(2 * math.pi * u[:, 1]),
                      torch.sqrt(u[:, 0]) * torch.sin(2 * math.pi * u[:, 1]), torch.sqrt(1 - u[:, 0])], -1)
    wo = torch.tensor([0.3, 0.0, math.sqrt(0.91)], dtype=torch.float64)
    zero, one = torch.zeros(3, dtype=torch.float64), torch.ones(3, dtype=torch.float64)
    r = torch.tensor(float(roughness), dtype=torch.float64)
    value = brdf_torch.eval_cos_weighted(wi, wo, n, one, zero, r, A_MIN) \
        - brdf_torch.eval_cos_weighted(wi, wo, n, zero, zero, r, A_MIN)
    np.testing.assert_allclose((value / (wi[:, 2:] / math.pi)).numpy(), 1.0, rtol=1e-9)


# ------------------------------------------------------------------------- sampling (chi-square tests)
class LobeDomain:
    """A ``mitsuba.chi2`` domain that resolves sharp lobes: polar coordinates about ``axis`` (local frame),
    x = azimuth in [-pi, pi], y in [0, 1] with the polar angle ``theta(y) = theta0 (exp(y L) - 1)``,
    ``L = log(1 + pi / theta0)``: the whole sphere, with cells of ~``theta0 * L / res`` near the axis,
    growing geometrically away from it. Not area-preserving: :meth:`jacobian` is ``dw / (dx dy)``, by which
    the pdf is multiplied (``ChiSquareTest`` integrates ``pdf_func`` over parameter cells)."""

    def __init__(self, mi, axis, theta0):
        self.mi = mi
        self.frame = mi.Frame3f(mi.Vector3f(axis))
        self.theta0, self.log_range = theta0, math.log1p(math.pi / theta0)

    def bounds(self):
        return self.mi.ScalarBoundingBox2f([-math.pi, 0.0], [math.pi, 1.0])

    def aspect(self):
        return 1.0  # res x res cells

    def map_forward(self, p):
        import drjit as dr

        theta = self.theta0 * (dr.exp(p.y * self.log_range) - 1.0)
        s, c = dr.sincos(theta)
        sp, cp = dr.sincos(p.x)
        return self.frame.to_world(self.mi.Vector3f(s * cp, s * sp, c))

    def _polar(self, w):
        import drjit as dr

        v = self.frame.to_local(w)
        return dr.atan2(dr.sqrt(v.x * v.x + v.y * v.y), v.z), v

    def map_backward(self, w):
        import drjit as dr

        theta, v = self._polar(w)
        return self.mi.Vector2f(dr.atan2(v.y, v.x), dr.log(1.0 + theta / self.theta0) / self.log_range)

    def jacobian(self, w):
        import drjit as dr

        theta, _ = self._polar(w)
        return dr.sin(theta) * self.log_range * (theta + self.theta0)


def _chi2(mi, bsdf, wi, a, sample_from=None):
    """Run ``ChiSquareTest`` + ``BSDFAdapter`` for the BSDF dict ``bsdf`` seen from local ``wi`` on a
    :class:`LobeDomain` about the mirror direction with ``theta0 = a``; samples from ``sample_from`` when given
    (a negative control). The pdf counts only the upper hemisphere (where samples can have a non-zero weight;
    Mitsuba's ``roughplastic`` reports a non-zero pdf below the horizon, which fails any histogram)."""
    import drjit as dr
    from mitsuba.chi2 import BSDFAdapter, ChiSquareTest

    domain = LobeDomain(mi, [-wi[0], -wi[1], wi[2]], a)
    sample_func, pdf = BSDFAdapter(bsdf["type"], bsdf, wi=wi)
    if sample_from is not None:
        sample_func, _ = BSDFAdapter(sample_from["type"], sample_from, wi=wi)

    def pdf_func(w):
        return dr.select(w.z > 0, pdf(w), 0.0) * domain.jacobian(w)

    # res 101 (the default) on the lobe domain; ires 16 so that cells cut by the horizon (a = 1 at normal
    # incidence) integrate accurately (ires 4 and 8 reject Mitsuba's roughconductor there, 16 accepts it).
    test = ChiSquareTest(domain=domain, sample_func=sample_func, pdf_func=pdf_func, sample_dim=3, res=101, ires=16,
                         sample_count=1_000_000, seed=0)
    return test.run(significance_level=0.01, test_count=CHI2_TESTS, quiet=True), test


CHI2_ROUGHNESS = (0.05, 0.2, 0.5, 1.0)
CHI2_COS_I = (1.0, 0.5)
CHI2_TESTS = len(CHI2_ROUGHNESS) * len(CHI2_COS_I) * 2  # the project BSDF's tests (Sidak correction)


@pytest.mark.requires_vectorized
@pytest.mark.parametrize("roughness", CHI2_ROUGHNESS)
def test_bsdf_sampling_chi2(mi_vectorized, roughness):
    """The plugin's sample() is distributed as its pdf(): pure specular (diffuse 0) and with a diffuse part,
    at normal and 60-degree incidence. The settings are discriminative: Mitsuba's roughconductor and
    roughplastic (Beckmann, same alpha) pass side by side, and sampling roughconductor at 1.05 alpha
    against the pdf of alpha is rejected. With the default SphericalDomain (res 101, ires 4) Mitsuba's own
    plugins fail at alpha 0.0025 and 0.04: cells of ~0.1 rad cannot resolve those lobes."""
    mi = mi_vectorized
    a = max(roughness ** 2, A_MIN)
    for cos_i in CHI2_COS_I:
        wi = [math.sqrt(1.0 - cos_i ** 2), 0.0, cos_i]
        rgb = {"type": "rgb", "value": [0.5, 0.2, 0.1]}
        cases = {
            "cook_torrance specular": {"type": "cook_torrance", "diffuse": 0.0, "specular": 0.5,
                                       "roughness": roughness, "a_min": A_MIN},
            "cook_torrance diffuse+specular": {"type": "cook_torrance", "diffuse": rgb, "specular": 0.04,
                                               "roughness": roughness, "a_min": A_MIN},
            "control roughconductor": {"type": "roughconductor", "distribution": "beckmann", "alpha": a},
            "control roughplastic": {"type": "roughplastic", "distribution": "beckmann", "alpha": a},
        }
        for name, bsdf in cases.items():
            ok, test = _chi2(mi, bsdf, wi, a)
            assert ok, f"{name}, roughness {roughness}, cos_i {cos_i}: {test.messages}"
        wider = {"type": "roughconductor", "distribution": "beckmann", "alpha": 1.05 * a}
        ok, test = _chi2(mi, cases["control roughconductor"], wi, a, sample_from=wider)
        assert not ok, f"negative control (alpha x 1.05) accepted at roughness {roughness}: {test.messages}"
