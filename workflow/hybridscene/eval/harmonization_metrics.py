"""Evaluation of harmonized images against a synthetic scene's true radiance (before exposure and white balance).

The images of a method (raw, baseline, ours) are linear RGB in the metric cameras (``mvs/cameras.json``, the
true frame for synthetic scenes). :func:`truth_in_view` brings the ground truth of the same view
(``capture/gt/{view}.exr``, true camera) into the metric camera: the true mesh is ray cast through the metric
camera's pixels, the hit points are projected into the true camera and the true maps sampled there (radiance
bilinear, materials nearest; a pixel counts where the projected depth matches the true depth).

Diffuse pixels: true specular albedo 0 (every channel), raw not saturated. View-dependent pixels: specular albedo
above ``min_specular`` and roughness below ``glossy_max_roughness`` (the material's class: a glossy object is
view-dependent everywhere, though most of it looks diffuse from most views). Highlights (:func:`true_highlights`):
pixels whose true radiance exceeds ``highlight_ratio`` times the median true radiance of the same surface point
over the other views that see it (the reprojected statistics of the material stage, on the true mesh and
cameras): what a mask of view-dependent pixels should find in this view. The mask is scored against both.
The errors of a method are measured after one global scale per scene (not per view): the least-squares scale
over its diffuse pixels for the RMSE, the median log ratio for the median |log ratio| (pixels where both values
exceed ``min_value``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.cameras import Camera
from ..core.params import param
from ..core.pixels import bilinear


@dataclass
class EvaluateHarmonizeParams:
    """Parameters of ``evaluate_harmonization``."""

    stride: int = param(2, "every stride-th pixel in x and y enters the pixel statistics", minimum=1)
    glossy_max_roughness: float = param(0.5, "view-dependent pixels: true roughness below this", minimum=0.0,
                                        maximum=1.0)
    min_specular: float = param(0.0, "view-dependent pixels: true specular albedo (largest channel) above this",
                                minimum=0.0)
    min_value: float = param(0.01, "the log ratio uses pixels where the image and the truth exceed this (linear)",
                             exclusive_minimum=0.0)
    saturation: float = param(0.99, "raw pixels at or above this in a channel are left out (clipped: no method "
                              "can recover them)", exclusive_minimum=0.0)
    depth_tolerance: float = param(0.01, "truth lookup: the metric pixel's surface point and the true depth agree "
                                   "within this fraction of the depth", exclusive_minimum=0.0)
    highlight_ratio: float = param(1.25, "a true highlight: the pixel's true luminance exceeds this times the "
                                   "median luminance of its surface point over the views that see it",
                                   exclusive_minimum=1.0)
    highlight_min: float = param(0.02, "... and exceeds that median by at least this much (linear)", minimum=0.0)


def true_highlights(radiance: np.ndarray, median: np.ndarray, valid: np.ndarray,
                    params: EvaluateHarmonizeParams) -> np.ndarray:
    """(H, W) bool highlights of a view: ``radiance`` (H, W, 3) its true linear radiance, ``median`` (H, W, 3) the
    median true radiance of each pixel's surface point over the views that see it (and the pixel), ``valid``
    (H, W) bool: luminance above ``highlight_ratio`` x the median's and by at least ``highlight_min``."""
    from ..core.colour import luminance

    lum, med = luminance(radiance), luminance(median)
    return valid & (lum > params.highlight_ratio * med) & (lum - med > params.highlight_min)


def truth_in_view(true_scene, true_camera: Camera, camera: Camera, radiance: np.ndarray, depth: np.ndarray,
                  valid: np.ndarray, specular: np.ndarray, roughness: np.ndarray, depth_tolerance: float,
                  highlight: np.ndarray | None = None) -> dict:
    """Ground truth of ``true_camera`` (maps (H_t, W_t, ...)) resampled into ``camera`` (H, W): ``radiance``
    (H, W, 3) linear, ``specular`` (H, W, 3), ``roughness`` (H, W), ``valid`` (H, W) bool, and with
    ``highlight`` (H_t, W_t) bool (:func:`true_highlights`) ``highlight`` (H, W) bool. ``true_scene``: the true
    mesh's :func:`hybridscene.render.scene.mesh_scene`."""
    from ..render.gbuffer import render_gbuffer

    g = render_gbuffer(true_scene, camera)
    h, w = camera.height, camera.width
    hit = g["valid"].reshape(-1)
    pts = g["position"].reshape(-1, 3)[hit]
    uv, z = true_camera.project(pts)
    x, y = uv[:, 0], uv[:, 1]
    ht, wt = depth.shape
    inside = (z > 1e-6) & (x >= 0) & (x < wt) & (y >= 0) & (y < ht)
    xi, yi = np.clip(x.astype(np.int64), 0, wt - 1), np.clip(y.astype(np.int64), 0, ht - 1)
    ok = inside & valid[yi, xi] & (np.abs(depth[yi, xi] - z) <= depth_tolerance * np.maximum(z, 1e-6))
    out = {"radiance": np.zeros((h * w, 3), np.float32), "specular": np.zeros((h * w, 3), np.float32),
           "roughness": np.ones(h * w, np.float32), "valid": np.zeros(h * w, bool)}
    idx = np.nonzero(hit)[0][ok]
    out["radiance"][idx] = bilinear(radiance, x[ok], y[ok])
    out["specular"][idx] = specular[yi[ok], xi[ok]]
    out["roughness"][idx] = roughness[yi[ok], xi[ok]]
    out["valid"][idx] = True
    if highlight is not None:
        out["highlight"] = np.zeros(h * w, bool)
        out["highlight"][idx] = highlight[yi[ok], xi[ok]]
    return {k: v.reshape((h, w) + v.shape[1:]) for k, v in out.items()}


def pixel_classes(truth: dict, raw: np.ndarray, params: EvaluateHarmonizeParams) -> dict:
    """(H, W) bool ``diffuse`` and ``view_dependent`` pixels of a view (:func:`truth_in_view`, raw image)."""
    unsaturated = np.all(raw < params.saturation, axis=-1)
    spec = truth["specular"].max(axis=-1)
    diffuse = truth["valid"] & (spec <= 0.0) & unsaturated
    vd = truth["valid"] & (spec > params.min_specular) & (truth["roughness"] < params.glossy_max_roughness) \
        & unsaturated
    return {"diffuse": diffuse, "view_dependent": vd}


@dataclass
class _Samples:
    image: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    view: list = field(default_factory=list)


class HarmonizationErrors:
    """Collects, per method and pixel class, (image, truth) colour pairs of every ``stride``-th pixel of each
    view, and mask agreement counts; :meth:`summary` gives the errors after one global scale per method."""

    def __init__(self, methods: list[str], params: EvaluateHarmonizeParams):
        self.methods, self.params = list(methods), params
        self.samples = {(m, c): _Samples() for m in methods for c in ("diffuse", "view_dependent")}
        self.views: list[str] = []
        self.mask_counts = {"tp": 0, "fp": 0, "fn": 0}
        self.highlight_counts = {"tp": 0, "fp": 0, "fn": 0}

    def add(self, view: str, truth: dict, images: dict[str, np.ndarray], mask: np.ndarray | None = None) -> None:
        """One view: ``truth`` of :func:`truth_in_view`, ``images`` {method: (H, W, 3)} (``raw`` among them),
        ``mask`` (H, W) bool view-dependent mask of ours (or None)."""
        s = self.params.stride
        classes = pixel_classes(truth, images["raw"], self.params)
        k = len(self.views)
        self.views.append(view)
        for cls, sel in classes.items():
            sel = sel[::s, ::s]
            t = truth["radiance"][::s, ::s][sel]
            for m in self.methods:
                buf = self.samples[(m, cls)]
                buf.image.append(images[m][::s, ::s][sel].astype(np.float32))
                buf.truth.append(t)
                buf.view.append(np.full(len(t), k, np.int32))
        if mask is not None:
            on = truth["valid"]
            truths = [(self.mask_counts, classes["view_dependent"])]
            if "highlight" in truth:
                truths.append((self.highlight_counts, truth["highlight"] & on))
            for counts, vd in truths:
                counts["tp"] += int((mask & vd).sum())
                counts["fp"] += int((mask & ~vd & on).sum())
                counts["fn"] += int((~mask & vd).sum())

    def _arrays(self, method: str, cls: str):
        b = self.samples[(method, cls)]
        if not b.image:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int32)
        return (np.concatenate(b.image).astype(np.float64), np.concatenate(b.truth).astype(np.float64),
                np.concatenate(b.view))

    def summary(self) -> dict:
        """{"methods": {method: {"scale", "log_scale", "diffuse": {"rmse", "median_abs_log_ratio", "pixels",
        "per_view_rmse"}, "view_dependent": {...}}}, "mask": {"precision", "recall", counts}}."""
        p = self.params
        out = {}
        for m in self.methods:
            x, t, _ = self._arrays(m, "diffuse")
            scale = float((x * t).sum() / max((x * x).sum(), 1e-12)) if len(x) else 1.0
            pos = (x > p.min_value) & (t > p.min_value)
            log_scale = float(np.median(np.log(t[pos]) - np.log(x[pos]))) if pos.any() else 0.0
            res = {"scale": scale, "log_scale": log_scale}
            for cls in ("diffuse", "view_dependent"):
                x, t, v = self._arrays(m, cls)
                if not len(x):
                    res[cls] = {"pixels": 0}
                    continue
                err = scale * x - t
                pos = (x > p.min_value) & (t > p.min_value)
                lr = np.abs(np.log(t[pos]) - np.log(x[pos]) - log_scale)
                per_view = {}
                for k in np.unique(v):
                    e = err[v == k]
                    per_view[self.views[k]] = float(np.sqrt(np.mean(e * e)))
                res[cls] = {"rmse": float(np.sqrt(np.mean(err * err))),
                            "median_abs_log_ratio": float(np.median(lr)) if len(lr) else 0.0,
                            "pixels": int(len(x)), "per_view_rmse": per_view}
            out[m] = res
        def scores(c):
            return {**c, "precision": c["tp"] / max(c["tp"] + c["fp"], 1),
                    "recall": c["tp"] / max(c["tp"] + c["fn"], 1)}

        return {"methods": out, "mask": scores(self.mask_counts),
                "mask_highlights": scores(self.highlight_counts)}


def spread_summary(mean: np.ndarray, std: np.ndarray, count: np.ndarray, min_views: int = 3,
                   min_value: float = 0.01) -> dict:
    """Cross-view spread of surface points (e.g. vertices) seen by at least ``min_views`` views: ``mean``,
    ``std`` (N, 3) linear colour statistics over the views, ``count`` (N,). Returns {"points", "median_std"
    (largest channel), "median_relative_std" (std / mean, points whose mean exceeds ``min_value``)}."""
    use = count >= min_views
    bright = use & np.all(mean > min_value, axis=-1)
    rel = (std[bright] / mean[bright]).max(axis=-1)
    return {"points": int(use.sum()), "median_std": float(np.median(std[use].max(-1))) if use.any() else 0.0,
            "median_relative_std": float(np.median(rel)) if len(rel) else 0.0}


def write_report_table(path, report: dict) -> None:
    """Markdown table of a harmonization report (:func:`HarmonizationErrors.summary` plus spread, held-out
    PSNR and timing entries of the report)."""
    rows = ["| method | diffuse RMSE | diffuse median abs log ratio | view-dependent RMSE | cross-view relative "
            "std | held-out PSNR (dB) | held-out PSNR against the truth (dB) |", "|---|---|---|---|---|---|---|"]
    for m, r in report["methods"].items():
        d, v = r.get("diffuse", {}), r.get("view_dependent", {})
        spread = report.get("spread", {}).get(m, {}).get("median_relative_std")
        psnr = report.get("heldout_psnr", {}).get(m)
        psnr_true = report.get("heldout", {}).get(m, {}).get("psnr_true")

        def fmt(value, digits=4):
            return "-" if value is None else f"{value:.{digits}f}"

        rows.append(f"| {m} | {fmt(d.get('rmse'))} | {fmt(d.get('median_abs_log_ratio'))} | {fmt(v.get('rmse'))} "
                    f"| {fmt(spread)} | {fmt(psnr, 2)} | {fmt(psnr_true, 2)} |")
    mask = report.get("mask", {})
    held = report.get("heldout", {})
    notes = []
    if held:
        gains = ", ".join(f"{m} {r['psnr_gain']:.2f}" for m, r in held.items() if "psnr_gain" in r)
        notes.append(f"Held-out PSNR after a per-view RGB gain (each photo's own exposure removed): {gains} dB.")
        scene = ", ".join(f"{m} {r['psnr_scene']:.2f}" for m, r in held.items() if "psnr_scene" in r)
        if scene:
            notes.append(f"After one RGB gain for the whole scene instead (the textures' overall level, not each "
                         f"photo's exposure): {scene} dB.")
        oracle = next((r["psnr_oracle"] for r in held.values() if "psnr_oracle" in r), None)
        if oracle is not None:
            notes.append(f"The true radiance itself, after one RGB gain for the scene, scores {oracle:.2f} dB against "
                         "the held-out photos: the ceiling of the held-out PSNR for anything that does not know each "
                         "photo's exposure.")
        diffuse = {m: r for m, r in held.items() if "psnr_diffuse" in r}
        if diffuse:
            first = next(iter(diffuse.values()))
            scores = ", ".join(f"{m} {r['psnr_diffuse']:.2f} ({r['psnr_gain_diffuse']:.2f} after the per-view gain)"
                               for m, r in diffuse.items())
            notes.append("On the pixels a diffuse texture can render (true specular albedo 0; the other "
                         f"{first['glossy_fraction']:.1%} are glossy): held-out PSNR {scores} dB; the true radiance "
                         f"{first['psnr_oracle_diffuse']:.2f} dB.")
    lines = ["# Harmonization (toy scene ground truth)", "", *rows, "", *notes,
             f"Mask against the true view-dependent pixels: precision {mask.get('precision', 0):.3f}, "
             f"recall {mask.get('recall', 0):.3f}."]
    hl = report.get("mask_highlights", {})
    if hl.get("tp", 0) + hl.get("fn", 0) > 0:
        lines.append(f"Mask against the true highlights: precision {hl['precision']:.3f}, recall {hl['recall']:.3f}.")
    t = report.get("seconds_per_view")
    if t:
        lines.append(f"Seconds per view (harmonize_view, median, wall): {t.get('median_total', 0):.2f} job, "
                     f"{t.get('median_render', 0):.2f} G-buffer and texture lookup, {t.get('median_harmonize', 0):.2f} "
                     f"harmonization (diffuse {t.get('median_diffuse', 0):.2f}, mask {t.get('median_mask', 0):.2f}, "
                     f"Poisson {t.get('median_poisson', 0):.2f}).")
        if "median_cpu_harmonize" in t:
            lines.append(f"CPU seconds per view (median): {t['median_cpu_harmonize']:.2f} harmonization, "
                         f"{t['median_cpu_render']:.2f} G-buffer.")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def plot_report(path, report: dict) -> None:
    """PNG of three bar charts: the diffuse RMSE, the diffuse median |log ratio| and the view-dependent RMSE
    per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(report["methods"])
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    for i, (cls, key, title) in enumerate((("diffuse", "rmse", "diffuse RMSE"),
                                            ("diffuse", "median_abs_log_ratio", "diffuse median |log ratio|"),
                                            ("view_dependent", "rmse", "view-dependent RMSE"))):
        vals = [report["methods"][m].get(cls, {}).get(key, 0.0) for m in methods]
        ax[i].bar(methods, vals, color=["0.6", "tab:orange", "tab:blue"][:len(methods)])
        ax[i].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
