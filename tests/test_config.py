"""config/schema.yaml is generated from the parameter dataclasses; config/config.yaml validates against it."""

from __future__ import annotations

import dataclasses
import typing

import jsonschema
import pytest
import yaml

from conftest import REPO, load_stage_module
from hybridscene.core import config_schema
from hybridscene.core.params import default_of, from_mapping, param
from hybridscene.core.stage import params_from_dict

TEMPLATE = yaml.safe_load((REPO / "config/schema.template.yaml").read_text())
# Config section -> (parameter class, fields left out), from the template's one table.
SECTIONS = {name: (config_schema.load_class(node["x-params"]), tuple(node.get("x-exclude", ())))
            for name, node in TEMPLATE["properties"].items() if "x-params" in node}
STAGES = sorted(p.stem for p in (REPO / "workflow/scripts").glob("*.py"))
DESCRIPTION_CLASSES = ("hybridscene.data.camera_rig:CameraRig", "hybridscene.data.capture:CaptureSettings",
                       "hybridscene.data.capture:RenderSettings")


@pytest.fixture(scope="module")
def schema():
    return yaml.safe_load((REPO / "config/schema.yaml").read_text())


@pytest.fixture(scope="module")
def config():
    return yaml.safe_load((REPO / "config/config.yaml").read_text())


def test_schema_is_generated_from_the_dataclasses():
    """A default or description changed in a dataclass (or the template) must be regenerated into the schema."""
    committed = (REPO / "config/schema.yaml").read_text()
    assert committed == config_schema.render(), (
        "config/schema.yaml is out of date: run python -m hybridscene.core.config_schema --write config/schema.yaml")
    assert config_schema.main(["--check", str(REPO / "config/schema.yaml")]) == 0


def test_every_stage_section_is_generated():
    assert set(SECTIONS) == {"colour", "photos", "ground_truth",
                             "sfm", "register_heldout",
                             "select_views", "estimate_depth", "refine_depth", "filter_depth",
                             "fuse_depth", "mesh_points", "evaluate_mvs", "texture_mesh", "evaluate_texture",
                             "harmonize", "variance_mesh", "harmonize_view", "harmonize_baseline", "vd_texture",
                             "evaluate_harmonization",
                             "material_stats", "merge_materials", "dataset", "dataset_tiny", "material_network",
                             "predict_materials", "material_loss", "train_materials", "evaluate_materials",
                             "pvm_mesh", "pvm_tiles", "render_novel_view", "render_camera_path", "evaluate_ibr",
                             "sweep_ibr",
                             "rerender", "neural", "neural_generator", "neural_exploration"}


def test_config_validates(schema, config):
    jsonschema.validate(config, schema)


def test_every_key_has_description_and_default(schema):
    def walk(node, path):
        for key, sub in node.get("properties", {}).items():
            assert sub.get("description"), f"{path}{key} has no description"
            assert "default" in sub, f"{path}{key} has no default"
            walk(sub, f"{path}{key}.")
        if isinstance(node.get("additionalProperties"), dict):
            walk(node["additionalProperties"], f"{path}*.")

    walk(schema, "")


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_schema_defaults_match_parameter_classes(schema, section):
    cls, exclude = SECTIONS[section]
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in exclude}
    props = schema["properties"][section]["properties"]
    assert list(props) == list(fields), f"{section}: schema {list(props)} vs parameters {list(fields)}"
    for name, f in fields.items():
        default = default_of(f)
        expected = list(default) if isinstance(default, tuple) else default
        if isinstance(expected, dict):  # pytest.approx does not nest (sweep_ibr.values: lists per parameter)
            assert props[name]["default"] == expected, f"{section}.{name}"
        else:
            assert props[name]["default"] == pytest.approx(expected), f"{section}.{name}"
        assert props[name]["description"] == f.metadata["help"], f"{section}.{name}"


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_config_sections_build_their_parameter_class(config, section):
    cls, exclude = SECTIONS[section]
    params = params_from_dict(cls, config.get(section, {}))
    assert isinstance(params, cls)


def test_unknown_keys_are_rejected(schema, config):
    config = {**config, "sfm": {**config["sfm"], "bogus": 1}}
    with pytest.raises(jsonschema.ValidationError, match="bogus"):
        jsonschema.validate(config, schema)


@pytest.mark.parametrize("section, key, value", [
    ("sfm", "camera_model", "FISHEYE"),  # choices -> enum
    ("sfm", "max_unregistered_fraction", 1.5),  # maximum
    ("sfm", "adapt_peak_thresholds", [0.004, 0.0]),  # item bound
    ("estimate_depth", "downscale", 0),  # minimum
    ("select_views", "depth_percentiles", [1.0, 50.0, 99.0]),  # fixed-length tuple
    ("colour", "transfer", "linear"),
    ("texture_mesh", "resolution", 2048.5),  # integer
])
def test_declared_bounds_and_types_are_in_the_schema(schema, config, section, key, value):
    bad = {**config, section: {**config.get(section, {}), key: value}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_scene_keys_come_from_their_fields(schema):
    scene = schema["properties"]["scenes"]["additionalProperties"]["properties"]
    metric = config_schema.load_class("hybridscene.geometry.align:MetricParams")
    assert scene["metres_per_unit"]["default"] == metric().metres_per_unit
    assert scene["metres_per_unit"]["exclusiveMinimum"] == 0
    assert scene["heldout"] == {"description": scene["heldout"]["description"], "type": "array",
                                "items": {"type": "string"}, "default": []}


def test_type_schema():
    ts = config_schema.type_schema
    assert ts(bool) == {"type": "boolean"} and ts(float) == {"type": "number"} and ts(dict) == {"type": "object"}
    assert ts(list[int]) == {"type": "array", "items": {"type": "integer"}}
    assert ts(tuple[float, float]) == {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    assert ts(tuple[float, ...]) == {"type": "array", "items": {"type": "number"}}
    assert ts(typing.Optional[int]) == {"type": ["integer", "null"]}
    assert ts(int | str) == {"type": ["integer", "string"]}


def test_field_without_description_is_an_error():
    @dataclasses.dataclass
    class Bad:
        a: int = param(1, "described")
        b: int = 2

    with pytest.raises(ValueError, match="Bad.b has no description"):
        config_schema.section_schema(Bad)


@pytest.mark.parametrize("stage", STAGES)
def test_stage_parameters_live_in_the_package_and_are_described(stage):
    """Each stage script imports its parameter dataclass from the package; every field has a description."""
    mod = load_stage_module(stage)
    own = [n for n, v in vars(mod).items() if dataclasses.is_dataclass(v) and v.__module__ == mod.__name__]
    assert not own, f"{stage}.py defines parameter classes {own}; move them into the package module of the stage"
    classes = {v for n, v in vars(mod).items() if dataclasses.is_dataclass(v) and n.endswith("Params")}
    assert classes, f"{stage}.py has no parameter class"
    for cls in classes:
        assert cls.__module__.startswith("hybridscene."), cls
        for f in dataclasses.fields(cls):
            assert f.metadata.get("help"), f"{cls.__name__}.{f.name} has no description (param(..., help))"


@pytest.mark.parametrize("spec", DESCRIPTION_CLASSES)
def test_description_sections_are_described(spec):
    cls = config_schema.load_class(spec)
    for f in dataclasses.fields(cls):
        assert f.metadata.get("help"), f"{cls.__name__}.{f.name} has no description"
    assert from_mapping(cls, {}, "section") == cls()
