"""PatchMatch propagation (geometry/patch_match.py), the geometric cost term (geometry/matching_cost.py) and the
geometric refinement (geometry/depth_refinement.py) on the analytic slanted plane of test_plane_sweep.py (exact
depth and normal truth)."""

from __future__ import annotations

import numpy as np
import pytest

from hybridscene.geometry.depth_refinement import RefineParams, refine_depth
from hybridscene.geometry.matching_cost import MatchLevel
from hybridscene.geometry.patch_match import propagate, tangent_normals
from test_plane_sweep import _case, _plane, _render


@pytest.fixture(scope="module")
def case():
    import torch

    torch.manual_seed(0)
    return _case(30.0)


def _level(case, src_depths=None):
    import torch

    ref, img, srcs, simgs, truth, _ = case
    return MatchLevel(img, ref, simgs, srcs, 1, 7, torch.device("cpu"), src_depths=src_depths)


def test_tangent_normals_of_a_slanted_plane(case):
    """The tangent-plane normals of the true depth field are the plane's normal (camera frame = world here)."""
    import torch

    ref, _, _, _, truth, normal = case
    lv = _level(case)
    n = tangent_normals(torch.from_numpy(truth), lv.rays.view(3, lv.h, lv.w), 2).numpy()
    cos = np.einsum("khw,k->hw", n, normal)
    assert np.all(np.isfinite(n)) and np.median(cos) > 0.9999 and (cos > 0.999).mean() > 0.95


def test_propagation_repairs_a_wrong_half_and_keeps_the_right_one(case):
    """Left half at the true depth, right half 20% too far (a wrong sweep winner): slanted planes propagate
    from the left across the image (distances 2 and 8, 8 iterations) and the right half lands within 1%; the
    correct half is not disturbed (the margin keeps it)."""
    import torch

    ref, _, _, _, truth, _ = case
    lv = _level(case)
    z0 = truth.copy()
    z0[:, truth.shape[1] // 2:] *= 1.2
    z, cost, moved = propagate(lv, torch.from_numpy(z0), 0.5 * truth.min(), 2.0 * truth.max(), iterations=8,
                               distances=(2, 8), delta=0.02, normal_radius=2, k_top=3, min_rel_std=0.01,
                               margin=0.05)
    z = z.numpy()
    rel = np.abs(z - truth) / truth
    inner = (slice(6, -6), slice(6, -6))
    right = np.zeros_like(truth, bool)
    right[:, truth.shape[1] // 2:] = True
    assert (rel[inner][right[inner]] < 0.01).mean() > 0.95
    assert np.median(rel[inner][~right[inner]]) < 0.002 and np.all(np.isfinite(cost.numpy()))
    assert moved.numpy()[inner][right[inner]].mean() > 0.95


def test_geometric_term_and_support_count(case):
    """With the sources' true depth maps, the reprojection error is ~0 at the truth and every source supports
    it; a source whose map is 30% off supports nothing, and a source with an empty map neither."""
    import torch

    ref, img, srcs, simgs, truth, _ = case
    src_truth = [_render(c, _plane(30.0))[1] for c in srcs]
    bad = [src_truth[0], src_truth[1] * 1.3, np.zeros_like(src_truth[2]), src_truth[3]]
    lv = _level(case, bad)
    count = lv.consistent_sources(torch.from_numpy(truth), 1.0).numpy()
    inner = (slice(8, -8), slice(8, -8))
    assert np.median(count[inner]) == 2
    with_geom = lv.cost(torch.from_numpy(truth).view(1, -1).float(), 3, 0.01, 0.3, 2.0)[0].numpy()
    photo = lv.cost(torch.from_numpy(truth).view(1, -1).float(), 3, 0.01)[0].numpy()
    # the best 3 of 4 sources include 1 without support (capped error 2 px * 0.3 = 0.6 / 3 per pixel)
    assert np.allclose(np.median((with_geom - photo)[inner]), 0.6 / 3, atol=0.02)


def test_refinement_does_not_invent_unsupported_pixels(case):
    """The photometric map valid on the left half only; with sources whose depth maps are empty, the right half
    has no geometric support and stays invalid (min_support 2), while the left half stays valid and accurate;
    with true source maps the right half becomes valid and accurate."""
    ref, img, srcs, simgs, truth, normal = case
    valid = np.zeros_like(truth, bool)
    valid[:, : truth.shape[1] // 2] = True
    depth = np.where(valid, truth, 0.0).astype(np.float32)
    p = RefineParams(downscale=1, window=7, iterations=3)
    empty = refine_depth(img, ref, simgs, srcs, [np.zeros_like(truth)] * len(srcs), depth, valid,
                         0.5 * truth.min(), 2.0 * truth.max(), p)
    right = ~valid
    assert empty["valid"][right].mean() < 0.01 and empty["valid"][~right].mean() > 0.95
    rel = np.abs(empty["depth"] - truth) / truth
    assert np.median(rel[empty["valid"]]) < 0.002
    src_truth = [_render(c, _plane(30.0))[1] for c in srcs]
    full = refine_depth(img, ref, simgs, srcs, src_truth, depth, valid, 0.5 * truth.min(), 2.0 * truth.max(), p)
    inner = np.zeros_like(right)
    inner[8:-8, 8:-8] = True
    good = full["valid"] & (np.abs(full["depth"] - truth) < 0.01 * truth)
    assert good[right & inner].mean() > 0.9


def test_refine_stage_passes_an_empty_map_on(tmp_path, load_stage):
    """A photometric map with no valid pixel (or no neighbours) is passed on unchanged, not an error or NaN."""
    import json

    from hybridscene.core.cameras import save_cameras
    from hybridscene.core.image_io import DepthMap, read_depth, write_depth

    ref, img, srcs, simgs, truth, _ = _case(0.0)
    save_cameras(tmp_path / "cameras.json", [ref] + srcs)
    (tmp_path / "nb.json").write_text(json.dumps({"ref": {"neighbours": [s.name for s in srcs], "depth_min": 1.0,
                                                          "depth_max": 6.0}}))
    for c in [ref] + srcs:
        zero = np.zeros_like(truth, np.float32)
        write_depth(tmp_path / "raw" / f"{c.name}.exr", DepthMap(zero, zero > 0, np.zeros(truth.shape + (3,),
                                                                                        np.float32), zero + 2))
    stage = load_stage("refine_depth")
    stage.main(str(tmp_path / "cameras.json"), str(tmp_path / "images"), str(tmp_path / "nb.json"),
               str(tmp_path / "raw"), "ref", str(tmp_path / "out.exr"), stage.Params())
    out = read_depth(tmp_path / "out.exr")
    assert not out.valid.any() and np.all(out.z == 0)
