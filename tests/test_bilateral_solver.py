"""The fast bilateral solver (materials/bilateral_solver.py): denoising of a piecewise-constant image with
edges kept, the linear system it solves (against a dense solve), bistochastization, analytic gradients
against finite differences, and the hard cases (zero confidence, constant target, NaN, odd sizes).

Measured when written (seeds 0-2, 96x128, three regions, noise 0.1, Li et al.'s roughness setting): RMSE
against the clean image 0.100 -> 0.0018-0.0025 (factor 40-55) with a noise-free guide, 0.0031-0.0040 (factor
25-32) with guide noise 0.005; on the 1-pixel bands either side of the region edges 0.10 -> 0.002-0.007,
where a Gaussian blur of std 4 pixels gives 0.23. Guide noise of 0.01 and more leaves single pixels alone in
their grid cell (no neighbouring vertex), which keep their noisy target (factor 11 at 0.01, 3.7 at 0.02):
a property of the method with chroma bins of 2 / 255, not of CG (more iterations change nothing).
"""

from __future__ import annotations

import pytest
import torch

from hybridscene.core.params import check
from hybridscene.materials.bilateral_solver import (CONFIDENCE_FLOOR, BilateralGrid, BilateralParams, _System,
                                                    bilateral_solve, bistochastize, li2020_params)

F64 = torch.float64
COLOURS = torch.tensor([[0.6, 0.15, 0.1], [0.1, 0.25, 0.6], [0.45, 0.45, 0.45]])  # linear RGB of 3 regions
VALUES = torch.tensor([0.2, 0.55, 0.9])  # the clean target of each region


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """One intra-op thread (see tests/test_brdf_torch.py)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _regions(h, w):
    """(H, W) labels: left half 0, right half 1, a central disc 2."""
    yy, xx = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    label = (xx >= w // 2).long()
    label[((yy - h // 2) ** 2 + (xx - w // 2) ** 2) < (h // 4) ** 2] = 2
    return label


def _edge_band(label):
    """(H, W) bool: the pixels with a 4-neighbour of another region (1 pixel each side of every edge)."""
    band = torch.zeros(label.shape, dtype=torch.bool)
    dx, dy = label[:, 1:] != label[:, :-1], label[1:] != label[:-1]
    band[:, 1:] |= dx
    band[:, :-1] |= dx
    band[1:] |= dy
    band[:-1] |= dy
    return band


def _scene(h, w, seed, guide_noise):
    """(guide (3, H, W), clean (1, H, W), noisy (1, H, W), edge band (H, W)); noise std 0.1 on the target."""
    gen = torch.Generator().manual_seed(seed)
    label = _regions(h, w)
    guide = (COLOURS[label].permute(2, 0, 1) + guide_noise * torch.randn(3, h, w, generator=gen)).clamp(0, 1)
    clean = VALUES[label][None]
    noisy = clean + 0.1 * torch.randn(1, h, w, generator=gen)
    return guide, clean, noisy, _edge_band(label)


def _rmse(a, b):
    return float(((a - b) ** 2).mean().sqrt())


def _gaussian_blur(x, std):
    """(1, H, W) -> (1, H, W) separable Gaussian blur (replicated border): the edge-blind comparison."""
    r = int(3 * std)
    k = torch.exp(-torch.arange(-r, r + 1, dtype=x.dtype) ** 2 / (2 * std * std))
    k = k / k.sum()
    padded = torch.nn.functional.pad(x[None], (r, r, r, r), mode="replicate")
    return torch.nn.functional.conv2d(padded, (k[:, None] * k[None, :])[None, None])[0]


@pytest.mark.parametrize("guide_noise, min_factor", [(0.0, 25.0), (0.005, 15.0)])
@pytest.mark.parametrize("seed", [0, 1])
def test_denoises_piecewise_constant_and_keeps_edges(seed, guide_noise, min_factor):
    h, w = 96, 128
    guide, clean, noisy, band = _scene(h, w, seed, guide_noise)
    out = bilateral_solve(noisy, torch.ones(1, h, w), guide, li2020_params("roughness"))
    assert out.shape == (1, h, w) and out.dtype == torch.float32
    rmse_in, rmse_out = _rmse(noisy, clean), _rmse(out, clean)
    assert rmse_in / rmse_out > min_factor, (rmse_in, rmse_out)
    # Edges: the pixels next to a region boundary are as clean as the rest; an edge-blind blur is not.
    band_in, band_out = _rmse(noisy[:, band], clean[:, band]), _rmse(out[:, band], clean[:, band])
    band_blur = _rmse(_gaussian_blur(noisy, 4.0)[:, band], clean[:, band])
    assert band_out < 0.1 * band_in, (band_in, band_out)
    assert band_blur > band_in, band_blur  # the band check does see smoothing across edges


def test_zero_confidence_pixels_follow_their_region():
    """Outliers with confidence 0 take their region's value; the confident pixels are kept."""
    h, w = 48, 64
    guide, clean, _, _ = _scene(h, w, 0, 0.0)
    gen = torch.Generator().manual_seed(1)
    outlier = torch.rand(1, h, w, generator=gen) < 0.2
    target = torch.where(outlier, torch.rand(1, h, w, generator=gen), clean)
    confidence = (~outlier).float()
    out = bilateral_solve(target, confidence, guide, li2020_params("roughness"))
    assert float((out - clean).abs().max()) < 2e-3
    # the same outliers with full confidence stay visible
    trusted = bilateral_solve(target, torch.ones(1, h, w), guide, li2020_params("roughness"))
    assert _rmse(trusted, clean) > 10 * _rmse(out, clean)


def _small_problem(h=5, w=7, channels=2, seed=0):
    """A tiny float64 problem whose grid has several connected vertices: a guide of two colours with a
    ramp, target and confidence in (0.2, 1); sigmas small enough for a few dozen vertices."""
    gen = torch.Generator().manual_seed(seed)
    xx = torch.arange(w, dtype=F64)[None, :].expand(h, w)
    guide = torch.stack([0.2 + 0.05 * xx, 0.3 + 0.0 * xx, 0.6 - 0.04 * xx])
    guide[:, : h // 2] = torch.tensor([0.7, 0.2, 0.1], dtype=F64)[:, None, None]
    target = torch.rand(channels, h, w, generator=gen, dtype=F64)
    confidence = 0.2 + 0.8 * torch.rand(1, h, w, generator=gen, dtype=F64)
    params = BilateralParams(sigma_luma=16.0, sigma_chroma=8.0, sigma_spatial=2.0, lam=5.0, cg_iterations=500,
                             cg_tolerance=1e-13)
    return target, confidence, guide, params


def _dense_matrix(system, n_vertices):
    eye = torch.eye(n_vertices, dtype=F64)
    return system.apply(eye)


def test_solution_matches_a_dense_solve_and_ten_iterations_are_close():
    target, confidence, guide, params = _small_problem()
    c, h, w = target.shape
    grid = BilateralGrid(guide, params.sigma_luma, params.sigma_chroma, params.sigma_spatial, dtype=F64)
    assert 1 < grid.n_vertices < h * w
    conf = confidence.reshape(-1) + CONFIDENCE_FLOOR
    system = _System(grid, conf, params)
    a = _dense_matrix(system, grid.n_vertices)
    assert torch.allclose(a, a.t(), atol=1e-12)  # symmetric
    assert float(torch.linalg.eigvalsh(a).min()) > 0  # positive definite
    b = grid.splat(conf[:, None] * target.reshape(c, -1).t())
    expected = grid.slice(torch.linalg.solve(a, b)).t().reshape(c, h, w)
    out = bilateral_solve(target, confidence, guide, params)
    assert out.dtype == F64
    assert torch.allclose(out, expected, atol=1e-10)
    params.cg_iterations, params.cg_tolerance = 10, 1e-5
    assert float((bilateral_solve(target, confidence, guide, params) - expected).abs().max()) < 1e-2


def test_bistochastization_normalises_the_pixel_affinity():
    """Rows of the pixel affinity ``S^T Dm0^-1 Dn B Dn Dm0^-1 S`` (``m0 = S 1``) sum to 1 once ``n B n = m0``;
    10 iterations on a textured guide reach that to 1e-3, and the corrected ``m`` makes it exact."""
    gen = torch.Generator().manual_seed(0)
    h, w = 40, 56
    guide = torch.rand(3, h, w, generator=gen, dtype=F64).mul(0.3) + torch.linspace(0, 0.6, w, dtype=F64)
    grid = BilateralGrid(guide, 8.0, 4.0, 4.0, dtype=F64)
    m, n = bistochastize(grid)
    m0 = grid.splat(torch.ones(h * w, dtype=F64))
    assert torch.allclose(m, n * grid.blur(n), rtol=1e-12)
    assert float((m / m0 - 1).abs().max()) < 1e-3
    v = grid.splat(torch.ones(h * w, dtype=F64)) / m0  # the affinity applied to the all-ones pixel vector
    row_sums = grid.slice(n * grid.blur(n * v) / m0)
    assert float((row_sums - 1).abs().max()) < 1e-3
    # the smoothness matrix annihilates constants exactly
    smooth = m * 1.0 - n * grid.blur(n)
    assert float(smooth.abs().max()) < 1e-10 * float(m.max())


def test_gradients_match_finite_differences():
    target, confidence, guide, params = _small_problem()
    target.requires_grad_(True)
    confidence.requires_grad_(True)
    weights = torch.randn(target.shape, generator=torch.Generator().manual_seed(3), dtype=F64)

    def loss(t, c):
        out = bilateral_solve(t, c, guide, params)
        return (weights * out).sum() + (out ** 2).sum()

    assert torch.autograd.gradcheck(loss, (target, confidence), eps=1e-6, atol=1e-7, rtol=1e-5)
    # and through a single output channel of a multi-channel solve
    assert torch.autograd.gradcheck(lambda t, c: bilateral_solve(t, c, guide, params)[1],
                                    (target, confidence), eps=1e-6, atol=1e-7, rtol=1e-5)


def test_float32_training_use_has_finite_gradients():
    h, w = 33, 47
    guide, clean, noisy, _ = _scene(h, w, 2, 0.01)
    target = noisy.clone().requires_grad_(True)
    confidence = torch.rand(1, h, w, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    out = bilateral_solve(target, confidence, guide, li2020_params("albedo"))
    ((out - clean) ** 2).mean().backward()
    assert torch.isfinite(target.grad).all() and torch.isfinite(confidence.grad).all()
    assert float(target.grad.abs().sum()) > 0 and float(confidence.grad.abs().sum()) > 0


def test_channels_are_solved_together_as_separately():
    target, confidence, guide, params = _small_problem(channels=3)
    params.cg_iterations, params.cg_tolerance = 10, 0.0
    together = bilateral_solve(target, confidence, guide, params)
    for k in range(3):
        alone = bilateral_solve(target[k:k + 1], confidence, guide, params)
        assert torch.allclose(together[k:k + 1], alone, atol=1e-12)


def test_zero_confidence_everywhere_gives_a_finite_bounded_result():
    h, w = 24, 31
    guide, clean, noisy, _ = _scene(h, w, 0, 0.005)
    out = bilateral_solve(noisy, torch.zeros(1, h, w), guide, li2020_params("roughness"))
    assert torch.isfinite(out).all()
    # uniform confidence of the floor: the bilateral average of the target itself
    assert float(out.min()) >= float(noisy.min()) - 1e-4 and float(out.max()) <= float(noisy.max()) + 1e-4
    assert _rmse(out, clean) < 0.5 * _rmse(noisy, clean)


@pytest.mark.parametrize("confidence", ["zeros", "random"])
def test_constant_target_stays_constant(confidence):
    h, w = 29, 37
    guide, _, _, _ = _scene(h, w, 1, 0.02)
    conf = torch.zeros(1, h, w) if confidence == "zeros" else torch.rand(1, h, w, generator=torch.Generator()
                                                                              .manual_seed(0))
    target = torch.full((2, h, w), 0.37)
    target[1] = 0.81
    out = bilateral_solve(target, conf, guide, li2020_params("albedo"))
    assert float((out - target).abs().max()) < 1e-6  # the Laplacian form: exact up to float32 rounding


@pytest.mark.parametrize("h, w", [(1, 1), (1, 13), (13, 1), (11, 7), (17, 30)])
def test_odd_sizes(h, w):
    gen = torch.Generator().manual_seed(h * 100 + w)
    guide = torch.rand(3, h, w, generator=gen)
    target = torch.rand(2, h, w, generator=gen)
    out = bilateral_solve(target, torch.ones(1, h, w), guide, li2020_params("roughness"))
    assert out.shape == (2, h, w) and torch.isfinite(out).all()
    if h * w == 1:
        assert torch.allclose(out, target, atol=1e-6)  # one pixel: nothing to smooth with


@pytest.mark.parametrize("which", ["target", "confidence", "guide"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nan_or_inf_input_is_refused(which, bad):
    h, w = 6, 9
    inputs = {"target": torch.rand(1, h, w), "confidence": torch.ones(1, h, w), "guide": torch.rand(3, h, w)}
    inputs[which][0, 2, 3] = bad
    with pytest.raises(ValueError, match=f"{which}.*NaN or Inf"):
        bilateral_solve(inputs["target"], inputs["confidence"], inputs["guide"])


def test_bad_shapes_negative_confidence_and_huge_guide_are_refused():
    t, c, g = torch.rand(1, 6, 9), torch.ones(1, 6, 9), torch.rand(3, 6, 9)
    with pytest.raises(ValueError, match=r"\(C, H, W\).*\(6, 9\)"):
        bilateral_solve(t[0], c, g)
    with pytest.raises(ValueError, match=r"confidence must be \(1, 6, 9\).*\(6, 9\)"):
        bilateral_solve(t, c[0], g)
    with pytest.raises(ValueError, match=r"guide \(3, 6, 9\).*\(6, 9, 3\)"):
        bilateral_solve(t, c, g.permute(1, 2, 0))
    with pytest.raises(ValueError, match="must be >= 0"):
        bilateral_solve(t, -c, g)
    with pytest.raises(ValueError, match="too large to hash"):
        bilateral_solve(t, c, g * 1e12)
    with pytest.raises(ValueError, match=r"\(C, H, W\)"):
        bilateral_solve(torch.rand(1, 0, 9), c, g)


def test_li2020_settings():
    rough, albedo = li2020_params("roughness"), li2020_params("albedo")
    assert (rough.sigma_luma, rough.sigma_chroma, rough.sigma_spatial, rough.lam, rough.cg_iterations) == \
        (8.0, 2.0, 8.0, 300.0, 10)
    assert (albedo.sigma_luma, albedo.sigma_chroma, albedo.sigma_spatial, albedo.lam, albedo.cg_iterations) == \
        (8.0, 2.0, 7.0, 200.0, 12)
    assert rough == BilateralParams() and rough is not li2020_params("roughness")
    check(rough)
    check(albedo)
    with pytest.raises(ValueError, match="roughness"):
        li2020_params("normal")
