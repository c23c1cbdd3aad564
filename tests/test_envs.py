"""The conda environment files agree with pyproject.toml."""

from __future__ import annotations

import re
import tomllib

import yaml


def _name(req: str) -> str:
    return re.split(r"[<>=!~ \[]", req, maxsplit=1)[0].lower()


def test_env_files_pin_what_pyproject_pins(repo):
    deps = tomllib.loads((repo / "pyproject.toml").read_text())["project"]["dependencies"]
    pinned = {_name(d): d.replace(" ", "") for d in deps}
    envs = sorted((repo / "envs").glob("*.yaml"))
    assert envs, "no environment files in envs/"
    for env_file in envs:
        env = yaml.safe_load(env_file.read_text())
        assert "python=3.11" in env["dependencies"], env_file
        pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict) and "pip" in d)
        assert "-e .." in pip, f"{env_file} does not install the project package"
        for req in (r for r in pip if not r.startswith("-")):
            name = _name(req)
            assert name in pinned, f"{env_file}: {name} is not a dependency in pyproject.toml"
            assert req.replace(" ", "") == pinned[name], f"{env_file}: {req!r} != pyproject {pinned[name]!r}"


def test_every_rule_names_an_existing_env(repo):
    for smk in (repo / "rules").glob("*.smk"):
        for env in re.findall(r'conda:\s*\n\s*"([^"]+)"', smk.read_text()):
            assert (smk.parent / env).resolve().is_file(), f"{smk.name}: missing {env}"
