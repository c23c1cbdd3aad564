"""Mitsuba variant choice (render/variant.py): forcing, probing in a child process, errors."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hybridscene.core.errors import PipelineError
from hybridscene.render import variant


@pytest.fixture
def fresh(monkeypatch):
    """No forced variant and empty probe caches (in this process and in the environment)."""
    monkeypatch.delenv(variant.FORCE_ENV, raising=False)
    monkeypatch.delenv(variant.PROBED_ENV, raising=False)
    monkeypatch.setattr(variant, "_probed", {})
    monkeypatch.setattr(variant, "_chosen", {})
    return variant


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
