"""The toy scene generator, its atlas and cameras, and the render_view stage on a tiny configuration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hybridscene.core.errors import PipelineError
from hybridscene.data.camera_rig import CameraRig, camera_rig, toy_cameras, view_names
from hybridscene.data.capture import (
    CaptureSettings,
    RenderSettings,
    capture_settings,
    capture_variation,
    render_settings,
    sampling_settings,
)
from hybridscene.data.scenes import resolve_description
from hybridscene.data.toy_scene import build_toy_scene, scene_parts

REPO = Path(__file__).resolve().parents[1]
GOLD = (1.0, 0.78, 0.34)
TINY = {"camera_rig": {"n_views": 4, "heldout_every": 2, "width": 64, "height": 48},
        "render": {"spp": 4}, "atlas": {"resolution": 256, "padding_px": 2}}


@pytest.fixture(scope="module")
def default_desc():
    return resolve_description(REPO / "resources/scenes/toy/scene.yaml", None)


@pytest.fixture(scope="module")
def small_scene(default_desc):
    """The default scene with a 512 atlas (geometry unchanged)."""
    desc = resolve_description_from(default_desc, {"atlas": {"resolution": 512, "padding_px": 3}})
    return desc, build_toy_scene(desc, seed=0)


def resolve_description_from(desc: dict, overrides: dict) -> dict:
    from hybridscene.data.scenes import deep_merge

    return deep_merge(desc, overrides)


def test_view_names(default_desc):
    train, held = view_names(default_desc)
    assert len(train) == 42 and held == [f"view_{i:03d}" for i in (7, 15, 23, 31, 39, 47)]
    assert train[0] == "view_000" and not set(train) & set(held)
    t2, h2 = view_names(resolve_description_from(default_desc, TINY))
    assert t2 == ["view_000", "view_002"] and h2 == ["view_001", "view_003"]


def test_cameras_in_room_looking_at_objects(default_desc):
    cams = toy_cameras(default_desc)
    assert [c.name for c in cams] == [f"view_{i:03d}" for i in range(48)]
    X, Y, Z = default_desc["room"]["size"]
    target = np.array(default_desc["camera_rig"]["target"])
    for c in cams:
        assert (c.width, c.height) == (640, 480)
        x, y, z = c.center
        assert abs(x) < X / 2 - 0.3 and 0.3 < y < Y - 0.3 and abs(z) < Z / 2 - 0.3
        px, depth = c.project(target[None])
        assert depth[0] > 0.5 and 0.3 * 640 < px[0, 0] < 0.7 * 640 and 0.3 * 480 < px[0, 1] < 0.7 * 480
        assert c.R[1] @ np.array([0, -1.0, 0]) > 0.7  # image up is world up
    # Neighbouring views overlap: their viewing directions differ by < 20 degrees (fov_x 70).
    for a, b in zip(cams, cams[1:] + cams[:1]):
        assert np.degrees(np.arccos(np.clip(a.forward @ b.forward, -1, 1))) < 20


def test_mesh_orientation_and_size(small_scene):
    desc, scene = small_scene
    m = scene.mesh
    v, f, n = m.vertices.astype(np.float64), m.faces, m.normals.astype(np.float64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(np.linalg.norm(fn, axis=1) > 0)
    assert np.all(np.einsum("ij,ij->i", fn, n[f].sum(1)) > 0), "winding disagrees with vertex normals"
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)
    # Room surfaces face inwards: a step along the normal from a face centre stays inside the room.
    X, Y, Z = desc["room"]["size"]
    room = np.isin(scene.face_part, [scene.parts.index(p) for p in ("floor", "ceiling", "wall_left")])
    c = v[f[room]].mean(1) + 0.01 * fn[room] / np.linalg.norm(fn[room], axis=1, keepdims=True)
    assert np.all((np.abs(c[:, 0]) < X / 2) & (c[:, 1] > 0) & (c[:, 1] < Y) & (np.abs(c[:, 2]) < Z / 2))
    for part in ("glossy_sphere", "gold_sphere"):
        assert 2000 <= np.sum(scene.face_part == scene.parts.index(part)) <= 5000
    assert len(f) < 20000
    assert scene_parts(desc) == scene.parts  # without building the atlas


def test_charts_disjoint_padded_and_uvs_inside(small_scene):
    desc, scene = small_scene
    res, pad = 512, 3
    owner = np.full((res, res), -1)
    for i, ch in enumerate(scene.charts):
        x0, y0, w, h = ch["rect"]
        assert x0 - pad >= 0 and y0 - pad >= 0 and x0 + w + pad <= res and y0 + h + pad <= res
        block = owner[y0 - pad:y0 + h + pad, x0 - pad:x0 + w + pad]
        assert np.all(block == -1), f"chart {ch['name']} overlaps another"
        block[:] = i
    # Every vertex uv lies inside the interior of a chart of its own part.
    uv = scene.mesh.uv
    px = uv[:, 0] * res
    py = (1 - uv[:, 1]) * res
    vpart = np.full(len(uv), -1)
    vpart[scene.mesh.faces.ravel()] = np.repeat(scene.face_part, 3)
    for ch in scene.charts:
        x0, y0, w, h = ch["rect"]
        inside = (px >= x0 - 1e-3) & (px <= x0 + w + 1e-3) & (py >= y0 - 1e-3) & (py <= y0 + h + 1e-3)
        assert np.all(vpart[inside] == scene.parts.index(ch["part"]))
    assert np.all(scene.atlas["diffuse"] >= 0) and np.all(scene.atlas["diffuse"] <= 1)


def test_seeded(default_desc):
    desc = resolve_description_from(default_desc, TINY)
    a, b, c = (build_toy_scene(desc, s).atlas["diffuse"] for s in (0, 0, 1))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).mean() > 0.01
    capture = capture_settings(desc)
    ev, wb = capture_variation(capture, 3)
    ev2, wb2 = capture_variation(capture_settings(desc), 3)
    assert ev == ev2 and np.array_equal(wb, wb2) and abs(ev) <= 0.5 and np.all(np.abs(wb - 1) <= 0.04)
    assert capture_variation(capture, 4)[0] != ev
    reseeded = capture_settings(resolve_description_from(desc, {"capture": {"seed": 5}}))
    assert reseeded.seed == 5 and capture_variation(reseeded, 3)[0] != ev


def test_description_sections_parsed_once_with_defaults(default_desc):
    """camera_rig / capture / render: values from the description, defaults from the dataclasses only."""
    rig = camera_rig(default_desc)
    assert rig.n_views == 48 and rig.target == (0.0, 0.45, 0.0) and isinstance(rig.height_cycles, float)
    assert camera_rig({"camera_rig": {}}) == CameraRig()
    assert capture_settings({}) == CaptureSettings() and render_settings({}) == RenderSettings()
    assert render_settings(default_desc).a_min == RenderSettings().a_min == 1e-3
    assert sampling_settings(RenderSettings())[:2] == (16, True)  # one spp default for toy and Mitsuba scenes
    assert sampling_settings(RenderSettings(), spp=64)[1] is False
    assert sampling_settings(RenderSettings(), 4, "off")[1] is False


@pytest.mark.parametrize("section, values, message", [
    ("camera_rig", {"n_view": 3}, "camera_rig.n_view"),
    ("camera_rig", {"n_views": 0}, "camera_rig.n_views must be >= 1"),
    ("camera_rig", {"radii": [1.0]}, "camera_rig.radii must have 2 elements"),
    ("camera_rig", {"width": "wide"}, "camera_rig.width must be int"),
    ("capture", {"sed": 1}, "capture.sed"),
    ("render", {"spp": 8, "a_mn": 0.01}, "render.a_mn"),
    ("render", {"max_depth": "deep"}, "render.max_depth"),
])
def test_description_section_errors_name_the_key(section, values, message):
    desc = {"camera_rig": {}, section: values}
    parse = {"camera_rig": camera_rig, "capture": capture_settings, "render": render_settings}[section]
    with pytest.raises(PipelineError, match=message.replace(".", r"\.").replace("[", r"\[")):
        parse(desc)
    with pytest.raises(PipelineError, match="camera_rig"):
        view_names({})


@pytest.mark.requires_vectorized
def test_atlas_at_hit_uv_reproduces_materials(small_scene):
    """Ray-cast the mesh; the atlas at each hit uv gives the material of the hit triangle's part."""
    from hybridscene.core.cameras import Camera
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_shape_index, sample_atlas, scene_dict
    from hybridscene.render.variant import use_mitsuba

    desc, scene = small_scene
    mi = use_mitsuba()
    sc = mi.load_dict(scene_dict(scene.mesh, scene.atlas, 1e-3, light=scene.light))
    cam0 = toy_cameras(desc)[0]
    cam = Camera(cam0.name, 160, 120, np.diag([0.25, 0.25, 1]) @ cam0.K, cam0.R, cam0.t)
    g = render_gbuffer(sc, cam)
    on_mesh = g["valid"] & (g["shape"] == mesh_shape_index(sc))
    part = np.full(g["triangle"].shape, -1)
    part[on_mesh] = scene.face_part[g["triangle"][on_mesh]]
    seen = set()
    for name, mat in scene.materials.items():
        sel = part == scene.parts.index(name)
        if sel.sum() < 20:
            continue
        seen.add(name)
        uv = g["uv"][sel]
        np.testing.assert_allclose(sample_atlas(scene.atlas["specular"], uv), np.tile(mat["specular"], (len(uv), 1)),
                                   atol=1e-6, err_msg=name)
        np.testing.assert_allclose(sample_atlas(scene.atlas["roughness"], uv), mat["roughness"], atol=1e-6,
                                   err_msg=name)
        if mat["diffuse"] is not None:
            np.testing.assert_allclose(sample_atlas(scene.atlas["diffuse"], uv),
                                       np.tile(mat["diffuse"], (len(uv), 1)), atol=1e-6, err_msg=name)
    assert {"gold_sphere", "glossy_sphere", "box", "rough_cylinder", "floor"} <= seen
    np.testing.assert_allclose(scene.materials["gold_sphere"]["specular"], GOLD)


@pytest.fixture(scope="module")
def tiny_capture(tmp_path_factory, default_desc):
    """build_toy_scene + render_view (64x48, 4 spp) of view_001, twice with capture.seed 0 and once with 5."""
    from conftest import load_stage_module

    build, render = load_stage_module("build_toy_scene"), load_stage_module("render_view")
    root = tmp_path_factory.mktemp("tiny")
    desc_path = root / "description.yaml"
    desc_path.write_text(yaml.safe_dump(resolve_description_from(default_desc, TINY)))
    reseeded = root / "description_seed5.yaml"
    reseeded.write_text(yaml.safe_dump(resolve_description_from(default_desc, {**TINY, "capture": {"seed": 5}})))
    gt = {k: str(root / "gt" / f) for k, f in (("mesh", "mesh.ply"), ("atlas", "atlas.exr"),
                                                 ("cameras", "cameras.json"))}
    build.main(description=str(desc_path), views=str(root / "views.json"), params=build.Params(), **gt)
    runs = {}
    for tag, path in (("a", desc_path), ("b", desc_path), ("c", reseeded)):
        out = {"image": root / tag / "view_001.png", "gt": root / tag / "view_001.exr",
               "meta": root / tag / "view_001.json"}
        render.main(description=str(path), view="view_001", params=render.Params(), **gt,
                    **{k: str(v) for k, v in out.items()})
        runs[tag] = out
    return root, runs


@pytest.mark.requires_vectorized
def test_render_view_tiny(tiny_capture):
    from hybridscene.core.colour import encode_8bit
    from hybridscene.core.image_io import DEPTH, DIFFUSE, NORMAL, RGB, ROUGHNESS, SPECULAR, read_exr, read_photo

    root, runs = tiny_capture
    assert json.loads((root / "views.json").read_text()) == {"train": ["view_000", "view_002"],
                                                             "heldout": ["view_001", "view_003"]}
    r = runs["a"]
    meta = json.loads(r["meta"].read_text())
    assert meta["spp"] == 4 and meta["denoised"] is True and 3 <= meta["max_depth"] <= 16
    assert meta["variant"] and meta["render_seconds"] > 0 and abs(meta["exposure_ev"]) <= 0.5
    img = read_photo(r["image"])
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and 10 < img.mean() < 245
    gt = read_exr(r["gt"], RGB + DEPTH + NORMAL + DIFFUSE + SPECULAR + ROUGHNESS)
    rgb, z, valid = gt[..., :3], gt[..., 3], gt[..., 4] > 0.5
    assert np.all(np.isfinite(gt)) and rgb.mean() > 0.01
    # The photo is the radiance after exposure and white balance, encoded as the camera does.
    expected = encode_8bit(rgb * 2.0 ** meta["exposure_ev"] * np.array(meta["white_balance"], np.float32))
    assert np.abs(img.astype(int) - expected.astype(int)).max() <= 1
    assert valid.mean() > 0.9 and np.all(z[valid] > 0.2) and np.all(gt[~valid, 3:] == 0)
    np.testing.assert_allclose(np.linalg.norm(gt[valid][:, 5:8], axis=1), 1, atol=1e-3)
    # Gold sphere pixels: where specular is gold-like, the whole material matches the description.
    spec = gt[..., 11:14]
    gold = valid & (np.abs(spec - GOLD).max(-1) < 1e-3)
    assert gold.sum() > 5
    np.testing.assert_allclose(gt[gold][:, 8:11], 0.02, atol=1e-5)
    np.testing.assert_allclose(gt[gold][:, 14], 0.25, atol=1e-5)


@pytest.mark.requires_vectorized
def test_render_view_seeded(tiny_capture):
    from hybridscene.core.image_io import RGB, read_exr, read_photo

    _, runs = tiny_capture
    a, b, c = runs["a"], runs["b"], runs["c"]
    np.testing.assert_array_equal(read_photo(a["image"]), read_photo(b["image"]))
    np.testing.assert_array_equal(read_exr(a["gt"], RGB), read_exr(b["gt"], RGB))
    ma, mc = (json.loads(r["meta"].read_text()) for r in (a, c))
    assert ma["exposure_ev"] != mc["exposure_ev"] and ma["render_seed"] != mc["render_seed"]
    assert (ma["capture_seed"], mc["capture_seed"]) == (0, 5)


@pytest.mark.requires_vectorized
def test_auto_max_depth(small_scene):
    """Closed room, albedo ~0.5, a gold mirror-like sphere: 6 + 1; the same content without walls: open, 3."""
    from hybridscene.core.mesh_io import Mesh
    from hybridscene.render.scene import auto_max_depth, scene_dict
    from hybridscene.render.variant import use_mitsuba

    desc, scene = small_scene
    mi = use_mitsuba()
    origins = np.array([c.center for c in toy_cameras(desc)])
    closed = mi.load_dict(scene_dict(scene.mesh, scene.atlas, 1e-3, light=scene.light))
    depth, why = auto_max_depth(closed, origins, scene.atlas)
    assert depth == 7 and "closed" in why and "mirror" in why
    keep = scene.face_part == scene.parts.index("floor")
    m = scene.mesh
    floor = Mesh(m.vertices, m.faces[keep], m.normals, None, m.uv)
    depth_open, why_open = auto_max_depth(mi.load_dict(scene_dict(floor, scene.atlas, 1e-3)), origins, scene.atlas)
    assert depth_open == 3 and "open" in why_open


@pytest.mark.requires_vectorized
def test_render_view_batch_equals_one_job_per_view(tiny_capture, tmp_path):
    """A batch job (rules/capture.smk renders render.views_per_job views per job) writes, for every view, the
    same files as a job of that view alone: each view's seeds come from the capture seed and its index."""
    from conftest import load_stage_module

    from hybridscene.core.image_io import RGB, read_exr, read_photo

    root, runs = tiny_capture
    render = load_stage_module("render_view")
    gt = {k: str(root / "gt" / f) for k, f in (("mesh", "mesh.ply"), ("atlas", "atlas.exr"),
                                                 ("cameras", "cameras.json"))}
    views = ["view_000", "view_001"]
    out = {k: [str(tmp_path / f"{v}.{ext}") for v in views] for k, ext in (("image", "png"), ("gt", "exr"),
                                                                           ("meta", "json"))}
    render.main(description=str(root / "description.yaml"), view=views, params=render.Params(), **gt, **out)
    single = runs["a"]
    np.testing.assert_array_equal(read_photo(out["image"][1]), read_photo(single["image"]))
    np.testing.assert_array_equal(read_exr(out["gt"][1], RGB), read_exr(single["gt"], RGB))
    batch_meta, single_meta = (json.loads(Path(p).read_text()) for p in (out["meta"][1], single["meta"]))
    assert batch_meta["render_seed"] == single_meta["render_seed"] and batch_meta["view"] == "view_001"
    with pytest.raises(PipelineError, match="2 views but 1 images"):
        render.main(description=str(root / "description.yaml"), view=views, params=render.Params(), **gt,
                    image=out["image"][:1], gt=out["gt"], meta=out["meta"])
