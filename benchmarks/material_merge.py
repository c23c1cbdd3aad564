"""Material merge variants: how the per-texel combination of the per-view maps changes the atlas's error
(issue 11, part 3; the evaluation's "what the merge variants change").

On held-out dataset configurations: the shipped ``ours`` network predicts every view (the evaluation's inputs:
the dataset's statistics and photographs, ``predict_materials`` settings at scale 1.0 as ``evaluate_materials``
runs dataset views: their pixel scale is that of training), the views' samples are gathered once
over the true mesh's atlas with every view kept (``merge_materials`` visibility), then each variant combines
them: the stage's median of the ``max_samples`` largest-footprint views (cos / z^2), the median of more or fewer
views, the weighted median and mean (weights cos / z^2), and a lower quantile of the roughness samples (a
highlight shows in few views: is a low roughness estimate the evidence to keep?). Errors as ``evaluate_materials``
pools them: MSE on the texels some view saw against the true atlas, and per view on the pixels the truth, the
statistics and the mesh call surface with the atlas looked up through the view. Also the stage variant's atlas
error by the number of views that saw each texel, and by part of each scene (a room surface or an object: its
library material and class, its share of the seen texels and of the scene's squared error, the true and merged
means).

    .venv/bin/snakemake --cores 2 results/dataset/eval_00{0,1}/stats/view_000.exr   # the inputs
    .venv/bin/python benchmarks/material_merge.py [--dataset dataset] [--configs eval_000 eval_001] [--name N]

Writes ``results/<dataset>/report/<N>.{json,md,png}``, ``<N>_coverage.md`` and ``<N>_parts.md`` (``N``:
``benchmark_material_merge`` unless ``--name`` says otherwise, e.g. for training configurations); about 3 minutes
on 2 idle cores.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

import dataset_networks  # noqa: E402
from capture_sfm import write_table  # noqa: E402
from conftest import load_stage_module  # noqa: E402
from hybridscene.core.cameras import load_cameras  # noqa: E402
from hybridscene.core.image_io import read_ground_truth, read_statistics  # noqa: E402
from hybridscene.core.material_classes import MATERIAL_CLASSES  # noqa: E402
from hybridscene.core.mesh_io import read_ply  # noqa: E402
from hybridscene.data.scenes import resolve_description  # noqa: E402
from hybridscene.eval.material_metrics import ErrorSums, Maps, atlas_in_view  # noqa: E402
from hybridscene.geometry.material_merge import CHANNELS, MergeParams  # noqa: E402
from hybridscene.geometry.texturing import SampleBuffer, fill_unseen, gather_samples, rasterize_atlas  # noqa: E402

# (name, combination, views kept): "median" the stage's (every kept view once), "wmedian"/"wmean" weighted by
# cos / z^2, "r<q>" the median for D and S and the q-quantile of the roughness samples.
VARIANTS = [("median", 16), ("median", 0), ("median", 8), ("median", 4), ("median", 1), ("wmedian", 16),
            ("wmean", 16), ("r0.25", 16), ("r0", 16)]
COVERAGE_BINS = [(1, 1), (2, 3), (4, 7), (8, 15), (16, 1 << 30)]


def kept(buffer: SampleBuffer, k: int) -> SampleBuffer:
    """The ``k`` highest-weight samples per texel of ``buffer`` (0: all) as a new buffer."""
    if not k or k >= buffer.weight.shape[1]:
        return buffer
    order = np.argsort(-buffer.weight, axis=1)[:, :k]
    out = SampleBuffer(len(order), k, buffer.colour.shape[2])
    out.colour = np.take_along_axis(buffer.colour, order[..., None], axis=1)
    out.weight = np.take_along_axis(buffer.weight, order, axis=1)
    return out


def combine(buffer: SampleBuffer, how: str) -> np.ndarray:
    """(N, 7) per texel: diffuse RGB, specular RGB, roughness by the variant ``how``."""
    if how == "wmedian":
        return buffer.weighted_median()
    if how == "wmean":
        return buffer.weighted_mean()
    out = buffer.median()
    if how.startswith("r"):
        r = np.where(buffer.weight > 0, buffer.colour[..., 6].astype(np.float32), np.nan)
        seen = buffer.weight.max(axis=1) > 0
        out[seen, 6] = np.nanquantile(r[seen], float(how[1:]), axis=1)
    return out


def scene_samples(root: Path, config: str, nets, net_params, device, evaluate):
    """Per-view predictions, the gathered samples (every view kept), the true atlas values of the covered texels,
    the part of the scene each covered texel belongs to and what the per-view errors need."""
    from hybridscene.data.toy_scene import part_material, scene_parts
    from hybridscene.materials.inference import PredictParams, predict_view
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    capture = root / config / "capture"
    cams = load_cameras(capture / "gt" / "cameras.json")
    mesh = read_ply(capture / "gt" / "mesh.ply")
    description = resolve_description(str(root / "configs" / f"{config}.yaml"), None)
    truth_atlas, _ = evaluate.true_scene(description, mesh, "")
    pp = PredictParams()
    views, truths, masks, gbufs = {}, {}, {}, {}
    scene = mesh_scene(mesh, uv=True)
    for cam in cams:
        st = read_statistics(root / config / "stats" / f"{cam.name}.exr", cam, geometry=True)
        image = evaluate.load_image(capture / "images", cam)
        views[cam.name], _ = predict_view(nets, net_params, cam, image, st, device, scale=1.0,
                                          precision=pp.precision)
        gt = read_ground_truth(capture / "gt" / f"{cam.name}.exr", cam)
        g = render_gbuffer(scene, cam)
        gbufs[cam.name] = {"valid": g["valid"], "uv": g["uv"]}
        truths[cam.name] = Maps(gt.diffuse, gt.specular, gt.roughness)
        masks[cam.name] = gt.valid & st.valid & g["valid"]
    h, w = truth_atlas.diffuse.shape[:2]
    params = MergeParams(max_samples=len(cams))
    texels = rasterize_atlas(mesh, w, h, params.chunk_texels)
    samples = gather_samples(mesh, texels, cams, lambda n: (views[n].channels(), views[n].valid),
                             params.texture_params(), CHANNELS)
    true_values = np.concatenate([truth_atlas.diffuse, truth_atlas.specular, truth_atlas.roughness[..., None]],
                                 axis=-1).reshape(-1, CHANNELS)[samples.index]
    faces = texels.triangle.reshape(-1)[samples.index]
    parts = scene_parts(description)
    print(config, f"{len(cams)} views predicted and gathered", flush=True)
    return {"config": config, "samples": samples, "true": true_values, "cams": cams, "truths": truths,
            "masks": masks, "gbufs": gbufs, "part": mesh.face_data["bsdf_id"][faces],
            "material_class": mesh.face_data["material_class"][faces], "parts": parts,
            "libraries": [part_material(description, p).get("library", "") for p in parts]}


def as_maps(values: np.ndarray) -> Maps:
    return Maps(values[..., :3], values[..., 3:6], values[..., 6])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    dataset_networks.add_arguments(ap)
    ap.add_argument("--name", default="benchmark_material_merge", help="stem of the report files")
    args = ap.parse_args(argv)
    root, report, device, nets, net_params = dataset_networks.open_dataset(args)
    evaluate = load_stage_module("evaluate_materials")
    scenes = [scene_samples(root, c, nets, net_params, device, evaluate) for c in args.configs]

    rows, stage_values = [], []  # stage_values: per scene the stage variant's (VARIANTS[0]) texel values
    for how, k in VARIANTS:
        atlas_err, view_err = ErrorSums(), ErrorSums()
        for s in scenes:
            smp = s["samples"]
            seen = smp.views > 0
            values = combine(kept(smp.buffer, k), how)
            if (how, k) == VARIANTS[0]:
                stage_values.append(values)
            atlas_err.add(as_maps(values[seen]), as_maps(s["true"][seen]), np.ones(int(seen.sum()), bool))
            atlas = as_maps(fill_unseen(smp.to_atlas(values), smp.to_atlas(seen, False)))
            for cam in s["cams"]:
                view_err.add(atlas_in_view(atlas, s["gbufs"][cam.name]), s["truths"][cam.name], s["masks"][cam.name])
        a, v = atlas_err.result(), view_err.result()
        rows.append({"variant": how, "views_kept": k or "all", "atlas_D": a["diffuse"], "atlas_S": a["specular"],
                     "atlas_R": a["roughness"], "view_D": v["diffuse"], "view_S": v["specular"],
                     "view_R": v["roughness"]})
        print(rows[-1], flush=True)

    by_coverage = []
    for lo, hi in COVERAGE_BINS:
        e, n_seen, n = ErrorSums(), 0, 0
        for s, values in zip(scenes, stage_values):
            smp = s["samples"]
            seen = smp.views > 0
            sel = (smp.views >= lo) & (smp.views <= hi)
            e.add(as_maps(values[sel]), as_maps(s["true"][sel]), np.ones(int(sel.sum()), bool))
            n_seen, n = n_seen + int(seen.sum()), n + int(sel.sum())
        r = e.result()
        by_coverage.append({"views": f"{lo}-{hi}" if hi < 1 << 30 else f">={lo}", "share_of_seen": n / max(n_seen, 1),
                            "atlas_D": r["diffuse"], "atlas_S": r["specular"], "atlas_R": r["roughness"]})
    by_part = part_rows(scenes, stage_values)
    meta = {"dataset": args.dataset, "configs": args.configs, "weights": args.weights, "device": str(device),
            "views": [len(s["cams"]) for s in scenes]}
    (report / f"{args.name}.json").write_text(json.dumps(
        {"meta": meta, "rows": rows, "by_coverage": by_coverage, "by_part": by_part}, indent=1))
    md = report / f"{args.name}.md"
    write_table(md, rows, list(rows[0]), f"Merge variants on {', '.join(args.configs)} (ours, shipped weights): "
                "atlas MSE on the seen texels, per-view MSE of the atlas looked up through the views")
    write_table(report / f"{args.name}_coverage.md", by_coverage, list(by_coverage[0]),
                "The stage's merge (median of the 16 largest-footprint views): atlas MSE by views per texel")
    write_table(report / f"{args.name}_parts.md", by_part, list(by_part[0]),
                "The stage's merge by part of each scene: share of the scene's seen texels and of its atlas squared "
                "error (D: mean over RGB), true and merged means (D: mean over RGB), mean views per texel")
    plot(report / f"{args.name}.png", rows, by_coverage)


def part_rows(scenes: list[dict], stage_values: list[np.ndarray], min_share: float = 0.005) -> list[dict]:
    """Per scene and part (at least ``min_share`` of the scene's seen texels) of the stage variant's atlas: the
    part's share of the seen texels and of the squared error of D and R, the true and merged mean D and R."""
    out = []
    for s, values in zip(scenes, stage_values):
        seen = s["samples"].views > 0
        est, true, part = values[seen], s["true"][seen], s["part"][seen]
        err_d = ((est[:, :3] - true[:, :3]) ** 2).mean(axis=1)
        err_r = (est[:, 6] - true[:, 6]) ** 2
        total_d, total_r = max(float(err_d.sum()), 1e-30), max(float(err_r.sum()), 1e-30)  # a perfect scene: 0 shares
        for k in np.unique(part):
            q = part == k
            if q.mean() < min_share:
                continue
            out.append({"scene": s["config"], "part": s["parts"][k], "library": s["libraries"][k],
                        "class": MATERIAL_CLASSES[int(s["material_class"][seen][q][0])],
                        "share_of_seen": float(q.mean()), "share_of_D_error": float(err_d[q].sum() / total_d),
                        "share_of_R_error": float(err_r[q].sum() / total_r),
                        "true_D": float(true[q, :3].mean()), "merged_D": float(est[q, :3].mean()),
                        "true_R": float(true[q, 6].mean()), "merged_R": float(est[q, 6].mean()),
                        "views": float(s["samples"].views[seen][q].mean())})
    return out


def plot(path: Path, rows: list[dict], by_coverage: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    labels = [f"{r['variant']} {r['views_kept']}" for r in rows]
    x = np.arange(len(rows))
    for off, key in ((-0.2, "atlas_D"), (0.2, "atlas_R")):
        ax[0].bar(x + off, [r[key] for r in rows], 0.4, label=key.replace("_", " "))
    ax[0].set_xticks(x, labels, rotation=45, ha="right", fontsize=8)
    ax[0].set_ylabel("MSE")
    ax[0].legend()
    ax[0].set_title("merge variants")
    xc = np.arange(len(by_coverage))
    for off, key in ((-0.2, "atlas_D"), (0.2, "atlas_R")):
        ax[1].bar(xc + off, [r[key] for r in by_coverage], 0.4, label=key.replace("_", " "))
    ax[1].set_xticks(xc, [f"{r['views']}\n{100 * r['share_of_seen']:.0f}%" for r in by_coverage], fontsize=8)
    ax[1].set_xlabel("views that saw the texel (share of the seen texels)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
