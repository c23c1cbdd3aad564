"""The render worker: a separate process that renders training samples (G-buffer + path-traced target of a patch).

:class:`RenderWorker` starts the process (``spawn``: a fresh interpreter with its own Mitsuba and Dr.Jit), which
loads the variable scene once (one kernel compilation) and then serves :class:`SampleRequest` s in order. A
worker that dies (crash, killed) or does not answer within ``timeout_s`` is killed and restarted, and every
request without an answer is sent again (up to ``max_retries`` times each): nothing is lost and, the renders
being seeded, the results are those an uninterrupted worker gives. ``restarts``, ``retries``, ``timeouts`` and
``crashes`` count what happened.

Results travel as files: the worker writes each sample to an ``.npz`` file in a spool folder (temporary name,
then rename) and sends a short message naming it, so a worker killed in the middle of sending leaves no partial
message behind that the parent would block on (short pipe writes are atomic).

Requests may carry a ``fault`` for tests ("crash": the worker exits at once; "hang": it sleeps; "nan": the
target gets a NaN): it is sent with the first attempt only.
"""

from __future__ import annotations

import logging
import os
import queue
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import PipelineError

log = logging.getLogger(__name__)
FAULTS = ("crash", "hang", "nan")


@dataclass
class WorkerSettings:
    """What the worker renders: frame ``width`` x ``height``, ``patch`` side, the G-buffer ``channels`` at
    ``gbuffer_spp``, targets at ``target_spp``; ``threads`` for Dr.Jit (at least 2 there)."""

    width: int
    height: int
    patch: int
    channels: list[str]
    gbuffer_spp: int
    target_spp: int
    threads: int = 1


@dataclass
class SampleRequest:
    """One sample: scene vector ``u`` (P,), patch position (``a``, ``b``) in [0, 1]^2 (None, None: the whole
    frame), ``seed`` of both renders, ``spp`` (0: the settings' target_spp), an optional test ``fault``."""

    id: int
    u: list
    a: float | None
    b: float | None
    seed: int
    spp: int = 0
    fault: str | None = None


@dataclass
class WorkerStats:
    restarts: int = 0
    retries: int = 0
    timeouts: int = 0
    crashes: int = 0
    rendered: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    events: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("restarts", "retries", "timeouts", "crashes", "rendered", "seconds",
                                             "cpu_seconds")}


def render_sample(renderer, settings: WorkerSettings, req: SampleRequest) -> dict:
    """{"gbuffer": {channel: (S, S, k)}, "target": (S, S, 3), "x0", "y0", "seconds", "cpu_seconds" (the worker
    process's, all threads)} of one request."""
    from .variable_scene import patch_origin

    t0, c0 = time.perf_counter(), time.process_time()
    ls = renderer.loaded
    patch = None
    if req.a is not None:
        patch = patch_origin(req.a, req.b, ls.width, ls.height, ls.patch)
    g = renderer.gbuffer(req.u, patch, seed=req.seed)
    target = renderer.path_traced(req.u, req.spp or settings.target_spp, seed=req.seed, patch=patch)
    x0, y0 = patch if patch is not None else (0, 0)
    return {"gbuffer": g, "target": target, "x0": x0, "y0": y0, "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0}


def _spool(result: dict, folder: str, rid: int) -> str:
    """Write a result of :func:`render_sample` to ``folder`` as ``<rid>.npz`` (atomically); returns the path."""
    arrays = {f"g_{k}": v for k, v in result["gbuffer"].items()}
    arrays.update(target=result["target"], meta=np.array([result["x0"], result["y0"], result["seconds"],
                                                            result["cpu_seconds"]]))
    final = os.path.join(folder, f"{rid}.npz")
    tmp = os.path.join(folder, f".{rid}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, final)
    return final


def _unspool(path: str) -> dict:
    with np.load(path) as z:
        out = {"gbuffer": {k[2:]: z[k] for k in z.files if k.startswith("g_")}, "target": z["target"]}
        x0, y0, seconds, cpu = z["meta"]
    os.remove(path)
    out.update(x0=int(x0), y0=int(y0), seconds=float(seconds), cpu_seconds=float(cpu))
    return out


def _serve(source: dict, path: str | None, settings: WorkerSettings, spool: str, requests, results) -> None:
    """The worker process: load the scene, answer "ready", then one result per request until None."""
    try:
        from ..core.threads import set_threads
        from .aov import Renderer
        from .variable_scene import LoadedScene, parse_variable_scene

        set_threads(settings.threads)
        scene = parse_variable_scene(source, path)
        loaded = LoadedScene(scene, settings.width, settings.height, settings.patch)
        renderer = Renderer(loaded, settings.channels, settings.gbuffer_spp)
        results.put(("ready", None, None))
    except Exception as e:  # reported to the parent, which raises it as one line
        results.put(("error", None, f"{type(e).__name__}: {e}"))
        return
    while True:
        req = requests.get()
        if req is None:
            return
        if req.fault == "crash":
            os._exit(3)
        if req.fault == "hang":
            time.sleep(3600)
        try:
            out = render_sample(renderer, settings, req)
            if req.fault == "nan":
                out["target"][0, 0, 0] = np.nan
            results.put(("done", req.id, _spool(out, spool, req.id)))
        except Exception as e:
            results.put(("failed", req.id, f"{type(e).__name__}: {e}"))


class RenderWorker:
    """A render worker process for the variable scene ``source`` (the parsed YAML mapping) of file ``path``."""

    def __init__(self, source: dict, path: str | None, settings: WorkerSettings, timeout_s: float = 120.0,
                 start_timeout_s: float = 600.0, max_retries: int = 3):
        self.source, self.path, self.settings = source, path, settings
        self.timeout_s, self.start_timeout_s, self.max_retries = timeout_s, start_timeout_s, max_retries
        self.stats = WorkerStats()
        self.proc = None
        import tempfile

        self.spool = tempfile.mkdtemp(prefix="neural_worker_")
        self._start()

    def _start(self) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.requests, self.results = ctx.Queue(), ctx.Queue()
        self.proc = ctx.Process(target=_serve, args=(self.source, self.path, self.settings, self.spool,
                                                     self.requests, self.results), daemon=True)
        self.proc.start()
        t0 = time.perf_counter()
        while True:
            try:
                kind, _, payload = self.results.get(timeout=1.0)
            except queue.Empty:
                if not self.proc.is_alive():
                    raise PipelineError(f"render worker died while loading the scene (exit {self.proc.exitcode})",
                                        self.path) from None
                if time.perf_counter() - t0 > self.start_timeout_s:
                    self._kill()
                    raise PipelineError(f"render worker did not load the scene in {self.start_timeout_s:.0f} s",
                                        self.path) from None
                continue
            if kind == "ready":
                log.info("render worker %d ready in %.1f s", self.proc.pid, time.perf_counter() - t0)
                return
            if kind == "error":
                self._kill()
                raise PipelineError(f"render worker cannot load the scene: {payload}", self.path)

    def _kill(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            self.proc.kill()
        if self.proc is not None:
            self.proc.join(timeout=10)
        for q in (getattr(self, "requests", None), getattr(self, "results", None)):
            if q is not None:
                q.close()
                q.cancel_join_thread()

    def _restart(self, why: str) -> None:
        self.stats.restarts += 1
        self.stats.events.append(why)
        log.warning("render worker restarted: %s", why)
        self._kill()
        self._start()

    def render(self, reqs: list[SampleRequest]) -> list[dict]:
        """Results of ``reqs``, in their order (see the module docstring for crashes and time-outs)."""
        t0 = time.perf_counter()
        pending = {r.id: r for r in reqs}
        attempts = {r.id: 0 for r in reqs}
        done: dict[int, dict] = {}
        for r in reqs:
            self.requests.put(r)
        while pending:
            try:
                kind, rid, payload = self.results.get(timeout=self.timeout_s)
            except queue.Empty:
                kind, rid, payload = "timeout", None, None
            if kind == "done":
                if rid in pending:
                    done[rid] = _unspool(payload)
                    del pending[rid]
                elif os.path.exists(payload):  # an answer to an earlier attempt
                    os.remove(payload)
                continue
            if kind == "failed":
                raise PipelineError(f"render worker failed on sample {rid}: {payload}", self.path)
            alive = self.proc.is_alive()
            if kind == "timeout" and alive:
                self.stats.timeouts += 1
                why = f"no answer within {self.timeout_s:.0f} s"
            else:
                self.stats.crashes += 1
                why = f"worker exited (code {self.proc.exitcode})"
            self._restart(why)
            for rid_, r in pending.items():
                attempts[rid_] += 1
                if attempts[rid_] > self.max_retries:
                    raise PipelineError(f"sample {rid_} failed {attempts[rid_]} times ({why})", self.path)
                self.stats.retries += 1
                r.fault = None  # a test fault is delivered once
                self.requests.put(r)
        self.stats.rendered += len(reqs)
        self.stats.cpu_seconds += sum(done[r.id]["cpu_seconds"] for r in reqs)
        self.stats.seconds += time.perf_counter() - t0
        return [done[r.id] for r in reqs]

    def close(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            try:
                self.requests.put(None)
                self.proc.join(timeout=10)
            except (OSError, ValueError):
                pass
        self._kill()
        self.proc = None
        import shutil

        shutil.rmtree(self.spool, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
