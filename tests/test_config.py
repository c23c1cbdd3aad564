"""config/config.yaml and config/schema.yaml agree with each other and with the stages' parameter classes."""

from __future__ import annotations

import dataclasses

import jsonschema
import pytest
import yaml

from conftest import REPO, load_stage_module
from hybridscene.geometry.colmap_utils import SfmParams

SECTIONS = {
    "sfm": SfmParams,
    "select_views": lambda: load_stage_module("select_views").Params,
    "estimate_depth": lambda: load_stage_module("estimate_depth").Params,
    "filter_depth": lambda: load_stage_module("filter_depth").Params,
    "fuse_depth": lambda: load_stage_module("fuse_depth").Params,
    "mesh_points": lambda: load_stage_module("mesh_points").MeshingParams,
    "evaluate_mvs": lambda: load_stage_module("evaluate_mvs").EvaluateMvsParams,
    "texture_mesh": lambda: load_stage_module("texture_mesh").Params,
    "evaluate_texture": lambda: load_stage_module("evaluate_texture").Params,
    "colour": lambda: load_stage_module("decode_image").Params,
    "photos": lambda: {f.name: f for f in dataclasses.fields(load_stage_module("plan_photos").Params)
                       if f.name != "heldout"},
}


def _fields(spec):
    spec = spec() if callable(spec) and not dataclasses.is_dataclass(spec) else spec
    if isinstance(spec, dict):
        return spec
    return {f.name: f for f in dataclasses.fields(spec)}


@pytest.fixture(scope="module")
def schema():
    return yaml.safe_load((REPO / "config/schema.yaml").read_text())


def test_config_validates(schema):
    jsonschema.validate(yaml.safe_load((REPO / "config/config.yaml").read_text()), schema)


def test_every_key_has_description_and_default(schema):
    def walk(node, path):
        for key, sub in node.get("properties", {}).items():
            assert "description" in sub, f"{path}{key} has no description"
            assert "default" in sub, f"{path}{key} has no default"
            walk(sub, f"{path}{key}.")
        if isinstance(node.get("additionalProperties"), dict):
            walk(node["additionalProperties"], f"{path}*.")

    walk(schema, "")


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_schema_defaults_match_parameter_classes(schema, section):
    fields = _fields(SECTIONS[section])
    props = schema["properties"][section]["properties"]
    assert set(props) == set(fields), f"{section}: schema {sorted(props)} vs parameters {sorted(fields)}"
    for name, f in fields.items():
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        expected = list(default) if isinstance(default, tuple) else default
        assert props[name]["default"] == pytest.approx(expected), f"{section}.{name}"


def test_unknown_keys_are_rejected(schema):
    config = yaml.safe_load((REPO / "config/config.yaml").read_text())
    config["sfm"]["bogus"] = 1
    with pytest.raises(jsonschema.ValidationError, match="bogus"):
        jsonschema.validate(config, schema)
