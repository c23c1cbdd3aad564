"""Shared fixtures. The package is installed editable (pip install -e .); fall back to the source tree."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO / "workflow") not in sys.path:
    sys.path.insert(0, str(REPO / "workflow"))


@pytest.fixture
def repo() -> Path:
    return REPO


def load_stage_module(name: str):
    """Import ``workflow/scripts/<name>.py`` as a module (stage scripts are not in the package)."""
    import importlib.util

    mod_name = f"stage_{name}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, REPO / "workflow" / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def load_stage():
    """``load_stage("run_sfm")`` -> the stage script as a module (call its ``main``)."""
    return load_stage_module


@pytest.fixture(autouse=True, scope="session")
def _mitsuba_variant():
    """Set the pipeline's Mitsuba variant once, so tests that switch variants can switch back to it."""
    try:
        from hybridscene.render.variant import use_mitsuba

        use_mitsuba()
    except ImportError:
        pass
    yield
