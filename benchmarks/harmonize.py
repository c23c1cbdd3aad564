"""Harmonization accuracy against time: the Gaussian size, the graph-cut grid (full or downscaled), lambda, the
variance exclusion and the brighter-than-texture candidates of the mask, on views of a synthetic scene after the
pipeline's harmonize stages inputs exist.

Per view, once: the G-buffer of the textured mesh (``mesh/textured.ply``), the rendered textures (the reference
of ``harmonize.passes`` 2, ``harmonize/normalized/texture.exr``, and of passes 1, ``mesh/texture.exr``), the
back-projected spread of ``harmonize/variance.ply``, the true radiance and materials resampled into the
metric camera (:func:`hybridscene.eval.harmonization_metrics.truth_in_view`) and the true highlights as
``evaluate_harmonization`` finds them (against the median over the true views). Then, per setting,
:func:`hybridscene.appearance.harmonize.harmonize_image` on every view (CPU seconds, one thread) and the errors of
:class:`~hybridscene.eval.harmonization_metrics.HarmonizationErrors` (one global scale per setting over the
views used). Writes ``results/<scene>/report/benchmark_harmonize.{json,md,png}``.

Usage: ``python benchmarks/harmonize.py [--scene toy] [--views 8] [--quick] [--groups bright_ratio ...]``.
"""

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO / "tests"))

from capture_sfm import write_table  # noqa: E402
from conftest import load_stage_module  # noqa: E402
from hybridscene.appearance.harmonize import HarmonizeParams, harmonize_image, interpolate_vertex_values  # noqa: E402
from hybridscene.core.cameras import load_cameras  # noqa: E402
from hybridscene.core.image_io import read_ground_truth, read_rgb, read_texture  # noqa: E402
from hybridscene.core.mesh_io import read_ply  # noqa: E402
from hybridscene.core.threads import set_threads  # noqa: E402
from hybridscene.eval.harmonization_metrics import EvaluateHarmonizeParams, HarmonizationErrors  # noqa: E402
from hybridscene.eval.image_metrics import render_textured  # noqa: E402


def prepare(scene_dir: Path, n_views: int):
    """Per view (evenly spread over the registered views): camera, raw image, rendered texture, valid, spread,
    truth."""
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    cams = load_cameras(scene_dir / "mvs/cameras.json")
    cams = [cams[i] for i in np.linspace(0, len(cams) - 1, min(n_views, len(cams))).round().astype(int)]
    true_cams = {c.name: c for c in load_cameras(scene_dir / "capture/gt/cameras.json")}
    mesh = read_ply(scene_dir / "mesh/textured.ply")
    var = read_ply(scene_dir / "harmonize/variance.ply")
    std = np.stack([var.vertex_data[k] for k in ("std_r", "std_g", "std_b")], axis=1)
    # The reference of harmonize.passes 2 (the bake of the globally normalized views) and of passes 1 (raw bake).
    tex2 = read_texture(scene_dir / "harmonize/normalized/texture.exr")
    tex1 = read_texture(scene_dir / "mesh/texture.exr")
    scene = mesh_scene(mesh, uv=True)
    true_mesh = read_ply(scene_dir / "capture/gt/mesh.ply")
    true_scene = mesh_scene(true_mesh, "gt")
    true_views: dict = {}

    def true_view(name):  # every true view, read once (the other views of the highlight statistics too)
        if name not in true_views:
            true_views[name] = read_ground_truth(scene_dir / "capture/gt" / f"{name}.exr", true_cams[name])
        return true_views[name]

    metric_params = EvaluateHarmonizeParams()
    evaluate = load_stage_module("evaluate_harmonization")
    views = []
    for cam in cams:
        g = render_gbuffer(scene, cam)
        refs = {}
        for passes, tex in ((2, tex2), (1, tex1)):
            rendered, covered = render_textured(None, cam, tex.channels(), gbuffer=g)
            refs[passes] = (rendered[..., :3], covered & (rendered[..., 3] >= 0.5) if tex.seen is not None
                            else covered)
        spread = interpolate_vertex_values(std, mesh.faces, g["triangle"], g["barycentric"]).max(axis=-1)
        # the truth and its highlights as evaluate_harmonization finds them
        truth = evaluate.view_truth(true_mesh, true_scene, true_cams, cam, true_view, metric_params)
        views.append((cam, read_rgb(scene_dir / "mvs/images" / f"{cam.name}.exr", cam), refs, spread, truth))
        print(f"prepared {cam.name}", flush=True)
    return views


def run_setting(views, params: HarmonizeParams, passes: int = 2) -> dict:
    errors = HarmonizationErrors(["raw", "ours"], EvaluateHarmonizeParams())
    seconds = []
    for cam, raw, refs, spread, truth in views:
        rendered, valid = refs[passes]
        t0 = time.process_time()
        out, mask, _ = harmonize_image(raw, rendered, valid, spread, params)
        seconds.append(time.process_time() - t0)
        errors.add(cam.name, truth, {"raw": raw, "ours": out}, mask)
    s = errors.summary()
    ours, raw = s["methods"]["ours"], s["methods"]["raw"]
    return {"diffuse_rmse": ours["diffuse"]["rmse"], "diffuse_log": ours["diffuse"]["median_abs_log_ratio"],
            "vd_rmse": ours["view_dependent"]["rmse"], "raw_diffuse_rmse": raw["diffuse"]["rmse"],
            "raw_diffuse_log": raw["diffuse"]["median_abs_log_ratio"], "raw_vd_rmse": raw["view_dependent"]["rmse"],
            "precision": s["mask"]["precision"], "recall": s["mask"]["recall"],
            "highlight_precision": s["mask_highlights"]["precision"],
            "highlight_recall": s["mask_highlights"]["recall"],
            "cpu_s_per_view": float(np.mean(seconds))}


def settings(quick: bool) -> list[tuple[str, str, HarmonizeParams, int]]:
    """(group, name, parameters, passes) of every setting; passes 1 harmonizes towards the raw bake."""
    base = HarmonizeParams()
    out = [("default", "default", base), ("passes", "passes 1 (raw bake)", base, 1),
           ("passes", "passes 1, global gain only", replace(base, mode="global", vd_mask=False), 1),
           ("passes", "passes 2, global gain only", replace(base, mode="global", vd_mask=False))]
    for s in ((0.03, 0.1) if quick else (0.01, 0.02, 0.06, 0.1)):
        out.append(("sigma_fraction", f"sigma {s}", replace(base, sigma_fraction=s)))
    for k in ((2,) if quick else (2, 4)):
        out.append(("cut_downscale", f"cut grid 1/{k}", replace(base, cut_downscale=k)))
    for lam in ((0.0, 8.0) if quick else (0.0, 0.5, 8.0)):
        out.append(("cut_lambda", f"lambda {lam}", replace(base, cut_lambda=lam)))
    for b in ((1.25,) if quick else (1.1, 1.25, 1.5)):
        out.append(("bright_ratio", f"bright ratio {b}", replace(base, bright_ratio=b)))
    out.append(("ablation", "no variance exclusion", replace(base, variance_threshold=1e9)))
    out.append(("ablation", "no trim", replace(base, trim_fraction=0.0)))
    out.append(("ablation", "no vd mask", replace(base, vd_mask=False)))
    return [o if len(o) == 4 else o + (2,) for o in out]


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for r in rows:
        ax[0].scatter(r["cpu_s_per_view"], r["diffuse_rmse"])
        ax[0].annotate(r["setting"], (r["cpu_s_per_view"], r["diffuse_rmse"]), fontsize=7)
        ax[1].scatter(r["recall"], r["precision"])
        ax[1].annotate(r["setting"], (r["recall"], r["precision"]), fontsize=7)
    ax[0].axhline(rows[0]["raw_diffuse_rmse"] / 5, ls="--", c="0.5", label="raw / 5 (goal)")
    ax[0].set_xlabel("CPU seconds per view")
    ax[0].set_ylabel("diffuse RMSE (one global scale)")
    ax[0].legend()
    ax[1].set_xlabel("mask recall")
    ax[1].set_ylabel("mask precision")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="toy")
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--groups", nargs="*", help="only the default and these groups of settings (e.g. bright_ratio)")
    args = ap.parse_args()
    set_threads(1)
    scene_dir = REPO / "results" / args.scene
    views = prepare(scene_dir, args.views)
    rows = []
    for group, name, params, passes in settings(args.quick):
        if args.groups and group not in {"default", *args.groups}:
            continue
        r = {"group": group, "setting": name, **run_setting(views, params, passes)}
        rows.append(r)
        print(json.dumps(r), flush=True)
    report = scene_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    (report / "benchmark_harmonize.json").write_text(json.dumps({"views": [v[0].name for v in views],
                                                                 "rows": rows}, indent=1))
    write_table(report / "benchmark_harmonize.md", rows,
                ["setting", "diffuse_rmse", "diffuse_log", "vd_rmse", "precision", "recall", "highlight_precision",
                 "highlight_recall", "cpu_s_per_view"],
                f"Harmonization settings ({args.scene}, {len(views)} views; raw diffuse RMSE "
                f"{rows[0]['raw_diffuse_rmse']:.4f}, median |log ratio| {rows[0]['raw_diffuse_log']:.4f}, "
                f"view-dependent RMSE {rows[0]['raw_vd_rmse']:.4f})")
    plot(rows, report / "benchmark_harmonize.png")


if __name__ == "__main__":
    main()
