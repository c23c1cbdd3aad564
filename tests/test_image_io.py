"""Round trips of the typed EXR kinds of core.image_io, and their errors for missing channels."""

from __future__ import annotations

import numpy as np
import pytest

from hybridscene.core.cameras import Camera
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import (
    DepthMap,
    GroundTruthView,
    MaterialAtlas,
    Texture,
    ViewStatistics,
    exr_channel_names,
    read_atlas,
    read_depth,
    read_ground_truth,
    read_mask,
    read_rgb,
    read_statistics,
    read_texture,
    write_atlas,
    write_depth,
    write_exr,
    write_ground_truth,
    write_mask,
    write_rgb,
    write_statistics,
    write_texture,
)

H, W = 6, 8


def _rng():
    return np.random.default_rng(0)


def _camera(w=W, h=H):
    return Camera("v", w, h, [[10, 0, w / 2], [0, 10, h / 2], [0, 0, 1]], np.eye(3), np.zeros(3))


def test_depth_round_trip(tmp_path):
    rng = _rng()
    valid = rng.random((H, W)) > 0.3
    z = rng.uniform(1, 5, (H, W)).astype(np.float32)
    n = rng.normal(size=(H, W, 3)).astype(np.float32)
    cost = rng.uniform(0, 2, (H, W)).astype(np.float32)
    count = rng.integers(0, 5, (H, W)).astype(np.int32)
    write_depth(tmp_path / "d.exr", DepthMap(z, valid, n, cost, count))
    assert set(exr_channel_names(tmp_path / "d.exr")) == {"Z", "valid", "N.X", "N.Y", "N.Z", "cost", "consistent"}
    d = read_depth(tmp_path / "d.exr", _camera(), normals=True, cost=True, consistent=True)
    np.testing.assert_array_equal(d.valid, valid)
    np.testing.assert_array_equal(d.z, np.where(valid, z, 0))  # no depth where invalid (docs/conventions.md)
    np.testing.assert_array_equal(d.normals, np.where(valid[..., None], n, 0))
    np.testing.assert_array_equal(d.cost, cost)  # the cost is kept everywhere
    np.testing.assert_array_equal(d.consistent, count)
    plain = read_depth(tmp_path / "d.exr")
    assert plain.normals is None and plain.cost is None and plain.consistent is None


def test_depth_missing_channels_name_the_file(tmp_path):
    write_depth(tmp_path / "d.exr", DepthMap(np.ones((H, W)), np.ones((H, W), bool)))
    with pytest.raises(PipelineError, match=r"d\.exr.*N\.X"):
        read_depth(tmp_path / "d.exr", normals=True)
    with pytest.raises(PipelineError, match=r"d\.exr.*cost"):
        read_depth(tmp_path / "d.exr", cost=True)
    write_exr(tmp_path / "z.exr", {"Z": np.ones((H, W))})
    with pytest.raises(PipelineError, match=r"z\.exr.*valid"):
        read_depth(tmp_path / "z.exr")
    with pytest.raises(PipelineError, match=r"d\.exr.*camera v"):
        read_depth(tmp_path / "d.exr", _camera(W + 1, H))


def test_ground_truth_round_trip(tmp_path):
    rng = _rng()
    valid = rng.random((H, W)) > 0.3
    known = rng.random((H, W)) > 0.5

    def img(c=3):
        return rng.random((H, W, c) if c > 1 else (H, W)).astype(np.float32)

    gt = GroundTruthView(img(), img(1), valid, img(), img(), img(), img(1), known)
    write_ground_truth(tmp_path / "g.exr", gt)
    assert set(exr_channel_names(tmp_path / "g.exr")) == {
        "R", "G", "B", "Z", "valid", "N.X", "N.Y", "N.Z", "diffuse.R", "diffuse.G", "diffuse.B",
        "specular.R", "specular.G", "specular.B", "roughness.Y", "known"}
    got = read_ground_truth(tmp_path / "g.exr", _camera(), known=True)
    np.testing.assert_array_equal(got.radiance, gt.radiance)  # radiance everywhere, the rest only where valid
    np.testing.assert_array_equal(got.valid, valid)
    np.testing.assert_array_equal(got.known, known & valid)
    for key in ("depth", "normals", "diffuse", "specular", "roughness"):
        want = getattr(gt, key)
        mask = valid if want.ndim == 2 else valid[..., None]
        np.testing.assert_array_equal(getattr(got, key), np.where(mask, want, 0), err_msg=key)
    assert read_ground_truth(tmp_path / "g.exr").known is None
    write_ground_truth(tmp_path / "nok.exr", GroundTruthView(*[getattr(gt, k) for k in (
        "radiance", "depth", "valid", "normals", "diffuse", "specular", "roughness")]))
    with pytest.raises(PipelineError, match=r"nok\.exr.*known"):
        read_ground_truth(tmp_path / "nok.exr", known=True)


def test_atlas_round_trip(tmp_path):
    rng = _rng()
    atlas = MaterialAtlas(rng.random((H, W, 3)).astype(np.float32), rng.random((H, W, 3)).astype(np.float32),
                          rng.random((H, W)).astype(np.float32))
    write_atlas(tmp_path / "a.exr", atlas)
    got = read_atlas(tmp_path / "a.exr")
    for key, value in atlas.as_dict().items():
        np.testing.assert_array_equal(getattr(got, key), value)
    write_exr(tmp_path / "b.exr", {"diffuse.R": np.zeros((H, W))})
    with pytest.raises(PipelineError, match=r"b\.exr.*diffuse\.G"):
        read_atlas(tmp_path / "b.exr")


def test_texture_round_trip(tmp_path):
    rng = _rng()
    rgb = rng.random((H, W, 3)).astype(np.float32)
    seen = rng.random((H, W)) > 0.5
    write_texture(tmp_path / "t.exr", Texture(rgb, seen))
    got = read_texture(tmp_path / "t.exr")
    np.testing.assert_array_equal(got.rgb, rgb)
    np.testing.assert_array_equal(got.seen, seen)
    np.testing.assert_array_equal(got.channels()[..., 3], seen.astype(np.float32))
    assert read_texture(tmp_path / "t.exr", seen=False).seen is None
    write_texture(tmp_path / "u.exr", Texture(rgb))
    assert read_texture(tmp_path / "u.exr").seen is None and read_texture(tmp_path / "u.exr").channels().shape[-1] == 3
    with pytest.raises(PipelineError, match=r"u\.exr.*seen"):
        read_texture(tmp_path / "u.exr", seen=True)


def test_rgb_mask_and_statistics_round_trip(tmp_path):
    rng = _rng()
    rgb = rng.random((H, W, 3)).astype(np.float32)
    write_rgb(tmp_path / "i.exr", rgb)
    np.testing.assert_array_equal(read_rgb(tmp_path / "i.exr", _camera()), rgb)
    mask = rng.random((H, W)) > 0.5
    write_mask(tmp_path / "m.exr", mask, "occluder")
    assert exr_channel_names(tmp_path / "m.exr") == ["occluder"]
    np.testing.assert_array_equal(read_mask(tmp_path / "m.exr", "occluder"), mask)
    with pytest.raises(PipelineError, match=r"m\.exr.*'mask'"):
        read_mask(tmp_path / "m.exr")
    with pytest.raises(PipelineError, match=r"m\.exr.*'R'"):
        read_rgb(tmp_path / "m.exr")
    stats = ViewStatistics(*(rng.random((H, W, 3)).astype(np.float32) for _ in range(3)))
    write_statistics(tmp_path / "s.exr", stats)
    assert set(exr_channel_names(tmp_path / "s.exr")) == {f"{s}.{c}" for s in ("min", "median", "max") for c in "RGB"}
    got = read_statistics(tmp_path / "s.exr")
    for key in ("min", "median", "max"):
        np.testing.assert_array_equal(getattr(got, key), getattr(stats, key))
    with pytest.raises(ValueError, match="3 channels"):
        write_rgb(tmp_path / "bad.exr", rgb[..., :2])
