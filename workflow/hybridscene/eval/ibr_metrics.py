"""Evaluation of the IBR renderers at held-out views (issue 10): PSNR, DSSIM, FLIP, region scores, goals, time.

Frames and photos are linear RGB (H, W, 3). Scores are computed raw and after a per-view RGB gain fitted on the
whole frame (:func:`image_metrics.rgb_gain`: the held-out photos carry their own exposure and white balance);
DSSIM and FLIP on the gain-compensated frame. FLIP (flip-evaluator, LDR) compares sRGB encodings clipped to
[0, 1]; None when the package is not installed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.colour import linear_to_srgb
from ..core.params import param
from .image_metrics import dssim, psnr, rgb_gain


@dataclass
class EvaluateIbrParams:
    """Held-out evaluation of the IBR renderers (config section ``evaluate_ibr``)."""

    inputs: list[str] = param(["raw", "harmonized"], "input sets evaluated (ibr/{inputs}/): raw = linear images and "
                              "texture, harmonized = harmonize.images' images, the rebaked texture and the "
                              "view-dependent texture (read by the rules)")
    specular_min: float = param(0.04, "true view-dependent region: mean true specular albedo at least this",
                                minimum=0)
    roughness_max: float = param(0.5, "true view-dependent region: true roughness at most this", minimum=0)
    geometry_threshold: float = param(0.03, "geometrically hard region: |global mesh depth - true depth| above this "
                                            "(metres; pixels the global mesh misses count too)", minimum=0)
    pvm_margin_db: float = param(0.5, "goal: hybrid PSNR within this many dB of PVM on every view", minimum=0)


def flip(a: np.ndarray, b: np.ndarray) -> float | None:
    """Mean LDR FLIP of (H, W, 3) linear ``a`` against the reference ``b`` (sRGB in [0, 1]); None without
    flip-evaluator."""
    try:
        import flip_evaluator
    except ImportError:
        return None
    ref = np.ascontiguousarray(linear_to_srgb(np.clip(b, 0, 1)).astype(np.float32))
    test = np.ascontiguousarray(linear_to_srgb(np.clip(a, 0, 1)).astype(np.float32))
    _, mean, _ = flip_evaluator.evaluate(ref, test, "LDR", inputsRGB=True, applyMagma=False)
    return float(mean)


def frame_scores(frame: np.ndarray, photo: np.ndarray, mask: np.ndarray, regions: dict[str, np.ndarray]) -> dict:
    """Scores of one frame against its held-out ``photo`` over ``mask`` (H, W) bool: ``psnr`` (raw), ``psnr_gain``,
    ``dssim``, ``flip`` (after the gain), ``gain`` and ``psnr_gain_<region>`` for each of ``regions`` (H, W) bool
    (None where the region is empty)."""
    gain = rgb_gain(frame, photo, mask)
    comp = frame * gain.astype(np.float32)
    out = {"psnr": psnr(frame, photo, mask), "psnr_gain": psnr(comp, photo, mask),
           "dssim": dssim(comp, photo, mask), "flip": flip(comp, photo), "gain": gain.tolist()}
    for name, region in regions.items():
        r = region & mask
        out[f"psnr_gain_{name}"] = psnr(comp, photo, r) if r.any() else None
        out[f"fraction_{name}"] = float(r.mean())
    return out


def heldout_regions(gt, global_depth: np.ndarray, params: EvaluateIbrParams) -> tuple[np.ndarray, dict]:
    """The scored pixels of a held-out view and its regions: (``gt.valid`` (H, W) bool, {"view_dependent": true
    specular albedo >= ``specular_min`` and roughness <= ``roughness_max``, "geometry_hard": the global mesh's depth
    ``global_depth`` (H, W, metres, 0 = no surface) off the true depth by more than ``geometry_threshold`` or
    missing}) from the view's :class:`~hybridscene.core.image_io.GroundTruthView` ``gt``."""
    glossy = gt.valid & (gt.specular.mean(2) >= params.specular_min) & (gt.roughness <= params.roughness_max)
    hard = gt.valid & ((global_depth <= 0) | (np.abs(global_depth - gt.depth) > params.geometry_threshold))
    return gt.valid, {"view_dependent": glossy, "geometry_hard": hard}


def goals(per_view: dict[str, dict[str, dict]], margin_db: float) -> dict:
    """Per view (``per_view[view][method]`` scores): hybrid >= max(TM, ULR) and hybrid >= PVM - ``margin_db`` (PSNR
    after gain); the views that fail each."""
    best_fail, pvm_fail = [], []
    for v, m in per_view.items():
        h = m["hybrid"]["psnr_gain"]
        if h < max(m["tm"]["psnr_gain"], m["ulr"]["psnr_gain"]):
            best_fail.append(v)
        if h < m["pvm"]["psnr_gain"] - margin_db:
            pvm_fail.append(v)
    return {"hybrid_ge_best_of_tm_ulr": not best_fail, "views_below_best_of_tm_ulr": best_fail,
            "hybrid_within_margin_of_pvm": not pvm_fail, "views_below_pvm_margin": pvm_fail}


def mean_over_views(per_view: dict[str, dict[str, dict]]) -> dict[str, dict]:
    """{method: {score: mean over views}} of the numeric scores (None entries left out)."""
    out: dict[str, dict] = {}
    for m in next(iter(per_view.values()), {}):
        keys = [k for k, v in next(iter(per_view.values()))[m].items() if k != "gain"]
        out[m] = {}
        for k in keys:
            vals = [per_view[v][m][k] for v in per_view if per_view[v][m].get(k) is not None]
            out[m][k] = float(np.mean(vals)) if vals else None
    return out


def markdown_table(summary: dict) -> str:
    """Markdown tables of ``summary`` ({inputs: {"mean": {method: scores}, "time": {method: {step: s}}}})."""
    lines = [("| inputs | method | PSNR raw | PSNR gain | DSSIM | FLIP | PSNR gain (view-dependent) | "
              "PSNR gain (geometry hard) | s / frame |"), "|" + " --- |" * 9]

    def f(x, fmt="{:.2f}"):
        return "-" if x is None else fmt.format(x)

    for inputs, s in summary.items():
        for m, sc in s["mean"].items():
            t = s["time"].get(m, {}).get("total")
            lines.append(f"| {inputs} | {m} | {f(sc['psnr'])} | {f(sc['psnr_gain'])} | {f(sc['dssim'], '{:.4f}')} | "
                         f"{f(sc.get('flip'), '{:.4f}')} | {f(sc.get('psnr_gain_view_dependent'))} | "
                         f"{f(sc.get('psnr_gain_geometry_hard'))} | {f(t, '{:.3f}')} |")
    steps = sorted({k for s in summary.values() for t in s["time"].values() for k in t if k != "total"})
    lines += ["", "Time per frame (s), mean over the held-out views:", "",
              "| inputs | method | " + " | ".join(steps) + " | total |", "|" + " --- |" * (len(steps) + 3)]
    for inputs, s in summary.items():
        for m, t in s["time"].items():
            lines.append(f"| {inputs} | {m} | " + " | ".join(f"{t.get(k, 0.0):.3f}" for k in steps)
                         + f" | {t.get('total', 0.0):.3f} |")
    return "\n".join(lines) + "\n"


def plot(summary: dict, path) -> None:
    """PSNR (after gain) per method and input set, and the hybrid's and PVM's time per step, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4))
    sets = list(summary)
    methods = list(next(iter(summary.values()))["mean"]) if summary else []
    x = np.arange(len(methods))
    for i, s in enumerate(sets):
        a.bar(x + i * 0.8 / max(1, len(sets)), [summary[s]["mean"][m]["psnr_gain"] for m in methods],
              0.8 / max(1, len(sets)), label=s)
    a.set_xticks(x + 0.4 - 0.4 / max(1, len(sets)), methods)
    a.set_ylabel("PSNR after gain (dB)")
    a.legend()
    if sets:
        t = summary[sets[0]]["time"]
        steps = sorted({k for v in t.values() for k in v if k != "total"})
        bottom = np.zeros(len(methods))
        for k in steps:
            vals = np.array([t.get(m, {}).get(k, 0.0) for m in methods])
            b.bar(methods, vals, bottom=bottom, label=k)
            bottom += vals
        b.set_ylabel(f"seconds per frame ({sets[0]})")
        b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---- The accuracy-against-time sweep (hybridscene.ibr.sweep) ------------------------------------------------------
def sweep_rows(records: list[dict], defaults: dict, affects: dict) -> list[dict]:
    """One row per (parameter, value, method) of :func:`hybridscene.ibr.sweep.run_sweep`'s ``records``, sorted by
    value, the base setting (record of parameter None; ``defaults`` {parameter: its value there}) repeated in each
    parameter's rows (``default`` True), for the methods ``affects`` {parameter: methods} names: parameter, value,
    default, method, psnr_gain, dssim, flip, psnr_gain_view_dependent, psnr_gain_geometry_hard, wall_seconds,
    cpu_seconds (means over the views) and the hybrid's shares pvm, tm, ulr (None for PVM)."""
    base = next(r for r in records if r["parameter"] is None)
    rows = []
    for name, methods in affects.items():
        mine = [r for r in records if r["parameter"] == name]
        points = [(defaults[name], base, True)] + [(r["value"], r, False) for r in mine]
        for value, rec, is_default in sorted(points, key=lambda t: t[0]):
            for m in methods:
                mean = rec["methods"][m]["mean"]
                row = {"parameter": name, "value": value, "default": is_default, "method": m,
                       **{k: mean.get(k) for k in ("psnr_gain", "dssim", "flip", "psnr_gain_view_dependent",
                                                   "psnr_gain_geometry_hard", "wall_seconds", "cpu_seconds")}}
                share = rec["methods"][m].get("share")
                row.update({k: (share or {}).get(k) for k in ("pvm", "tm", "ulr")})
                rows.append(row)
    return rows


def sweep_table(rows: list[dict], inputs: str, views: list[str]) -> str:
    """Markdown table of :func:`sweep_rows` (the default value in bold)."""
    def f(x, fmt="{:.2f}"):
        return "-" if x is None else fmt.format(x)

    lines = [f"Accuracy against time, one parameter at a time (inputs {inputs}; mean over the held-out views "
             f"{', '.join(views)}; **bold**: render_novel_view's value). Seconds per frame of the method alone, "
             "its G-buffer included; CPU: process CPU seconds, all threads.", "",
             "| parameter | value | method | PSNR gain | DSSIM | FLIP | PSNR gain (view-dependent) | "
             "PSNR gain (geometry hard) | wall s / frame | CPU s / frame | hybrid PVM / TM / ULR |",
             "|" + " --- |" * 11]
    for r in rows:
        v = f"{r['value']:g}"
        share = "-" if r["pvm"] is None else f"{r['pvm']:.2f} / {r['tm']:.2f} / {r['ulr']:.2f}"
        lines.append(f"| {r['parameter']} | {f'**{v}**' if r['default'] else v} | {r['method']} | "
                     f"{f(r['psnr_gain'])} | {f(r['dssim'], '{:.4f}')} | {f(r['flip'], '{:.4f}')} | "
                     f"{f(r['psnr_gain_view_dependent'])} | {f(r['psnr_gain_geometry_hard'])} | "
                     f"{f(r['wall_seconds'], '{:.3f}')} | {f(r['cpu_seconds'], '{:.3f}')} | {share} |")
    return "\n".join(lines) + "\n"


def sweep_plot(rows: list[dict], path) -> None:
    """PSNR after gain and FLIP against CPU seconds per frame, one series per parameter (values annotated, the
    default marked by a star), one column per method (hybrid, PVM), as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m in ("hybrid", "pvm") if any(r["method"] == m for r in rows)]
    fig, axes = plt.subplots(2, len(methods), figsize=(6.5 * len(methods), 8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    params = list(dict.fromkeys(r["parameter"] for r in rows))
    for j, m in enumerate(methods):
        for i, (key, label) in enumerate((("psnr_gain", "PSNR after gain (dB)"), ("flip", "FLIP (lower is better)"))):
            ax = axes[i, j]
            for k, name in enumerate(params):
                pts = [r for r in rows if r["method"] == m and r["parameter"] == name and r[key] is not None]
                if not pts:
                    continue
                c = colours[k % len(colours)]
                ax.plot([r["cpu_seconds"] for r in pts], [r[key] for r in pts], "o-", color=c, label=name, ms=4)
                for r in pts:
                    ax.annotate(f"{r['value']:g}", (r["cpu_seconds"], r[key]), fontsize=6, color=c,
                                xytext=(3, 2), textcoords="offset points")
                d = [r for r in pts if r["default"]]
                ax.plot([r["cpu_seconds"] for r in d], [r[key] for r in d], "*", color="k", ms=11, zorder=5)
            ax.set_title(f"{m}: {label.split(' (')[0]}")
            ax.set_xlabel("CPU seconds per frame")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.legend(fontsize=7, title="star: default", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
