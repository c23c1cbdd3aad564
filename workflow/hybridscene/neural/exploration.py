"""Active exploration (Diolatzis et al. 2022): Markov chains over the scene vector and the patch position.

* :class:`Chains`: ``chains`` states in [0, 1]^D (D = P + 2: the scene vector, then the patch position (a, b)).
  A proposal is, with probability ``large_step``, a fresh uniform sample, else a small step: every component
  moves by ``+-U(small_step)`` (random sign) and wraps round [0, 1). A chain moves to its proposal when the
  proposal's value (the sample's loss x the norm of the Adam step it causes) is >= the chain's current value;
  rejected proposals are trained on too. ``large_step = 1`` is uniform sampling (the ablation).
* :func:`reuse_probability`: a training slot reuses a sample of the replay buffer with probability
  ``sigmoid(ema_saved - ema_new + bias)``, where the EMAs are of ``ln(loss)`` of the replayed and of the newly
  rendered samples (bias 4.6 = ln 100: reuse 99% of the time until new samples are 100x worse than replayed).
* :class:`ReplayBuffer`: the last ``capacity`` samples; drawn with probability proportional to their last loss.
* :func:`adam_step_norms`: per sample, the norm of the Adam step that its gradient alone causes with the
  optimizer's current second moments, ``|| lr * g_i / (sqrt(v_hat) + eps) ||`` (per-sample gradients by
  ``torch.func``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.params import param


@dataclass
class ExplorationParams:
    """Active exploration (config ``neural.exploration``)."""

    chains: int = param(16, "Markov chains, one training slot each (Diolatzis et al.: 16 patches per batch)",
                        minimum=1)
    large_step: float = param(0.3, "probability of a large (uniform) step; 1 is uniform sampling (the ablation)",
                              minimum=0.0, maximum=1.0)
    small_step: tuple[float, float] = param((0.04, 0.05), "size range of a small step per component (random sign, "
                                            "wrapped round [0, 1))", items={"minimum": 0.0, "maximum": 0.5})
    reuse_bias: float = param(4.6, "reuse probability sigmoid(ema_saved - ema_new + reuse_bias) (EMAs of ln loss)")
    ema_decay: float = param(0.9, "decay of the loss EMAs of replayed and of new samples", minimum=0.0,
                             exclusive_maximum=1.0)
    buffer: int = param(256, "replay buffer capacity (patches)", minimum=1)
    warmup: int = param(64, "new samples rendered before any reuse", minimum=0)


class Chains:
    """``n`` chains over [0, 1]^``dim`` with seeded proposals (see the module docstring)."""

    def __init__(self, n: int, dim: int, params: ExplorationParams, rng: np.random.Generator):
        self.params, self.rng = params, rng
        self.state = rng.uniform(size=(n, dim))
        self.value = np.full(n, -np.inf)  # the first proposal of every chain is accepted
        self.accepted = np.zeros(n, np.int64)
        self.proposed = np.zeros(n, np.int64)

    def propose(self, k: int) -> tuple[np.ndarray, bool]:
        """Proposal of chain ``k``: ((dim,) in [0, 1), large step?)."""
        p, rng = self.params, self.rng
        dim = self.state.shape[1]
        if rng.uniform() < p.large_step:
            return rng.uniform(size=dim), True
        lo, hi = p.small_step
        step = rng.uniform(lo, hi, size=dim) * rng.choice((-1.0, 1.0), size=dim)
        return np.mod(self.state[k] + step, 1.0), False

    def update(self, k: int, proposal: np.ndarray, value: float) -> bool:
        """Move chain ``k`` to ``proposal`` when ``value`` >= its current value; returns whether it moved."""
        self.proposed[k] += 1
        if value >= self.value[k]:
            self.state[k], self.value[k] = proposal, value
            self.accepted[k] += 1
            return True
        return False

    def state_dict(self) -> dict:
        return {"state": self.state.copy(), "value": self.value.copy(), "accepted": self.accepted.copy(),
                "proposed": self.proposed.copy()}

    def load_state_dict(self, d: dict) -> None:
        for k in ("state", "value", "accepted", "proposed"):
            setattr(self, k, np.array(d[k]))


def reuse_probability(ema_saved: float | None, ema_new: float | None, bias: float) -> float:
    """``sigmoid(ema_saved - ema_new + bias)``; the bias alone while either EMA is unknown."""
    x = bias + (0.0 if ema_saved is None or ema_new is None else ema_saved - ema_new)
    return 1.0 / (1.0 + math.exp(-x))


def ema(old: float | None, value: float, decay: float) -> float:
    return value if old is None else decay * old + (1.0 - decay) * value


class ReplayBuffer:
    """The last ``capacity`` samples (dicts of arrays), each with its last loss; drawn loss-weighted."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.items: list[dict] = []
        self.loss: list[float] = []
        self._next = 0

    def __len__(self) -> int:
        return len(self.items)

    def add(self, item: dict, loss: float) -> None:
        if len(self.items) < self.capacity:
            self.items.append(item)
            self.loss.append(float(loss))
        else:
            self.items[self._next] = item
            self.loss[self._next] = float(loss)
            self._next = (self._next + 1) % self.capacity

    def draw(self, rng: np.random.Generator) -> int:
        """Index of a sample, with probability proportional to its loss (uniform if all are 0)."""
        w = np.maximum(np.asarray(self.loss, np.float64), 0.0)
        if not np.isfinite(w).all() or w.sum() <= 0:
            return int(rng.integers(len(w)))
        return int(rng.choice(len(w), p=w / w.sum()))

    def set_loss(self, index: int, loss: float) -> None:
        self.loss[index] = float(loss)

    def state_dict(self) -> dict:
        return {"capacity": self.capacity, "items": self.items, "loss": self.loss, "next": self._next}

    def load_state_dict(self, d: dict) -> None:
        self.capacity, self.items, self.loss, self._next = d["capacity"], list(d["items"]), list(d["loss"]), d["next"]


def adam_step_norms(model, loss_fn, inputs: tuple, optimizer) -> np.ndarray:
    """(B,) norms of the Adam step each sample's gradient alone would cause (see the module docstring).

    ``loss_fn(model_output_fn, *sample_inputs)`` returns a sample's scalar loss, where the inputs are ``inputs``
    (tensors with the batch first) taken one sample at a time. Uses the optimizer's ``exp_avg_sq`` (bias
    corrected) and ``lr``, ``eps``; before the first step (no moments) the plain gradient norm times ``lr``."""
    import torch
    from torch.func import functional_call, grad, vmap

    names = [n for n, _ in model.named_parameters()]
    params = {n: p.detach() for n, p in model.named_parameters()}

    def sample_loss(p, *x):
        xb = tuple(t.unsqueeze(0) for t in x)
        return loss_fn(lambda *a: functional_call(model, p, a), *xb)

    grads = vmap(grad(sample_loss), in_dims=(None,) + (0,) * len(inputs))(params, *inputs)
    group = optimizer.param_groups[0]
    lr, eps = group["lr"], group["eps"]
    beta2 = group["betas"][1]
    total = None
    by_param = dict(model.named_parameters())
    for n in names:
        g = grads[n]
        st = optimizer.state.get(by_param[n], {})
        if "exp_avg_sq" in st:
            step = float(st["step"]) if not torch.is_tensor(st["step"]) else float(st["step"].item())
            v_hat = st["exp_avg_sq"] / (1.0 - beta2 ** max(step, 1.0))
            s = lr * g / (v_hat.sqrt() + eps)
        else:
            s = lr * g
        sq = (s * s).reshape(s.shape[0], -1).sum(1)
        total = sq if total is None else total + sq
    return total.sqrt().detach().cpu().numpy()
