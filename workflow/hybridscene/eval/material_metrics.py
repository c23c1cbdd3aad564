"""Accuracy of estimated material maps against the truth (issue 11, part 4; stage ``evaluate_materials``).

The maps are those of the project's BRDF (docs/conventions.md, "Materials"): ``diffuse`` and ``specular`` (.., 3)
linear RGB albedos in [0, 1], ``roughness`` (..) in [0, 1]. Anything with these three attributes is a set of maps
here (:class:`~hybridscene.core.image_io.MaterialView`, ``GroundTruthView``, ``MaterialAtlas``,
:class:`Maps`); a view's maps are (H, W, ...) images, an atlas's (H, W, ...) texels.

The error of one map is its mean squared error over the pixels (texels) of a mask, averaged over its channels
(``diffuse`` and ``specular``: the mean of the 3 channels' squared errors; ``roughness``: one channel).
:class:`ErrorSums` accumulates squared errors and counts, so the MSE of several views, or of several scenes, is
pooled over all their pixels (each pixel counts once, not each view). Errors are reported on every pixel of the
mask (``all``) and on its glossy pixels (``glossy``: true specular luminance above ``glossy_specular`` and true
roughness below ``glossy_roughness``). The diffuse error is also given after the least-squares rescaling of
the estimate by one factor per scene, and by one per channel (:meth:`ErrorSums.result`): the albedo's overall level
and colour, which photos under one unknown lighting do not determine, taken apart from the rest.

Where the maps come from (the stage script): per view (``view``) the per-view maps of the networks (``ours_im``,
``no_rp_im``), or an atlas looked up at the view's G-buffer of the true mesh (``ours``, ``no_rp``, ``texture``:
:func:`atlas_in_view`), or the constant baseline (:func:`constant_maps`); in the atlas (``atlas``) the merged
atlases on the texels some view saw (coverage > 0). The networks evaluated are ``evaluate_materials.models``
(``ours`` always; without ``no_rp`` its rows, previews and re-renderings are absent and the goals that compare with
it say :data:`NOT_EVALUATED`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.colour import luminance
from ..core.errors import PipelineError
from ..core.params import param

MAPS = ("diffuse", "specular", "roughness")
SUBSETS = ("all", "glossy")
# Of a set of pixels (one scene's views, its atlas), the diffuse MSE after the least-squares rescaling of the
# estimate by one factor and by one factor per channel, and those factors (ErrorSums.result).
SCALED_ERRORS = ("diffuse_scaled", "diffuse_balanced", "diffuse_scale", "diffuse_gains")
POOLED = (*MAPS, "diffuse_scaled", "diffuse_balanced")  # pooled over scenes by pixel count (pool)
# Methods of the report, in its order: the method, its ablation without the reprojected statistics (No RP), the
# method's per-view maps before the merge (Ours Im.) and No RP's, the median-colour atlas as an all-diffuse asset
# (Texture) and the training set's mean maps everywhere (constant).
METHODS = ("ours", "no_rp", "ours_im", "no_rp_im", "texture", "constant")
ATLAS_METHODS = ("ours", "no_rp", "texture", "constant")
# The networks the stage can evaluate (materials.inference.MODELS, the rules' MATERIAL_MODELS): each gives its
# atlas (the name) and its per-view maps (the name + "_im").
NETWORK_MODELS = ("ours", "no_rp")
NOT_EVALUATED = "not evaluated"  # a goal whose comparison needs a network that evaluate_materials.models left out
# The method's numbers on Veach Ajar (Prakash 2022, MSE of D / R / S) and the goals of issue 11 on them.
REFERENCE = {"scene": "Veach Ajar (Prakash 2022)",
             "ours": {"diffuse": 0.022, "roughness": 0.056, "specular": 0.017},
             "no_rp": {"diffuse": 0.142, "roughness": 0.373, "specular": 0.055}}
GOAL_FRACTION = 0.5  # goal: ours <= this times the method's own numbers on held-out procedural scenes


@dataclass
class EvaluateMaterialsParams:
    """Parameters of the material evaluation (config section ``evaluate_materials``)."""

    configurations: list[str] = param(["eval_000", "eval_001"], "dataset evaluation configurations evaluated "
                                      "(held-out base rooms; results/<dataset>/report/materials.json)")
    models: list[str] = param(list(NETWORK_MODELS), "networks evaluated (ours, no_rp; ours always): without no_rp "
                              "its rows, previews and re-renderings are left out and the goals that compare with it "
                              "say 'not evaluated'")
    weights: str = param("shipped", "weights of the networks evaluated (models), as predict_materials.weights: "
                         "shipped = resources/models/materials_<model>.pt, trained = "
                         "results/models/materials/<model>/weights.pt", choices=("shipped", "trained"))
    glossy_specular: float = param(0.02, "glossy pixels: true specular luminance (F0) above this", minimum=0)
    glossy_roughness: float = param(0.5, "glossy pixels: and true roughness below this", minimum=0, maximum=1)
    view_counts: list[int] = param([1, 4, 12], "also merge ours from this many views (evenly spaced; counts below the "
                                   "scene's): merge seconds and atlas MSE against the view count",
                                   items={"minimum": 1})
    rerender: bool = param(True, "re-render the true scene and the estimated atlases with Mitsuba (PSNR, DSSIM)")
    rerender_views: int = param(4, "input views re-rendered (evenly spaced)", minimum=0)
    novel_views: int = param(4, "novel views re-rendered: the capture ellipse turned by half a view step, "
                             "novel_height higher", minimum=0)
    novel_height: float = param(0.3, "novel views: camera heights raised by this, m")
    rerender_spp: int = param(16, "samples per pixel of the re-renderings (then OIDN, the capture's quality)",
                              minimum=1)
    rerender_width: int = param(320, "re-renderings at most this many pixels wide (wider cameras downscaled by an "
                                "integer factor)", minimum=16)
    added_light: list[float] = param([0.3, 0.85, 0.7], "modified lighting: a point light added at these fractions "
                                     "(x, y, z; 0 = min, 1 = max) of the mesh's bounding box",
                                     items={"minimum": 0, "maximum": 1})
    added_light_intensity: float = param(2.0, "modified lighting: the added light's intensity (W/sr-like, grey)",
                                         exclusive_minimum=0)
    capture_light_scale: float = param(0.5, "modified lighting: the capture's lights and sky scaled by this",
                                       minimum=0)
    exposure_key: float = param(0.18, "re-renderings: an exposure per lighting maps the true renders' median "
                                "luminance to this (the same exposure for every method)", exclusive_minimum=0)
    preview_texels: int = param(256, "side of each atlas in the atlas preview (downsampled)", minimum=16)

    def __post_init__(self):
        check_models(self.models)


def check_models(models) -> None:
    """``PipelineError`` unless ``models`` (evaluate_materials.models) names networks of :data:`NETWORK_MODELS`,
    each once, ``ours`` among them."""
    unknown = [m for m in models if m not in NETWORK_MODELS]
    if unknown or len(set(models)) != len(models) or "ours" not in models:
        raise PipelineError(f"evaluate_materials.models must name distinct networks of {list(NETWORK_MODELS)}, "
                            f"ours among them; got {list(models)}")


def evaluated_methods(models, methods=METHODS) -> list[str]:
    """The methods of ``methods`` (:data:`METHODS` order) that exist when the networks ``models`` are evaluated:
    the baselines, and each network's atlas and per-view maps (``<model>``, ``<model>_im``) of those in ``models``."""
    return [m for m in methods if m.removesuffix("_im") not in NETWORK_MODELS or m.removesuffix("_im") in models]


@dataclass(frozen=True)
class Maps:
    """A set of material maps (any leading shape): ``diffuse``, ``specular`` (..., 3), ``roughness`` (...)."""

    diffuse: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray


def check_finite(maps, what: str) -> None:
    """``ValueError`` naming ``what`` and the map when a map of ``maps`` holds NaN or Inf (an estimate with NaN
    would otherwise give a NaN error, or none)."""
    for name in MAPS:
        a = np.asarray(getattr(maps, name))
        bad = int(a.size - np.count_nonzero(np.isfinite(a)))
        if bad:
            raise ValueError(f"{what}: {name} has {bad} NaN or Inf values (of shape {a.shape})")


def glossy_mask(truth, params: EvaluateMaterialsParams) -> np.ndarray:
    """(...) bool: true specular luminance > ``glossy_specular`` and true roughness < ``glossy_roughness``."""
    return (luminance(np.asarray(truth.specular)) > params.glossy_specular) & \
        (np.asarray(truth.roughness) < params.glossy_roughness)


class ErrorSums:
    """Sums of squared errors per map and the pixel count, over the masks of every :meth:`add`; for the diffuse
    map also the per-channel sums of estimate x truth, estimate^2 and truth^2, from which :meth:`result` gives
    the error left after the least-squares rescaling of the estimate (:data:`SCALED_ERRORS`)."""

    def __init__(self):
        self.sse = dict.fromkeys(MAPS, 0.0)
        self.n = 0
        self.products = np.zeros((3, 3))  # rows: sum e t, sum e^2, sum t^2 of the diffuse map; columns R, G, B

    def add(self, estimate, truth, mask: np.ndarray) -> None:
        """Add the pixels of the (H, W) bool ``mask`` of the maps ``estimate`` against ``truth`` (same shapes)."""
        mask = np.asarray(mask, bool)
        for name in MAPS:
            e, t = np.asarray(getattr(estimate, name)), np.asarray(getattr(truth, name))
            if e.shape != t.shape or e.shape[:mask.ndim] != mask.shape:
                raise ValueError(f"{name}: estimate of shape {e.shape}, truth {t.shape}, mask {mask.shape}")
            e, t = e[mask].astype(np.float64), t[mask].astype(np.float64)
            d = e - t
            self.sse[name] += float(np.sum(d * d)) / (d.shape[1] if d.ndim == 2 else 1)
            if name == "diffuse":
                self.products += [np.sum(e * t, axis=0), np.sum(e * e, axis=0), np.sum(t * t, axis=0)]
        self.n += int(mask.sum())

    def merge(self, other: ErrorSums) -> None:
        for name in MAPS:
            self.sse[name] += other.sse[name]
        self.n += other.n
        self.products += other.products

    def result(self) -> dict:
        """{"diffuse", "specular", "roughness": MSE (None without pixels), "pixels": count, and the diffuse map
        rescaled by least squares over all the pixels added: "diffuse_scaled" its MSE after one factor
        ("diffuse_scale": the factor), "diffuse_balanced" after one factor per channel ("diffuse_gains")}.

        Rescaling the estimate by s changes the squared error sum e t, e^2, t^2 into t^2 - 2 s e t + s^2 e^2,
        least at s = (e t) / (e^2): the error with the albedo's overall level (one factor) or also its colour
        (one per channel) taken from the truth, what single-illumination photos cannot tell from the light's
        strength and colour. An all-zero estimate keeps factor 0 (its error is the truth's energy)."""
        et, ee, tt = self.products
        gains = np.where(ee > 0, et / np.maximum(ee, 1e-300), 0.0)
        scale = float(et.sum() / ee.sum()) if ee.sum() > 0 else 0.0
        scaled = max(float(tt.sum() - scale * et.sum()), 0.0) / 3  # t^2 - s e t at the optimum, channel mean
        balanced = float(np.maximum(tt - gains * et, 0.0).sum()) / 3
        out = {**{k: (self.sse[k] / self.n if self.n else None) for k in MAPS}, "pixels": self.n}
        if not self.n:
            return {**out, **dict.fromkeys(SCALED_ERRORS)}
        return {**out, "diffuse_scaled": scaled / self.n, "diffuse_balanced": balanced / self.n,
                "diffuse_scale": scale, "diffuse_gains": gains.tolist()}


class MaterialErrors:
    """:class:`ErrorSums` of every (subset, method): ``add`` one view's (or the atlas's) estimates at once."""

    def __init__(self, params: EvaluateMaterialsParams):
        self.params = params
        self.sums: dict[str, dict[str, ErrorSums]] = {s: {} for s in SUBSETS}

    def add(self, estimates: dict, truth, mask: np.ndarray, what: str = "") -> dict:
        """Errors of each estimate of ``estimates`` ({method: maps}) against ``truth`` on ``mask`` (all) and on
        its glossy pixels; returns this call's {method: {map: MSE, "pixels"}} on all pixels."""
        glossy = mask & glossy_mask(truth, self.params)
        out = {}
        for method, est in estimates.items():
            check_finite(est, f"{what} {method}".strip())
            one = ErrorSums()
            one.add(est, truth, mask)
            self.sums["all"].setdefault(method, ErrorSums()).merge(one)
            self.sums["glossy"].setdefault(method, ErrorSums()).add(est, truth, glossy)
            out[method] = one.result()
        return out

    def result(self) -> dict:
        """{subset: {method: {map: MSE, "pixels"}}}."""
        return {s: {m: e.result() for m, e in by.items()} for s, by in self.sums.items()}


def pool(results: list[dict]) -> dict:
    """Pool {map: MSE, "pixels"} entries over all their pixels (MSE weighted by the pixel counts), and the
    rescaled diffuse errors (:data:`POOLED`) where every entry has them: each entry's own factor (one scene's),
    so the pooled value is the error after one factor per scene."""
    n = sum(r["pixels"] for r in results)
    keys = [k for k in POOLED if all(k in r for r in results)]
    return {**{k: (sum(r[k] * r["pixels"] for r in results if r["pixels"]) / n if n else None) for k in keys},
            "pixels": n}


def covered_texels(atlases) -> np.ndarray:
    """(H, W) bool: the texels that some view saw in every one of ``atlases`` (``MaterialAtlas`` with
    ``coverage``: views per texel, 0 where filled from neighbours); the atlas errors count these only."""
    atlases = list(atlases)
    if not atlases or any(a.coverage is None for a in atlases):
        raise ValueError("covered texels: every atlas needs its coverage channel")
    return np.logical_and.reduce([np.asarray(a.coverage) > 0 for a in atlases])


def constant_maps(means: dict, shape: tuple[int, ...]) -> Maps:
    """Maps of ``shape`` (H, W) holding the training set's means (:func:`material_means`) everywhere."""
    return Maps(np.broadcast_to(np.asarray(means["diffuse"], np.float32), (*shape, 3)),
                np.broadcast_to(np.asarray(means["specular"], np.float32), (*shape, 3)),
                np.full(shape, float(means["roughness"]), np.float32))


class MeanMaps:
    """Running mean of D, S, R over the valid pixels of many true views (the constant baseline)."""

    def __init__(self):
        self.sums = {"diffuse": np.zeros(3), "specular": np.zeros(3), "roughness": 0.0}
        self.n, self.views = 0, 0

    def add(self, truth, valid: np.ndarray) -> None:
        for name in MAPS:
            self.sums[name] = self.sums[name] + np.asarray(getattr(truth, name))[valid].astype(np.float64).sum(0)
        self.n += int(valid.sum())
        self.views += 1

    def result(self) -> dict:
        """{"diffuse": [3], "specular": [3], "roughness": float, "pixels", "views"}."""
        if not self.n:
            raise ValueError("material means: no valid pixel in any view")
        mean = {k: self.sums[k] / self.n for k in MAPS}
        return {"diffuse": mean["diffuse"].tolist(), "specular": mean["specular"].tolist(),
                "roughness": float(mean["roughness"]), "pixels": self.n, "views": self.views}


def atlas_in_view(atlas, gbuffer: dict) -> Maps:
    """The maps of an atlas seen through a view: the bilinear lookup (:func:`hybridscene.render.scene.sample_atlas`,
    Mitsuba's twin) at the uv of ``gbuffer`` (:func:`hybridscene.render.gbuffer.render_gbuffer` of the atlas's
    mesh), (H, W, ...) and 0 where the G-buffer is not valid."""
    from ..render.scene import sample_atlas

    valid, uv = gbuffer["valid"], gbuffer["uv"]
    out = []
    for name in MAPS:
        a = np.asarray(getattr(atlas, name), np.float32)
        img = np.zeros(valid.shape + a.shape[2:], np.float32)
        img[valid] = sample_atlas(a, uv[valid])
        out.append(img)
    return Maps(*out)


def evenly_spaced(names: list, k: int) -> list:
    """``k`` of ``names`` spread evenly round the list (every ``len / k``-th from the first; views on a closed
    camera path), all of them when k >= len."""
    if k >= len(names):
        return list(names)
    return [names[i * len(names) // k] for i in range(k)]


def goals(overall: dict) -> dict:
    """The goals of issue 11 on the pooled errors ``overall`` ({"view"|"atlas": {subset: {method: errors}}}): ours
    <= half of the method's Veach Ajar numbers, and ours below No RP on every map; each {map: bool}, per level
    (``ours_below_no_rp``: :data:`NOT_EVALUATED` when ``overall`` has no No RP, never a pass or a fail)."""
    out = {}
    for level in ("atlas", "view"):
        by = overall.get(level, {}).get("all", {})
        ours, no_rp = by.get("ours"), by.get("no_rp")
        if not ours:
            continue
        out[level] = {
            "ours_at_most_half_of_method": {k: ours[k] is not None and ours[k] <= GOAL_FRACTION * REFERENCE["ours"][k]
                                            for k in MAPS},
            "ours_below_no_rp": NOT_EVALUATED if no_rp is None else
            {k: ours[k] is not None and no_rp[k] is not None and ours[k] < no_rp[k] for k in MAPS}}
    return out


# Seconds of the statistics: a Snakemake benchmark (the column "s") or a stage log's per-view lines ("..., 0.29 s").
_LOG_SECONDS = re.compile(r"view_?\w*: .* ([0-9.]+) s$")


def benchmark_seconds(path: str | Path) -> list[float]:
    """Wall seconds of each Snakemake benchmark file at ``path`` (a .tsv, or a folder of them); [] if none."""
    p = Path(path)
    files = sorted(p.glob("*.tsv")) if p.is_dir() else ([p] if p.is_file() else [])
    out = []
    for f in files:
        lines = f.read_text().splitlines()
        if len(lines) >= 2 and lines[0].split("\t")[0] == "s":
            out.append(float(lines[1].split("\t")[0]))
    return out


def log_view_seconds(path: str | Path) -> list[float]:
    """The per-view seconds a statistics log reports (lines ``<view>: ..., X.XX s``) at ``path`` (a log, or a
    folder of them); [] if none."""
    p = Path(path)
    files = sorted(p.glob("*.log")) if p.is_dir() else ([p] if p.is_file() else [])
    out = []
    for f in files:
        for line in f.read_text().splitlines():
            m = _LOG_SECONDS.search(line.strip())
            if m and "candidate views" in line:
                out.append(float(m.group(1)))
    return out


# ------------------------------------------------------------------------------------------------ the report
REFERENCE_RERENDER = {"ours": 22.55, "texture": 17.58}  # the method's mean re-rendering PSNR (dB)
RERENDER_GOAL_DB = 3.0  # goal: ours beats Texture by this under the modified lighting
RERENDER_METHODS = ("ours", "no_rp", "texture")
LABELS = {"ours": "Ours", "no_rp": "No RP", "ours_im": "Ours Im.", "no_rp_im": "No RP Im.", "texture": "Texture",
          "constant": "constant"}


def summarize(scenes: list[dict]) -> dict:
    """The report over several scene reports (``evaluate_materials``): per level ("view", "atlas"), subset and
    method the MSE pooled over every scene's pixels; the re-rendering scores and the seconds averaged over the
    scenes; the method's reference numbers and the goals. ``models``: the networks every scene evaluated (the keys
    of its ``weights``)."""
    if not scenes:
        raise ValueError("no scene reports")
    models = [m for m in NETWORK_MODELS if all(m in s["weights"] for s in scenes)]
    overall = {}
    for level in ("view", "atlas"):
        overall[level] = {}
        for subset in SUBSETS:
            methods = [m for m in METHODS if all(m in s[level][subset] for s in scenes)]
            overall[level][subset] = {m: pool([s[level][subset][m] for s in scenes]) for m in methods}
    out = {"scenes": [s["scene"] for s in scenes], "models": models, "overall": overall,
           "thresholds": scenes[0]["thresholds"], "constant": scenes[0]["constant"],
           "weights": scenes[0]["weights"],
           "reference": {**REFERENCE, "rerender_psnr": REFERENCE_RERENDER},
           "goals": goals(overall), "by_scene": {s["scene"]: {k: s[k] for k in ("view", "atlas", "views",
                                                                                  "view_size", "atlas_size")}
                                                for s in scenes}}
    sec = [s["seconds"] for s in scenes]
    out["seconds"] = {"per_view": {k: float(np.mean([x["ours_per_view"][k] for x in sec]))
                                   for k in ("statistics", "prediction", "merge", "total")},
                      "statistics_measured": all(x["ours_per_view"]["statistics_measured"] for x in sec),
                      "pixels_per_view": sorted({x["pixels_per_view"] for x in sec}),
                      "prediction_per_view": {m: float(np.mean([x["prediction"]["per_view"][m] for x in sec]))
                                              for m in sec[0]["prediction"]["per_view"]},
                      "merge_by_view_count": _by_view_count(sec),
                      "by_scene": {s["scene"]: s["seconds"]["ours_per_view"] for s in scenes}}
    rr = [s["rerender"] for s in scenes if "rerender" in s]
    if rr:
        out["rerender"] = {}
        for lighting in rr[0]:
            if not isinstance(rr[0][lighting], dict) or "scores" not in rr[0][lighting]:
                continue
            out["rerender"][lighting] = {
                kind: {m: {k: float(np.mean([r[lighting]["scores"][kind][m][k] for r in rr]))
                           for k in ("psnr", "dssim")}
                       for m in evaluated_methods(models, RERENDER_METHODS)
                       if all(m in r[lighting]["scores"].get(kind, {}) for r in rr)}
                for kind in rr[0][lighting]["scores"]}
        mod = out["rerender"].get("modified", {}).get("all", {})
        if "ours" in mod and "texture" in mod:
            gain = mod["ours"]["psnr"] - mod["texture"]["psnr"]
            out["goals"]["rerender"] = {"ours_minus_texture_db_modified_lighting": gain,
                                        "ours_beats_texture_by_3db": bool(gain >= RERENDER_GOAL_DB)}
    return out


def _by_view_count(seconds: list[dict]) -> list[dict]:
    """Merge seconds (and ours' atlas MSE, all texels) against the view count, averaged over the scenes that
    merged that many views."""
    rows = {}
    for s in seconds:
        for r in s["merge_by_view_count"]:
            rows.setdefault(r["views"], []).append(r)
    return [{"views": k, "scenes": len(v), "seconds": float(np.mean([r["seconds"] for r in v])),
             "seconds_per_view": float(np.mean([r["seconds_per_view"] for r in v])),
             "covered_fraction": float(np.mean([r["covered_fraction"] for r in v])),
             "atlas": pool([r["atlas"]["all"] for r in v])} for k, v in sorted(rows.items())]


def _f(v, fmt="{:.4f}") -> str:
    return "-" if v is None else fmt.format(v)


def scaled_diffuse_lines(report: dict) -> list[str]:
    """Markdown: the diffuse MSE (all pixels) as measured, after one least-squares factor per scene and after one
    per channel and scene (:meth:`ErrorSums.result`), pooled, and each scene's factor; [] for reports without
    them."""
    first = report["overall"]["view"]["all"]
    if not first or any("diffuse_scaled" not in e for e in first.values()):
        return []
    lines = ["## Diffuse MSE after rescaling (all pixels)", "",
             "The albedo's overall level and colour are what photos under one unknown lighting cannot tell from the "
             "light's strength and colour: the MSE after the one factor per scene (then one per channel) that fits "
             "the estimate to the truth best (least squares) separates that from the rest of the error.", "",
             "| level | method | D | D, one factor per scene | D, one per channel | factor per scene |",
             "| --- | --- | --- | --- | --- | --- |"]
    for level in ("view", "atlas"):
        for m, e in report["overall"][level]["all"].items():
            factors = ", ".join(_f(s[level]["all"][m].get("diffuse_scale"), "{:.3f}")
                                for s in report["by_scene"].values() if m in s[level]["all"])
            lines.append(f"| {level} | {LABELS.get(m, m)} | {_f(e['diffuse'])} | {_f(e.get('diffuse_scaled'))} | "
                         f"{_f(e.get('diffuse_balanced'))} | {factors} |")
    return lines + [""]


def markdown_report(report: dict) -> str:
    """The report's tables (MSE per level and subset, re-rendering, seconds, goals) as Markdown."""
    lines = [f"# Material estimation: {', '.join(report['scenes'])}", "",
             f"MSE of diffuse (D), specular (S), roughness (R), pooled over the pixels of all scenes; glossy: true "
             f"specular luminance > {report['thresholds']['glossy_specular']} and roughness < "
             f"{report['thresholds']['glossy_roughness']}. Weights: " +
             ", ".join(f"{k} {v['file']} (step {v['step']} of {v['total_steps']})"
                       for k, v in report["weights"].items()) + ".",
             ""]
    models = report.get("models", list(NETWORK_MODELS))
    left_out = [m for m in NETWORK_MODELS if m not in models]
    if left_out:
        lines[-2] += (f" {NOT_EVALUATED.capitalize()}: {', '.join(LABELS[m] for m in left_out)} "
                      "(evaluate_materials.models).")
    ref = report["reference"]
    for level, title in (("view", "per view"), ("atlas", "in the atlas (texels some view saw)")):
        for subset in SUBSETS:
            lines += [f"## MSE {title}, {subset} pixels", "", "| method | D | S | R | pixels |",
                      "| --- | --- | --- | --- | --- |"]
            for m, e in report["overall"][level][subset].items():
                lines.append(f"| {LABELS.get(m, m)} | {_f(e['diffuse'])} | {_f(e['specular'])} | {_f(e['roughness'])} "
                             f"| {e['pixels']} |")
            if subset == "all":
                for m in ("ours", "no_rp"):
                    lines.append(f"| {LABELS[m]}, the method on {ref['scene']} | {ref[m]['diffuse']} | "
                                 f"{ref[m]['specular']} | {ref[m]['roughness']} | |")
            lines.append("")
    lines += ["## MSE per scene (all pixels)", "", "| scene | level | method | D | S | R |",
              "| --- | --- | --- | --- | --- | --- |"]
    for scene, s in report["by_scene"].items():
        for level in ("view", "atlas"):
            for m, e in s[level]["all"].items():
                lines.append(f"| {scene} | {level} | {LABELS.get(m, m)} | {_f(e['diffuse'])} | {_f(e['specular'])} | "
                             f"{_f(e['roughness'])} |")
    lines.append("")
    lines += scaled_diffuse_lines(report)
    if "rerender" in report:
        shown = evaluated_methods(models, RERENDER_METHODS)
        lines += ["## Re-rendering (Mitsuba, the true mesh; sRGB after one exposure per lighting)", "",
                  "| lighting | views | " + " | ".join(f"{LABELS[m]} PSNR dB / DSSIM" for m in shown) + " |",
                  "| --- | --- | " + " | ".join("---" for _ in shown) + " |"]
        for lighting, by_kind in report["rerender"].items():
            for kind, by in by_kind.items():
                lines.append(f"| {lighting} | {kind} | " + " | ".join(
                    f"{by[m]['psnr']:.2f} / {by[m]['dssim']:.4f}" if m in by else "-" for m in shown) + " |")
        lines += [f"\nThe method: ours {ref['rerender_psnr']['ours']} dB, Texture {ref['rerender_psnr']['texture']} dB "
                  "(mean PSNR).", ""]
    s = report["seconds"]
    lines += ["## Seconds per view (ours)", "", "| statistics | prediction | merge | total | pixels per view |",
              "| --- | --- | --- | --- | --- |",
              f"| {s['per_view']['statistics']:.3f}{'' if s['statistics_measured'] else ' (not measured)'} | "
              f"{s['per_view']['prediction']:.3f} | {s['per_view']['merge']:.3f} | {s['per_view']['total']:.3f} | "
              f"{', '.join(str(p) for p in s['pixels_per_view'])} |", "",
              "Merge against the view count (ours):", "",
              "| views | merge s | s per view | covered texels | atlas D | S | R |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in s["merge_by_view_count"]:
        a = r["atlas"]
        lines.append(f"| {r['views']} | {r['seconds']:.1f} | {r['seconds_per_view']:.3f} | "
                     f"{r['covered_fraction']:.3f} | {_f(a['diffuse'])} | {_f(a['specular'])} | {_f(a['roughness'])} |")
    lines += ["", "## Goals", ""]
    for level, g in report["goals"].items():
        def said(v):
            if isinstance(v, str):
                return v
            if isinstance(v, dict):
                return ", ".join(f"{m} {'yes' if ok else 'no'}" for m, ok in v.items())
            return ("yes" if v else "no") if isinstance(v, bool) else _f(v, "{:.2f}")

        lines.append(f"- {level}: " + "; ".join(f"{k}: {said(v)}" for k, v in g.items()))
    return "\n".join(lines) + "\n"


def plot_report(report: dict, path: str | Path) -> None:
    """PNG: bars of the pooled MSE per map and method (per view and atlas, all and glossy pixels; the method's
    Veach Ajar numbers beside "all"), and the re-rendering PSNR per lighting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..core.files import atomic_path

    panels = [(level, subset) for level in ("view", "atlas") for subset in SUBSETS]
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(5 * (len(panels) + 1), 4))
    colours = dict(zip(METHODS + ("ref_ours", "ref_no_rp"), plt.cm.tab10.colors))
    for ax, (level, subset) in zip(axes, panels):
        by = dict(report["overall"][level][subset])
        if subset == "all":
            by.update({"ref_ours": report["reference"]["ours"], "ref_no_rp": report["reference"]["no_rp"]})
        width = 0.8 / max(len(by), 1)
        for j, (m, e) in enumerate(by.items()):
            label = {"ref_ours": "Ours (method, Veach Ajar)",
                     "ref_no_rp": "No RP (method, Veach Ajar)"}.get(m, LABELS.get(m, m))
            ax.bar(np.arange(3) + j * width, [e[k] or 0.0 for k in MAPS], width, label=label, color=colours[m],
                   hatch="//" if m.startswith("ref_") else None)
        ax.set_xticks(np.arange(3) + 0.4 - width / 2, ["diffuse", "specular", "roughness"])
        ax.set_yscale("log")
        ax.set_title(f"MSE {level}, {subset} pixels")
    handles, labels = axes[0].get_legend_handles_labels()
    ax = axes[-1]
    if "rerender" in report:
        lightings = list(report["rerender"])
        shown = evaluated_methods(report.get("models", NETWORK_MODELS), RERENDER_METHODS)
        for j, m in enumerate(shown):
            ax.bar(np.arange(len(lightings)) + j * 0.25,
                   [report["rerender"][lg].get("all", {}).get(m, {}).get("psnr", 0.0) for lg in lightings], 0.25,
                   label=LABELS[m], color=colours[m])
        ax.set_xticks(np.arange(len(lightings)) + 0.125 * (len(shown) - 1), lightings)
        ax.set_ylabel("PSNR (dB)")
    ax.set_title("re-rendering, all views")
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    fig.suptitle(f"material estimation on {', '.join(report['scenes'])}")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
