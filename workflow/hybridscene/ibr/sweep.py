"""Accuracy against time of the novel-view renderers: a one-at-a-time sweep of the method's parameters (issue 10).

The method chose sigma, alpha, gamma (PVM's spatial filter), ``layers`` (PVM's depth layers), tau_depth, tau_var and
sigma_blur (the hybrid's selection) by such a sweep. :func:`run_sweep` renders the held-out views with the base
setting (``render_novel_view``, the method's values) and then with each listed value of one parameter at a time, the
others at the base, re-using one :class:`IbrRenderer` (its per-scene state does not depend on the parameters: only
``renderer.p`` changes between settings). Per setting it renders only the methods the parameter affects
(:data:`AFFECTS`), one method per call, and times each call in wall and process CPU seconds (all threads), after
one untimed warm-up frame per method. Scoring is the caller's (a callable, so that this module does not import
``eval``).
"""

from __future__ import annotations

import dataclasses
import logging
import time
import typing
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import check, param
from .novel_view import IbrParams, IbrRenderer

log = logging.getLogger(__name__)

# The swept parameters of IbrParams and the methods each affects (TM and ULR use none of them; PVM-H uses layers,
# but the sweep reports the method's PVM and the hybrid).
AFFECTS = {"sigma": ("pvm", "hybrid"), "alpha": ("pvm", "hybrid"), "gamma": ("pvm", "hybrid"),
           "layers": ("pvm", "hybrid"), "tau_depth": ("hybrid",), "tau_var": ("hybrid",), "sigma_blur": ("hybrid",),
           "pvm_consistency": ("hybrid",), "min_weight": ("hybrid",)}


@dataclass
class SweepIbrParams:
    """Accuracy against time of PVM and the hybrid (config section ``sweep_ibr``): one parameter at a time, the
    others at render_novel_view's values."""

    values: dict = param({"sigma": [1.5, 3.0, 4.5, 6.0], "alpha": [0.0, 3.5, 7.0, 14.0],
                          "gamma": [1.0, 3.5, 7.0, 14.0], "layers": [4, 8, 12, 16],
                          "tau_depth": [0.6, 0.7, 0.83, 0.9, 0.95], "tau_var": [0.03, 0.04, 0.06, 0.08, 0.12],
                          "sigma_blur": [0.0, 2.0, 4.0, 8.0], "pvm_consistency": [0.0, 1.5, 3.0, 5.0, 8.0, 16.0],
                          "min_weight": [0.001, 0.003, 0.01, 0.03, 0.1]},
                         "values per swept parameter of render_novel_view (sigma, alpha, gamma, layers, tau_depth, "
                         "tau_var, sigma_blur, pvm_consistency, min_weight; each a non-empty list); "
                         "render_novel_view's value is always rendered too, once for all parameters")
    parameters: list[str] = param([], "the parameters of values swept, in this order; empty: all of them (a "
                             "--configfile merges into values rather than replacing it: name here the ones to sweep)")
    views: int = param(3, "held-out views rendered per setting (the first of the scene's novel views)", minimum=1)
    inputs: str = param("harmonized", "input set of the renderers (as render_novel_view's {inputs}; read by the rules)",
                        choices=("raw", "harmonized"))

    def __post_init__(self):
        settings(IbrParams(), self)  # unknown parameters, empty lists, values out of bounds: a PipelineError now


@dataclass(frozen=True)
class Setting:
    """One setting of the sweep: ``parameter`` set to ``value`` (None: the base), ``params`` the renderer's."""

    parameter: str | None
    value: float | int | None
    params: IbrParams

    @property
    def methods(self) -> tuple[str, ...]:
        return ("pvm", "hybrid") if self.parameter is None else AFFECTS[self.parameter]


def swept_parameters(sweep: SweepIbrParams) -> list[str]:
    """The names swept, in order: ``sweep.parameters``, or every key of ``sweep.values`` when it is empty."""
    return list(sweep.parameters) or list(sweep.values)


def settings(base: IbrParams, sweep: SweepIbrParams) -> list[Setting]:
    """The base setting, then each parameter's values in config order (``sweep.parameters``, or every key of
    ``sweep.values``; the base value left out: it is the base setting). Errors name the key: an unknown parameter,
    a name of ``parameters`` without values, a value list that is empty or not a list, a value of the wrong type or
    outside the bounds render_novel_view declares for it."""
    if not isinstance(sweep.values, dict) or not sweep.values:
        raise PipelineError(f"sweep_ibr.values must be a non-empty mapping of parameter to values, got "
                            f"{sweep.values!r}; known parameters: {', '.join(AFFECTS)}")
    unknown = [k for k in sweep.values if k not in AFFECTS]
    if unknown:
        raise PipelineError(f"sweep_ibr.values: unknown parameter(s) {unknown}; known: {', '.join(AFFECTS)}")
    missing = [k for k in sweep.parameters if k not in sweep.values]
    if missing:
        raise PipelineError(f"sweep_ibr.parameters: {missing} not in sweep_ibr.values ({', '.join(sweep.values)})")
    types = typing.get_type_hints(IbrParams)
    out = [Setting(None, None, base)]
    for name in swept_parameters(sweep):
        values = sweep.values[name]
        where = f"sweep_ibr.values.{name}"
        if not isinstance(values, (list, tuple)) or not values:
            raise PipelineError(f"{where} must be a non-empty list of values, got {values!r}")
        for v in values:
            want_int = types[name] is int
            if isinstance(v, bool) or not isinstance(v, (int, float)) or (want_int and not isinstance(v, int)):
                raise PipelineError(f"{where}: {v!r} is not {'an integer' if want_int else 'a number'}")
            p = dataclasses.replace(base, **{name: int(v) if want_int else float(v)})
            try:
                check(p, "render_novel_view")
            except PipelineError as e:
                raise PipelineError(f"{where}: {e}") from None
            if getattr(p, name) != getattr(base, name) and all(
                    s.parameter != name or s.value != getattr(p, name) for s in out):
                out.append(Setting(name, getattr(p, name), p))
    return out


def timed_render(renderer: IbrRenderer, camera: Camera, method: str) -> tuple[dict, float, float]:
    """Render ``method`` at ``camera``: (the renderer's result for it, wall seconds, process CPU seconds)."""
    import torch

    w0, c0 = time.perf_counter(), time.process_time()
    with torch.no_grad():
        out = renderer.render(camera, (method,))[method]
    return out, time.perf_counter() - w0, time.process_time() - c0


def run_sweep(renderer: IbrRenderer, cameras: list[Camera], base: IbrParams, sweep: SweepIbrParams,
              score: Callable[[str, np.ndarray], dict]) -> list[dict]:
    """Render ``cameras`` (the held-out views) with every setting of :func:`settings` and score each frame with
    ``score(view name, (H, W, 3) linear RGB frame)`` -> {score name: float or None}. Returns one record per setting:
    {"parameter" (None: the base), "value", "methods": {method: {"views": {view: scores + "wall_seconds",
    "cpu_seconds"}, "mean": the mean over views of each numeric entry (None left out), "share" (hybrid: its
    algorithms' shares of the frame, mean over views)}}}."""
    todo = settings(base, sweep)
    renderer.p = base
    for m in ("pvm", "hybrid"):  # warm-up: first calls of torch kernels and Dr.Jit compilation
        timed_render(renderer, cameras[0], m)
    records = []
    for i, s in enumerate(todo):
        renderer.p = s.params
        rec = {"parameter": s.parameter, "value": s.value, "methods": {}}
        for m in s.methods:
            per_view, shares = {}, []
            for cam in cameras:
                out, wall, cpu = timed_render(renderer, cam, m)
                per_view[cam.name] = {**score(cam.name, out["image"]), "wall_seconds": wall, "cpu_seconds": cpu,
                                      "holes": int(out["hole"].sum())}
                if "share" in out:
                    shares.append(out["share"])
            rec["methods"][m] = {"views": per_view, "mean": _mean(per_view)}
            if shares:
                rec["methods"][m]["share"] = {k: float(np.mean([sh[k] for sh in shares])) for k in shares[0]}
        log.info("setting %d/%d %s=%s: %s", i + 1, len(todo), s.parameter or "base", s.value,
                 {m: (round(r["mean"].get("psnr_gain") or 0.0, 2), round(r["mean"]["cpu_seconds"], 3))
                  for m, r in rec["methods"].items()})
        records.append(rec)
    renderer.p = base
    return records


def _mean(per_view: dict[str, dict]) -> dict:
    keys = [k for k, v in next(iter(per_view.values())).items() if isinstance(v, (int, float)) or v is None]
    out = {}
    for k in keys:
        vals = [d[k] for d in per_view.values() if isinstance(d.get(k), (int, float))]
        out[k] = float(np.mean(vals)) if vals else None
    return out
