"""The harmonization stages end to end on a tiny toy capture (6 views 128x96, true mesh with uv, true cameras):
rebake_texture (the raw texture), harmonize_view's global first pass and a rebake (harmonize.passes 2),
variance_mesh, harmonize_view, harmonize_baseline, vd_texture; the diffuse error against the true radiance (one
global scale) must fall well below raw's (measured: RMSE raw 0.0237, baseline 0.0150, ours 0.0112; median |log
ratio| 0.082, 0.082, 0.063; about 40 s on the shared 2 cores)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

WIDTH, HEIGHT, N_VIEWS, ATLAS = 128, 96, 6, 256
TINY = {"camera_rig": {"n_views": N_VIEWS, "heldout_every": 0, "width": WIDTH, "height": HEIGHT},
        "render": {"spp": 2}, "atlas": {"resolution": ATLAS, "padding_px": 2}}


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    """The tiny toy capture, its photos decoded to linear, and every harmonization stage run on it."""
    from conftest import REPO, load_stage_module
    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.colour import decode_8bit
    from hybridscene.core.image_io import read_photo, write_rgb
    from hybridscene.data.scenes import deep_merge, resolve_description

    root = tmp_path_factory.mktemp("toy_harmonize")
    desc = deep_merge(resolve_description(REPO / "resources/scenes/toy/scene.yaml", None), TINY)
    (root / "description.yaml").write_text(yaml.safe_dump(desc))
    build, render = load_stage_module("build_toy_scene"), load_stage_module("render_view")
    gt = {k: str(root / "gt" / f) for k, f in (("mesh", "mesh.ply"), ("atlas", "atlas.exr"),
                                                 ("cameras", "cameras.json"))}
    build.main(description=str(root / "description.yaml"), views=str(root / "views.json"), params=build.Params(),
               **gt)
    views = json.loads((root / "views.json").read_text())["train"]
    render.main(description=str(root / "description.yaml"), view=views, params=render.Params(), **gt,
                **{k: [str(root / d / f"{v}.{ext}") for v in views]
                   for k, d, ext in (("image", "images", "png"), ("gt", "gt", "exr"), ("meta", "meta", "json"))})
    for v in views:
        write_rgb(root / "raw" / f"{v}.exr", decode_8bit(read_photo(root / "images" / f"{v}.png")))
    cams, mesh = gt["cameras"], gt["mesh"]
    rebake = load_stage_module("rebake_texture")
    rebake.main(mesh, gt["atlas"], cams, str(root / "raw"), str(root / "textured.ply"), str(root / "texture.exr"),
                str(root / "texture.png"), rebake.Params())
    hv, hb = load_stage_module("harmonize_view"), load_stage_module("harmonize_baseline")

    def harmonize(v, out, texture, variance, params):
        hv.main(str(root / "raw" / f"{v}.exr"), str(root / "textured.ply"), str(root / texture), variance, cams,
                str(root / out / f"{v}.exr"), str(root / f"{out}_masks" / f"{v}.exr"),
                str(root / f"{out}_previews" / f"{v}.png"), str(root / f"{out}_info" / f"{v}.json"), v, params)

    # harmonize.passes 2, as the rules: global gains towards the raw bake, a rebake, the variance mesh from those.
    for v in views:
        harmonize(v, "normalized", "texture.exr", "", hv.Params(mode="global", vd_mask=False))
    rebake.main(str(root / "textured.ply"), str(root / "texture.exr"), cams, str(root / "normalized"),
                str(root / "textured2.ply"), str(root / "texture2.exr"), str(root / "texture2.png"), rebake.Params())
    variance = load_stage_module("variance_mesh")
    variance.main(str(root / "textured.ply"), cams, str(root / "normalized"), str(root / "variance.ply"),
                  variance.Params())
    for v in views:
        harmonize(v, "ours", "texture2.exr", str(root / "variance.ply"), hv.Params())
        hb.main(str(root / "raw" / f"{v}.exr"), str(root / "textured.ply"), str(root / "texture.exr"), cams,
                str(root / "baseline" / f"{v}.exr"), str(root / "bpreviews" / f"{v}.png"),
                str(root / "binfo" / f"{v}.json"), v, hb.Params())
    vd = load_stage_module("vd_texture")
    vd.main(str(root / "textured.ply"), str(root / "texture.exr"), cams, str(root / "ours"),
            str(root / "vd_texture.exr"), str(root / "vd_texture.png"), vd.Params())
    return root, load_cameras(cams)


@pytest.mark.requires_vectorized
def test_stages_write_their_outputs(staged):
    from hybridscene.core.image_io import exr_size, read_rgb, read_vd
    from hybridscene.core.mesh_io import read_ply

    root, cams = staged
    var = read_ply(root / "variance.ply")
    assert {"std_r", "std_g", "std_b", "mean_r", "count"} <= set(var.vertex_data)
    assert var.vertex_data["count"].max() >= 2
    for c in cams:
        out = read_rgb(root / "ours" / f"{c.name}.exr", c)
        assert np.all(np.isfinite(out)) and out.min() >= 0
        m = read_vd(root / "ours_masks" / f"{c.name}.exr", c)
        assert m.min() >= 0 and m.max() <= 1
        info = json.loads((root / "ours_info" / f"{c.name}.json").read_text())
        assert info["used_fraction"] > 0.3 and info["clamped_fraction"] < 0.01
    assert exr_size(root / "vd_texture.exr") == (ATLAS, ATLAS)
    vd = read_vd(root / "vd_texture.exr")
    assert 0 <= vd.min() and vd.max() <= 1


@pytest.mark.requires_vectorized
def test_vd_texture_is_higher_on_the_true_glossy_texels(staged):
    """The harmonized colours' spread across the views (vd_texture) against the true atlas of the same uv layout:
    higher where the surface is glossy (specular >= 0.04, roughness <= 0.5) than where it is diffuse."""
    from hybridscene.core.image_io import read_atlas, read_vd

    root, _ = staged
    truth = read_atlas(root / "gt" / "atlas.exr")
    vd = read_vd(root / "vd_texture.exr")
    glossy = (truth.specular.mean(-1) >= 0.04) & (truth.roughness <= 0.5)
    inside = vd > 0  # a spread: seen by 2 or more views (or filled from such a texel)
    assert (glossy & inside).sum() > 100 and (~glossy & inside).sum() > 100
    g, d = float(vd[glossy & inside].mean()), float(vd[~glossy & inside].mean())
    assert g > 1.3 * d, (g, d)  # measured 0.077 against 0.051


@pytest.mark.requires_vectorized
def test_diffuse_error_falls_below_raw(staged):
    from hybridscene.core.image_io import read_ground_truth, read_rgb
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.eval.harmonization_metrics import EvaluateHarmonizeParams, HarmonizationErrors, truth_in_view
    from hybridscene.render.scene import mesh_scene

    root, cams = staged
    scene = mesh_scene(read_ply(root / "gt/mesh.ply"), "gt")
    errors = HarmonizationErrors(["raw", "baseline", "ours"], EvaluateHarmonizeParams(stride=1))
    for c in cams:
        g = read_ground_truth(root / "gt" / f"{c.name}.exr", c)
        truth = truth_in_view(scene, c, c, g.radiance, g.depth, g.valid, g.specular, g.roughness, 0.01)
        assert truth["valid"].mean() > 0.9
        images = {m: read_rgb(root / m / f"{c.name}.exr", c) for m in ("raw", "baseline", "ours")}
        errors.add(c.name, truth, images)
    s = errors.summary()["methods"]
    d = {m: s[m]["diffuse"] for m in s}
    print({m: (round(v["rmse"], 4), round(v["median_abs_log_ratio"], 4)) for m, v in d.items()})
    assert d["ours"]["rmse"] < 0.5 * d["raw"]["rmse"]
    # The tiny views' render noise (2 spp, 128x96) dominates the log ratio of dark pixels: a smaller margin there.
    assert d["ours"]["median_abs_log_ratio"] < 0.85 * d["raw"]["median_abs_log_ratio"]
    assert d["baseline"]["rmse"] < d["raw"]["rmse"]


def test_true_highlights_and_mask_scores_against_them():
    """A pixel brighter than its surface point's cross-view median is a highlight; the mask is scored against
    the highlights beside the glossy-material pixels (counts of both)."""
    from hybridscene.eval.harmonization_metrics import EvaluateHarmonizeParams, HarmonizationErrors, true_highlights

    p = EvaluateHarmonizeParams(stride=1, highlight_ratio=1.25, highlight_min=0.02)
    median = np.full((4, 4, 3), 0.2, np.float32)
    radiance = median.copy()
    radiance[0, 0] = 0.6  # a highlight
    radiance[0, 1] = 0.24  # 1.2x: within the ratio
    radiance[1, 1] = 0.6  # bright but not on the surface
    valid = np.ones((4, 4), bool)
    valid[1, 1] = False
    hl = true_highlights(radiance, median, valid, p)
    assert hl.sum() == 1 and hl[0, 0]
    assert not true_highlights(np.full((2, 2, 3), 0.012, np.float32), np.full((2, 2, 3), 0.001, np.float32),
                               np.ones((2, 2), bool), p).any()  # 12x, but by less than highlight_min

    truth = {"radiance": radiance, "specular": np.zeros((4, 4, 3), np.float32), "roughness": np.ones((4, 4)),
             "valid": valid, "highlight": hl}
    truth["specular"][0, :2] = 0.5  # the glossy material: two pixels
    truth["roughness"][0, :2] = 0.1
    mask = np.zeros((4, 4), bool)
    mask[0, 0] = mask[3, 3] = True
    errors = HarmonizationErrors(["raw"], p)
    errors.add("v", truth, {"raw": radiance}, mask)
    s = errors.summary()
    assert (s["mask"]["tp"], s["mask"]["fp"], s["mask"]["fn"]) == (1, 1, 1)
    assert (s["mask_highlights"]["tp"], s["mask_highlights"]["fp"], s["mask_highlights"]["fn"]) == (1, 1, 0)
    assert s["mask_highlights"]["recall"] == 1.0 and s["mask_highlights"]["precision"] == 0.5


@pytest.mark.requires_vectorized
def test_evaluation_stage_reports_both_mask_scores(staged, tmp_path):
    """evaluate_harmonization on the tiny capture: the report has the errors of each method, the mask against
    the material pixels and against the true highlights (counts consistent), and the held-out PSNRs."""
    from conftest import load_stage_module

    root, cams = staged
    ev = load_stage_module("evaluate_harmonization")
    for name, psnr in (("raw.json", 20.0), ("rebaked.json", 21.0)):
        (tmp_path / name).write_text(json.dumps({"mean": {"psnr": psnr, "psnr_true": psnr + 3, "psnr_gain": psnr + 2,
                                                          "psnr_scene": psnr + 0.5, "psnr_oracle": 30.0,
                                                          "psnr_diffuse": psnr + 4, "psnr_gain_diffuse": psnr + 9,
                                                          "psnr_oracle_diffuse": 31.0, "glossy_fraction": 0.15}}))
    out = tmp_path / "report"
    ev.main(str(root / "gt/cameras.json"), str(root / "gt/cameras.json"), str(root / "gt/mesh.ply"),
            str(root / "textured.ply"), str(tmp_path / "raw.json"), str(tmp_path / "rebaked.json"), str(root / "raw"),
            str(root / "baseline"), str(root / "ours"), str(root / "ours_masks"), str(root / "ours_info"),
            str(root / "gt"), str(out / "harmonize.json"), str(out / "harmonize.md"), str(out / "harmonize.png"),
            "ours", ev.Params())
    rep = json.loads((out / "harmonize.json").read_text())
    assert set(rep["methods"]) == {"raw", "baseline", "ours"}
    hl = rep["mask_highlights"]
    assert rep["highlight_pixels"] == hl["tp"] + hl["fn"] and 0 <= hl["precision"] <= 1 and 0 <= hl["recall"] <= 1
    assert rep["heldout_psnr_true"] == {"raw": 23.0, "ours": 24.0}
    md = (out / "harmonize.md").read_text()
    assert "held-out PSNR against the truth" in md and "raw 22.00, ours 23.00 dB" in md and "scores 30.00 dB" in md
    assert "one RGB gain for the whole scene" in md and "raw 20.50, ours 21.50 dB" in md
    assert "the other 15.0% are glossy" in md and "ours 25.00 (30.00 after" in md and "true radiance 31.00 dB" in md
