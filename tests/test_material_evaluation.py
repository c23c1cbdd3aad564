"""Evaluation of the material estimation (issue 11, part 4): metrics, baselines, the stage on a tiny dataset."""

from dataclasses import replace

import numpy as np
import pytest

from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import MaterialAtlas, MaterialView
from hybridscene.eval.image_metrics import dssim
from hybridscene.eval.material_metrics import (EvaluateMaterialsParams, ErrorSums, Maps, MaterialErrors, MeanMaps,
                                               benchmark_seconds, check_finite, constant_maps, covered_texels,
                                               evenly_spaced, glossy_mask, goals, log_view_seconds, pool)

P = EvaluateMaterialsParams()


def _maps(d, s, r):
    return Maps(np.asarray(d, np.float32), np.asarray(s, np.float32), np.asarray(r, np.float32))


def _hand_case():
    """2x2 truth and estimate; the mask leaves out pixel (1, 1), where the estimate is far off."""
    truth = _maps(np.full((2, 2, 3), 0.5), np.full((2, 2, 3), 0.04), [[0.2, 0.8], [0.3, 0.1]])
    d = np.full((2, 2, 3), 0.5)
    d[0, 0] = [0.6, 0.5, 0.5]
    d[1, 0] = 0.2
    d[1, 1] = 1.0
    est = _maps(d, np.zeros((2, 2, 3)), np.full((2, 2), 0.5))
    return truth, est, np.array([[True, True], [True, False]])


def test_errors_against_hand_computed_values():
    truth, est, mask = _hand_case()
    e = ErrorSums()
    e.add(est, truth, mask)
    r = e.result()
    assert r["pixels"] == 3
    assert r["diffuse"] == pytest.approx((0.01 / 3 + 0.0 + 0.09) / 3)  # per pixel, the mean over the 3 channels
    assert r["specular"] == pytest.approx(0.04 ** 2)
    assert r["roughness"] == pytest.approx((0.3 ** 2 + 0.3 ** 2 + 0.2 ** 2) / 3)
    # Glossy: specular luminance 0.04 > 0.02 and roughness < 0.5: pixels (0, 0) and (1, 0) of the mask.
    assert glossy_mask(truth, P).tolist() == [[True, False], [True, True]]
    errors = MaterialErrors(P)
    one = errors.add({"m": est}, truth, mask)
    assert one["m"] == r
    g = errors.result()["glossy"]["m"]
    assert g["pixels"] == 2 and g["diffuse"] == pytest.approx((0.01 / 3 + 0.09) / 2)
    assert g["roughness"] == pytest.approx((0.3 ** 2 + 0.2 ** 2) / 2)
    # A second view pools over all pixels (each pixel counts once, not each view).
    errors.add({"m": truth}, truth, np.ones((2, 2), bool))
    assert errors.result()["all"]["m"]["diffuse"] == pytest.approx(r["diffuse"] * 3 / 7)
    assert pool([{"diffuse": 0.1, "specular": 0.0, "roughness": 0.0, "pixels": 1},
                 {"diffuse": 0.4, "specular": 0.0, "roughness": 0.0, "pixels": 3}])["diffuse"] == pytest.approx(0.325)
    empty = ErrorSums()
    empty.add(est, truth, np.zeros((2, 2), bool))
    assert empty.result() == {"diffuse": None, "specular": None, "roughness": None, "pixels": 0,
                              "diffuse_scaled": None, "diffuse_balanced": None, "diffuse_scale": None,
                              "diffuse_gains": None}
    with pytest.raises(ValueError, match="shape"):
        ErrorSums().add(est, _maps(np.zeros((3, 2, 3)), np.zeros((3, 2, 3)), np.zeros((3, 2))), mask)


def test_rescaled_diffuse_error_takes_out_one_factor_per_scene():
    rng = np.random.default_rng(3)
    truth_a = _maps(rng.uniform(0.1, 0.9, (4, 5, 3)), np.zeros((4, 5, 3)), np.zeros((4, 5)))
    truth_b = _maps(rng.uniform(0.1, 0.9, (3, 5, 3)), np.zeros((3, 5, 3)), np.zeros((3, 5)))
    mask_a, mask_b = np.ones((4, 5), bool), rng.uniform(size=(3, 5)) < 0.7
    # Scene a: twice too bright; scene b: too dark, and too blue.
    est_a = _maps(2.0 * truth_a.diffuse, truth_a.specular, truth_a.roughness)
    est_b = _maps(truth_b.diffuse * [0.5, 0.5, 0.8], truth_b.specular, truth_b.roughness)
    ra, rb = ErrorSums(), ErrorSums()
    ra.add(est_a, truth_a, mask_a)
    rb.add(est_b, truth_b, mask_b)
    a, b = ra.result(), rb.result()
    assert a["diffuse"] == pytest.approx(np.mean(truth_a.diffuse ** 2))
    assert a["diffuse_scale"] == pytest.approx(0.5) and a["diffuse_scaled"] == pytest.approx(0.0, abs=1e-12)
    assert a["diffuse_gains"] == pytest.approx([0.5] * 3)
    assert b["diffuse_gains"] == pytest.approx([2.0, 2.0, 1.25])
    assert b["diffuse_balanced"] == pytest.approx(0.0, abs=1e-12)
    # One factor for b: the least-squares one, checked against a direct search.
    d, t = est_b.diffuse[mask_b], truth_b.diffuse[mask_b]
    grid = np.linspace(1.0, 2.5, 30001)
    best = min(np.mean((g * d - t) ** 2) for g in grid)
    assert b["diffuse_scaled"] == pytest.approx(best, rel=1e-6)
    assert 0 < b["diffuse_scaled"] < b["diffuse"]
    # Pooled over the scenes: each keeps its own factor.
    pooled = pool([a, b])
    assert pooled["diffuse_scaled"] == pytest.approx(b["diffuse_scaled"] * b["pixels"] / (a["pixels"] + b["pixels"]))
    assert pooled["diffuse_balanced"] == pytest.approx(0.0, abs=1e-12)
    # Views of one scene share the factor: added view by view, as the stage does, they give the same result.
    split = ErrorSums()
    for rows in (slice(0, 2), slice(2, 4)):
        part = ErrorSums()
        part.add(_maps(est_a.diffuse[rows], est_a.specular[rows], est_a.roughness[rows]),
                 _maps(truth_a.diffuse[rows], truth_a.specular[rows], truth_a.roughness[rows]), mask_a[rows])
        split.merge(part)
    whole = split.result()
    assert whole.pop("diffuse_gains") == pytest.approx(a["diffuse_gains"])
    assert whole == pytest.approx({k: v for k, v in a.items() if k != "diffuse_gains"})
    # An all-zero estimate: factor 0, the error is the truth's energy.
    zero = ErrorSums()
    zero.add(_maps(np.zeros((4, 5, 3)), truth_a.specular, truth_a.roughness), truth_a, mask_a)
    z = zero.result()
    assert z["diffuse_scale"] == 0.0 and z["diffuse_scaled"] == pytest.approx(z["diffuse"])


def test_constant_baseline_is_the_pixel_mean():
    a = _maps(np.full((2, 2, 3), 0.2), np.full((2, 2, 3), 0.02), np.full((2, 2), 0.4))
    b = _maps(np.full((1, 2, 3), 0.8), np.full((1, 2, 3), 0.08), np.full((1, 2), 1.0))
    acc = MeanMaps()
    acc.add(a, np.array([[True, True], [True, False]]))
    acc.add(b, np.ones((1, 2), bool))
    m = acc.result()
    assert m["pixels"] == 5 and m["views"] == 2
    assert m["diffuse"] == pytest.approx([(3 * 0.2 + 2 * 0.8) / 5] * 3)
    assert m["roughness"] == pytest.approx((3 * 0.4 + 2 * 1.0) / 5)
    c = constant_maps(m, (3, 4))
    assert c.diffuse.shape == (3, 4, 3) and c.roughness.shape == (3, 4)
    assert np.allclose(c.specular, m["specular"])
    with pytest.raises(ValueError, match="no valid pixel"):
        MeanMaps().result()


def test_nan_in_an_estimate_is_a_clear_error():
    truth, est, mask = _hand_case()
    bad = replace(est, roughness=est.roughness.copy())
    bad.roughness[1, 1] = np.nan  # outside the mask too: the estimate itself is broken
    with pytest.raises(ValueError, match="view v1 ours: roughness has 1 NaN"):
        MaterialErrors(P).add({"ours": bad}, truth, mask, "view v1")
    with pytest.raises(ValueError, match="x: diffuse has 12 NaN or Inf"):
        check_finite(replace(est, diffuse=np.full((2, 2, 3), np.inf)), "x")


def test_unseen_texels_are_excluded():
    """Texels no view saw (coverage 0, values filled from neighbours) do not count, whatever they hold."""
    truth = MaterialAtlas(np.full((4, 4, 3), 0.5, np.float32), np.full((4, 4, 3), 0.04, np.float32),
                          np.full((4, 4), 0.3, np.float32))
    coverage = np.zeros((4, 4), np.int32)
    coverage[:2] = 3
    est = MaterialAtlas(np.full((4, 4, 3), 0.6, np.float32), truth.specular.copy(), truth.roughness.copy(), coverage)
    garbage = replace(est, diffuse=est.diffuse.copy())
    garbage.diffuse[2:] = 1.0
    other = replace(est, coverage=np.where(np.arange(4)[None] == 0, 0, coverage))  # one more texel unseen per row
    covered = covered_texels([est, other])
    assert covered.sum() == 6
    for atlas in (est, garbage):
        r = MaterialErrors(P).add({"ours": atlas}, truth, covered)["ours"]
        assert r["pixels"] == 6 and r["diffuse"] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="coverage"):
        covered_texels([truth])


def test_goals_dssim_and_helpers(tmp_path):
    ok = {"diffuse": 0.01, "specular": 0.008, "roughness": 0.02, "pixels": 10}
    bad = {"diffuse": 0.02, "specular": 0.001, "roughness": 0.03, "pixels": 10}
    g = goals({"atlas": {"all": {"ours": ok, "no_rp": bad}}})
    assert g["atlas"]["ours_at_most_half_of_method"] == {"diffuse": True, "specular": True, "roughness": True}
    assert g["atlas"]["ours_below_no_rp"] == {"diffuse": True, "specular": False, "roughness": True}
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 1, (32, 40, 3))
    assert dssim(img, img) == pytest.approx(0.0, abs=1e-9)
    a, b = dssim(np.clip(img + 0.05 * rng.normal(size=img.shape), 0, 1), img), dssim(np.zeros_like(img), img)
    assert 0 < a < b <= 0.5 + 1e-6
    assert evenly_spaced(list("abcdefghij"), 3) == ["a", "d", "g"] and evenly_spaced(list("ab"), 5) == ["a", "b"]
    (tmp_path / "b.tsv").write_text("s\th:m:s\tmax_rss\n43.59\t0:00:43\t617.08\n")
    (tmp_path / "x.log").write_text("2026 __main__ INFO: view_037: 34 candidate views, 61440 pixels, 0 seen by no "
                                    "other view, mean 9.09 views, 0.29 s\n2026 __main__ INFO: 40 views in 39.2 s\n")
    assert benchmark_seconds(tmp_path / "b.tsv") == [43.59] and benchmark_seconds(tmp_path) == [43.59]
    assert log_view_seconds(tmp_path / "x.log") == [0.29] and benchmark_seconds(tmp_path / "none.tsv") == []


def _true_atlas(root, config="eval_000"):
    from hybridscene.data.dataset import configuration_info
    from hybridscene.data.scenes import resolve_description
    from hybridscene.data.toy_scene import build_toy_scene

    desc = resolve_description(root / "configs" / f"{config}.yaml", None)
    return build_toy_scene(desc, int(configuration_info(desc)["seed"]))


@pytest.mark.requires_vectorized
def test_true_maps_give_zero_per_view_and_nearly_zero_through_the_merge(tiny_dataset):
    """The true per-view maps as the estimate: MSE 0 per view; merged onto the true mesh, the atlas of the
    true maps against the true atlas on the covered texels within the resampling of 64x40 views onto a 256^2
    atlas (measured: diffuse 3.6e-4, specular 5.7e-6, roughness 5.0e-3: thin tile joints of another roughness,
    a few pixels wide in the atlas, blurred by the views' pixels); the true atlas looked up through the views' G-buffers
    against the views' truth (Mitsuba's bilinear lookup against its NumPy twin) below 1e-6."""
    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.image_io import read_ground_truth
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.eval.material_metrics import atlas_in_view
    from hybridscene.geometry.material_merge import MergeParams, merge_material_views
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    d = tiny_dataset / "eval_000"
    cams = load_cameras(d / "capture/gt/cameras.json")
    mesh = read_ply(d / "capture/gt/mesh.ply")
    built = _true_atlas(tiny_dataset)
    assert np.array_equal(built.mesh.faces, mesh.faces) and np.allclose(built.mesh.uv, mesh.uv)
    truth = MaterialAtlas(built.atlas["diffuse"], built.atlas["specular"], built.atlas["roughness"])
    gts = {c.name: read_ground_truth(d / f"capture/gt/{c.name}.exr", c) for c in cams}
    views = {n: MaterialView(g.diffuse, g.specular, g.roughness, g.valid) for n, g in gts.items()}
    per_view, lookup = MaterialErrors(P), MaterialErrors(P)
    scene = mesh_scene(mesh, uv=True)
    for c in cams:
        per_view.add({"truth": views[c.name]}, gts[c.name], gts[c.name].valid)
        g = render_gbuffer(scene, c)
        lookup.add({"atlas": atlas_in_view(truth, g)}, gts[c.name], gts[c.name].valid & g["valid"])
    r = per_view.result()["all"]["truth"]
    assert r["pixels"] > 0.5 * len(cams) * 64 * 40 and (r["diffuse"], r["specular"], r["roughness"]) == (0, 0, 0)
    r = lookup.result()["all"]["atlas"]
    assert r["pixels"] > 0.9 * per_view.result()["all"]["truth"]["pixels"]
    assert max(r["diffuse"], r["specular"], r["roughness"]) < 1e-6
    merged = merge_material_views(mesh, cams, views.__getitem__, (256, 256), MergeParams(), path="mesh")
    covered = covered_texels([merged.atlas])
    assert 0 < covered.sum() < merged.covered.sum()  # 3 views see part of the room
    r = MaterialErrors(P).add({"merged": merged.atlas}, truth, covered)["merged"]
    assert r["diffuse"] < 1e-3 and r["specular"] < 2e-5 and r["roughness"] < 1e-2


@pytest.fixture(scope="module")
def tiny_weights(tiny_dataset, tmp_path_factory):
    """Weights of both models after 3 steps on dataset_tiny (their maps mean nothing; the stage runs)."""
    torch = pytest.importorskip("torch")
    from hybridscene.materials.losses import LossParams
    from hybridscene.materials.networks import NetworkParams
    from hybridscene.materials.training import TrainParams, dataset_views, train

    out = tmp_path_factory.mktemp("weights")
    tr, va = dataset_views(tiny_dataset / "train_000"), dataset_views(tiny_dataset / "eval_000")
    p = TrainParams(batch=2, crop=32, diffuse_steps=1, specular_steps=1, diffuse_refine_steps=0, joint_steps=1,
                    validate_every=3, checkpoint_every=3, log_every=1, validation_views=1, compile_loss=False,
                    cache_mb=20)
    for model, inputs in (("ours", "stats"), ("no_rp", "image")):
        net = NetworkParams(width=8, levels=3, dropout=0.0, bilateral=False, inputs=inputs)
        train(tr, va, out / model, p, net, LossParams(), device=torch.device("cpu"), name=model)
    return {m: out / m / "weights.pt" for m in ("ours", "no_rp")}


@pytest.mark.requires_vectorized
def test_stage_on_a_held_out_tiny_configuration(tiny_dataset, tiny_weights, tmp_path, load_stage, restore_threads):
    """evaluate_materials on eval_000 of dataset_tiny (3 views), then report_materials: every method and level,
    the all-diffuse Texture baseline's specular error is the mean squared true specular, the constant's is the
    squared distance to the training mean, the re-renderings give finite scores, the report's tables and plot."""
    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.files import read_json
    from hybridscene.core.image_io import read_ground_truth, read_statistics
    from hybridscene.core.params import NoParams

    d = tiny_dataset / "eval_000"
    load_stage("material_means").main(dataset=str(tiny_dataset), configurations="train_000",
                                      means=str(tmp_path / "means.json"), params=NoParams())
    means = read_json(tmp_path / "means.json")
    assert means["views"] == 3 and 0 < means["roughness"] < 1
    stage = load_stage("evaluate_materials")
    out = tmp_path / "out"
    files = dict(report=str(out / "eval_000.json"), preview_atlas=str(out / "atlas.png"),
                 preview_views=str(out / "views.png"), preview_rerender=str(out / "rerender.png"))
    params = EvaluateMaterialsParams(view_counts=[1], rerender_views=1, novel_views=1, rerender_spp=2,
                                     preview_texels=32)
    stage.main(description=str(tiny_dataset / "configs/eval_000.yaml"), mesh=str(d / "capture/gt/mesh.ply"),
               cameras=str(d / "capture/gt/cameras.json"), true_cameras=str(d / "capture/gt/cameras.json"),
               truth=str(d / "capture/gt"), images=str(d / "capture/images"), stats=str(d / "stats"),
               weights_ours=str(tiny_weights["ours"]), weights_no_rp=str(tiny_weights["no_rp"]),
               means=str(tmp_path / "means.json"), params=params, name="eval_000", predict={"scale": 1.0},
               stats_benchmark=str(tmp_path / "missing.tsv"), **files)
    rep = read_json(out / "eval_000.json")
    assert rep["per_view_truth"] == ["capture ground truth"] and "rebuilt" in rep["true_atlas"]
    assert set(rep["view"]["all"]) == {"ours", "no_rp", "ours_im", "no_rp_im", "texture", "constant"}
    assert set(rep["atlas"]["all"]) == {"ours", "no_rp", "texture", "constant"}
    for level in ("view", "atlas"):
        for subset in ("all", "glossy"):
            for e in rep[level][subset].values():
                assert e["pixels"] > 0 and all(np.isfinite(e[k]) for k in ("diffuse", "specular", "roughness"))
    # The baselines' errors by hand, on the pixels the stage used (truth, statistics and G-buffer all valid:
    # with the true geometry the statistics' and the truth's valid pixels agree).
    sse_s, sse_c, n = 0.0, 0.0, 0
    for c in load_cameras(d / "capture/gt/cameras.json"):
        gt = read_ground_truth(d / f"capture/gt/{c.name}.exr", c)
        m = gt.valid & read_statistics(d / f"stats/{c.name}.exr", c, geometry=True).valid
        sse_s += float(np.sum(gt.specular[m].astype(np.float64) ** 2)) / 3
        sse_c += float(np.sum((gt.roughness[m].astype(np.float64) - means["roughness"]) ** 2))
        n += int(m.sum())
    view = rep["view"]["all"]
    assert abs(view["texture"]["pixels"] - n) <= 0.01 * n
    assert view["texture"]["specular"] == pytest.approx(sse_s / n, rel=0.02)
    assert view["constant"]["roughness"] == pytest.approx(sse_c / n, rel=0.02)
    assert rep["seconds"]["statistics"]["per_view_benchmark"] is None and rep["seconds"]["network_scale"] == 1.0
    assert [r["views"] for r in rep["seconds"]["merge_by_view_count"]] == [1, 3]
    rr = rep["rerender"]
    assert set(rr) >= {"capture", "modified"} and rr["modified"]["views"] == {"input": ["view_000"],
                                                                            "novel": ["novel_000"]}
    for lighting in ("capture", "modified"):
        for m in ("ours", "no_rp", "texture"):
            s = rr[lighting]["scores"]["all"][m]
            assert 0 < s["psnr"] < 100 and 0 < s["dssim"] < 0.5
    for f in files.values():
        assert (out / f.split("/")[-1]).stat().st_size > 100
    report = load_stage("report_materials")
    report.main(scenes=[str(out / "eval_000.json")], report=str(tmp_path / "materials.json"),
                table=str(tmp_path / "materials.md"), plot=str(tmp_path / "materials.png"), params=NoParams())
    summary = read_json(tmp_path / "materials.json")
    # One scene: the pooled errors are its own (the factors stay per scene, in by_scene).
    pooled, own = summary["overall"]["atlas"]["all"]["ours"], rep["atlas"]["all"]["ours"]
    assert pooled == {k: own[k] for k in pooled} and set(pooled) >= {"diffuse", "diffuse_scaled", "pixels"}
    assert own["diffuse_scaled"] <= own["diffuse"] and own["diffuse_balanced"] <= own["diffuse_scaled"]
    assert summary["by_scene"]["eval_000"]["atlas"]["all"]["ours"]["diffuse_scale"] == own["diffuse_scale"]
    assert "ours_minus_texture_db_modified_lighting" in summary["goals"]["rerender"]
    table = (tmp_path / "materials.md").read_text()
    assert "| Ours Im. |" in table and "Veach Ajar" in table and "Re-rendering" in table
    assert "Diffuse MSE after rescaling" in table
    assert (tmp_path / "materials.png").stat().st_size > 10000


@pytest.mark.requires_vectorized
def test_a_mesh_that_the_description_does_not_build_is_refused(tiny_dataset, load_stage):
    """The true atlas is rebuilt from the description only when the rebuilt mesh is the true mesh."""
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.data.scenes import resolve_description

    stage = load_stage("evaluate_materials")
    desc = resolve_description(tiny_dataset / "configs/eval_000.yaml", None)
    mesh = read_ply(tiny_dataset / "eval_000/capture/gt/mesh.ply")
    atlas, how = stage.true_scene(desc, mesh, "")
    assert atlas.diffuse.shape == (256, 256, 3) and "rebuilt" in how
    moved = replace(mesh, vertices=mesh.vertices + np.float32(0.01))
    with pytest.raises(PipelineError, match="differs from the true mesh"):
        stage.true_scene(desc, moved, "")


@pytest.mark.requires_vectorized
def test_per_view_truth_of_an_estimated_camera_comes_from_the_true_atlas(tiny_dataset, load_stage):
    """With the capture's camera the truth is the capture's ground truth; with another camera (SfM: the toy
    pipeline's undistorted views are one pixel smaller, their principal point half a pixel off) the true atlas
    through that camera, which for the capture's own camera agrees with the ground truth."""
    from hybridscene.core.cameras import Camera, load_cameras
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    stage = load_stage("evaluate_materials")
    d = tiny_dataset / "eval_000"
    cam = load_cameras(d / "capture/gt/cameras.json")[0]
    built = _true_atlas(tiny_dataset)
    atlas = MaterialAtlas(built.atlas["diffuse"], built.atlas["specular"], built.atlas["roughness"])
    scene = mesh_scene(built.mesh, uv=True)
    gt, valid, source = stage.view_truth(cam, cam, d / "capture/gt", atlas, render_gbuffer(scene, cam))
    assert source == "capture ground truth"
    K = cam.K.copy()
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    sfm = Camera(cam.name, cam.width - 1, cam.height - 1, K, cam.R, cam.t)
    est, est_valid, source = stage.view_truth(sfm, cam, d / "capture/gt", atlas, render_gbuffer(scene, sfm))
    assert source == "true atlas through the view's camera" and est.diffuse.shape == (39, 63, 3)
    both = valid[:-1, :-1] & est_valid
    assert both.mean() > 0.5
    assert np.abs(est.diffuse[both] - gt.diffuse[:-1, :-1][both]).mean() < 0.05  # the same surface, half a pixel off


def test_models_setting_and_goals_without_no_rp():
    """evaluate_materials.models: distinct networks, ours among them; the methods of a subset; a goal that compares
    with No RP says "not evaluated" without it (never a pass or a fail)."""
    from hybridscene.core.params import from_mapping
    from hybridscene.eval.material_metrics import METHODS, NETWORK_MODELS, NOT_EVALUATED, evaluated_methods
    from hybridscene.materials.inference import MODELS

    assert NETWORK_MODELS == MODELS and P.models == ["ours", "no_rp"]
    assert from_mapping(EvaluateMaterialsParams, {"models": ["ours"]}, "evaluate_materials").models == ["ours"]
    for bad in (["no_rp"], ["ours", "ours"], ["ours", "nope"], []):
        with pytest.raises(PipelineError, match="evaluate_materials.models"):
            from_mapping(EvaluateMaterialsParams, {"models": bad}, "evaluate_materials")
    assert evaluated_methods(["ours", "no_rp"]) == list(METHODS)
    assert evaluated_methods(["ours"]) == ["ours", "ours_im", "texture", "constant"]
    ok = {"diffuse": 0.01, "specular": 0.008, "roughness": 0.02, "pixels": 10}
    g = goals({"atlas": {"all": {"ours": ok, "texture": ok}}})
    assert g["atlas"]["ours_below_no_rp"] == NOT_EVALUATED
    assert g["atlas"]["ours_at_most_half_of_method"] == {"diffuse": True, "specular": True, "roughness": True}


@pytest.mark.requires_vectorized
def test_stage_with_ours_only(tiny_dataset, tiny_weights, tmp_path, load_stage, restore_threads):
    """evaluate_materials.models [ours] (no No RP weights): no No RP anywhere in the scene report (errors, weights,
    re-renderings), previews of ours alone (the atlas preview one row shorter), and in report_materials the goal
    against No RP "not evaluated", the tables without No RP's rows and columns."""
    from hybridscene.core.files import read_json
    from hybridscene.core.image_io import read_photo
    from hybridscene.core.params import NoParams

    d = tiny_dataset / "eval_000"
    load_stage("material_means").main(dataset=str(tiny_dataset), configurations="train_000",
                                      means=str(tmp_path / "means.json"), params=NoParams())
    out = tmp_path / "out"
    files = dict(report=str(out / "eval_000.json"), preview_atlas=str(out / "atlas.png"),
                 preview_views=str(out / "views.png"), preview_rerender=str(out / "rerender.png"))
    params = EvaluateMaterialsParams(models=["ours"], view_counts=[1], rerender_views=1, novel_views=1,
                                     rerender_spp=2, preview_texels=32)
    load_stage("evaluate_materials").main(
        description=str(tiny_dataset / "configs/eval_000.yaml"), mesh=str(d / "capture/gt/mesh.ply"),
        cameras=str(d / "capture/gt/cameras.json"), true_cameras=str(d / "capture/gt/cameras.json"),
        truth=str(d / "capture/gt"), images=str(d / "capture/images"), stats=str(d / "stats"),
        weights_ours=str(tiny_weights["ours"]), means=str(tmp_path / "means.json"), params=params, name="eval_000",
        predict={"scale": 1.0}, **files)
    rep = read_json(out / "eval_000.json")
    assert rep["models"] == ["ours"] and set(rep["weights"]) == {"ours"}
    for subset in ("all", "glossy"):
        assert set(rep["view"][subset]) == {"ours", "ours_im", "texture", "constant"}
        assert set(rep["atlas"][subset]) == {"ours", "texture", "constant"}
    assert all(set(v) == {"ours", "ours_im", "texture", "constant"} for v in rep["per_view"].values())
    assert set(rep["seconds"]["prediction"]["per_view"]) == {"ours"} and set(rep["seconds"]["merge"]) == {"ours",
                                                                                                         "texture"}
    for lighting in ("capture", "modified"):
        assert set(rep["rerender"][lighting]["scores"]["all"]) == {"ours", "texture"}
    # Previews: atlas rows truth, ours, texture (32 texels each); views: the photo, truth, ours, ours_im, texture,
    # constant (40 pixels each); re-renderings: truth, ours, texture side by side.
    assert read_photo(out / "atlas.png").shape[:2] == (3 * 32, 3 * 32)
    assert read_photo(out / "views.png").shape[:2] == (6 * 40, 3 * 64)
    rr = read_photo(out / "rerender.png")
    assert rr.shape[1] == 3 * 64 and rr.shape[0] > 1
    report = load_stage("report_materials")
    report.main(scenes=[str(out / "eval_000.json")], report=str(tmp_path / "materials.json"),
                table=str(tmp_path / "materials.md"), plot=str(tmp_path / "materials.png"), params=NoParams())
    summary = read_json(tmp_path / "materials.json")
    assert summary["models"] == ["ours"]
    for level in ("view", "atlas"):
        assert "no_rp" not in summary["overall"][level]["all"] and "no_rp_im" not in summary["overall"][level]["all"]
        assert summary["goals"][level]["ours_below_no_rp"] == "not evaluated"
    assert set(summary["seconds"]["prediction_per_view"]) == {"ours"}
    assert set(summary["rerender"]["modified"]["all"]) == {"ours", "texture"}
    table = (tmp_path / "materials.md").read_text()
    assert "Not evaluated: No RP" in table and "ours_below_no_rp: not evaluated" in table
    assert "| No RP |" not in table and "| No RP Im. |" not in table and "No RP PSNR" not in table
    assert "| No RP, the method on" in table  # the method's published numbers stay
    assert (tmp_path / "materials.png").stat().st_size > 10000


def test_missing_shipped_weights_stop_the_planning(tmp_path):
    """evaluate_materials.weights shipped, a model's shipped file missing (a copy of the workflow whose
    resources/models lacks materials_no_rp.pt): the dry run fails naming the file and the two ways out;
    with evaluate_materials.models [ours] the same dry run plans the evaluation."""
    import subprocess
    import sys

    from conftest import REPO

    wf = tmp_path / "workflow_copy"
    wf.mkdir()
    (wf / "Snakefile").write_text((REPO / "Snakefile").read_text())
    for name in ("rules", "config", "workflow", "envs"):
        (wf / name).symlink_to(REPO / name)
    models = wf / "resources" / "models"
    models.mkdir(parents=True)
    for p in (REPO / "resources").iterdir():
        if p.name != "models":
            (wf / "resources" / p.name).symlink_to(p)
    for p in (REPO / "resources" / "models").iterdir():
        if p.name != "materials_no_rp.pt":
            (models / p.name).symlink_to(p)
    assert (models / "materials_ours.pt").exists()
    work = tmp_path / "work"
    work.mkdir()

    def dry_run(evaluate):
        return subprocess.run([sys.executable, "-m", "snakemake", "-s", str(wf / "Snakefile"), "--directory",
                               str(work), "-n", "results/dataset_tiny/report/materials.json", "--config",
                               f"evaluate_materials={evaluate}"], capture_output=True, text=True, timeout=600)

    res = dry_run("{configurations: [eval_000], weights: shipped}")
    said = res.stdout + res.stderr
    assert res.returncode != 0 and "MissingInputException" not in said, said[-3000:]
    assert "InputFunctionException" in said and f"{models / 'materials_no_rp.pt'}" in said, said[-3000:]
    assert "evaluate_materials.models: [ours]" in said and "evaluate_materials.weights: trained" in said
    res = dry_run("{configurations: [eval_000], weights: shipped, models: [ours]}")
    assert res.returncode == 0, (res.stdout + res.stderr)[-3000:]
    assert "evaluate_materials_config" in res.stdout and "materials_no_rp" not in res.stdout


@pytest.mark.requires_vectorized
def test_rerender_with_input_and_novel_cameras_of_different_sizes(tiny_dataset):
    """The toy's undistorted input cameras (638x478) and its novel cameras (640x480) scale to different sizes:
    the re-rendering scores each view on its own mask (the toy's materials evaluation crashed stacking them)."""
    from hybridscene.core.cameras import Camera, load_cameras
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.data.scenes import resolve_description
    from hybridscene.eval.material_rerender import rerender_scores

    d = tiny_dataset / "eval_000"
    desc = resolve_description(str(tiny_dataset / "configs/eval_000.yaml"), None)
    cams = [Camera(c.name, c.width - 2, c.height - 2, c.K, c.R, c.t)
            for c in load_cameras(d / "capture/gt/cameras.json")]
    atlas = {"diffuse": np.full((8, 8, 3), 0.5, np.float32), "specular": np.full((8, 8, 3), 0.04, np.float32),
             "roughness": np.full((8, 8), 0.3, np.float32)}
    params = EvaluateMaterialsParams(rerender_views=1, novel_views=1, rerender_spp=2, rerender_width=64)
    rep, prev = rerender_scores(read_ply(d / "capture/gt/mesh.ply"), atlas, {"texture": atlas}, desc, cams,
                                0.1, 4, "fast", params)
    for lighting in rep:
        sizes = {im.shape for im in prev[lighting]["truth"]}
        assert len(sizes) == 2, sizes  # the input and the novel view differ in size
        # The same atlas as the truth, with the same sample seeds: a perfect score on every view.
        assert all(v["psnr"] > 60 for v in rep[lighting]["per_view"]["texture"].values())
