"""The project BRDF: NumPy reference (core/brdf.py) and the Mitsuba plugin (render/bsdf.py) agree.

Mitsuba directions are local (normal +z); its ``si.wi`` is the reference's ``wo`` (viewer) and its ``wo``
the reference's ``wi`` (light). Mitsuba ``eval`` = reference ``eval_cos_weighted``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hybridscene.core.brdf import beckmann_d, eval_brdf, eval_cos_weighted

A_MIN = 1e-3
BACKENDS = ("scalar_rgb", "llvm_ad_rgb", "cuda_ad_rgb")


# ----------------------------------------------------------------------------------------------- helpers
def _random_dirs(rng, n, below=0.0):
    """(n, 3) unit vectors in the upper hemisphere (a fraction ``below`` mirrored below it)."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v[:, 2] = np.abs(v[:, 2])
    v[rng.random(n) < below, 2] *= -1
    return v


def _random_params(rng, n):
    diffuse = rng.random((n, 3)).astype(np.float32)
    specular = rng.random((n, 3)).astype(np.float32)
    roughness = rng.random(n).astype(np.float32)
    return diffuse, specular, roughness


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.fixture(params=BACKENDS)
def mi(request):
    """Mitsuba with the variant ``request.param`` set and the plugin registered; skipped when unusable."""
    from hybridscene.render.variant import probe_variant

    ok, why = probe_variant(request.param)
    if not ok:
        pytest.skip(f"{request.param}: {why}")
    import mitsuba

    previous = mitsuba.variant()
    mitsuba.set_variant(request.param)
    from hybridscene.render.bsdf import register_bsdf

    register_bsdf()
    yield mitsuba
    if previous is not None:
        mitsuba.set_variant(previous)  # leave the process as other tests found it


def _bitmap(mi, values):
    """(N, C) float32 -> an N x 1 nearest-neighbour raw bitmap texture (lane i reads texel i)."""
    arr = np.ascontiguousarray(np.asarray(values, dtype=np.float32).reshape(1, len(values), -1))
    return {"type": "bitmap", "bitmap": mi.Bitmap(arr), "raw": True, "filter_type": "nearest",
            "wrap_mode": "clamp"}


def _make_bsdf(mi, diffuse, specular, roughness, a_min=A_MIN):
    return mi.load_dict({"type": "cook_torrance", "diffuse": _bitmap(mi, diffuse), "specular": _bitmap(mi, specular),
                         "roughness": _bitmap(mi, roughness), "a_min": a_min})


def _vectorized(mi):
    return not mi.variant().startswith("scalar")


def _interaction(mi, wi, i=None):
    """SurfaceInteraction with local ``wi`` (N, 3) and uv on texel centres (lane ``i`` only in scalar)."""
    import drjit as dr

    n = len(wi)
    u = (np.arange(n) + 0.5) / n
    if i is None:
        si = dr.zeros(mi.SurfaceInteraction3f, n)
        si.wi = mi.Vector3f(*wi.T.astype(np.float32))
        si.uv = mi.Point2f(u.astype(np.float32), np.full(n, 0.5, np.float32))
    else:
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi = mi.ScalarVector3f(*wi[i].astype(np.float32).tolist())
        si.uv = mi.ScalarPoint2f(float(u[i]), 0.5)
    return si


def _mi_eval_pdf(mi, bsdf, wi, wo):
    """Mitsuba (value (N, 3), pdf (N,)) for local viewer directions ``wi`` and light directions ``wo``."""
    ctx = mi.BSDFContext()
    if _vectorized(mi):
        value, pdf = bsdf.eval_pdf(ctx, _interaction(mi, wi), mi.Vector3f(*wo.T.astype(np.float32)))
        return np.array(value).T.reshape(-1, 3), np.array(pdf).reshape(-1)
    out = [bsdf.eval_pdf(ctx, _interaction(mi, wi, i), mi.ScalarVector3f(*wo[i].astype(np.float32).tolist()))
           for i in range(len(wi))]
    return np.array([list(v) for v, _ in out]), np.array([p for _, p in out])


def _mi_sample(mi, bsdf, wi, s1, s2):
    """Mitsuba sample(): (wo (N, 3), pdf (N,), weight (N, 3)) for local ``wi`` (N, 3) and samples."""
    ctx = mi.BSDFContext()
    if _vectorized(mi):
        bs, w = bsdf.sample(ctx, _interaction(mi, wi), mi.Float(s1.astype(np.float32)),
                            mi.Point2f(*s2.T.astype(np.float32)))
        return np.array(bs.wo).T.reshape(-1, 3), np.array(bs.pdf).reshape(-1), np.array(w).T.reshape(-1, 3)
    wos, pdfs, ws = [], [], []
    for i in range(len(wi)):
        bs, w = bsdf.sample(ctx, _interaction(mi, wi, i), float(s1[i]), mi.ScalarPoint2f(*s2[i].tolist()))
        wos.append(list(bs.wo)), pdfs.append(bs.pdf), ws.append(list(w))
    return np.array(wos), np.array(pdfs), np.array(ws)


def _hemisphere_grid(n_theta, n_phi):
    """Midpoint grid on the upper hemisphere: ((n_theta * n_phi, 3) directions, (n_theta * n_phi,) solid angles)."""
    theta = (np.arange(n_theta) + 0.5) * (np.pi / 2 / n_theta)
    phi = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    dw = (np.sin(t) * (np.pi / 2 / n_theta) * (2 * np.pi / n_phi)).reshape(-1)
    return d, dw


# ------------------------------------------------------------------------------------- NumPy reference
def test_reference_normal_incidence_closed_form():
    n = np.array([[0.0, 0.0, 1.0]])
    d, s, r = np.array([[0.2, 0.5, 0.8]]), np.array([[0.04, 0.3, 0.9]]), np.array([0.5])
    a = 0.25
    # wi = wo = n: D = 1 / (pi a^2), G = 1, F = F0, cos_i = cos_o = 1.
    expected = d / np.pi + s / (4 * np.pi * a * a)
    np.testing.assert_allclose(eval_brdf(n, n, n, d, s, r, A_MIN), expected, rtol=1e-12)


def test_reference_zero_below_horizon_reciprocal_and_finite():
    rng = np.random.default_rng(1)
    n_dirs = 2000
    q = _rotation(rng)
    wi, wo = _random_dirs(rng, n_dirs, below=0.2) @ q.T, _random_dirs(rng, n_dirs, below=0.2) @ q.T
    normal = np.tile(q[:, 2], (n_dirs, 1))
    d, s, r = _random_params(rng, n_dirs)
    r[:100] = 0.0  # a = a_min
    f = eval_brdf(wi, wo, normal, d, s, r, A_MIN)
    assert np.all(np.isfinite(f)) and np.all(f >= 0)
    below = (np.sum(wi * normal, 1) <= 0) | (np.sum(wo * normal, 1) <= 0)
    assert below.any() and np.all(f[below] == 0)
    np.testing.assert_allclose(f, eval_brdf(wo, wi, normal, d, s, r, A_MIN), rtol=1e-12)
    # Grazing and mirror configurations with a tiny a stay finite.
    graze = np.array([[1.0, 0.0, 1e-9], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    f = eval_brdf(graze, graze[[0, 0, 2]], np.tile([0.0, 0.0, 1.0], (3, 1)), d[:3], s[:3], np.zeros(3), 1e-7)
    assert np.all(np.isfinite(f))
    with pytest.raises(ValueError):
        eval_brdf(wi, wo, normal, d, s, r, 0.0)


def test_reference_beckmann_normalised():
    """Integral of D(h) cos(theta_h) over the hemisphere is 1."""
    h, dw = _hemisphere_grid(4000, 8)
    for a in (0.05, 0.3, 1.0):
        total = np.sum(beckmann_d(h[:, 2], np.full(len(h), a)) * h[:, 2] * dw)
        assert abs(total - 1.0) < 1e-3, (a, total)


# ------------------------------------------------------------------------------ Mitsuba vs reference
def test_mitsuba_eval_matches_reference(mi):
    rng = np.random.default_rng(2)
    n_dirs = 1000
    d, s, r = _random_params(rng, n_dirs)
    wi = _random_dirs(rng, n_dirs, below=0.05).astype(np.float32)
    wo = _random_dirs(rng, n_dirs, below=0.05).astype(np.float32)
    # A quarter of the light directions near the mirror direction, where the specular lobe matters.
    k = n_dirs // 4
    mirror = wi[:k] * np.array([-1, -1, 1]) + 0.05 * rng.normal(size=(k, 3))
    wo[:k] = (mirror / np.linalg.norm(mirror, axis=1, keepdims=True)).astype(np.float32)
    value, pdf = _mi_eval_pdf(mi, _make_bsdf(mi, d, s, r), wi, wo)
    # The reference runs in world space: rotate the local frame.
    q = _rotation(rng)
    ref = eval_cos_weighted(wo.astype(np.float64) @ q.T, wi.astype(np.float64) @ q.T, np.tile(q[:, 2], (n_dirs, 1)),
                            d, s, r, A_MIN)
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(pdf))
    rel = np.abs(value - ref) / (np.abs(ref) + 1e-6)
    assert rel.max() < 1e-4, (rel.max(), np.argmax(rel.max(axis=1)))
    assert np.all(value[(wi[:, 2] <= 0) | (wo[:, 2] <= 0)] == 0)
    assert np.all(pdf >= 0)


def test_mitsuba_rgb_roughness_uses_channel_mean(mi):
    rng = np.random.default_rng(3)
    n_dirs = 64
    d, s, _ = _random_params(rng, n_dirs)
    r3 = rng.random((n_dirs, 3)).astype(np.float32)
    wi, wo = _random_dirs(rng, n_dirs), _random_dirs(rng, n_dirs)
    value, _ = _mi_eval_pdf(mi, _make_bsdf(mi, d, s, r3), wi, wo)
    ref = eval_cos_weighted(wo, wi, np.tile([0.0, 0.0, 1.0], (n_dirs, 1)), d, s, r3.mean(axis=1), A_MIN)
    np.testing.assert_allclose(value, ref, rtol=1e-4, atol=1e-6)


def test_mitsuba_degenerate_cases_finite(mi):
    """Grazing, back-facing and mirror directions with roughness 0 (a = a_min) give finite values."""
    wi = np.array([[1.0, 0.0, 0.0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 1e-7]])
    wo = np.array([[-1.0, 0.0, 0.0], [-0.6, 0.0, 0.8], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 1e-7]])
    ones = np.ones((len(wi), 3), np.float32)
    bsdf = _make_bsdf(mi, 0.5 * ones, 0.5 * ones, np.zeros(len(wi), np.float32), a_min=1e-6)
    value, pdf = _mi_eval_pdf(mi, bsdf, wi, wo)
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(pdf))
    assert np.all(value[[0, 3]] == 0)
    rng = np.random.default_rng(4)
    wo_s, pdf_s, weight = _mi_sample(mi, bsdf, wi, rng.random(len(wi)), rng.random((len(wi), 2)))
    assert np.all(np.isfinite(wo_s)) and np.all(np.isfinite(pdf_s)) and np.all(np.isfinite(weight))
    with pytest.raises(Exception, match="a_min"):
        mi.load_dict({"type": "cook_torrance"})


# ------------------------------------------------------------------------------ sampling and energy
@pytest.mark.parametrize("roughness,cos_i", [(0.3, 1.0), (0.6, 0.5), (1.0, 0.15)])
def test_sampling_estimates_albedo_and_pdf_normalised(mi, roughness, cos_i):
    n_samples = 1 << 17 if _vectorized(mi) else 1 << 13
    rng = np.random.default_rng(5)
    d = np.array([0.3, 0.5, 0.7], np.float32)
    s = np.array([0.9, 0.5, 0.04], np.float32)
    sin_i = np.sqrt(1 - cos_i * cos_i)
    view = np.array([sin_i, 0.0, cos_i])
    # Reference albedo: integral of f cos over the hemisphere with the NumPy reference on a fine grid.
    grid, dw = _hemisphere_grid(600, 1200)
    g = len(grid)
    ref_f = eval_cos_weighted(grid, np.tile(view, (g, 1)), np.tile([0.0, 0.0, 1.0], (g, 1)), np.tile(d, (g, 1)),
                              np.tile(s, (g, 1)), np.full(g, roughness), A_MIN)
    albedo = np.sum(ref_f * dw[:, None], axis=0)
    # sample() weights average to the albedo.
    bsdf = _make_bsdf(mi, np.tile(d, (n_samples, 1)), np.tile(s, (n_samples, 1)),
                      np.full(n_samples, roughness, np.float32))
    wo, pdf, weight = _mi_sample(mi, bsdf, np.tile(view, (n_samples, 1)), rng.random(n_samples),
                                 rng.random((n_samples, 2)))
    assert np.all(np.isfinite(weight)) and np.all(weight >= 0)
    estimate = weight.mean(axis=0)
    tol = 0.015 if _vectorized(mi) else 0.04
    np.testing.assert_allclose(estimate, albedo, rtol=tol)
    # The pdf sample() reports equals pdf() at the sampled direction, and eval/pdf equals the weight.
    m = min(n_samples, 2048)
    value_m, pdf_m = _mi_eval_pdf(mi, _make_bsdf(mi, np.tile(d, (m, 1)), np.tile(s, (m, 1)),
                                                 np.full(m, roughness, np.float32)), np.tile(view, (m, 1)), wo[:m])
    np.testing.assert_allclose(pdf[:m], pdf_m, rtol=1e-4, atol=1e-6)
    ok = pdf_m > 0
    np.testing.assert_allclose(weight[:m][ok], value_m[ok] / pdf_m[ok, None], rtol=1e-3, atol=1e-6)
    # The pdf integrates to the fraction of samples that land above the horizon (specular samples
    # reflected below it are rejected), and that fraction is close to 1.
    if _vectorized(mi):
        grid_m, dw_m = _hemisphere_grid(300, 600)
        k = len(grid_m)
        _, pdf_grid = _mi_eval_pdf(mi, _make_bsdf(mi, np.tile(d, (k, 1)), np.tile(s, (k, 1)),
                                                  np.full(k, roughness, np.float32)), np.tile(view, (k, 1)), grid_m)
        total = np.sum(pdf_grid * dw_m)
        valid = np.mean(pdf > 0)
        assert abs(total - valid) < 0.01, (total, valid)
        assert 0.8 < total <= 1.0 + 1e-3


# -------------------------------------------------------------------------------------------- render
def test_render_sphere_under_constant_emitter():
    from hybridscene.render.bsdf import register_bsdf
    from hybridscene.render.variant import use_mitsuba

    mi = use_mitsuba()
    register_bsdf()
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 4},
        "light": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        "ball": {"type": "sphere", "bsdf": {"type": "cook_torrance",
                                            "diffuse": {"type": "rgb", "value": [0.6, 0.4, 0.2]},
                                            "specular": 0.04, "roughness": 0.3, "a_min": A_MIN}},
        "cam": {"type": "perspective", "fov": 30,
                "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                "film": {"type": "hdrfilm", "width": 16, "height": 16},
                "sampler": {"type": "independent", "sample_count": 32, "seed": 0}},
    })
    img = np.array(mi.render(scene, seed=0))[..., :3]
    assert img.shape == (16, 16, 3) and np.all(np.isfinite(img))
    centre = img[5:11, 5:11].mean(axis=(0, 1))
    # Under a white furnace the sphere shows roughly its albedo: diffuse plus a few percent of Fresnel.
    assert np.all(centre > np.array([0.6, 0.4, 0.2]) * 0.9) and np.all(centre < np.array([0.6, 0.4, 0.2]) + 0.15)
    assert np.allclose(img[0, 0], 1.0, atol=1e-3)  # background corner sees the emitter
