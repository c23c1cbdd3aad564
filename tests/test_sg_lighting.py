"""Spherical-Gaussian and point-light shading (materials/sg_lighting.py): the closed forms, the SG shading
against numerical integration of the exact BRDF under the same light, float32 safety, gradients, and the
seeded point-light directions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hybridscene.core import brdf as ref_brdf
from hybridscene.materials import sg_lighting as sg
from hybridscene.materials.brdf_torch import beckmann_alpha, eval_cos_weighted

A_MIN = 1e-3
F64 = torch.float64


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """One intra-op thread (see tests/test_brdf_torch.py)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _cap(axis, cos_t, phi):
    """Unit directions (..., 3) at polar cosine ``cos_t`` and azimuth ``phi`` about unit ``axis`` (..., 3)."""
    t1, t2 = sg._tangent_frame(axis)
    sin_t = torch.sqrt(torch.clamp(1 - cos_t * cos_t, min=0))
    return (sin_t * torch.cos(phi))[..., None] * t1 + (sin_t * torch.sin(phi))[..., None] * t2 + cos_t[..., None] * axis


def _reference(n, wo, diffuse, specular, roughness, axis, sharpness, amplitude, gen, m=1 << 13):
    """Monte Carlo ``int L(wi) f(wi, wo) cos_i dwi`` of the exact BRDF under one SG light per configuration:
    ((B, 3) total, (B, 3) standard error, (B, 3) diffuse part), float64, ``m`` samples each.

    Samples come from an equal mixture of the SG light (exact inversion), Beckmann half vectors reflected
    about ``wo`` and the cosine lobe; each is weighted by the mixture's pdf (unbiased, and no lobe is missed
    whatever the sharpness of the light or the roughness)."""
    b = n.shape[0]
    n_, wo_ = n[:, None], wo[:, None]
    lam = sharpness[:, None].clamp(min=1e-4)
    a = beckmann_alpha(roughness, A_MIN)[:, None]
    u = torch.rand(b, m, 3, generator=gen, dtype=F64)
    phi = 2 * math.pi * u[..., 1]
    w_light = _cap(axis[:, None].expand(b, m, 3), 1 + torch.log1p(-u[..., 0] * -torch.expm1(-2 * lam)) / lam, phi)
    tan2 = -a * a * torch.log1p(-u[..., 0])
    h = _cap(n_.expand(b, m, 3), 1 / torch.sqrt(1 + tan2), phi)
    w_spec = 2 * (h * wo_).sum(-1, keepdim=True) * h - wo_
    w_cos = _cap(n_.expand(b, m, 3), torch.sqrt(u[..., 0]), phi)
    k = (u[..., 2] * 3).long()[..., None]
    wi = torch.where(k == 0, w_light, torch.where(k == 1, w_spec, w_cos))
    pdf_light = lam * torch.exp(lam * ((wi * axis[:, None]).sum(-1) - 1)) / (2 * math.pi * -torch.expm1(-2 * lam))
    hh = torch.nn.functional.normalize(wi + wo_, dim=-1)
    c = (hh * n_).sum(-1).clamp(min=1e-12)
    d_h = torch.exp(-(1 - c * c) / (c * c * a * a)) / (math.pi * a * a * c ** 4)
    pdf_spec = d_h * c / (4 * (hh * wo_).sum(-1).abs().clamp(min=1e-12))
    cos_i = (wi * n_).sum(-1)
    pdf = (pdf_light + pdf_spec + cos_i.clamp(min=0) / math.pi) / 3
    light = sg.sg_eval(wi, axis[:, None], sharpness[:, None], amplitude[:, None])
    f_cos = eval_cos_weighted(wi, wo_, n_, diffuse[:, None], specular[:, None], roughness[:, None], A_MIN)
    x = torch.where(pdf[..., None] > 0, light * f_cos / pdf[..., None], torch.zeros_like(f_cos))
    xd = torch.where((cos_i > 0)[..., None], light * diffuse[:, None] * cos_i[..., None] / math.pi / pdf[..., None],
                     torch.zeros_like(f_cos))
    return x.mean(1), x.std(1) / math.sqrt(m), xd.mean(1)


def _configurations(gen, b):
    """``b`` random shading configurations: normals anywhere, views with cos_o in [0.1, 1], roughness in
    [0, 1], one SG light of sharpness log-uniform in [0.1, 300], above the horizon (l . n >= 0.2), for half of
    them within ~45 degrees of the mirror direction."""
    def rand(*s):
        return torch.rand(*s, generator=gen, dtype=F64)

    n = torch.nn.functional.normalize(torch.randn(b, 3, generator=gen, dtype=F64), dim=-1)
    wo = _cap(n, 0.1 + 0.9 * rand(b), 2 * math.pi * rand(b))
    mirror = 2 * (wo * n).sum(-1, keepdim=True) * n - wo
    near = _cap(mirror, 1 - 0.3 * rand(b), 2 * math.pi * rand(b))
    anywhere = _cap(n, 0.2 + 0.8 * rand(b), 2 * math.pi * rand(b))
    use_near = ((torch.arange(b) % 2 == 0) & ((near * n).sum(-1) >= 0.2))[:, None]
    axis = torch.where(use_near, near, anywhere)
    sharpness = torch.exp(math.log(0.1) + math.log(3000) * rand(b))
    return dict(n=n, wo=wo, diffuse=rand(b, 3), specular=rand(b, 3), roughness=rand(b), axis=axis,
                sharpness=sharpness, amplitude=0.5 + rand(b, 3))


def _shade(c, **over):
    c = {**c, **over}
    return sg.shade_sg(c["n"], c["wo"], c["diffuse"], c["specular"], c["roughness"], A_MIN, c["axis"][:, None],
                       c["sharpness"][:, None], c["amplitude"][:, None])


# ------------------------------------------------------------------------------------------ closed forms
def test_sg_closed_forms_against_quadrature():
    """SG integral, product and the renormalised Beckmann lobe, against a fine midpoint grid."""
    from test_brdf import _hemisphere_grid

    up, dw_up = (torch.as_tensor(x, dtype=F64) for x in _hemisphere_grid(2000, 200))
    grid = torch.cat([up, up * torch.tensor([1.0, 1.0, -1.0], dtype=F64)])  # the whole sphere
    dw = torch.cat([dw_up, dw_up])
    z = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    for lam in (0.0, 0.5, 3.0, 50.0):
        lam_t = torch.tensor(lam, dtype=F64)
        numeric = (torch.exp(lam_t * (grid @ z - 1)) * dw).sum()
        assert abs(sg.sg_integral(lam_t) - numeric) < 1e-4 * numeric, lam
    a1 = torch.nn.functional.normalize(torch.tensor([0.3, 0.1, 1.0], dtype=F64), dim=0)
    a2 = torch.nn.functional.normalize(torch.tensor([-0.5, 0.2, 0.8], dtype=F64), dim=0)
    axis, lam, log_scale = sg.sg_product(a1, torch.tensor(7.0, dtype=F64), a2, torch.tensor(20.0, dtype=F64))
    pointwise = torch.exp(7.0 * (grid @ a1 - 1) + 20.0 * (grid @ a2 - 1))
    np.testing.assert_allclose((torch.exp(log_scale) * torch.exp(lam * (grid @ axis - 1))).numpy(), pointwise.numpy(),
                               rtol=1e-10, atol=1e-300)
    # The Beckmann lobe: int D cos_h = 1 over the hemisphere after renormalisation; with Wang's amplitude
    # 1 / (pi a^2) it is 0.875 at a = 0.5 (the number); for small a the two agree.
    for r in (0.2, 0.5, math.sqrt(0.5), 1.0):
        lam_d, mu_d = sg.beckmann_sg(torch.tensor(r, dtype=F64), A_MIN)
        energy = (mu_d * torch.exp(lam_d * (up[:, 2] - 1)) * up[:, 2] * dw_up).sum()
        assert abs(energy - 1) < 1e-3, (r, energy)
    lam_d, mu_d = sg.beckmann_sg(torch.tensor(math.sqrt(0.5), dtype=F64), A_MIN)
    assert abs(1 / (math.pi * 0.25) / mu_d - 0.875) < 1e-3
    lam_d, mu_d = sg.beckmann_sg(torch.tensor(0.0, dtype=F64), A_MIN)
    assert lam_d == 2 / A_MIN ** 2 and abs(mu_d * math.pi * A_MIN ** 2 - 1) < 1e-5


def test_shade_sg_sums_lights_and_broadcasts():
    gen = torch.Generator().manual_seed(20)
    c = _configurations(gen, 8)
    two = sg.shade_sg(c["n"], c["wo"], c["diffuse"], c["specular"], c["roughness"], A_MIN,
                      torch.stack([c["axis"], c["axis"].flip(0)], 1), torch.stack([c["sharpness"], c["sharpness"]], 1),
                      torch.stack([c["amplitude"], 2 * c["amplitude"]], 1))
    one = _shade(c) + _shade(c, axis=c["axis"].flip(0), amplitude=2 * c["amplitude"])
    np.testing.assert_allclose(two.numpy(), one.numpy(), rtol=1e-12)
    # One light for an (H, W) image of surface points.
    img = sg.shade_sg(c["n"].reshape(2, 4, 3), c["wo"].reshape(2, 4, 3), c["diffuse"].reshape(2, 4, 3),
                      c["specular"].reshape(2, 4, 3), c["roughness"].reshape(2, 4), A_MIN, c["axis"][:1],
                      c["sharpness"][:1], c["amplitude"][:1])
    assert img.shape == (2, 4, 3)


# ----------------------------------------------------------------------------- against integration
def test_shade_sg_against_numerical_integration():
    """SG shading vs Monte Carlo integration of the exact BRDF under the same SG light (128 seeded random
    configurations, 8192 mixture samples each, median standard error 1.1%); relative error per
    configuration (worst channel). Measured with 1024 configurations (same generator, seed 0; MC error
    median 1.3%):

    ==========================  ======  =====  =====
    part, configurations        median  q90    max
    ==========================  ======  =====  =====
    total, all                  0.083   0.36   16
    total, roughness < 0.3      0.040   0.095  0.46
    total, roughness >= 0.5     0.15    0.46   1.4
    diffuse part, all           0.065   0.125  0.29
    ==========================  ======  =====  =====

    The large errors are rough materials seen at grazing angles (one isotropic lobe with the shadowing taken
    at its axis) and roughness near 1 under sharp lights (the renormalised lobe's peak is 1.76 x Beckmann's).
    The bounds below leave room for the sampling spread of 128 configurations (seeds 1-3: total median
    0.079-0.088, q90 0.28-0.39; roughness < 0.3 median 0.029-0.045, q90 0.08-0.12; diffuse max 0.25-0.34).
    """
    gen = torch.Generator().manual_seed(21)
    c = _configurations(gen, 128)
    ref, err, ref_d = _reference(**c, gen=gen)
    out = _shade(c)
    out_d = out - _shade(c, diffuse=torch.zeros_like(c["diffuse"]))
    assert torch.median(err / ref) < 0.02

    def rel(x, y):
        return ((x - y).abs() / y).max(-1).values

    total, diffuse = rel(out, ref), rel(out_d, ref_d)
    smooth = total[c["roughness"] < 0.3]
    assert total.median() < 0.12 and total.quantile(0.9) < 0.5, (total.median(), total.quantile(0.9))
    assert smooth.median() < 0.07 and smooth.quantile(0.9) < 0.18, (smooth.median(), smooth.quantile(0.9))
    assert diffuse.median() < 0.09 and diffuse.max() < 0.4, (diffuse.median(), diffuse.max())


def test_sharp_lobes_exact_limits():
    """Where the approximations become exact: a mirror-like material under a broad light sees the light at the
    mirror direction (within 0.5% plus 4 standard errors of the integration, per configuration), and a diffuse
    surface under a sharp light gets the irradiance E = 2 pi mu / lam * cos (measured within 0.07%)."""
    gen = torch.Generator().manual_seed(22)
    c = _configurations(gen, 32)
    zero = torch.zeros_like(c["diffuse"])
    # Mirror-like: roughness 0 (a = 1e-3), light sharpness <= 30.
    sharp = _shade(c, roughness=torch.zeros(32, dtype=F64), diffuse=zero, sharpness=c["sharpness"].clamp(max=30))
    ref, err, _ = _reference(**{**c, "roughness": torch.zeros(32, dtype=F64), "diffuse": zero,
                                "sharpness": c["sharpness"].clamp(max=30)}, gen=gen)
    assert ((sharp - ref).abs() <= 0.005 * ref + 4 * err).all()
    # Diffuse under a sharp light above the horizon.
    lam = torch.full((32,), 1e4, dtype=F64)
    cos_l = (c["axis"] * c["n"]).sum(-1, keepdim=True)
    lit = _shade(c, sharpness=lam, specular=zero) - _shade(c, sharpness=lam, specular=zero, diffuse=zero)
    expected = c["diffuse"] / math.pi * c["amplitude"] * 2 * math.pi / 1e4 * cos_l
    np.testing.assert_allclose(lit.numpy(), expected.numpy(), rtol=3e-3)


# ------------------------------------------------------------------------------ float32 and gradients
def test_float32_degenerate_cases_finite():
    """float32: roughness 0 (sharpness 2e6), grazing and back-facing views, lights below the horizon, sharpness
    0 and 1e5: finite values and gradients; 0 for back-facing views; float32 within 1e-3 of float64."""
    cos_o = torch.tensor([1.0, 0.5, 1e-3, 1e-6, 1e-8, 0.0, -0.5, 0.7])
    wo = torch.stack([torch.sqrt(1 - cos_o ** 2), torch.zeros(8), cos_o], -1)
    n = torch.tensor([0.0, 0.0, 1.0]).expand(8, 3)
    light = torch.nn.functional.normalize(torch.tensor([[-0.6, 0, 0.8], [0, 0, 1], [-1, 0, 1e-3], [1, 0, -0.5],
                                                        [0, 0, -1], [-1, 0, 0.0], [0.3, 0.3, 0.9], [-0.7, 0, 0.7]]),
                                          dim=-1)
    for roughness in (0.0, 0.5, 1.0):
        for lam in (0.0, 1.0, 100.0, 1e5):
            inputs = [wo.clone().requires_grad_(), n.clone().requires_grad_(), torch.full((8, 3), 0.5).requires_grad_(),
                      torch.full((8, 3), 0.9).requires_grad_(), torch.full((8,), roughness).requires_grad_(),
                      light[:, None].clone().requires_grad_(), torch.full((8, 1), lam).requires_grad_(),
                      torch.ones(8, 1, 3).requires_grad_()]
            out = sg.shade_sg(inputs[1], inputs[0], *inputs[2:5], A_MIN, *inputs[5:])
            out.sum().backward()
            assert torch.isfinite(out).all() and (out >= 0).all(), (roughness, lam, out)
            assert torch.all(out[5:7] == 0)
            for i, t in enumerate(inputs):
                assert torch.isfinite(t.grad).all(), (roughness, lam, i, t.grad)
            out64 = sg.shade_sg(*(x.detach().double() for x in (inputs[1], inputs[0], *inputs[2:5])), A_MIN,
                                *(x.detach().double() for x in inputs[5:]))
            np.testing.assert_allclose(out.detach().double().numpy(), out64.numpy(), rtol=1e-3, atol=1e-7)


def test_gradcheck_float64():
    gen = torch.Generator().manual_seed(23)
    c = _configurations(gen, 4)
    c["roughness"] = 0.2 + 0.6 * c["roughness"]
    keys = ("n", "wo", "diffuse", "specular", "roughness", "axis", "sharpness", "amplitude")
    inputs = [c[k].clone().requires_grad_() for k in keys]

    def f(n, wo, d, s, r, axis, lam, amp):
        return sg.shade_sg(n, wo, d, s, r, A_MIN, axis[:, None], lam[:, None], amp[:, None])

    assert torch.autograd.gradcheck(f, inputs, eps=1e-7, atol=1e-6, rtol=1e-5)
    wi, wo = sg.point_light_directions(c["n"], torch.Generator().manual_seed(0))
    pl = [x.clone().requires_grad_() for x in (wi, wo, c["n"], c["diffuse"], c["specular"], c["roughness"])]
    assert torch.autograd.gradcheck(lambda *x: sg.shade_point(*x, A_MIN, 2.0), pl, eps=1e-7, atol=1e-6, rtol=1e-5)


# ---------------------------------------------------------------------------------------- point light
def test_point_light_directions_seeded_and_distributed():
    n = torch.nn.functional.normalize(torch.randn(20000, 3, generator=torch.Generator().manual_seed(1)), dim=-1)
    wi, wo = sg.point_light_directions(n, torch.Generator().manual_seed(5), shift=0.1, max_view_deg=80.0)
    wi2, wo2 = sg.point_light_directions(n, torch.Generator().manual_seed(5), shift=0.1, max_view_deg=80.0)
    assert torch.equal(wi, wi2) and torch.equal(wo, wo2)
    wi3, _ = sg.point_light_directions(n, torch.Generator().manual_seed(6), shift=0.1, max_view_deg=80.0)
    assert not torch.equal(wi, wi3)
    assert wi.shape == wo.shape == (20000, 3) and wi.dtype == torch.float32
    np.testing.assert_allclose(wi.norm(dim=-1).numpy(), 1, atol=1e-5)
    np.testing.assert_allclose(wo.norm(dim=-1).numpy(), 1, atol=1e-5)
    cos_o, cos_i = (wo * n).sum(-1), (wi * n).sum(-1)
    # Views uniform over the solid angle of the 80-degree cap: cos_o uniform in [cos 80, 1].
    c80 = math.cos(math.radians(80))
    assert cos_o.min() >= c80 - 1e-6 and abs(cos_o.mean() - (1 + c80) / 2) < 0.01
    assert abs(((cos_o - c80) / (1 - c80) < 0.5).float().mean() - 0.5) < 0.015
    assert (cos_i >= 0).all()
    # The light is the mirror direction shifted by a 2D Gaussian of std 0.1 rad: the angle to the mirror
    # direction is Rayleigh, mean 0.1 sqrt(pi / 2) (where the shift does not cross the horizon).
    mirror = 2 * cos_o[:, None] * n - wo
    angle = torch.arccos(((wi * mirror).sum(-1)).clamp(-1, 1))
    assert abs(angle[cos_o > 0.5].mean() - 0.1 * math.sqrt(math.pi / 2)) < 0.005
    wi0, wo0 = sg.point_light_directions(n, torch.Generator().manual_seed(5), shift=0.0)
    np.testing.assert_allclose(wi0.numpy(), (2 * (wo0 * n).sum(-1, keepdim=True) * n - wo0).numpy(), atol=1e-5)
    with pytest.raises(ValueError, match="max_view_deg"):
        sg.point_light_directions(n, torch.Generator(), max_view_deg=95)


def test_shade_point_matches_reference():
    """A point light: f(wi, wo) cos_i E, equal to the NumPy reference's (float64)."""
    gen = torch.Generator().manual_seed(24)
    n = torch.nn.functional.normalize(torch.randn(500, 3, generator=gen, dtype=F64), dim=-1)
    wi, wo = sg.point_light_directions(n, gen, shift=0.2)
    d, s, r = (torch.rand(500, 3, generator=gen, dtype=F64), torch.rand(500, 3, generator=gen, dtype=F64),
               torch.rand(500, generator=gen, dtype=F64))
    e = torch.tensor([1.0, 2.0, 0.5], dtype=F64)
    out = sg.shade_point(wi, wo, n, d, s, r, A_MIN, e)
    ref = ref_brdf.eval_cos_weighted(*(x.numpy() for x in (wi, wo, n, d, s, r)), A_MIN) * e.numpy()
    np.testing.assert_allclose(out.numpy(), ref, rtol=1e-9)
    assert (out > 0).all()  # every light is above the horizon and every view in front
