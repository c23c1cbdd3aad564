"""Shared fixtures. The package is installed editable (pip install -e .); fall back to the source tree."""

from __future__ import annotations

import os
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


VECTORIZED = ("cuda_ad_rgb", "llvm_ad_rgb")
_vectorized: dict[str, str | None] = {}


def vectorized_mitsuba_unusable() -> str | None:
    """None when this process renders with Mitsuba's llvm or cuda variant (the pipeline's choice, by
    :func:`hybridscene.render.variant.choose_variant` and its child-process probe), else why not. Cached."""
    if "why" not in _vectorized:
        why = None
        try:
            from hybridscene.core.errors import PipelineError
            from hybridscene.render import variant

            try:
                name = variant.choose_variant()
            except PipelineError as e:
                name, why = None, str(e)
            if name is not None and not name.startswith(("llvm_", "cuda_")):
                forced = os.environ.get(variant.FORCE_ENV, "").strip()
                why = (f"{variant.FORCE_ENV}={forced} forces it" if forced else
                       "; ".join(f"{v}: {variant.probe_variant(v)[1]}" for v in VECTORIZED))
                why = f"the variant here is {name} ({why})"
        except ImportError as e:
            why = f"Mitsuba cannot be imported ({e})"
        _vectorized["why"] = why
    return _vectorized["why"]


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """``@pytest.mark.requires_vectorized`` (ray casting, G-buffers): skip, with the reason, before the
    test's fixtures run, when Mitsuba's llvm_ad_rgb / cuda_ad_rgb variant is not usable here."""
    if item.get_closest_marker("requires_vectorized"):
        why = vectorized_mitsuba_unusable()
        if why:
            pytest.skip(f"needs Mitsuba's llvm_ad_rgb or cuda_ad_rgb variant (install LLVM >= 16, e.g. "
                        f"apt-get install libllvm19): {why}")


@pytest.fixture
def restore_threads(monkeypatch):
    """Undo what ``core.threads.set_threads`` (run by the stage runner) does to this process: module state,
    thread environment variables, torch's and Dr.Jit's pools (those already imported)."""
    import os

    from hybridscene.core import threads

    for var in threads.ENV_VARS:  # monkeypatch restores these, whatever set_threads writes
        if var in os.environ:
            monkeypatch.setenv(var, os.environ[var])
        else:
            monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(threads, "_threads", None)
    monkeypatch.setattr(threads, "_applied", {})
    import torch  # imported here so that its pool is restored even when the test imports it first

    try:
        import drjit
    except ImportError:
        drjit = None
    before = (torch.get_num_threads(), drjit.thread_count() if drjit else None)
    yield
    torch.set_num_threads(before[0])
    if drjit:
        drjit.set_thread_count(before[1])


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A dataset of two configurations of dataset_tiny (train_000, eval_000; 3 views of 64x40 each), rendered,
    with their statistics (from the true geometry). Read-only for the tests that share it."""
    import yaml
    from hybridscene.appearance.view_statistics import StatsParams
    from hybridscene.core.material_classes import GroundTruthParams
    from hybridscene.core.params import from_mapping
    from hybridscene.data.dataset import DatasetParams

    tiny = from_mapping(DatasetParams, yaml.safe_load((REPO / "config/config.yaml").read_text())["dataset_tiny"],
                        "dataset_tiny")
    make, render = load_stage_module("dataset_config"), load_stage_module("render_dataset_config")
    stats = load_stage_module("dataset_stats")
    root = tmp_path_factory.mktemp("dataset")
    for name in ("train_000", "eval_000"):
        config = root / "configs" / f"{name}.yaml"
        make.main(configuration=str(config), name=name, dataset="dataset_tiny", params=tiny)
        out = root / name
        render.main(configuration=str(config), mesh=str(out / "capture/gt/mesh.ply"),
                    cameras=str(out / "capture/gt/cameras.json"), stats=str(out / "stats.json"),
                    capture=str(out / "capture"), params=GroundTruthParams())
        stats.main(cameras=str(out / "capture/gt/cameras.json"), capture=str(out / "capture"),
                   stats=str(out / "stats"), params=StatsParams())
    return root


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """The tiny toy configuration run by Snakemake from capture to the textured mesh and its reports, once per
    session, in a temporary folder (tests/tiny_pipeline.py). Read-only for the tests that share it.
    ``HYBRIDSCENE_TEST_TINY_RUN=DIR``: use the run already in DIR (a finished run of the same code, for
    developers rerunning the slow tests; CI never sets it)."""
    from tiny_pipeline import TARGETS, snakemake

    if os.environ.get("HYBRIDSCENE_TEST_TINY_RUN"):
        return Path(os.environ["HYBRIDSCENE_TEST_TINY_RUN"])
    workdir = tmp_path_factory.mktemp("tiny")
    snakemake(workdir, "--cores", "2", *TARGETS)
    return workdir
