"""The `mitsuba` capture kind: any XML scene, ground-truth maps for the BSDFs that map onto the project's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import DIFFUSE, ROUGHNESS, SPECULAR, read_exr, read_photo


@pytest.fixture
def tiny_cbox(tmp_path, load_stage):
    describe = load_stage("write_scene_description")
    desc = tmp_path / "description.yaml"
    describe.main(str(REPO / "resources/scenes/cbox/scene.yaml"), str(desc),
                  describe.Params(overrides={"camera_rig": {"n_views": 4, "width": 64, "height": 48},
                                             "render": {"spp": 4}}))
    prepare = load_stage("prepare_mitsuba_scene")
    prepare.main(str(desc), str(tmp_path / "cameras.json"), str(tmp_path / "views.json"),
                 str(tmp_path / "bsdfs.json"), str(tmp_path / "mesh.ply"), prepare.Params())
    return tmp_path


def test_prepare_lists_bsdfs_and_cameras(tiny_cbox):
    inventory = {s["shape"]: s for s in json.loads((tiny_cbox / "bsdfs.json").read_text())["shapes"]}
    assert inventory["plastic_ball"]["bsdf"] == "RoughPlastic" and inventory["plastic_ball"]["maps_to_project_brdf"]
    assert inventory["gold_ball"]["maps_to_project_brdf"]
    assert not inventory["glass_ball"]["maps_to_project_brdf"]
    classes = {name: e["material_class"] for name, e in inventory.items()}
    assert classes == {"plastic_ball": "glossy", "gold_ball": "metal", "glass_ball": "glossy",
                       "room": "diffuse_textured", "light": "diffuse_weak"}
    assert not inventory["light"]["in_gt_mesh"] and inventory["light"]["gt_faces"] == 0
    assert inventory["room"]["texture_contrast"] == pytest.approx(0.458, abs=0.01)  # the checkerboard
    assert json.loads((tiny_cbox / "views.json").read_text())["train"] == ["view_000", "view_001", "view_002",
                                                                            "view_003"]


@pytest.mark.requires_vectorized
def test_render_view_maps(tiny_cbox, load_stage, caplog):
    render = load_stage("render_mitsuba_view")
    out = tiny_cbox / "out"
    render.main(str(tiny_cbox / "description.yaml"), str(tiny_cbox / "cameras.json"), str(out / "v.png"),
                str(out / "v.exr"), str(out / "v.json"), "view_000", render.Params())
    assert read_photo(out / "v.png").shape == (48, 64, 3)
    gt = read_exr(out / "v.exr", DIFFUSE + SPECULAR + ROUGHNESS + ("known", "valid", "Z"))
    known, valid = gt[..., 7] > 0.5, gt[..., 8] > 0.5
    assert valid.mean() > 0.9 and known.sum() > 0.5 * valid.sum()
    meta = json.loads((out / "v.json").read_text())
    assert meta["unknown_bsdfs"] == ["SmoothDielectric"]
    # The plastic ball: diffuse (0.6, 0.2, 0.1), F0 of IOR 1.5 = 0.04, roughness sqrt(0.09) = 0.3.
    plastic = known & (np.abs(gt[..., 0] - 0.6) < 1e-3) & (np.abs(gt[..., 1] - 0.2) < 1e-3)
    assert plastic.sum() > 10
    np.testing.assert_allclose(gt[plastic][:, 3:6], 0.04, atol=1e-4)
    np.testing.assert_allclose(gt[plastic][:, 6], 0.3, atol=1e-4)
    # The gold ball: no diffuse, yellow F0 (R > G > B), roughness 0.4.
    gold = known & (np.abs(gt[..., 6] - 0.4) < 1e-3)
    assert gold.sum() > 10
    f0 = gt[gold][:, 3:6].mean(axis=0)
    assert np.all(gt[gold][:, 0:3] == 0) and f0[0] > f0[1] > f0[2] and f0[0] > 0.8
    assert np.all(np.isfinite(gt))


def test_missing_xml_is_a_clear_error(tmp_path, load_stage):
    desc = tmp_path / "d.yaml"
    desc.write_text(yaml.safe_dump({"mitsuba_xml": str(tmp_path / "nope.xml"), "camera_rig": {"n_views": 3}}))
    prepare = load_stage("prepare_mitsuba_scene")
    with pytest.raises(PipelineError, match="nope.xml"):
        prepare.main(str(desc), str(tmp_path / "c.json"), str(tmp_path / "v.json"), str(tmp_path / "b.json"),
                     str(tmp_path / "m.ply"), prepare.Params())
    (tmp_path / "bad.xml").write_text("<scene version='3.0.0'><shape type='nosuchshape'/></scene>")
    desc.write_text(yaml.safe_dump({"mitsuba_xml": str(tmp_path / "bad.xml"), "camera_rig": {"n_views": 3}}))
    with pytest.raises(PipelineError, match="bad.xml"):
        prepare.main(str(desc), str(tmp_path / "c.json"), str(tmp_path / "v.json"), str(tmp_path / "b.json"),
                     str(tmp_path / "m.ply"), prepare.Params())
    assert not (tmp_path / "c.json").exists() and not (tmp_path / "m.ply").exists()


GT_XML = """<scene version="3.0.0">
    <shape type="sphere" id="ball">
        <point name="center" x="-0.4" y="0.3" z="0.1"/><float name="radius" value="0.3"/>
        <bsdf type="roughplastic"><float name="alpha" value="0.04"/></bsdf>
    </shape>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><scale x="1.5" y="1.5"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><texture type="checkerboard" name="reflectance">
            <rgb name="color0" value="0.2"/><rgb name="color1" value="0.8"/></texture></bsdf>
    </shape>
    <shape type="rectangle" id="back">
        <transform name="to_world"><scale x="1.5" y="1.0"/><translate y="1.0" z="-1.5"/></transform>
        <bsdf type="diffuse"><texture type="checkerboard" name="reflectance">
            <rgb name="color0" value="0.5"/><rgb name="color1" value="0.51"/></texture></bsdf>
    </shape>
    <shape type="ply" id="block">
        <string name="filename" value="block.ply"/>
        <transform name="to_world"><rotate y="1" angle="30"/><translate x="0.5" z="0.2"/></transform>
        <bsdf type="conductor"><string name="material" value="Cu"/></bsdf>
    </shape>
    <shape type="cylinder" id="post">
        <point name="p0" x="0.9" y="0" z="-0.8"/><point name="p1" x="0.9" y="0.8" z="-0.8"/>
        <float name="radius" value="0.1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.4, 0.3"/></bsdf>
    </shape>
    <shape type="disk" id="lamp">
        <transform name="to_world"><scale value="0.2"/><rotate x="1" angle="90"/><translate y="1.8"/></transform>
        <emitter type="area"><rgb name="radiance" value="5, 5, 5"/></emitter>
    </shape>
</scene>
"""


def _block_mesh():
    """Box [0, 0.4] x [0, 0.5] x [0, 0.3] of 12 triangles."""
    from hybridscene.core.mesh_io import Mesh

    corners = np.array([[x, y, z] for x in (0, 0.4) for y in (0, 0.5) for z in (0, 0.3)], np.float32)
    faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return Mesh(corners, np.array(faces, np.int32))


@pytest.mark.requires_vectorized
def test_gt_mesh_reproduces_mitsuba_depth_and_classes(tmp_path, load_stage):
    """The GT mesh of a scene with a sphere, rectangles, a PLY mesh, a cylinder and an emitting disk: every
    non-emitting shape as world-space triangles whose ray-cast depth matches Mitsuba's own to < 1 mm away
    from shape boundaries, with the right bsdf_id and material class per triangle."""
    from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
    from hybridscene.core.material_classes import MATERIAL_CLASSES
    from hybridscene.core.mesh_io import read_ply, write_ply
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import load_scene_file, mesh_scene
    from scipy.ndimage import maximum_filter, minimum_filter

    write_ply(tmp_path / "block.ply", _block_mesh())
    (tmp_path / "scene.xml").write_text(GT_XML)
    desc = tmp_path / "description.yaml"
    desc.write_text(yaml.safe_dump({"mitsuba_xml": str(tmp_path / "scene.xml"), "camera_rig": {"n_views": 3}}))
    prepare = load_stage("prepare_mitsuba_scene")
    out = {k: str(tmp_path / f) for k, f in (("cameras", "c.json"), ("views", "v.json"), ("bsdfs", "b.json"),
                                             ("gt_mesh", "mesh.ply"))}
    prepare.main(str(desc), **out, params=prepare.Params())

    inventory = json.loads((tmp_path / "b.json").read_text())
    assert inventory["material_classes"] == list(MATERIAL_CLASSES)
    for _ in range(3):  # same output whatever order Mitsuba's parallel loader gives the shapes
        again = {k: v + ".again" for k, v in out.items()}
        prepare.main(str(desc), **again, params=prepare.Params())
        assert json.loads(Path(again["bsdfs"]).read_text())["shapes"] == inventory["shapes"]
        assert Path(again["gt_mesh"]).read_bytes() == Path(out["gt_mesh"]).read_bytes()
    shapes = inventory["shapes"]
    by_name = {e["shape"]: e for e in shapes}
    assert {n: e["material_class"] for n, e in by_name.items()} == {
        "ball": "glossy", "floor": "diffuse_textured", "back": "diffuse_weak", "block": "metal",
        "post": "diffuse_weak", "lamp": "diffuse_weak"}
    # checkerboard 0.2 / 0.8: luminance std 0.3 / mean 0.5
    assert by_name["floor"]["texture_contrast"] == pytest.approx(0.6, abs=0.01)
    assert by_name["back"]["texture_contrast"] < 0.03
    assert not by_name["lamp"]["in_gt_mesh"] and by_name["lamp"]["gt_faces"] == 0
    assert by_name["block"]["gt_faces"] == 12 and by_name["floor"]["gt_faces"] == 2

    gt = read_ply(tmp_path / "mesh.ply")
    bsdf_id, cls = gt.face_data["bsdf_id"], gt.face_data["material_class"]
    for i, e in enumerate(shapes):
        assert np.count_nonzero(bsdf_id == i) == e["gt_faces"]
        assert np.all(cls[bsdf_id == i] == MATERIAL_CLASSES.index(e["material_class"]))
    block = gt.vertices[np.unique(gt.faces[bsdf_id == [e["shape"] for e in shapes].index("block")])]
    assert block[:, 1].max() == pytest.approx(0.5, abs=1e-6)  # in world space: translated, rotated about y

    scene = load_scene_file(str(tmp_path / "scene.xml"))
    gt_scene = mesh_scene(gt, "gt")
    # Shape index of the G-buffer -> index in bsdfs.json, by shape id: Mitsuba's shape order may differ between
    # two loads of one file (its loader runs in parallel).
    bsdf_of_shape = np.array([-1 if s.is_emitter() else [e["shape"] for e in shapes].index(s.id())
                              for s in scene.shapes()])
    for eye in ((1.6, 1.2, 1.8), (-1.5, 0.8, 1.2)):
        R, t = look_at(np.array(eye), np.array([0.0, 0.3, -0.2]), np.array([0.0, 1.0, 0.0]))
        cam = Camera("v", 160, 120, intrinsics_from_fov(160, 120, 70.0), R, t)
        a, b = render_gbuffer(scene, cam), render_gbuffer(gt_scene, cam)
        shape_a = np.where(a["valid"], bsdf_of_shape[np.maximum(a["shape"], 0)], -1)
        shape_b = np.where(b["valid"], bsdf_id[np.maximum(b["triangle"], 0)], -1)
        assert np.mean(shape_a == shape_b) > 0.99
        interior = (minimum_filter(shape_a, 3) == maximum_filter(shape_a, 3)) & (shape_a >= 0)
        interior &= shape_a == shape_b
        assert interior.mean() > 0.5  # the rest: background and one-pixel bands at shape boundaries
        err = np.abs(a["depth"] - b["depth"])[interior]
        assert err.max() < 1e-3, err.max()
        for name in ("ball", "floor", "block", "post"):  # every kind of shape is seen and compared
            assert np.any(interior & (shape_a == [e["shape"] for e in shapes].index(name))), name
