"""Budgeted training of a downstream network (method Fig. 5.5) and active exploration squared.

The downstream task is intrinsic decomposition: a U-Net of :mod:`hybridscene.materials.networks` (one track,
``budget_width`` channels) maps an image (auto-exposed: mean luminance 0.18, log-encoded as the material
networks' inputs) to its diffuse albedo (shading = image / albedo); loss L1 on the pixels that see the material
mesh. Validation: ``budget_validation`` path-traced images at ``reference_spp`` of seeded scene vectors, MSE of the
albedo on valid pixels. Every arm gets the same wall-clock budget ``budget_s`` (data generation + training;
validation time is not counted; ``budget_clock``: CPU seconds of the process, all threads, or wall seconds) and
the same network initialization:

* ``mitsuba``: path tracing (``budget_spp`` + OIDN) of uniformly drawn scenes for ``budget_pregenerate_fraction``
  of the budget, then training on those images for the rest;
* ``neural_uniform``: each step renders ``budget_batch`` new images with the trained neural renderer (G-buffer +
  network) at uniformly drawn scene vectors and trains on them;
* ``neural_ae``: the same, scene vectors drawn from the states the generator's own active exploration visited
  (plain AE: the configurations the renderer found hard);
* ``neural_ae2`` (active exploration squared): ``budget_batch`` chains over the scene vector (the exploration
  rules of :mod:`.exploration`) whose value is the downstream loss x the norm of the downstream Adam step of the
  sample; every ``guard_every`` steps the chain with the highest value is path-traced at one ``patch`` window
  (``target_spp``), and when the neural render differs from it by more than ``guard_threshold`` (L1 of log1p
  radiance) the sample is dropped and the chain restarted with a large step (counted).

Curves: unique training images and validation MSE against the arm's wall time. The generator's training time is
not in the neural arms' budgets (it is amortized over every downstream training) and is reported beside them.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from ..core.colour import luminance
from .exploration import Chains, ExplorationParams

log = logging.getLogger(__name__)
ARMS = ("mitsuba", "neural_uniform", "neural_ae", "neural_ae2")
KEY = 0.18


def _net(width: int):
    from ..materials.networks import NetworkParams, build_global_unet

    params = NetworkParams(width=width, levels=3, dropout=0.0, dropout_levels=0)
    return build_global_unet(3, 3, params), params


def _inputs(images: np.ndarray, epsilon: float):
    """(B, H, W, 3) linear radiance -> (B, 3, H, W) log-encoded network input after auto exposure."""
    import torch

    from ..materials.networks import log_normalize

    lum = luminance(images).reshape(len(images), -1).mean(1)
    x = images * (KEY / np.maximum(lum, 1e-6))[:, None, None, None]
    return log_normalize(torch.from_numpy(np.moveaxis(x, -1, 1).astype(np.float32)), epsilon)


def _targets(albedo: np.ndarray, valid: np.ndarray):
    import torch

    return (torch.from_numpy(np.moveaxis(albedo, -1, 1).astype(np.float32)),
            torch.from_numpy(np.moveaxis(valid, -1, 1).astype(np.float32)))


def per_sample_l1(pred, albedo, valid):
    """(B,) mean |pred - albedo| over each image's valid pixels."""
    d = ((pred - albedo).abs() * valid).sum(dim=(1, 2, 3))
    return d / (3.0 * valid.sum(dim=(1, 2, 3)).clamp_min(1.0))


def per_sample_grads(model, losses) -> list:
    """Per sample the gradients of its loss (one backward pass each, graph retained; for models that
    ``torch.func.vmap`` cannot take, e.g. with instance normalization)."""
    import torch

    params = [p for p in model.parameters() if p.requires_grad]
    return [torch.autograd.grad(losses[i], params, retain_graph=True, allow_unused=True) for i in range(len(losses))]


def adam_norms(model, grads: list, optimizer) -> np.ndarray:
    """(B,) norm of the Adam step each sample's gradients alone would cause with the optimizer's current second
    moments: ``|| lr g_i / (sqrt(v_hat) + eps) ||``."""
    import torch

    group = optimizer.param_groups[0]
    lr, eps, beta2 = group["lr"], group["eps"], group["betas"][1]
    params = [p for p in model.parameters() if p.requires_grad]
    out = []
    for sample in grads:
        total = 0.0
        for p, g in zip(params, sample):
            if g is None:
                continue
            st = optimizer.state.get(p, {})
            if "exp_avg_sq" in st:
                step = float(st["step"]) if not torch.is_tensor(st["step"]) else float(st["step"].item())
                s = lr * g / ((st["exp_avg_sq"] / (1 - beta2 ** max(step, 1.0))).sqrt() + eps)
            else:
                s = lr * g
            total += float((s * s).sum())
        out.append(math.sqrt(total))
    return np.array(out)


class Downstream:
    """The downstream network, its optimizer, validation set and curve (one per arm)."""

    def __init__(self, params, validation: dict, seed: int):
        import torch

        torch.manual_seed(seed)
        self.net, self.net_params = _net(params.budget_width)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=1e-3)
        self.val = validation
        self.curve: list[dict] = []
        self.unique = 0

    def train(self, images, albedo, valid, norms: bool = False):
        """One Adam step on a batch (B, H, W, 3) x3; returns (per-sample losses (B,), mean loss, per-sample Adam
        step norms (B,) or None)."""
        x = _inputs(images, self.net_params.log_epsilon)
        a, v = _targets(albedo, valid)
        self.net.train()
        per = per_sample_l1(self.net(x), a, v)
        grads = per_sample_grads(self.net, per) if norms else None
        loss = per.mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return per.detach().numpy(), float(loss.detach()), adam_norms(self.net, grads, self.opt) if norms else None

    def validate(self) -> float:
        import torch

        x = _inputs(self.val["images"], self.net_params.log_epsilon)
        a, v = _targets(self.val["albedo"], self.val["valid"])
        self.net.eval()
        with torch.no_grad():
            d = ((self.net(x) - a) ** 2 * v).sum() / (3.0 * v.sum().clamp_min(1.0))
        return float(d)

    def record(self, seconds: float, loss: float | None) -> None:
        self.curve.append({"seconds": round(seconds, 3), "unique_images": self.unique, "train_loss": loss,
                           "validation_mse": self.validate()})


def albedo_maps(g: dict) -> tuple[np.ndarray, np.ndarray]:
    """(albedo (H, W, 3), valid (H, W, 1)) of a G-buffer: the diffuse channel where the mesh is seen."""
    valid = (g["valid"] > 0.5).astype(np.float32)
    return g["diffuse"] * valid, valid


def warm_up(renderer, patch_renderer, model, names, params) -> float:
    """Compile every kernel and start OIDN once, before the budgets run; returns the seconds (not budgeted)."""
    from ..render.scene import denoise
    from .measure import neural_frame

    t0 = time.perf_counter()
    u0 = np.full(renderer.loaded.scene.dim, 0.5)
    img = renderer.path_traced(u0, params.budget_spp, seed=1)
    g = renderer.gbuffer(u0, seed=1)
    denoise(img, np.clip(g["diffuse"], 0, 1), g["normal"], params.denoise_quality)
    neural_frame(renderer, model, names, u0)
    if patch_renderer is not None:
        guard_error(patch_renderer, model, names, u0, params, seed=1)
    return time.perf_counter() - t0


def validation_set(renderer, params) -> dict:
    rng = np.random.default_rng(np.random.SeedSequence([params.seed, 11]))
    imgs, albs, vals = [], [], []
    for i in range(params.budget_validation):
        u = rng.uniform(size=renderer.loaded.scene.dim)
        imgs.append(renderer.path_traced(u, params.reference_spp, seed=50_000 + i))
        a, v = albedo_maps(renderer.gbuffer(u, seed=i))
        albs.append(a)
        vals.append(v)
    return {"images": np.stack(imgs), "albedo": np.stack(albs), "valid": np.stack(vals)}


def _neural_batch(renderer, model, names, us, seed):
    from .measure import neural_frame

    imgs, albs, vals = [], [], []
    for k, u in enumerate(us):
        img, _, g = neural_frame(renderer, model, names, u, seed=seed + k)
        a, v = albedo_maps(g)  # the renderer's channels include "valid"
        imgs.append(img)
        albs.append(a)
        vals.append(v)
    return np.stack(imgs), np.stack(albs), np.stack(vals)


def run_arm(arm: str, renderer, model, names, params, validation: dict, explored: np.ndarray | None,
            patch_renderer=None) -> dict:
    """One arm of the module docstring -> {"curve", "unique_images", "steps", ...}."""
    from ..render.scene import denoise

    p = params
    down = Downstream(p, validation, p.seed)
    dim = renderer.loaded.scene.dim
    rng = np.random.default_rng(np.random.SeedSequence([p.seed, 12, ARMS.index(arm)]))
    clock, steps, loss = 0.0, 0, None
    checkpoints = [p.budget_s * f for f in (0.0, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 1.0)]
    info: dict = {"arm": arm, "clock": p.budget_clock}
    now = time.process_time if p.budget_clock == "cpu" else time.perf_counter
    wall0 = time.perf_counter()

    def maybe_record(force=False):
        while checkpoints and (clock >= checkpoints[0] or force):
            down.record(clock, loss)
            checkpoints.pop(0)
            if force:
                break

    maybe_record()
    if arm == "mitsuba":
        data = []
        t_gen = p.budget_s * p.budget_pregenerate_fraction
        while clock < t_gen:
            t0 = now()
            u = rng.uniform(size=dim)
            img = renderer.path_traced(u, p.budget_spp, seed=70_000 + len(data))
            g = renderer.gbuffer(u, seed=len(data))
            img = denoise(img, np.clip(g["diffuse"] + g["specular"] + g["emitter"], 0, 1), g["normal"],
                          p.denoise_quality)
            a, v = albedo_maps(g)
            data.append((img, a, v))
            clock += now() - t0
            down.unique = len(data)
            maybe_record()
        info["pregenerated_images"] = len(data)
        info["pregenerate_seconds"] = clock
        while clock < p.budget_s:
            t0 = now()
            idx = rng.integers(len(data), size=p.budget_batch)
            _, loss, _ = down.train(*(np.stack([data[i][j] for i in idx]) for j in range(3)))
            steps += 1
            clock += now() - t0
            maybe_record()
    else:
        chains = None
        guard = {"checks": 0, "rejected": 0}
        if arm == "neural_ae2":
            chains = Chains(p.budget_batch, dim, ExplorationParams(), np.random.default_rng(
                np.random.SeedSequence([p.seed, 13])))
        while clock < p.budget_s:
            t0 = now()
            if arm == "neural_uniform":
                us, props = [rng.uniform(size=dim) for _ in range(p.budget_batch)], None
            elif arm == "neural_ae":
                us, props = [explored[i] for i in rng.integers(len(explored), size=p.budget_batch)], None
            else:
                props = [chains.propose(k)[0] for k in range(p.budget_batch)]
                us = props
            imgs, albs, vals = _neural_batch(renderer, model, names, us, seed=90_000 + steps * p.budget_batch)
            keep = np.ones(len(us), bool)
            per, loss, norms = down.train(imgs, albs, vals, norms=chains is not None)
            if chains is not None:
                values = per * norms
                if steps % p.guard_every == 0 and patch_renderer is not None:
                    k = int(np.argmax(values))
                    err = guard_error(patch_renderer, model, names, us[k], p, seed=steps)
                    guard["checks"] += 1
                    if err > p.guard_threshold:
                        guard["rejected"] += 1
                        keep[k] = False
                        chains.state[k], chains.value[k] = rng.uniform(size=dim), -np.inf
                        log.info("AE2 guard: step %d chain %d: neural vs path-traced L1(log1p) %.3f > %.3f: "
                                 "dropped, chain restarted", steps, k, err, p.guard_threshold)
                for k in range(len(us)):
                    if keep[k]:
                        chains.update(k, props[k], float(values[k]))
            down.unique += int(keep.sum())
            steps += 1
            clock += now() - t0
            maybe_record()
        if chains is not None:
            info["guard"] = guard
            info["acceptance"] = float(chains.accepted.sum() / max(chains.proposed.sum(), 1))
    if not down.curve or down.curve[-1]["seconds"] < clock:
        down.record(clock, loss)
    info.update(curve=down.curve, unique_images=down.unique, steps=steps, seconds=clock,
                wall_seconds_with_validation=time.perf_counter() - wall0,
                final_validation_mse=down.curve[-1]["validation_mse"])
    log.info("%s: %d steps, %d unique images in %.1f %s s: validation MSE %.5f", arm, steps, down.unique, clock,
             p.budget_clock, info["final_validation_mse"])
    return info


def guard_error(patch_renderer, model, names, u, params, seed: int) -> float:
    """L1 of log1p radiance between the neural render and a path-traced window (``patch``, ``target_spp``) of
    scene vector ``u`` (window at a seeded position)."""
    import torch

    from .aov import stack_channels
    from .generator import compose
    from .variable_scene import patch_origin

    ls = patch_renderer.loaded
    rng = np.random.default_rng(seed)
    pos = patch_origin(rng.uniform(), rng.uniform(), ls.width, ls.height, ls.patch)
    g = patch_renderer.gbuffer(u, pos, seed=seed)
    pt = patch_renderer.path_traced(u, params.target_spp, seed=seed, patch=pos)
    with torch.no_grad():
        gb, uu = torch.from_numpy(stack_channels(g, names))[None], torch.from_numpy(np.asarray(u, np.float32))[None]
        pred = model(gb, uu)
        out = compose(pred, torch.from_numpy(np.moveaxis(g["emission"], -1, 0))[None],
                      torch.from_numpy(np.moveaxis(g["emitter"], -1, 0))[None])[0].numpy()
    return float(np.mean(np.abs(np.log1p(np.moveaxis(out, 0, -1)) - np.log1p(np.maximum(pt, 0)))))
