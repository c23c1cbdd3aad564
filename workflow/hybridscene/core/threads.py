"""The thread count of the running job: set once at a stage's entry, read by every library call site.

The stage runner (:mod:`.stage`) calls :func:`set_threads` with the job's thread count (Snakemake's
``threads:`` of the rule, or ``--threads`` on the command line) before the stage's ``main`` runs. It

- records the value, which :func:`get_threads` returns; the pycolmap options (``num_threads``) and the
  pymeshlab Poisson filter (``threads``) are given this value where they are built;
- sets ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and the other variables Snakemake
  sets for shell jobs, for the libraries loaded after it (torch, pymeshlab's OpenMP). numpy's BLAS is loaded
  by the stage script's own imports, before the call: under Snakemake it already got the same variables
  from the job's environment; on the command line set ``OMP_NUM_THREADS`` in the shell as well;
- applies the value to torch (:func:`configure_torch`) and Dr.Jit (:func:`configure_drjit`) when they are
  already imported. Neither is imported here: the call sites that import them (:func:`torch_device`, used by
  every torch stage, and ``render.variant.use_mitsuba``) call those functions, so a stage
  that needs neither starts without them.

Without a call to :func:`set_threads` (library use, tests), :func:`get_threads` is ``OMP_NUM_THREADS`` when
it is a positive integer, else 1.
"""

from __future__ import annotations

import logging
import os
import sys

log = logging.getLogger(__name__)

# The variables Snakemake sets for the jobs it starts (snakemake/shell.py), set to the same value here.
ENV_VARS = ("OMP_NUM_THREADS", "GOTO_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
            "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

_threads: int | None = None
_applied: dict[str, int] = {}  # library -> the thread count it was last given


def _check(n) -> int:
    try:
        value = int(n)
    except (TypeError, ValueError):
        value = 0
    if value < 1 or value != n:
        from .errors import PipelineError

        raise PipelineError(f"thread count must be a positive integer, got {n!r}")
    return value


def set_threads(n: int) -> int:
    """Use ``n`` threads in this process (see the module docstring); returns ``n``."""
    global _threads
    n = _check(n)
    _threads = n
    for var in ENV_VARS:
        os.environ[var] = str(n)
    _applied.clear()
    if "torch" in sys.modules:
        configure_torch()
    if "drjit" in sys.modules:
        configure_drjit()
    log.info("threads: %d", n)
    return n


def get_threads() -> int:
    """The thread count of this job: the value of :func:`set_threads`, else ``OMP_NUM_THREADS``, else 1."""
    if _threads is not None:
        return _threads
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(env) if env.isdigit() and int(env) > 0 else 1


def torch_device():
    """``cuda`` when torch sees a GPU, else ``cpu``: the device of the torch code of every package (the same
    code runs on both). Imports torch through :func:`configure_torch`, so torch gets the job's threads."""
    torch = configure_torch()
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def configure_torch():
    """Import torch, give it :func:`get_threads` intra-op threads (and inter-op threads, which torch accepts
    only before its first parallel work; refused later, that is logged) and return the module."""
    import torch

    n = get_threads()
    if _applied.get("torch") != n:
        torch.set_num_threads(n)
        try:
            torch.set_num_interop_threads(n)
        except RuntimeError as e:  # inter-op pool already started or set: keep it
            log.debug("torch inter-op threads stay %d: %s", torch.get_num_interop_threads(), e)
        _applied["torch"] = n
    return torch


# Dr.Jit's pool never gets fewer threads than this: with 1, Mitsuba's Bitmap I/O (writing an image, loading an
# XML scene with a bitmap texture) waits forever, on the scalar and llvm variants alike (measured with Mitsuba
# 3.9.1 / Dr.Jit 1.5.0; tests/test_threads.py keeps checking it).
DRJIT_MIN_THREADS = 2


def configure_drjit():
    """Import Dr.Jit, give its thread pool (the LLVM backend, Mitsuba's CPU work) :func:`get_threads`
    threads, at least :data:`DRJIT_MIN_THREADS`, and return the module."""
    import drjit

    n = max(get_threads(), DRJIT_MIN_THREADS)
    if _applied.get("drjit") != n:
        drjit.set_thread_count(n)
        _applied["drjit"] = n
    return drjit
