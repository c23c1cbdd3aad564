"""The `mitsuba` capture kind: any XML scene, ground-truth maps for the BSDFs that map onto the project's."""

from __future__ import annotations

import json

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
                 str(tmp_path / "bsdfs.json"), prepare.Params())
    return tmp_path


def test_prepare_lists_bsdfs_and_cameras(tiny_cbox):
    inventory = {s["shape"]: s for s in json.loads((tiny_cbox / "bsdfs.json").read_text())["shapes"]}
    assert inventory["plastic_ball"]["bsdf"] == "RoughPlastic" and inventory["plastic_ball"]["maps_to_project_brdf"]
    assert inventory["gold_ball"]["maps_to_project_brdf"]
    assert not inventory["glass_ball"]["maps_to_project_brdf"]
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
                     prepare.Params())
    (tmp_path / "bad.xml").write_text("<scene version='3.0.0'><shape type='nosuchshape'/></scene>")
    desc.write_text(yaml.safe_dump({"mitsuba_xml": str(tmp_path / "bad.xml"), "camera_rig": {"n_views": 3}}))
    with pytest.raises(PipelineError, match="bad.xml"):
        prepare.main(str(desc), str(tmp_path / "c.json"), str(tmp_path / "v.json"), str(tmp_path / "b.json"),
                     prepare.Params())
    assert not (tmp_path / "c.json").exists()
