"""Report writer of the neural-rendering stages (issue 14): report/neural.json and its plots, from the JSON files of
the measurement (hybridscene.neural.measure), the budgeted training (hybridscene.neural.budget) and the two training
runs of the neural renderer (active exploration, uniform ablation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.files import read_json, write_json


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90)
    _plt().close(fig)
    tmp.replace(path)


def plot_training(histories: dict, path, title: str) -> None:
    """Training loss (per log interval) and validation loss against wall seconds, one line per run."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    for name, h in histories.items():
        tr = [t for t in h["train"] if t.get("loss") is not None]
        a.plot([t["seconds"] for t in tr], [t["loss"] for t in tr], label=name)
        b.plot([v["seconds"] for v in h["validation"]], [v["loss"] for v in h["validation"]], marker="o", label=name)
    for ax, what in ((a, "training loss"), (b, "validation loss (reference spp)")):
        ax.set_xlabel("wall seconds"), ax.set_ylabel(what), ax.set_yscale("log"), ax.grid(alpha=0.3), ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


def save_strip(images: list[np.ndarray], labels: list[str], path) -> None:
    """Display images (H, W, 3) in [0, 1] side by side with their labels, as a PNG."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(images), figsize=(3.2 * len(images), 3.4))
    for ax, img, label in zip(np.atleast_1d(axes), images, labels):
        ax.imshow(np.clip(img, 0, 1))
        ax.set_title(label, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    _save(fig, path)


ARM_KEYS = ("unique_images", "steps", "seconds", "wall_seconds_with_validation", "final_validation_mse",
            "pregenerated_images", "guard", "acceptance")


def write_report(measure: str, budget: str, active: str, uniform: str, report: str, plot: str) -> dict:
    """report/neural.json (summary of the four inputs) and neural.png (speed sweep, generator training, budgeted
    training and active exploration squared)."""
    m, bud, act, uni = (read_json(p) for p in (measure, budget, active, uniform))
    s = m["summary"]
    arms = bud["arms"]
    out = {
        "speed": s,
        "generator_training": {name: {"seconds": r["seconds"], "steps": r["step"], "counts": r["counts"],
                                      "worker": r.get("worker"),
                                      "final_validation_loss": (r["history"]["validation"] or [{}])[-1].get("loss")}
                               for name, r in (("active", act), ("uniform", uni))},
        "budgeted_training": {"budget_s": bud["budget_s"], "clock": bud.get("clock", "wall"), "size": bud["size"],
                              "generator_training_seconds_not_in_budget": bud["generator_training_seconds"],
                              "arms": {k: {key: v.get(key) for key in ARM_KEYS}
                                       for k, v in arms.items()}},
        "goals": {"neural_10x_path_at_matched_error": s["goal_10x_vs_path"],
                  "neural_10x_path_oidn_at_matched_error": s["goal_10x_vs_path_oidn"]},
    }
    write_json(report, out)
    plt = _plt()
    fig, ax = plt.subplots(1, 4, figsize=(19, 4))
    f0 = m["frames"][0]
    for key, label in (("path", "path tracing"), ("path_oidn", "path tracing + OIDN")):
        ax[0].plot([c["cpu"] for c in f0[key]], [c["psnr"] for c in f0[key]], marker="o", label=label)
    ax[0].scatter([f0["neural"]["cpu"]], [f0["neural"]["psnr"]], color="k", zorder=5, label="neural")
    ax[0].set_xscale("log"), ax[0].set_xlabel("CPU seconds per frame"), ax[0].set_ylabel("PSNR (dB, sRGB)")
    ax[0].set_title(f"frame 0, {s['width']}x{s['height']}"), ax[0].legend(), ax[0].grid(alpha=0.3)
    for name, r in (("active", act), ("uniform", uni)):
        v = r["history"]["validation"]
        ax[1].plot([e["seconds"] for e in v], [e["loss"] for e in v], marker="o", label=name)
    ax[1].set_xlabel("training seconds"), ax[1].set_ylabel("validation loss"), ax[1].set_yscale("log")
    ax[1].set_title("neural renderer"), ax[1].legend(), ax[1].grid(alpha=0.3)
    for k, v in arms.items():
        c = v["curve"]
        ax[2].plot([e["seconds"] for e in c], [e["validation_mse"] for e in c], marker="o", label=k)
        ax[3].plot([e["seconds"] for e in c], [e["unique_images"] for e in c], marker="o", label=k)
    clock = f"{bud.get('clock', 'wall')} seconds (budget)"
    ax[2].set_xlabel(clock), ax[2].set_ylabel("albedo validation MSE"), ax[2].set_yscale("log")
    ax[2].set_title("downstream network"), ax[2].legend(), ax[2].grid(alpha=0.3)
    ax[3].set_xlabel(clock), ax[3].set_ylabel("unique training images"), ax[3].set_yscale("log")
    ax[3].legend(), ax[3].grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, plot)
    return out
