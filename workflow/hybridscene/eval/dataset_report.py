"""Numbers and pictures of the synthetic training dataset (``report/dataset.json`` and its plots).

Each configuration's render job keeps a :class:`ViewTally` over its views (pixels per material kind and class,
histograms of the ground-truth maps, seconds); :func:`summarize` adds the tallies of all configurations into
the report: images per second, seconds per configuration, the material mix (share of the material pixels per
library kind and per class of :mod:`hybridscene.core.material_classes`) and the histograms of diffuse and
specular albedo (Rec. 709 luminance of the linear RGB) and of roughness.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.colour import luminance
from ..core.image_io import GroundTruthView

HIST_BINS = 32  # equal bins over [0, 1]


@dataclass
class ViewTally:
    """Sums over the views of one configuration: material pixels per kind and class, histogram counts
    (``HIST_BINS`` over [0, 1]) of D, S (luminance) and R over the material pixels, pixels without material."""

    kinds: dict[str, int] = field(default_factory=dict)
    classes: dict[str, int] = field(default_factory=dict)
    histograms: dict[str, list[int]] = field(default_factory=lambda: {k: [0] * HIST_BINS for k in "DSR"})
    other_pixels: int = 0

    def add(self, truth: GroundTruthView, pixel_part: np.ndarray, part_kind: list[str], part_class: list[str]):
        """Add one view: ``pixel_part`` (H, W) int part index (-1: no material: emitters, the environment)."""
        valid = pixel_part >= 0
        self.other_pixels += int((~valid).sum())
        counts = np.bincount(pixel_part[valid], minlength=len(part_kind))
        for p, n in enumerate(counts):
            if n:
                self.kinds[part_kind[p]] = self.kinds.get(part_kind[p], 0) + int(n)
                self.classes[part_class[p]] = self.classes.get(part_class[p], 0) + int(n)
        values = {"D": luminance(truth.diffuse[valid]), "S": luminance(truth.specular[valid]),
                  "R": truth.roughness[valid]}
        for key, v in values.items():
            h = np.histogram(np.clip(v, 0, 1), bins=HIST_BINS, range=(0.0, 1.0))[0]
            self.histograms[key] = [a + int(b) for a, b in zip(self.histograms[key], h)]

    def as_dict(self) -> dict:
        return {"kinds": dict(sorted(self.kinds.items())), "classes": dict(sorted(self.classes.items())),
                "histograms": self.histograms, "other_pixels": self.other_pixels}


def _shares(counts: dict[str, int]) -> dict[str, float]:
    total = sum(counts.values())
    return {k: round(v / total, 4) for k, v in sorted(counts.items())} if total else {}


def summarize(stats: list[dict]) -> dict:
    """The dataset report from the per-configuration ``stats.json`` contents (see the render stage): totals,
    throughput (views per second of render-job time, and of rendering alone), seconds per configuration,
    material mix and histograms, per split and base room."""
    if not stats:
        raise ValueError("summarize: no configuration statistics")
    kinds, classes = {}, {}
    hist = {k: np.zeros(HIST_BINS, np.int64) for k in "DSR"}
    seconds, views, render_s, rooms, splits = [], 0, 0.0, {}, {}
    for s in stats:
        t = s["tally"]
        for src, dst in ((t["kinds"], kinds), (t["classes"], classes)):
            for k, v in src.items():
                dst[k] = dst.get(k, 0) + v
        for k in "DSR":
            hist[k] += np.asarray(t["histograms"][k], np.int64)
        seconds.append(s["seconds"]["total"])
        views += s["views"]
        render_s += s["seconds"]["views"]
        rooms[s["base_room"]] = rooms.get(s["base_room"], 0) + 1
        splits.setdefault(s["split"], []).append(s["configuration"])
    total_s = float(sum(seconds))
    cpu = float(sum(s.get("cpu_seconds", {}).get("total", 0.0) for s in stats))
    first = stats[0]
    return {
        "configurations": len(stats), "views": views, "width": first["width"], "height": first["height"],
        "spp": first["spp"], "splits": {k: sorted(v) for k, v in sorted(splits.items())},
        "base_rooms": dict(sorted(rooms.items())),
        "images_per_second": round(views / total_s, 3) if total_s else None,
        "images_per_second_rendering": round(views / render_s, 3) if render_s else None,
        "seconds_per_configuration": {"mean": round(float(np.mean(seconds)), 2),
                                      "min": round(float(np.min(seconds)), 2),
                                      "max": round(float(np.max(seconds)), 2), "total": round(total_s, 1)},
        "seconds_per_view": {k: round(float(np.mean([s["seconds"]["per_view"][k] for s in stats])), 4)
                             for k in first["seconds"]["per_view"]},
        # CPU seconds of the render jobs (all threads, build and set-up included) per view, and the load average
        # the jobs saw: on a shared machine wall time depends on the other jobs, CPU time much less.
        "cpu_seconds_per_view": round(cpu / views, 4) if views else None,
        "load_average": round(float(np.mean([s.get("load_average", 0.0) for s in stats])), 2),
        "material_mix": {"kinds": _shares(kinds), "classes": _shares(classes)},
        "histograms": {"bins": HIST_BINS, "range": [0.0, 1.0],
                       "diffuse_luminance": hist["D"].tolist(), "specular_luminance": hist["S"].tolist(),
                       "roughness": hist["R"].tolist()},
    }


def plot_report(report: dict, path: str | Path) -> None:
    """PNG: the material mix (kinds, classes) and the histograms of D, S, R of ``report``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..core.files import atomic_path

    fig, axes = plt.subplots(1, 5, figsize=(20, 3.6))
    for ax, key, what in zip(axes[:2], ("kinds", "classes"), ("library kind", "material class")):
        mix = report["material_mix"][key]
        ax.barh(list(mix), list(mix.values()), color="tab:blue")
        ax.set_title(f"share of material pixels by {what}")
        ax.set_xlim(0, 1)
    edges = np.linspace(0, 1, report["histograms"]["bins"] + 1)
    for ax, (key, title) in zip(axes[2:], (("diffuse_luminance", "diffuse albedo (luminance)"),
                                           ("specular_luminance", "specular F0 (luminance)"),
                                           ("roughness", "roughness"))):
        counts = np.asarray(report["histograms"][key], float)
        ax.bar(edges[:-1], counts / max(counts.sum(), 1), width=np.diff(edges), align="edge", color="tab:orange")
        ax.set_yscale("log")  # dielectric F0 (0.02-0.06) would hide everything else on a linear axis
        ax.set_title(title)
        ax.set_xlabel("value")
        ax.set_ylabel("share of material pixels")
    fig.suptitle(f"{report['configurations']} configurations, {report['views']} views "
                 f"{report['width']}x{report['height']}, {report['images_per_second']} images/s")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def contact_sheet(rows: list[list[np.ndarray]]) -> np.ndarray:
    """Tile rows of equally sized (H, W, 3) linear images (one row per sample view: photo, maps) into one
    (rows * H, columns * W, 3) linear image with 2-pixel black gaps."""
    h, w = rows[0][0].shape[:2]
    cols = max(len(r) for r in rows)
    gap = 2
    sheet = np.zeros((len(rows) * (h + gap) - gap, cols * (w + gap) - gap, 3), np.float32)
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            if img.shape[:2] != (h, w):
                raise ValueError(f"contact_sheet: image {i},{j} is {img.shape}, expected ({h}, {w}, 3)")
            sheet[i * (h + gap):i * (h + gap) + h, j * (w + gap):j * (w + gap) + w] = img
    return sheet
