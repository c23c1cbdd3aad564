"""Harmonization of one view (hybridscene.appearance.harmonize): gains, graph-cut mask, Poisson re-injection,
the tone-curve baseline, vertex spread; the vd EXR kind and PLY vertex properties it stores."""

import numpy as np
import pytest
from hybridscene.appearance.harmonize import (
    BaselineParams, HarmonizeParams, diffuse_harmonize, harmonize_image, interpolate_vertex_values, poisson_blend,
    tone_curve_harmonize, vertex_spread, view_dependent_mask)
from hybridscene.core.image_io import read_vd, write_vd
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply


def textured_scene(h=96, w=128, seed=0):
    """A diffuse 'radiance' image with smooth shading and a few colour patches, (h, w, 3) in [0.05, 0.7]."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    base = 0.2 + 0.3 * (0.5 + 0.5 * np.sin(6 * xx)[..., None] * np.cos(4 * yy)[..., None]) * np.ones(3)
    for _ in range(8):
        y0, x0 = rng.integers(0, h - 16), rng.integers(0, w - 16)
        base[y0:y0 + 16, x0:x0 + 16] *= rng.uniform(0.5, 1.4, 3)
    return np.clip(base, 0.05, 0.7).astype(np.float32)


def test_gains_of_a_known_exposure_and_white_balance_are_recovered():
    truth = textured_scene()
    gain = np.array([1.6, 1.2, 0.7], np.float32)  # exposure +0.6 EV-ish with a white-balance shift
    image = truth * gain
    valid = np.ones(truth.shape[:2], bool)
    out, info = diffuse_harmonize(image, truth, valid, np.zeros(truth.shape[:2]), HarmonizeParams())
    assert info["global_gain"] == pytest.approx(1 / gain, rel=1e-3)
    assert np.abs(out - truth).max() < 1e-3
    assert info["clamped_fraction"] == 0.0


def test_gain_field_follows_a_smooth_exposure_ramp_and_keeps_detail():
    truth = textured_scene()
    ramp = np.linspace(0.7, 1.3, truth.shape[1], dtype=np.float32)[None, :, None]
    image = truth * ramp
    blurred_target = truth  # the texture is the truth here; the detail of out comes from the image
    out, _ = diffuse_harmonize(image, blurred_target, np.ones(truth.shape[:2], bool), np.zeros(truth.shape[:2]),
                               HarmonizeParams(trim_fraction=0.0))
    assert np.median(np.abs(out / truth - 1)) < 0.01
    raw = np.median(np.abs(image / truth - 1))
    assert raw > 0.1


@pytest.mark.parametrize("case", ["black", "saturated", "no_mesh", "constant"])
def test_hard_inputs_give_finite_outputs(case):
    h, w = 48, 64
    image = np.full((h, w, 3), 0.3, np.float32)
    target = np.full((h, w, 3), 0.4, np.float32)
    valid = np.ones((h, w), bool)
    if case == "black":
        image[:] = 0
    elif case == "saturated":
        image[:] = 1.0
    elif case == "no_mesh":
        valid[:] = False
        target[:] = 0
    out, mask, info = harmonize_image(image, target, valid, np.zeros((h, w)), HarmonizeParams())
    assert np.all(np.isfinite(out)) and out.shape == image.shape
    if case in ("black", "saturated", "no_mesh"):  # nothing to fit: gain 1, image unchanged
        np.testing.assert_allclose(out, image, atol=1e-6)
    else:
        np.testing.assert_allclose(out, target, atol=1e-4)
    if case != "saturated":  # an all-saturated view is brighter than the texture: it may be marked, unchanged
        assert not mask.any()


def test_gains_are_clamped_and_reported():
    truth = textured_scene()
    image = truth * 0.05  # a gain of 20 is needed
    _, info = diffuse_harmonize(image, truth, np.ones(truth.shape[:2], bool), np.zeros(truth.shape[:2]),
                                HarmonizeParams(max_gain=4.0))
    assert info["clamped_fraction"] == 1.0
    assert info["gain"].max() == pytest.approx(4.0)


def test_nan_input_is_a_clear_error():
    image = np.zeros((8, 8, 3), np.float32)
    image[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        diffuse_harmonize(image, np.zeros_like(image), np.ones((8, 8), bool), np.zeros((8, 8)), HarmonizeParams())
    with pytest.raises(ValueError, match=r"\(8, 8, 2\)"):
        diffuse_harmonize(np.zeros((8, 8, 2)), image, np.ones((8, 8), bool), np.zeros((8, 8)), HarmonizeParams())


def test_poisson_reproduces_an_image_from_its_own_gradients():
    img = textured_scene(40, 50).astype(np.float64)
    mask = np.zeros(img.shape[:2], bool)
    mask[5:30, 8:40] = True
    mask[32:, 45:] = True  # a region touching the image border (zero flux there)
    out = poisson_blend(img, img, mask)
    np.testing.assert_allclose(out, img, atol=1e-4)
    # A boundary shifted by a constant: the inside gets the source's gradients plus that constant.
    out = poisson_blend(img, img + 0.1, mask)
    np.testing.assert_allclose(out, img + 0.1, atol=1e-4)
    # The whole image as mask stays solvable (weak anchor to the boundary image).
    full = poisson_blend(img, img, np.ones(img.shape[:2], bool))
    assert np.all(np.isfinite(full))


def _highlight_case(h=96, w=128):
    truth = textured_scene(h, w)
    yy, xx = np.mgrid[0:h, 0:w]
    blob = np.exp(-((yy - 48) ** 2 + (xx - 64) ** 2) / (2 * 6.0 ** 2)).astype(np.float32)
    image = truth + 0.8 * blob[..., None]
    spread = 0.3 * blob  # a highlight moves between views: high colour spread
    return truth, image, spread, blob


def test_mask_finds_a_synthetic_highlight_and_poisson_keeps_it():
    truth, image, spread, blob = _highlight_case()
    true_vd = blob > 0.3
    valid = np.ones(truth.shape[:2], bool)
    out, mask, info = harmonize_image(image, truth, valid, spread, HarmonizeParams())
    precision = (mask & (blob > 0.1)).sum() / max(mask.sum(), 1)  # the tail of the highlight may be included
    recall = (mask & true_vd).sum() / true_vd.sum()
    assert precision > 0.9 and recall > 0.9, (precision, recall)
    # The highlight is kept: inside it the output follows the original, not the diffuse texture.
    assert np.abs(out[true_vd] - image[true_vd]).mean() < 0.25 * np.abs(truth[true_vd] - image[true_vd]).mean()
    assert np.abs(out[~mask] - truth[~mask]).mean() < 0.02


def test_bright_ratio_finds_a_highlight_that_is_neither_saturated_spread_nor_brightest():
    """A faint highlight (the variance mesh missed it: spread 0; below the view's brightest 2%, which a bright
    diffuse patch holds) is no candidate of the default mask; with bright_ratio, being brighter than the texture
    makes it one, and the diffuse rest stays unmarked."""
    truth = textured_scene()
    truth[10:40, 10:40] = 0.9  # the brightest pixels of the view: diffuse
    yy, xx = np.mgrid[0:96, 0:128]
    blob = np.exp(-((yy - 60) ** 2 + (xx - 80) ** 2) / (2 * 6.0 ** 2)).astype(np.float32)
    image = truth + 0.35 * blob[..., None]
    true_vd = blob > 0.5  # at least 1.25x the diffuse radiance (at most 0.7 around it)
    valid, spread = np.ones(truth.shape[:2], bool), np.zeros(truth.shape[:2], np.float32)
    _, off, _ = harmonize_image(image, truth, valid, spread, HarmonizeParams())
    _, on, _ = harmonize_image(image, truth, valid, spread, HarmonizeParams(bright_ratio=1.25))
    assert (off & true_vd).sum() == 0
    assert (on & true_vd).sum() / true_vd.sum() > 0.9 and (on & (blob > 0.05)).sum() / on.sum() > 0.9
    for diffuse in (textured_scene(), np.full((40, 60, 3), 0.5, np.float32)):
        ones = np.ones(diffuse.shape[:2], bool)
        _, mask, _ = harmonize_image(diffuse, diffuse, ones, np.zeros(diffuse.shape[:2]),
                                     HarmonizeParams(bright_ratio=1.1))
        assert not mask.any()


def test_mask_is_empty_on_diffuse_constant_and_random_images():
    rng = np.random.default_rng(1)
    p = HarmonizeParams()
    for image in (textured_scene(), np.full((40, 60, 3), 0.5, np.float32),
                  rng.uniform(0, 0.9, (40, 60, 3)).astype(np.float32)):
        valid = np.ones(image.shape[:2], bool)
        diffuse, info = diffuse_harmonize(image, image, valid, np.zeros(image.shape[:2]), p)
        mask = view_dependent_mask(image, diffuse, image, np.zeros(image.shape[:2]), valid,
                                   info["saturated"] | info["high_spread"] | info["trimmed"], p)
        assert not mask.any()


def test_mask_of_black_and_saturated_images():
    p = HarmonizeParams()
    for value in (0.0, 1.0):
        image = np.full((40, 60, 3), value, np.float32)
        valid = np.ones((40, 60), bool)
        out, mask, _ = harmonize_image(image, np.full_like(image, 0.4), valid, np.zeros((40, 60)), p)
        # Black: darker than the texture, nothing view-dependent. Saturated everywhere: nothing to fit a gain on,
        # brighter than the texture, so marked inside the confidence region; the image stays as it is.
        assert mask.any() == (value == 1.0)
        np.testing.assert_allclose(out, image, atol=1e-5)
    # Random view-dependence evidence: the mask stays inside the allowed region and the image border margin.
    rng = np.random.default_rng(2)
    image = rng.uniform(0, 1, (50, 70, 3)).astype(np.float32)
    spread = rng.uniform(0, 0.5, (50, 70)).astype(np.float32)
    _, mask, _ = harmonize_image(image, np.full_like(image, 0.3), np.ones((50, 70), bool), spread, p)
    m = round(p.border_fraction * 70)
    assert not mask[:m].any() and not mask[:, :m].any() and not mask[-m:].any()


def test_downscaled_cut_matches_full_resolution():
    truth, image, spread, _ = _highlight_case()
    valid = np.ones(truth.shape[:2], bool)
    _, full, _ = harmonize_image(image, truth, valid, spread, HarmonizeParams())
    _, coarse, _ = harmonize_image(image, truth, valid, spread, HarmonizeParams(cut_downscale=2))
    assert (full ^ coarse).sum() < 0.2 * full.sum()


def test_baseline_tone_curve_recovers_a_gamma_and_gain():
    truth = textured_scene()
    image = (0.8 * truth ** 1.1).astype(np.float32)  # the target is truth: out = (image / 0.8) ** (1 / 1.1)
    out, info = tone_curve_harmonize(image, truth, np.ones(truth.shape[:2], bool), BaselineParams())
    np.testing.assert_allclose(info["b"], 1 / 1.1, rtol=1e-3)
    assert np.abs(out - truth).max() < 1e-3
    black, info = tone_curve_harmonize(np.zeros_like(truth), truth, np.ones(truth.shape[:2], bool), BaselineParams())
    assert info["a"] == [1.0] * 3 and np.all(black == 0)


def test_vertex_spread_and_interpolation():
    colours = np.array([[[0.2, 0.2, 0.2], [0.4, 0.4, 0.4], [0, 0, 0]], [[0, 0, 0]] * 3], np.float32)
    weights = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, 0.0]], np.float32)
    mean, std, count = vertex_spread(colours, weights)
    np.testing.assert_allclose(mean[0], 0.3, atol=1e-6)
    np.testing.assert_allclose(std[0], 0.1, atol=1e-6)
    assert count.tolist() == [2, 0] and np.all(std[1] == 0)
    values = np.array([[0.0], [1.0], [2.0]], np.float32)
    tri = np.array([[0, -1]])
    bary = np.array([[[0.5, 0.25], [0, 0]]], np.float32)
    out = interpolate_vertex_values(values, np.array([[0, 1, 2]]), tri, bary)
    assert out[0, 0, 0] == pytest.approx(1.0) and out[0, 1, 0] == 0


def test_vd_map_and_vertex_properties_round_trip(tmp_path):
    vd = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    write_vd(tmp_path / "m.exr", vd)
    np.testing.assert_array_equal(read_vd(tmp_path / "m.exr"), vd)
    with pytest.raises(ValueError, match="outside"):
        write_vd(tmp_path / "bad.exr", vd + 1)
    mesh = Mesh(np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]), vertex_data={"std_r": np.array([0.1, 0.2, 0.3])})
    write_ply(tmp_path / "v.ply", mesh)
    back = read_ply(tmp_path / "v.ply")
    np.testing.assert_allclose(back.vertex_data["std_r"], [0.1, 0.2, 0.3], rtol=1e-6)
