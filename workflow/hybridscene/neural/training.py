"""Training of the neural renderer on a variable scene: active exploration (or uniform sampling), resumable.

One step fills ``neural_exploration.chains`` slots. A slot reuses a replay-buffer sample with the reuse
probability of :mod:`.exploration` (once ``warmup`` new samples exist), otherwise its chain proposes a new
(scene vector, patch position), which the render worker (:mod:`.worker`) renders: G-buffer and path-traced target
of the 32x32 window. A new patch with a non-finite value is dropped and counted (``dropped_nan``; the chain keeps
its state). The batch is trained with Adam on ``2 L1 + (1 - SSIM)`` of ``log1p`` reflected radiance; then each
new sample's value, its loss x the norm of its own Adam step, decides whether its chain moves (uniform sampling:
every large step is taken, the values are not computed). New samples enter the replay buffer with their loss,
replayed ones get their new loss.

With ``weight_average`` > 0 an exponential moving average of the weights is kept beside the trained ones; the
validation loss and ``weights.pt`` use it (the trained weights keep driving the steps and the chains).

Files in ``out_dir``: ``checkpoint.pt`` (network, its average, optimizer, chains, buffer, random states, history; every
``checkpoint_every`` steps and when SIGTERM / SIGINT stops the run: the same call continues from it, drawing what
the uninterrupted run would have drawn), ``weights.pt`` (the network and its settings, at the end),
``progress.json`` (step, wall seconds, CPU seconds of the trainer and its worker, losses, counts; rewritten at every
progress line).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from pathlib import Path

import numpy as np

from ..core.errors import PipelineError
from ..core.files import write_json
from .aov import stack_channels
from .exploration import Chains, ExplorationParams, ReplayBuffer, adam_step_norms, ema, reuse_probability
from .generator import GeneratorParams, build_generator, generator_loss, input_layout, target_log
from .settings import NeuralParams
from .worker import RenderWorker, SampleRequest, WorkerSettings

log = logging.getLogger(__name__)
MODES = ("active", "uniform")


def worker_settings(params: NeuralParams, gen: GeneratorParams, threads: int = 1) -> WorkerSettings:
    names, _ = input_layout(gen)
    return WorkerSettings(params.width, params.height, params.patch, names, params.gbuffer_spp, params.target_spp,
                          threads)


def sample_arrays(result: dict, names: list[str]) -> dict | None:
    """A rendered sample as the arrays the trainer keeps: {"g" (C, S, S), "e" (3, S, S) emission, "m" (1, S, S)
    emitter coverage, "t" (3, S, S) log1p target}, float32; None when any value is not finite."""
    g = stack_channels(result["gbuffer"], names)
    e = np.moveaxis(result["gbuffer"]["emission"], -1, 0).astype(np.float32)
    m = np.moveaxis(result["gbuffer"]["emitter"], -1, 0).astype(np.float32)
    radiance = np.moveaxis(result["target"], -1, 0).astype(np.float32)
    if not (np.isfinite(g).all() and np.isfinite(e).all() and np.isfinite(radiance).all()):
        return None
    return {"g": g, "e": e, "m": m, "t": target_log(radiance, e).astype(np.float32)}


def _tensors(items: list[dict], us: list[np.ndarray]):
    import torch

    g = torch.from_numpy(np.stack([it["g"] for it in items]))
    t = torch.from_numpy(np.stack([it["t"] for it in items]))
    u = torch.from_numpy(np.stack(us).astype(np.float32))
    return g, u, t


def _render_seed(seed: int, step: int, slot: int) -> int:
    return int(np.random.SeedSequence([seed, step, slot]).generate_state(1)[0] & 0x7FFFFFFF)


class GeneratorTrainer:
    """State and step of one training run (see the module docstring). ``mode``: ``active`` or ``uniform``."""

    def __init__(self, scene, params: NeuralParams, gen: GeneratorParams, expl: ExplorationParams, out_dir,
                 mode: str = "active", worker: RenderWorker | None = None, threads: int = 1):
        import torch

        if mode not in MODES:
            raise PipelineError(f"training mode must be one of {MODES}, got {mode!r}")
        if mode == "uniform":
            expl = dataclasses.replace(expl, large_step=1.0)
        self.scene, self.params, self.gen, self.expl, self.mode = scene, params, gen, expl, mode
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.names, _ = input_layout(gen)
        torch.manual_seed(params.seed)
        self.model = build_generator(gen, scene.dim)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=params.learning_rate)
        # the weights the validation and weights.pt use: the EMA of the trained ones, or the trained ones
        self.average = copy.deepcopy(self.model) if params.weight_average > 0 else self.model
        self.rng = np.random.default_rng(np.random.SeedSequence([params.seed, 1]))
        self.chains = Chains(expl.chains, scene.dim + 2, expl, np.random.default_rng(
            np.random.SeedSequence([params.seed, 2])))
        self.buffer = ReplayBuffer(expl.buffer)
        self.step, self.seconds, self.cpu_seconds = 0, 0.0, 0.0
        self.ema_saved = self.ema_new = None
        self.counts = {"new": 0, "reused": 0, "dropped_nan": 0, "accepted": 0, "large_steps": 0}
        self.history = {"train": [], "validation": []}
        self.explored: list[list[float]] = []  # (u, a, b, value) of every new sample
        self.validation: dict | None = None
        self._own_worker = worker is None
        self.worker = worker
        self._threads = threads
        if (self.out / "checkpoint.pt").is_file():
            self._load()

    # ---- persistence ----------------------------------------------------------------------------------------
    def _checkpoint(self) -> None:
        import torch

        blob = {"model": self.model.state_dict(), "average": self.average.state_dict(), "opt": self.opt.state_dict(),
                "chains": self.chains.state_dict(),
                "chain_rng": self.chains.rng.bit_generator.state, "rng": self.rng.bit_generator.state,
                "buffer": self.buffer.state_dict(), "step": self.step, "seconds": self.seconds,
                "cpu_seconds": self.cpu_seconds,
                "ema": (self.ema_saved, self.ema_new), "counts": self.counts, "history": self.history,
                "explored": self.explored, "validation": self.validation, "mode": self.mode,
                "generator": dataclasses.asdict(self.gen), "scene_dim": self.scene.dim}
        tmp = self.out / "checkpoint.tmp"
        torch.save(blob, tmp)
        tmp.replace(self.out / "checkpoint.pt")

    def _load(self) -> None:
        import torch

        path = self.out / "checkpoint.pt"
        try:
            blob = torch.load(path, map_location="cpu", weights_only=False)
            if blob["mode"] != self.mode or blob["generator"] != dataclasses.asdict(self.gen) \
                    or blob["scene_dim"] != self.scene.dim:
                raise PipelineError("checkpoint of another setting (mode, generator or scene); delete it to restart",
                                    path)
            self.model.load_state_dict(blob["model"])
            self.average.load_state_dict(blob.get("average", blob["model"]))
            self.opt.load_state_dict(blob["opt"])
            self.chains.load_state_dict(blob["chains"])
            self.chains.rng.bit_generator.state = blob["chain_rng"]
            self.rng.bit_generator.state = blob["rng"]
            self.buffer.load_state_dict(blob["buffer"])
            self.step, self.seconds = blob["step"], blob["seconds"]
            self.cpu_seconds = blob.get("cpu_seconds", 0.0)
            self.ema_saved, self.ema_new = blob["ema"]
            self.counts, self.history, self.explored = blob["counts"], blob["history"], blob["explored"]
            self.validation = blob["validation"]
        except (KeyError, RuntimeError, ValueError) as e:
            raise PipelineError(f"cannot resume from the checkpoint ({e}); delete it to restart", path) from None
        log.info("resumed at step %d (%.0f s trained)", self.step, self.seconds)

    # ---- rendering ------------------------------------------------------------------------------------------
    def _worker(self) -> RenderWorker:
        if self.worker is None:
            p = self.params
            self.worker = RenderWorker(self.scene.source, str(self.scene.path) if self.scene.path else None,
                                       worker_settings(p, self.gen, self._threads), p.render_timeout_s,
                                       p.start_timeout_s, p.max_retries)
        return self.worker

    def _ensure_validation(self) -> None:
        """The fixed validation patches (uniform draws, path-traced at reference_spp), rendered once."""
        if self.validation is not None:
            return
        p = self.params
        rng = np.random.default_rng(np.random.SeedSequence([p.seed, 3]))
        reqs = [SampleRequest(-1 - i, rng.uniform(size=self.scene.dim).tolist(), float(rng.uniform()),
                              float(rng.uniform()), _render_seed(p.seed + 1_000_003, 0, i), spp=p.reference_spp)
                for i in range(p.validation_patches)]
        t0 = time.perf_counter()
        items, us = [], []
        for r, res in zip(reqs, self._worker().render(reqs)):
            it = sample_arrays(res, self.names)
            if it is not None:
                items.append(it)
                us.append(np.asarray(r.u, np.float32))
        if not items:
            raise PipelineError("every validation patch had non-finite values", self.scene.path)
        self.validation = {"items": items, "u": us}
        log.info("%d validation patches at %d spp in %.1f s", len(items), p.reference_spp, time.perf_counter() - t0)

    def validation_loss(self) -> float:
        import torch

        self._ensure_validation()
        g, u, t = _tensors(self.validation["items"], self.validation["u"])
        with torch.no_grad():
            return float(generator_loss(self.average(g, u), t))

    # ---- one step -------------------------------------------------------------------------------------------
    def train_step(self, faults: dict | None = None) -> dict:
        """One step (see the module docstring); ``faults``: {slot: fault} injected into this step's new renders
        (tests). Returns the step's numbers."""
        import torch

        p, e = self.params, self.expl
        reuse_p = reuse_probability(self.ema_saved, self.ema_new, e.reuse_bias)
        reuse_ok = len(self.buffer) > 0 and self.counts["new"] >= e.warmup
        slots, reqs = [], []
        for k in range(e.chains):
            if reuse_ok and self.rng.uniform() < reuse_p:
                slots.append(("reuse", self.buffer.draw(self.rng)))
            else:
                prop, large = self.chains.propose(k)
                self.counts["large_steps"] += int(large)
                sid = self.step * e.chains + k
                reqs.append(SampleRequest(sid, prop[:-2].tolist(), float(prop[-2]), float(prop[-1]),
                                          _render_seed(p.seed, self.step, k), fault=(faults or {}).get(k)))
                slots.append(("new", k, prop, len(reqs) - 1))
        results = self._worker().render(reqs) if reqs else []
        self.cpu_seconds += sum(r["cpu_seconds"] for r in results)  # the worker's; the trainer's own: run()
        items, us, kinds = [], [], []
        for s in slots:
            if s[0] == "reuse":
                it = self.buffer.items[s[1]]
                items.append(it)
                us.append(it["u"])
                kinds.append(s)
            else:
                arr = sample_arrays(results[s[3]], self.names)
                if arr is None:
                    self.counts["dropped_nan"] += 1
                    log.warning("step %d: new patch of chain %d has non-finite values: dropped (%d so far)",
                                self.step, s[1], self.counts["dropped_nan"])
                    continue
                arr["u"] = np.asarray(s[2][:-2], np.float32)
                items.append(arr)
                us.append(arr["u"])
                kinds.append(s)
        if not items:
            self.step += 1
            return {"loss": float("nan"), "new": 0, "reused": 0}
        g, u, t = _tensors(items, us)
        for group in self.opt.param_groups:
            group["lr"] = self.learning_rate()
        self.model.train()
        per = generator_loss(self.model(g, u), t, reduce=False)
        loss = per.mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self._update_average()
        per_np = per.detach().numpy().astype(np.float64)
        new_idx = [i for i, s in enumerate(kinds) if s[0] == "new"]
        if new_idx and self.mode == "active":
            sel = torch.tensor(new_idx)
            norms = adam_step_norms(self.model, lambda f, gg, uu, tt: generator_loss(f(gg, uu), tt),
                                    (g[sel], u[sel], t[sel]), self.opt)
        else:
            norms = np.ones(len(new_idx))
        n_new = n_reused = 0
        for j, i in enumerate(new_idx):
            s = kinds[i]
            value = float(per_np[i] * norms[j])
            self.counts["accepted"] += int(self.chains.update(s[1], s[2], value))
            self.buffer.add(items[i], per_np[i])
            self.ema_new = ema(self.ema_new, math.log(max(per_np[i], 1e-12)), e.ema_decay)
            self.explored.append([*map(float, s[2]), value])
            n_new += 1
        for i, s in enumerate(kinds):
            if s[0] == "reuse":
                self.buffer.set_loss(s[1], per_np[i])
                self.ema_saved = ema(self.ema_saved, math.log(max(per_np[i], 1e-12)), e.ema_decay)
                n_reused += 1
        self.counts["new"] += n_new
        self.counts["reused"] += n_reused
        self.step += 1
        return {"loss": float(loss.detach()), "new": n_new, "reused": n_reused, "reuse_probability": reuse_p}

    def _update_average(self) -> None:
        """One step of the weights' EMA (``weight_average`` d): a <- a + (1 - d_t) (w - a) with
        d_t = min(d, (1 + t) / (10 + t)) at step t (0 ..), so the early average is not held at the initial
        weights."""
        if self.average is self.model:
            return
        import torch

        d = min(self.params.weight_average, (1 + self.step) / (10 + self.step))
        with torch.no_grad():
            for a, w in zip(self.average.parameters(), self.model.parameters()):
                a.lerp_(w, 1.0 - d)

    def learning_rate(self) -> float:
        """Adam's rate for the next step: ``learning_rate``, times ``(1 + cos(pi x)) / 2`` with ``cosine`` decay,
        x the run's progress (the larger of steps / ``steps`` and seconds / ``time_budget_s``, at most 1)."""
        p = self.params
        if p.learning_rate_decay == "constant":
            return p.learning_rate
        x = self.step / p.steps
        if p.time_budget_s > 0:
            x = max(x, self.seconds / p.time_budget_s)
        return p.learning_rate * 0.5 * (1.0 + math.cos(math.pi * min(x, 1.0)))

    def eta_seconds(self) -> float:
        """Wall seconds left: the steps left at the mean seconds per step so far, at most what is left of
        ``time_budget_s`` (the run stops at whichever comes first)."""
        p = self.params
        eta = (p.steps - self.step) * self.seconds / max(self.step, 1)
        if p.time_budget_s > 0:
            eta = min(eta, max(p.time_budget_s - self.seconds, 0.0))
        return eta

    # ---- the run --------------------------------------------------------------------------------------------
    def progress(self) -> dict:
        return {"step": self.step, "steps": self.params.steps, "seconds": self.seconds,
                "cpu_seconds": self.cpu_seconds, "mode": self.mode,
                "counts": dict(self.counts), "buffer": len(self.buffer),
                "ema_ln_loss": {"saved": self.ema_saved, "new": self.ema_new},
                "worker": self.worker.stats.as_dict() if self.worker is not None else None,
                "last_train": self.history["train"][-1] if self.history["train"] else None,
                "last_validation": self.history["validation"][-1] if self.history["validation"] else None}

    def run(self) -> dict:
        """Train to ``params.steps`` (or ``time_budget_s``), checkpointing; returns :meth:`progress`."""
        from ..materials.training import _StopOnSignal

        p = self.params
        stop = _StopOnSignal()
        losses: list[float] = []
        try:
            if not self.history["validation"]:
                self._ensure_validation()
                self.history["validation"].append({"step": self.step, "seconds": self.seconds,
                                                   "loss": self.validation_loss()})
            while self.step < p.steps and not (p.time_budget_s > 0 and self.seconds >= p.time_budget_s):
                t0, c0 = time.perf_counter(), time.process_time()
                out = self.train_step()
                self.seconds += time.perf_counter() - t0
                self.cpu_seconds += time.process_time() - c0
                if math.isfinite(out["loss"]):
                    losses.append(out["loss"])
                if self.step % p.log_every == 0:
                    entry = {"step": self.step, "seconds": round(self.seconds, 3),
                             "loss": float(np.mean(losses)) if losses else None, "new": self.counts["new"],
                             "reused": self.counts["reused"], "reuse_probability": out.get("reuse_probability")}
                    self.history["train"].append(entry)
                    losses = []
                    eta = self.eta_seconds()
                    log.info("step %d / %d (%s): loss %.4f, %d new + %d reused samples, %d dropped, reuse p %.3f, "
                             "%.2f s/step, ETA %.0f s", self.step, p.steps, self.mode, entry["loss"] or float("nan"),
                             self.counts["new"], self.counts["reused"], self.counts["dropped_nan"],
                             out.get("reuse_probability") or 0.0, self.seconds / max(self.step, 1), eta)
                    write_json(self.out / "progress.json", self.progress())
                if self.step % p.validate_every == 0:
                    t1 = time.perf_counter()
                    v = self.validation_loss()
                    self.seconds += time.perf_counter() - t1
                    self.history["validation"].append({"step": self.step, "seconds": round(self.seconds, 3),
                                                       "loss": v})
                    log.info("step %d: validation loss %.4f", self.step, v)
                if self.step % p.checkpoint_every == 0:
                    self._checkpoint()
                if stop.requested is not None:
                    log.warning("signal %d: checkpoint at step %d, then stop", stop.requested, self.step)
                    self._checkpoint()
                    raise SystemExit(128 + int(stop.requested))
            if not self.history["validation"] or self.history["validation"][-1]["step"] != self.step:
                self.history["validation"].append({"step": self.step, "seconds": round(self.seconds, 3),
                                                   "loss": self.validation_loss()})
            self._checkpoint()
            write_json(self.out / "progress.json", self.progress())
            return self.progress()
        finally:
            stop.restore()
            if self._own_worker and self.worker is not None:
                self.worker.close()
                self.worker = None

    def save_weights(self, path) -> None:
        import torch

        tmp = Path(path).with_suffix(".tmp")
        torch.save({"generator": dataclasses.asdict(self.gen), "scene_dim": self.scene.dim,
                    "state": self.average.state_dict(), "mode": self.mode, "progress": self.progress()}, tmp)
        tmp.replace(path)


def load_generator(path):
    """(model in eval mode, GeneratorParams, info) from :meth:`GeneratorTrainer.save_weights`'s file."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise PipelineError("neural renderer weights not found (the train_neural rule writes them)", p)
    try:
        blob = torch.load(p, map_location="cpu", weights_only=False)
        gen = GeneratorParams(**blob["generator"])
        model = build_generator(gen, int(blob["scene_dim"]))
        model.load_state_dict(blob["state"])
    except (KeyError, TypeError, RuntimeError) as e:
        raise PipelineError(f"not a neural renderer weights file ({e})", p) from None
    model.eval()
    return model, gen, blob
