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
Sibling jobs of one Snakemake run (separate processes, not children of each other) share them through a
JSON file, ``results/.cache/mitsuba_variants.json`` under the working directory (``HYBRIDSCENE_MITSUBA_CACHE``
names another file; ``off`` disables it). Its entries are keyed by what decides a probe's outcome: the
Mitsuba and Dr.Jit versions, the libLLVM Dr.Jit would load (``DRJIT_LIBLLVM_PATH`` and its target, else the
``libLLVM*.so*`` files of the library folders) and whether an NVIDIA device is present (with the driver's
version). It is read before
probing and written atomically (temporary file, then rename); an unreadable or corrupt file is ignored with
a warning (and replaced by the next write).

The variant set, Dr.Jit's thread pool gets the job's thread count (:mod:`hybridscene.core.threads`).
"""

from __future__ import annotations

import glob
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

from ..core.errors import PipelineError
from ..core.files import write_json

log = logging.getLogger(__name__)

FORCE_ENV = "HYBRIDSCENE_MITSUBA_VARIANT"
PROBED_ENV = "HYBRIDSCENE_MITSUBA_PROBED"
CACHE_ENV = "HYBRIDSCENE_MITSUBA_CACHE"
DEFAULT_CACHE = Path("results/.cache/mitsuba_variants.json")  # relative to the working directory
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


def cache_path() -> Path | None:
    """The probe cache file (``HYBRIDSCENE_MITSUBA_CACHE``, else :data:`DEFAULT_CACHE`); None when ``off``."""
    value = os.environ.get(CACHE_ENV, "").strip()
    if value.lower() == "off":
        return None
    return Path(value) if value else DEFAULT_CACHE


def _libllvm() -> dict:
    """The libLLVM Dr.Jit would load: ``DRJIT_LIBLLVM_PATH`` (and the file it resolves to), else the
    ``libLLVM*.so*`` files of ``LD_LIBRARY_PATH`` and the usual library folders (their names carry the
    version)."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH", "")
    if env:
        return {"DRJIT_LIBLLVM_PATH": env, "resolved": os.path.realpath(env)}
    dirs = [d for d in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if d]
    dirs += ["/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
             "/usr/local/lib", *sorted(glob.glob("/usr/lib/llvm-*/lib")), "/opt/homebrew/opt/llvm/lib"]
    found = sorted({f for d in dirs for f in glob.glob(os.path.join(d, "libLLVM*.so*"))
                    + glob.glob(os.path.join(d, "libLLVM*.dylib"))})
    return {"DRJIT_LIBLLVM_PATH": "", "found": found}


def cache_key() -> str:
    """What decides a probe's outcome on this machine, as one string (the cache entry's key)."""
    import drjit
    import mitsuba

    key = {"mitsuba": getattr(mitsuba, "__version__", "?"), "drjit": getattr(drjit, "__version__", "?"),
           "libllvm": _libllvm(), "nvidia": _nvidia_device_present()}
    try:  # the driver's version line, where there is one: a driver update re-probes
        key["nvidia_driver"] = Path("/proc/driver/nvidia/version").read_text().splitlines()[0].strip()
    except (OSError, IndexError):
        pass
    return json.dumps(key, sort_keys=True)


def _read_cache(path: Path) -> dict:
    """The cache file's entries ({key: {variant: [ok, reason]}}); {} when absent, unreadable or corrupt."""
    try:
        data = json.loads(path.read_text())
        entries = data["entries"]
        if not isinstance(entries, dict) or not all(isinstance(v, dict) for v in entries.values()):
            raise ValueError("'entries' is not a mapping of mappings")
        return entries
    except FileNotFoundError:
        return {}
    except (OSError, ValueError, KeyError, TypeError) as e:
        log.warning("Mitsuba variant cache %s ignored (unreadable or corrupt: %s); probing again", path, e)
        return {}


def _cached(variant: str) -> tuple[bool, str] | None:
    path = cache_path()
    if path is None:
        return None
    hit = _read_cache(path).get(cache_key(), {}).get(variant)
    if (isinstance(hit, list) and len(hit) == 2 and isinstance(hit[0], bool) and isinstance(hit[1], str)):
        return hit[0], f"{hit[1]} (cached in {path})"
    return None


def _store(variant: str, result: tuple[bool, str]) -> None:
    """Add ``result`` to the cache file (read, update, write atomically: core.files.write_json)."""
    path = cache_path()
    if path is None:
        return
    try:
        entries = _read_cache(path)
        entries.setdefault(cache_key(), {})[variant] = [bool(result[0]), result[1]]
        write_json(path, {"entries": entries})
    except OSError as e:
        log.warning("cannot write the Mitsuba variant cache %s: %s", path, e)


def probe_variant(variant: str, timeout_s: float = PROBE_TIMEOUT_S) -> tuple[bool, str]:
    """Try ``variant`` in a child process (set it, render 8x8). Returns (works, reason); cached per process,
    in the environment (child processes) and in :func:`cache_path` (sibling processes)."""
    _load_probed_env()
    if variant in _probed:
        return _probed[variant]
    if variant.startswith("cuda_") and not _nvidia_device_present():
        _probed[variant] = (False, "no NVIDIA device (/dev/nvidiactl, /proc/driver/nvidia absent)")
        _save_probed_env()
        return _probed[variant]
    cached = _cached(variant)
    if cached is not None:
        _probed[variant] = cached
        _save_probed_env()
        return cached
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE_CODE, variant], capture_output=True, text=True,
                              timeout=timeout_s)
        if proc.returncode == 0:
            result = (True, "probe rendered a finite image")
        else:
            lines = (proc.stderr or proc.stdout).strip().splitlines()
            how = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
            result = (False, f"probe failed ({how}): {lines[-1] if lines else 'no output'}")
        _store(variant, result)
    except subprocess.TimeoutExpired:  # perhaps a busy machine: not written to the file for sibling jobs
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
    """Set the chosen variant (once; an already-set variant is kept), give Dr.Jit the job's thread count
    and return the ``mitsuba`` module."""
    import mitsuba as mi

    from ..core.threads import configure_drjit

    configure_drjit()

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


def use_vectorized_mitsuba(preference: tuple[str, ...] = DEFAULT_PREFERENCE):
    """:func:`use_mitsuba`, requiring a vectorized variant (``llvm_`` or ``cuda_``: one call casts every ray);
    raises :class:`PipelineError` on ``scalar_rgb``."""
    mi = use_mitsuba(preference)
    if not mi.variant().startswith(("llvm_", "cuda_")):
        raise PipelineError(f"ray casting needs a vectorized Mitsuba variant (llvm_ad_rgb or cuda_ad_rgb), "
                            f"got {mi.variant()}; install LLVM >= 16 (e.g. apt-get install libllvm19)")
    return mi
