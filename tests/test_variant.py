"""Mitsuba variant choice (render/variant.py): forcing, probing in a child process, the probe cache file
shared by sibling processes, errors."""

from __future__ import annotations

import json
import logging
import os
import subprocess
from pathlib import Path

import pytest

from hybridscene.core.errors import PipelineError
from hybridscene.render import variant


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """No forced variant, empty probe caches (in this process and in the environment) and a cache file of
    this test's own."""
    monkeypatch.delenv(variant.FORCE_ENV, raising=False)
    monkeypatch.delenv(variant.PROBED_ENV, raising=False)
    monkeypatch.setenv(variant.CACHE_ENV, str(tmp_path / "cache" / "variants.json"))
    monkeypatch.setattr(variant, "_probed", {})
    monkeypatch.setattr(variant, "_chosen", {})
    return variant


def _new_process(monkeypatch):
    """What a sibling job starts with: no probe results in memory or inherited through the environment."""
    monkeypatch.delenv(variant.PROBED_ENV, raising=False)
    variant._probed.clear()
    variant._chosen.clear()


@pytest.fixture
def probes(monkeypatch):
    """Count probe child processes; each one 'renders' successfully without starting Python."""
    calls = []

    def fake_run(cmd, **kw):
        calls.append(cmd[-1])
        return subprocess.CompletedProcess(cmd, 0, stdout="mean 0.5\n", stderr="")

    monkeypatch.setattr(variant.subprocess, "run", fake_run)
    return calls


def test_probe_cache_is_read_by_a_fresh_process(fresh, probes, monkeypatch):
    assert variant.probe_variant("llvm_ad_rgb")[0] and probes == ["llvm_ad_rgb"]
    path = variant.cache_path()
    entries = json.loads(path.read_text())["entries"]
    assert entries[variant.cache_key()]["llvm_ad_rgb"][0] is True
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # written atomically: no leftovers
    _new_process(monkeypatch)
    ok, why = variant.probe_variant("llvm_ad_rgb")
    assert ok and "cached in" in why and probes == ["llvm_ad_rgb"]  # no second probe
    _new_process(monkeypatch)
    assert variant.choose_variant(("llvm_ad_rgb", "scalar_rgb")) == "llvm_ad_rgb"
    assert probes == ["llvm_ad_rgb"]


def test_probe_cache_key_change_probes_again(fresh, probes, monkeypatch):
    variant.probe_variant("llvm_ad_rgb")
    key = variant.cache_key()
    _new_process(monkeypatch)
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", "/opt/llvm-99/lib/libLLVM.so.99")  # another libLLVM
    assert variant.cache_key() != key
    variant.probe_variant("llvm_ad_rgb")
    assert probes == ["llvm_ad_rgb", "llvm_ad_rgb"]
    entries = json.loads(variant.cache_path().read_text())["entries"]
    assert len(entries) == 2 and key in entries  # both machines' results kept
    _new_process(monkeypatch)
    present = variant._nvidia_device_present()
    monkeypatch.setattr(variant, "_nvidia_device_present", lambda: not present)
    assert variant.cache_key() not in entries  # a GPU appearing or going changes the key too
    variant.probe_variant("llvm_ad_rgb")
    assert len(probes) == 3


def test_corrupt_probe_cache_is_ignored_with_a_warning(fresh, probes, monkeypatch, caplog):
    path = variant.cache_path()
    path.parent.mkdir(parents=True)
    path.write_text('{"entries": {"truncated')
    with caplog.at_level(logging.WARNING, logger=variant.__name__):
        assert variant.probe_variant("llvm_ad_rgb")[0]
    assert probes == ["llvm_ad_rgb"] and "corrupt" in caplog.text
    assert "llvm_ad_rgb" in json.loads(path.read_text())["entries"][variant.cache_key()]  # replaced
    _new_process(monkeypatch)
    path.write_text('["not", "a", "mapping"]')
    variant.probe_variant("llvm_ad_rgb")
    assert len(probes) == 2


def test_failed_probe_is_cached_too_and_cache_can_be_off(fresh, monkeypatch):
    calls = []

    def aborting(cmd, **kw):
        calls.append(cmd[-1])
        return subprocess.CompletedProcess(cmd, -6, stdout="", stderr="LLVM ERROR\n")

    monkeypatch.setattr(variant.subprocess, "run", aborting)
    assert not variant.probe_variant("llvm_ad_rgb")[0]
    _new_process(monkeypatch)
    ok, why = variant.probe_variant("llvm_ad_rgb")
    assert not ok and "signal 6" in why and "cached" in why and len(calls) == 1
    _new_process(monkeypatch)
    monkeypatch.setenv(variant.CACHE_ENV, "off")
    assert variant.cache_path() is None
    variant.probe_variant("llvm_ad_rgb")
    assert len(calls) == 2


def test_forced_variant_is_respected(fresh, monkeypatch):
    monkeypatch.setenv(variant.FORCE_ENV, "scalar_rgb")
    assert variant.choose_variant() == "scalar_rgb"
    assert variant._probed == {}  # a forced variant is not probed


def test_bad_forced_variant_raises(fresh, monkeypatch):
    monkeypatch.setenv(variant.FORCE_ENV, "no_such_variant")
    with pytest.raises(PipelineError, match="no_such_variant"):
        variant.choose_variant()


def test_probe_chooses_a_working_variant_and_caches_it(fresh):
    name = variant.choose_variant(("llvm_ad_rgb", "scalar_rgb"))
    assert name in ("llvm_ad_rgb", "scalar_rgb")
    assert variant._probed[name][0]
    assert f"{name}=1" in os.environ[variant.PROBED_ENV]
    # Second call: cached, no new probe.
    variant._probed.clear()
    assert variant.choose_variant(("llvm_ad_rgb", "scalar_rgb")) == name
    assert variant._probed == {}


def test_probe_results_inherited_from_environment(fresh, monkeypatch):
    monkeypatch.setenv(variant.PROBED_ENV, "llvm_ad_rgb=0;scalar_rgb=1")
    assert variant.choose_variant(("llvm_ad_rgb", "scalar_rgb")) == "scalar_rgb"
    assert "parent" in variant._probed["llvm_ad_rgb"][1]


def test_no_usable_variant_raises(fresh):
    with pytest.raises(PipelineError, match="no usable Mitsuba variant"):
        variant.choose_variant(("not_compiled_rgb",))


LLVM15 = Path("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")


@pytest.mark.skipif(not LLVM15.exists(), reason="needs libLLVM 15 to reproduce the abort")
def test_probe_survives_llvm15_abort(fresh, monkeypatch):
    """With LLVM 15 the llvm variant aborts the process on its first render; the probe reports it."""
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", str(LLVM15))
    ok, why = variant.probe_variant("llvm_ad_rgb")
    assert not ok and "probe failed" in why


def test_use_mitsuba_sets_a_variant(fresh, monkeypatch):
    monkeypatch.setenv(variant.FORCE_ENV, "scalar_rgb")
    mi = variant.use_mitsuba()
    assert mi.variant() is not None  # an already-set variant (other tests) is kept, else scalar_rgb
