"""Choose the Mitsuba variant once per process, from a preference list.

Order of decisions (each one logged with its reason):

1. A variant already set in this process (``mi.variant()``) is kept.
2. ``HYBRIDSCENE_MITSUBA_VARIANT`` forces a variant (tests use it); an unknown name raises
   :class:`PipelineError`; it is not probed.
3. Otherwise each variant of the preference list is probed, in order, by a child Python process that
   sets it and renders an 8x8 image of one sphere under a constant emitter. A probe is needed because
   some failures cannot be caught in-process: with LLVM 15, the ``llvm_*`` variants abort the whole process
   (SIGABRT) on their first render. ``DRJIT_LIBLLVM_PATH`` (passed on to the probe) may point Dr.Jit at a
   specific libLLVM. The first variant whose probe exits cleanly with a finite image wins.

Probe results are cached per process and mirrored in the environment variable
``HYBRIDSCENE_MITSUBA_PROBED`` (``"name=1;name=0"``), so child processes inherit them and do not probe again.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys

from ..core.errors import PipelineError

log = logging.getLogger(__name__)

FORCE_ENV = "HYBRIDSCENE_MITSUBA_VARIANT"
PROBED_ENV = "HYBRIDSCENE_MITSUBA_PROBED"
DEFAULT_PREFERENCE = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
PROBE_TIMEOUT_S = 120.0

_PROBE_CODE = """
import sys, math
import mitsuba as mi
mi.set_variant(sys.argv[1])
scene = mi.load_dict({
    "type": "scene", "integrator": {"type": "path", "max_depth": 3},
    "light": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
    "ball": {"type": "sphere", "bsdf": {"type": "diffuse"}},
    "cam": {"type": "perspective", "fov": 45,
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": 8, "height": 8},
            "sampler": {"type": "independent", "sample_count": 4}}})
import numpy as np
mean = float(np.mean(np.array(mi.render(scene, seed=0))))
print("mean", mean)
sys.exit(0 if math.isfinite(mean) and mean > 0 else 3)
"""

_probed: dict[str, tuple[bool, str]] = {}
_chosen: dict[tuple[str, ...], str] = {}


def _load_probed_env() -> None:
    for item in os.environ.get(PROBED_ENV, "").split(";"):
        name, _, ok = item.partition("=")
        if name and ok in ("0", "1") and name not in _probed:
            _probed[name] = (ok == "1", f"probed by a parent process ({PROBED_ENV})")


def _save_probed_env() -> None:
    os.environ[PROBED_ENV] = ";".join(f"{k}={int(ok)}" for k, (ok, _) in sorted(_probed.items()))


def _nvidia_device_present() -> bool:
    """Cheap check before a CUDA probe (which costs a second per process): is an NVIDIA driver there?"""
    return os.path.exists("/dev/nvidiactl") or os.path.exists("/proc/driver/nvidia")


def probe_variant(variant: str, timeout_s: float = PROBE_TIMEOUT_S) -> tuple[bool, str]:
    """Try ``variant`` in a child process (set it, render 8x8). Returns (works, reason); cached per process."""
    _load_probed_env()
    if variant in _probed:
        return _probed[variant]
    if variant.startswith("cuda_") and not _nvidia_device_present():
        _probed[variant] = (False, "no NVIDIA device (/dev/nvidiactl, /proc/driver/nvidia absent)")
        _save_probed_env()
        return _probed[variant]
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE_CODE, variant], capture_output=True, text=True,
                              timeout=timeout_s)
        if proc.returncode == 0:
            result = (True, "probe rendered a finite image")
        else:
            lines = (proc.stderr or proc.stdout).strip().splitlines()
            how = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
            result = (False, f"probe failed ({how}): {lines[-1] if lines else 'no output'}")
    except subprocess.TimeoutExpired:
        result = (False, f"probe timed out after {timeout_s:.0f} s")
    _probed[variant] = result
    _save_probed_env()
    return result


def _known_variants() -> list[str]:
    import mitsuba as mi

    return list(mi.variants())


def choose_variant(preference: tuple[str, ...] = DEFAULT_PREFERENCE) -> str:
    """Name of the Mitsuba variant to use: forced by ``HYBRIDSCENE_MITSUBA_VARIANT``, else the first of
    ``preference`` whose probe works. Cached per process. Raises :class:`PipelineError` when none works
    or a forced / preferred name is not a compiled variant."""
    known = _known_variants()
    forced = os.environ.get(FORCE_ENV, "").strip()
    if forced:
        if forced not in known:
            raise PipelineError(f"{FORCE_ENV}={forced!r} is not a Mitsuba variant; available: {known}")
        log.info("Mitsuba variant %s: forced by %s", forced, FORCE_ENV)
        return forced
    key = tuple(preference)
    if key in _chosen:
        return _chosen[key]
    reasons = []
    for name in key:
        if name not in known:
            reasons.append(f"{name}: not compiled in this Mitsuba")
            continue
        ok, why = probe_variant(name)
        if ok:
            log.info("Mitsuba variant %s: %s%s", name, why,
                     f" (rejected before: {'; '.join(reasons)})" if reasons else "")
            _chosen[key] = name
            return name
        log.info("Mitsuba variant %s rejected: %s", name, why)
        reasons.append(f"{name}: {why}")
    raise PipelineError(f"no usable Mitsuba variant among {list(key)}: {'; '.join(reasons) or 'empty list'}")


def use_mitsuba(preference: tuple[str, ...] = DEFAULT_PREFERENCE):
    """Set the chosen variant (once; an already-set variant is kept) and return the ``mitsuba`` module."""
    import mitsuba as mi

    current = mi.variant()
    if current is not None:
        forced = os.environ.get(FORCE_ENV, "").strip()
        if forced and forced != current:
            log.warning("Mitsuba variant %s already set in this process; ignoring %s=%s", current, FORCE_ENV, forced)
        return mi
    name = choose_variant(preference)
    try:
        mi.set_variant(name)
    except (ImportError, RuntimeError, AttributeError) as e:
        raise PipelineError(f"cannot set Mitsuba variant {name}: {e}") from None
    return mi
