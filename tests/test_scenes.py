"""Scene descriptions that extend another one (``extends:``), and the low-contrast toy variant."""

from __future__ import annotations

import pytest
import yaml

from conftest import REPO
from hybridscene.core.errors import PipelineError
from hybridscene.data.scenes import description_files, resolve_description


def _write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data))
    return path


def test_extends_merges_over_the_base_relative_to_the_file(tmp_path):
    base = _write(tmp_path / "base" / "scene.yaml", {
        "room": {"size": [5, 3, 4], "materials": {"walls": {"diffuse": 0.5, "roughness": 1.0}}},
        "objects": [{"name": "a"}, {"name": "b"}], "mitsuba_xml": "room.xml", "render": {"spp": 16}})
    child = _write(tmp_path / "variant" / "scene.yaml", {
        "extends": "../base/scene.yaml", "room": {"materials": {"walls": {"diffuse": 0.2}}},
        "objects": [{"name": "c"}]})
    grandchild = _write(tmp_path / "variant" / "tiny.yaml", {"extends": "scene.yaml", "render": {"spp": 4}})
    d = resolve_description(grandchild, {"render": {"denoise": False}})
    assert "extends" not in d
    assert d["room"] == {"size": [5, 3, 4], "materials": {"walls": {"diffuse": 0.2, "roughness": 1.0}}}
    assert d["objects"] == [{"name": "c"}]  # lists replace
    assert d["render"] == {"spp": 4, "denoise": False}
    assert d["mitsuba_xml"] == str((base.parent / "room.xml").resolve())  # relative to the file naming it
    assert description_files(grandchild) == [grandchild, child, child.parent / "../base/scene.yaml"]
    assert resolve_description(base, None)["mitsuba_xml"] == "room.xml"  # the top file: as written


def test_extends_cycle_and_missing_base_are_clear_errors(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    _write(a, {"extends": "b.yaml", "render": {"spp": 1}})
    _write(b, {"extends": "a.yaml"})
    with pytest.raises(PipelineError, match=r"cycle: .*a\.yaml -> .*b\.yaml -> .*a\.yaml"):
        resolve_description(a, None)
    assert description_files(a) == [a, b]  # stops at the cycle (resolve_description reports it)
    _write(a, {"extends": "a.yaml"})
    with pytest.raises(PipelineError, match="cycle"):
        resolve_description(a, None)
    _write(a, {"extends": "missing.yaml"})
    with pytest.raises(PipelineError, match=r"missing\.yaml: scene description not found \(extended by .*a\.yaml\)"):
        resolve_description(a, None)
    _write(a, {"extends": ["b.yaml"]})
    with pytest.raises(PipelineError, match="'extends' must name one description file"):
        resolve_description(a, None)


def test_toy_lowtex_extends_the_toy():
    toy = resolve_description(REPO / "resources/scenes/toy/scene.yaml", None)
    low = resolve_description(REPO / "resources/scenes/toy_lowtex/scene.yaml", None)
    for key in ("camera_rig", "capture", "render", "light", "atlas"):
        assert low[key] == toy[key], key
    assert low["room"]["size"] == toy["room"]["size"]
    assert [o["name"] for o in low["objects"]] == [o["name"] for o in toy["objects"]]
    plain = [o for o in low["objects"] if not isinstance(o["material"]["diffuse"], dict)
             and o["material"]["specular"] != 0 and o["material"]["roughness"] <= 0.2]
    assert [o["name"] for o in plain] == ["glossy_sphere"]  # one plain glossy object
    for part, mat in low["room"]["materials"].items():  # faint: narrow palettes, fewer marks than the toy
        spec = low["textures"][mat["diffuse"]["texture"]]
        base = toy["textures"][toy["room"]["materials"][part]["diffuse"]["texture"]]
        spread = max(max(c) - min(c) for c in zip(*spec["palette"]))
        assert spread <= 0.12, part
        assert spec["blobs_per_m2"] < base["blobs_per_m2"] / 5 and spec["lines_per_m2"] < base["lines_per_m2"] / 5
