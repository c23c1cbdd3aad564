"""Texture-space merge of per-view material maps (merge_materials) against the toy scene's true atlas.

A tiny toy capture (8 views 192x144, 256^2 atlas) is built and rendered as the pipeline does; its true per-view
maps (``capture/gt/{view}.exr``: diffuse, specular, roughness, valid) are fed to the merge as MaterialView files,
over the true mesh with uv (geometry ``provided``), so the merged atlas must reproduce ``capture/gt/atlas.exr``
on the texels the views see, up to the filtering of resampling: the per-view maps are the atlas looked up
(bilinear) at pixel centres, the merge looks them up (bilinear) at the texels' projections. Measured here: MSE
diffuse 1.3e-3 (it falls with the view resolution: 3.5e-3 at 96x72, 4.0e-4 at 384x288; the toy textures have
texel-scale grain), specular 2.9e-5, roughness 4.9e-5 (both constant per part: exact to float16 on 99% of the
seen texels, the rest at part boundaries).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import (
    DEPTH,
    DIFFUSE,
    ROUGHNESS,
    SPECULAR,
    MaterialAtlas,
    MaterialView,
    read_atlas,
    read_ground_truth,
    read_material_view,
    write_atlas,
    write_exr,
    write_material_view,
)

WIDTH, HEIGHT, N_VIEWS, ATLAS = 192, 144, 8, 256
TINY = {"camera_rig": {"n_views": N_VIEWS, "heldout_every": 0, "width": WIDTH, "height": HEIGHT},
        "render": {"spp": 1}, "atlas": {"resolution": ATLAS, "padding_px": 2}}
MAPS = ("diffuse", "specular", "roughness")
# Measured MSE (module docstring) with a margin of about 2.
MAX_MSE = {"diffuse": 2.5e-3, "specular": 1e-4, "roughness": 1e-4}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """build_toy_scene + render_view of the tiny toy capture; the true per-view maps as MaterialView files."""
    from conftest import REPO, load_stage_module
    from hybridscene.core.cameras import load_cameras
    from hybridscene.data.scenes import deep_merge, resolve_description

    root = tmp_path_factory.mktemp("toy_merge")
    desc = deep_merge(resolve_description(REPO / "resources/scenes/toy/scene.yaml", None), TINY)
    (root / "description.yaml").write_text(yaml.safe_dump(desc))
    build, render = load_stage_module("build_toy_scene"), load_stage_module("render_view")
    gt = {k: str(root / "gt" / f) for k, f in (("mesh", "mesh.ply"), ("atlas", "atlas.exr"),
                                                 ("cameras", "cameras.json"))}
    build.main(description=str(root / "description.yaml"), views=str(root / "views.json"), params=build.Params(),
               **gt)
    views = json.loads((root / "views.json").read_text())["train"]
    assert len(views) == N_VIEWS
    render.main(description=str(root / "description.yaml"), view=views, params=render.Params(), **gt,
                **{k: [str(root / d / f"{v}.{ext}") for v in views]
                   for k, d, ext in (("image", "images", "png"), ("gt", "gt", "exr"), ("meta", "meta", "json"))})
    cams = load_cameras(root / "gt/cameras.json")
    for c in cams:
        g = read_ground_truth(root / "gt" / f"{c.name}.exr", c)
        write_material_view(root / "views" / f"{c.name}.exr", MaterialView(g.diffuse, g.specular, g.roughness,
                                                                           g.valid))
    return root, cams


def run_merge(root, out, cameras="gt/cameras.json", maps="views", mesh="gt/mesh.ply", **params):
    """The merge_materials stage on the toy capture -> (merged atlas, seconds)."""
    import time

    from conftest import load_stage_module

    mod = load_stage_module("merge_materials")
    t0 = time.perf_counter()
    mod.main(str(root / mesh), str(root / cameras), str(root / maps), str(out / "atlas.exr"), str(out / "mesh.ply"),
             str(out / "previews"), mod.Params(geometry="provided", **params), reference=str(root / "gt/atlas.exr"))
    return read_atlas(out / "atlas.exr", coverage=True), time.perf_counter() - t0


@pytest.fixture(scope="module")
def merged(toy, tmp_path_factory):
    root, _ = toy
    out = tmp_path_factory.mktemp("merged")
    atlas, seconds = run_merge(root, out)
    print(f"merge of {N_VIEWS} views {WIDTH}x{HEIGHT} into a {ATLAS}^2 atlas: {seconds:.2f} s")
    return out, atlas


def texel_map(root):
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.geometry.texturing import rasterize_atlas

    return rasterize_atlas(read_ply(root / "gt/mesh.ply"), ATLAS, ATLAS)


def mse(a, b, mask):
    return float(np.mean((np.asarray(a, np.float64)[mask] - np.asarray(b, np.float64)[mask]) ** 2))


@pytest.mark.requires_vectorized
def test_merged_atlas_matches_the_true_atlas(toy, merged):
    from hybridscene.core.mesh_io import read_ply

    root, _ = toy
    out, atlas = merged
    truth = read_atlas(root / "gt/atlas.exr")
    tm = texel_map(root)
    seen = atlas.coverage > 0
    assert atlas.diffuse.shape == (ATLAS, ATLAS, 3) and atlas.roughness.shape == (ATLAS, ATLAS)
    assert not (seen & ~tm.covered).any() and seen.sum() > 0.5 * tm.covered.sum()
    assert 2 <= atlas.coverage.max() <= N_VIEWS
    errors = {k: mse(getattr(atlas, k), getattr(truth, k), seen) for k in MAPS}
    print("MSE on seen texels:", {k: f"{v:.2e}" for k, v in errors.items()})
    for k in MAPS:
        assert errors[k] < MAX_MSE[k], (k, errors[k])
    # Specular and roughness are constant per part: exact (float16 samples) away from the part boundaries.
    for k in ("specular", "roughness"):
        err = np.abs(getattr(atlas, k) - getattr(truth, k))[seen]
        assert np.mean(err.reshape(len(err), -1).max(-1) < 1e-3) > 0.97, k
    # Texels seen by one view are as good as the others: that view's value.
    one = atlas.coverage == 1
    assert one.sum() > 100 and mse(atlas.diffuse, truth.diffuse, one) < MAX_MSE["diffuse"]
    # The stage's other outputs: the mesh the atlas belongs to, the previews.
    mesh, written = read_ply(root / "gt/mesh.ply"), read_ply(out / "mesh.ply")
    np.testing.assert_array_equal(written.uv, mesh.uv)
    np.testing.assert_array_equal(written.faces, mesh.faces)
    for name in ("diffuse", "specular", "roughness", "coverage"):
        assert (out / "previews" / f"{name}.png").stat().st_size > 100


@pytest.mark.requires_vectorized
def test_texels_seen_by_no_view_are_filled(toy, merged):
    from scipy import ndimage

    root, _ = toy
    _, atlas = merged
    tm = texel_map(root)
    seen = atlas.coverage > 0
    unseen = tm.covered & ~seen  # inside charts (bottoms of objects, faces turned away from every camera)
    assert unseen.sum() > 100
    values = np.concatenate([atlas.diffuse, atlas.specular, atlas.roughness[..., None]], axis=-1)
    assert np.all(np.isfinite(values)) and values.min() >= 0.0 and values.max() <= 1.0
    # Each filled texel has the values of its nearest seen texel.
    _, (ii, jj) = ndimage.distance_transform_edt(~seen, return_indices=True)
    np.testing.assert_array_equal(values[~seen], values[ii, jj][~seen])


@pytest.mark.requires_vectorized
def test_a_view_alone_gives_its_value_and_the_median_takes_each_view_once(toy, tmp_path):
    """The last view's maps replaced by constants: where it alone sees a texel, the texel takes its constants;
    where it does not see the texel, nothing changes."""
    from hybridscene.core.cameras import save_cameras

    root, cams = toy
    const = {"diffuse": (0.2, 0.4, 0.6), "specular": (0.05, 0.5, 0.95), "roughness": 0.3}
    (tmp_path / "views").mkdir()
    for c in cams[:-1]:
        (tmp_path / "views" / f"{c.name}.exr").symlink_to(root / "views" / f"{c.name}.exr")
    last = read_material_view(root / "views" / f"{cams[-1].name}.exr", cams[-1])
    shape = last.valid.shape
    write_material_view(tmp_path / "views" / f"{cams[-1].name}.exr", MaterialView(
        np.broadcast_to(np.float32(const["diffuse"]), shape + (3,)),
        np.broadcast_to(np.float32(const["specular"]), shape + (3,)), np.full(shape, const["roughness"]),
        last.valid))
    save_cameras(tmp_path / "without_last.json", cams[:-1])
    save_cameras(tmp_path / "all.json", cams)
    for name in ("gt", "views"):  # run_merge takes paths relative to one root
        if not (tmp_path / name).exists():
            (tmp_path / name).symlink_to(root / name)
    a, _ = run_merge(tmp_path, tmp_path / "a", cameras="without_last.json")
    b, _ = run_merge(tmp_path, tmp_path / "b", cameras="all.json")
    alone = (a.coverage == 0) & (b.coverage == 1)
    untouched = a.coverage == b.coverage
    assert alone.sum() > 50 and untouched.sum() > 1000 and np.all(b.coverage - a.coverage <= 1)
    for k in MAPS:
        np.testing.assert_allclose(getattr(b, k)[alone], np.broadcast_to(const[k], getattr(b, k)[alone].shape),
                                   atol=5e-4, err_msg=k)  # float16 samples
        np.testing.assert_array_equal(getattr(b, k)[untouched & (a.coverage > 0)],
                                      getattr(a, k)[untouched & (a.coverage > 0)], err_msg=k)


def _write_raw_exr(path, channels: dict[str, np.ndarray]) -> None:
    """An EXR as another program may write it (NaN allowed: write_exr refuses them)."""
    import OpenImageIO as oiio

    names = list(channels)
    data = np.ascontiguousarray(np.stack([channels[n] for n in names], -1).astype(np.float32))
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], len(names), oiio.FLOAT)
    spec.channelnames = tuple(names)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(data)
    out.close()


@pytest.mark.requires_vectorized
def test_a_map_with_nan_is_an_error_naming_the_file(toy, tmp_path):
    from hybridscene.core.image_io import read_exr

    root, cams = toy
    (tmp_path / "views").mkdir()
    for c in cams:
        (tmp_path / "views" / f"{c.name}.exr").symlink_to(root / "views" / f"{c.name}.exr")
    bad = tmp_path / "views" / f"{cams[3].name}.exr"
    bad.unlink()
    names = DIFFUSE + SPECULAR + ROUGHNESS + (DEPTH[1],)
    data = read_exr(root / "views" / f"{cams[3].name}.exr", names)
    data[HEIGHT // 2, WIDTH // 2, 4] = np.nan
    _write_raw_exr(bad, {n: data[..., i] for i, n in enumerate(names)})
    (tmp_path / "gt").symlink_to(root / "gt")
    with pytest.raises(PipelineError, match=rf"{cams[3].name}\.exr.*NaN"):
        run_merge(tmp_path, tmp_path / "out")
    assert not (tmp_path / "out" / "atlas.exr").exists()


@pytest.mark.requires_vectorized
def test_a_mesh_without_uv_is_an_error_naming_the_file(toy, tmp_path):
    from hybridscene.core.mesh_io import Mesh, read_ply, write_ply

    root, _ = toy
    mesh = read_ply(root / "gt/mesh.ply")
    write_ply(tmp_path / "no_uv.ply", Mesh(mesh.vertices, mesh.faces))
    (tmp_path / "gt").symlink_to(root / "gt")
    (tmp_path / "views").symlink_to(root / "views")
    with pytest.raises(PipelineError, match=r"no_uv\.ply.*texture coordinates"):
        run_merge(tmp_path, tmp_path / "out", mesh="no_uv.ply")


def test_missing_view_map_is_an_error_naming_the_file(tmp_path, load_stage):
    from hybridscene.core.cameras import Camera, intrinsics_from_fov, save_cameras
    from hybridscene.core.mesh_io import Mesh, write_ply

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    write_ply(tmp_path / "m.ply", Mesh(v, np.array([[0, 1, 2]], np.int32), None, None, v[:, :2].copy()))
    save_cameras(tmp_path / "c.json", [Camera("v0", 8, 6, intrinsics_from_fov(8, 6, 60.0), np.eye(3), np.zeros(3))])
    (tmp_path / "maps").mkdir()
    mod = load_stage("merge_materials")
    with pytest.raises(PipelineError, match=r"maps/v0\.exr.*not found"):
        mod.main(str(tmp_path / "m.ply"), str(tmp_path / "c.json"), str(tmp_path / "maps"), str(tmp_path / "a.exr"),
                 str(tmp_path / "o.ply"), str(tmp_path / "p"), mod.Params())


def test_sample_buffer_median_counts_every_view_once():
    from hybridscene.geometry.texturing import SampleBuffer

    buf = SampleBuffer(4, 4, channels=7)
    # Texel 0: 1, 10, 2 (weights 1, 5, 1): unweighted median 2 (weighted: 10). Texel 1: 3, 5 -> 4 (the mean of
    # the two middle values). Texel 2: one sample. Texel 3: never seen -> 0.
    for texel, value, weight in ((0, 1.0, 1.0), (0, 10.0, 5.0), (0, 2.0, 1.0), (1, 3.0, 1.0), (1, 5.0, 2.0),
                                 (2, 0.25, 1.0)):
        buf.add(np.array([texel]), np.full((1, 7), value, np.float32), np.array([weight], np.float32))
    med = buf.median()
    assert med.shape == (4, 7)
    np.testing.assert_allclose(med[:, 0], [2.0, 4.0, 0.25, 0.0])
    np.testing.assert_allclose(med, np.repeat(med[:, :1], 7, axis=1))
    np.testing.assert_allclose(buf.weighted_median()[0], 10.0)
    # Chunked over texels: the same result.
    np.testing.assert_array_equal(buf.median(chunk=4), med)


def test_material_view_round_trip_and_size_check(tmp_path):
    from hybridscene.core.cameras import Camera, intrinsics_from_fov

    rng = np.random.default_rng(0)
    h, w = 6, 8
    valid = rng.random((h, w)) > 0.3
    view = MaterialView(rng.random((h, w, 3)).astype(np.float32), rng.random((h, w, 3)).astype(np.float32),
                        rng.random((h, w)).astype(np.float32), valid)
    write_material_view(tmp_path / "v.exr", view)
    cam = Camera("v", w, h, intrinsics_from_fov(w, h, 60.0), np.eye(3), np.zeros(3))
    got = read_material_view(tmp_path / "v.exr", cam)
    np.testing.assert_array_equal(got.valid, valid)
    for k in MAPS:  # zeroed where not valid
        want = getattr(view, k)
        np.testing.assert_array_equal(getattr(got, k), np.where(valid if want.ndim == 2 else valid[..., None],
                                                                want, 0), err_msg=k)
    assert got.channels().shape == (h, w, 7)
    wrong = Camera("v", w + 1, h, intrinsics_from_fov(w + 1, h, 60.0), np.eye(3), np.zeros(3))
    with pytest.raises(PipelineError, match=r"v\.exr.*9x6"):
        read_material_view(tmp_path / "v.exr", wrong)
    write_exr(tmp_path / "novalid.exr", {n: np.zeros((h, w)) for n in DIFFUSE + SPECULAR + ROUGHNESS})
    with pytest.raises(PipelineError, match=r"novalid\.exr.*valid"):
        read_material_view(tmp_path / "novalid.exr")


def test_atlas_round_trip_with_coverage(tmp_path):
    rng = np.random.default_rng(1)
    h, w = 5, 7
    maps = [rng.random((h, w, 3)).astype(np.float32), rng.random((h, w, 3)).astype(np.float32),
            rng.random((h, w)).astype(np.float32)]
    coverage = rng.integers(0, 40, (h, w)).astype(np.int32)
    write_atlas(tmp_path / "a.exr", MaterialAtlas(*maps, coverage))
    got = read_atlas(tmp_path / "a.exr")
    assert got.coverage.dtype == np.int32
    np.testing.assert_array_equal(got.coverage, coverage)
    for k, want in zip(MAPS, maps):
        np.testing.assert_array_equal(getattr(got, k), want)
    assert read_atlas(tmp_path / "a.exr", coverage=False).coverage is None
    write_atlas(tmp_path / "plain.exr", MaterialAtlas(*maps))  # the true atlas: no coverage
    assert read_atlas(tmp_path / "plain.exr").coverage is None
    with pytest.raises(PipelineError, match=r"plain\.exr.*coverage"):
        read_atlas(tmp_path / "plain.exr", coverage=True)


def test_stage_command_line(repo):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, str(repo / "workflow" / "scripts" / "merge_materials.py"), "--help"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "--reference" in res.stdout and "--max-samples" in res.stdout, res.stderr
