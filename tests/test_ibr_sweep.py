"""The IBR accuracy-against-time sweep (issue 10): settings and their errors, the stage on a tiny synthetic scene.

The scene is test_ibr's (a cube on a ground plane, 8 input views of 96 x 72), written to disk as the inputs of
render_novel_view, with two held-out views whose truth is ray cast from the true mesh.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hybridscene.core.errors import PipelineError
from hybridscene.core.params import from_mapping
from hybridscene.ibr.novel_view import IbrParams
from hybridscene.ibr.sweep import AFFECTS, SweepIbrParams, settings
from test_ibr import cameras, truth, world  # noqa: F401  (world: the module's fixture)


@pytest.mark.parametrize("values, message", [
    ({"sigmaa": [1.0]}, "unknown parameter(s) ['sigmaa']"),
    ({"sigma": []}, "sweep_ibr.values.sigma must be a non-empty list"),
    ({"sigma": 2.0}, "sweep_ibr.values.sigma must be a non-empty list"),
    ({}, "sweep_ibr.values must be a non-empty mapping"),
    ({"layers": [2.5]}, "sweep_ibr.values.layers: 2.5 is not an integer"),
    ({"sigma": [0.0]}, "sweep_ibr.values.sigma: render_novel_view.sigma must be > 0"),
    ({"tau_depth": [1.2]}, "render_novel_view.tau_depth must be <= 1"),
])
def test_bad_config_is_a_clear_error(values, message):
    with pytest.raises(PipelineError) as e:
        from_mapping(SweepIbrParams, {"values": values}, "sweep_ibr")
    assert message in str(e.value), str(e.value)


def test_parameters_pick_and_order_the_swept_values():
    """sweep_ibr.parameters sweeps only the named parameters of values, in its order (a --configfile merges into
    values, so this is how one parameter is swept); a name without values is a clear error."""
    from hybridscene.ibr.novel_view import IbrParams

    values = {"sigma": [2.0, 3.0], "layers": [4], "tau_var": [0.5]}
    sweep = from_mapping(SweepIbrParams, {"values": values, "parameters": ["tau_var", "sigma"]}, "sweep_ibr")
    got = [(s.parameter, s.value) for s in settings(IbrParams(), sweep)]
    assert got == [(None, None), ("tau_var", 0.5), ("sigma", 2.0)]  # sigma 3.0 is the base value: the base setting
    assert [s.parameter for s in settings(IbrParams(), from_mapping(SweepIbrParams, {"values": values},
                                                                    "sweep_ibr"))][1:] == ["sigma", "layers", "tau_var"]
    with pytest.raises(PipelineError, match=r"sweep_ibr.parameters: \['alpha'\] not in sweep_ibr.values"):
        from_mapping(SweepIbrParams, {"values": values, "parameters": ["alpha"]}, "sweep_ibr")


def test_bad_config_stops_the_planning(tmp_path):
    import yaml
    from conftest import REPO
    from tiny_pipeline import snakemake

    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"sweep_ibr": {"values": {"sigma": [1.0], "sigmaa": [1.0]}}}))
    res = snakemake(tmp_path, "-n", "results/toy_tiny/report/ibr_sweep.json", "--configfile",
                    str(REPO / "config/config.yaml"), str(tmp_path / "bad.yaml"), check=False)
    assert res.returncode != 0
    assert "sweep_ibr.values: unknown parameter(s) ['sigmaa']" in res.stdout + res.stderr


def test_settings_one_at_a_time():
    base = IbrParams()
    s = settings(base, SweepIbrParams())
    assert s[0].parameter is None and s[0].params == base and s[0].methods == ("pvm", "hybrid")
    defaults = SweepIbrParams().values
    assert set(defaults) == set(AFFECTS)
    for name, values in defaults.items():
        mine = [x for x in s if x.parameter == name]
        # the base value is the base setting, not rendered again
        assert [x.value for x in mine] == [v for v in values if v != getattr(base, name)], name
        for x in mine:
            changed = {k for k in vars(base) if getattr(x.params, k) != getattr(base, k)}
            assert changed == {name}
    assert all(isinstance(x.value, int) for x in s if x.parameter == "layers")


def _write_scene(w, folder, novel):
    """The world's inputs as files (render_novel_view's and evaluate_ibr's), held-out views ``novel``."""
    from hybridscene.core.cameras import save_cameras
    from hybridscene.core.files import write_json
    from hybridscene.core.image_io import GroundTruthView, Texture, write_ground_truth, write_rgb, write_texture
    from hybridscene.core.mesh_io import write_ply
    from hybridscene.ibr.pvm import write_tiles

    for sub in ("images", "meshes", "meshes/vote", "gt", "photos"):
        (folder / sub).mkdir(parents=True)
    save_cameras(folder / "cameras.json", w["cams"])
    for c in w["cams"]:
        write_rgb(folder / "images" / f"{c.name}.exr", w["images"][c.name])
        write_ply(folder / "meshes" / f"{c.name}.ply", w["meshes"][c.name])
        write_ply(folder / "meshes" / "vote" / f"{c.name}.ply", w["vote_meshes"][c.name])
    write_tiles(folder / "tiles.npz", w["tiles"])
    write_ply(folder / "textured.ply", w["textured"])
    write_texture(folder / "texture.exr", Texture(w["texture"]))
    save_cameras(folder / "gt" / "cameras.json", novel)
    for c in novel:
        img, g = truth(w["scene"], c)
        z = np.zeros((c.height, c.width, 3), np.float32)
        glossy = z.copy()
        glossy[:, : c.width // 2] = 0.5  # a true view-dependent region: the left half
        write_ground_truth(folder / "gt" / f"{c.name}.exr", GroundTruthView(
            img, g["depth"], g["valid"], z, z + 0.5, glossy, np.full((c.height, c.width), 0.2, np.float32)))
        write_rgb(folder / "photos" / f"{c.name}.exr", img)
    write_json(folder / "views.json", {"train": [c.name for c in w["cams"]], "heldout": [c.name for c in novel]})


@pytest.mark.requires_vectorized
def test_sweep_stage_writes_every_setting_and_its_default_is_a_plain_render(world, tmp_path, load_stage):  # noqa: F811
    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.image_io import read_ground_truth, read_rgb
    from hybridscene.eval.ibr_metrics import EvaluateIbrParams, frame_scores, heldout_regions
    from hybridscene.ibr.novel_view import IbrRenderer, load_inputs
    from hybridscene.render.gbuffer import render_depth

    novel = cameras(3, phase=np.pi / 8, prefix="novel")
    d = tmp_path / "scene"
    _write_scene(world, d, novel)
    sweep = from_mapping(SweepIbrParams, {"values": {"sigma": [2.0, 3.0], "layers": [4], "tau_var": [0.5]},
                                          "views": 2, "inputs": "raw"}, "sweep_ibr")
    out = tmp_path / "report"
    out.mkdir()
    files = dict(cameras=str(d / "cameras.json"), tiles=str(d / "tiles.npz"), textured=str(d / "textured.ply"),
                 texture=str(d / "texture.exr"), images=str(d / "images"), meshes=str(d / "meshes"))
    load_stage("sweep_ibr").main(**files, true_cameras=str(d / "gt" / "cameras.json"), views_json=str(d / "views.json"),
                                 report=str(out / "ibr_sweep.json"), table=str(out / "ibr_sweep.md"),
                                 plot=str(out / "ibr_sweep.png"), photos=str(d / "photos"), truth=str(d / "gt"),
                                 renderer={}, evaluation={}, params=sweep)
    rep = json.loads((out / "ibr_sweep.json").read_text())
    assert rep["views"] == ["novel_000", "novel_001"]  # the first sweep_ibr.views held-out views
    got = [(s["parameter"], s["value"], sorted(s["methods"])) for s in rep["settings"]]
    assert got == [(None, None, ["hybrid", "pvm"]), ("sigma", 2.0, ["hybrid", "pvm"]), ("layers", 4, ["hybrid", "pvm"]),
                   ("tau_var", 0.5, ["hybrid"])]
    # Rows: every value (the default once per parameter) x the methods the parameter affects.
    rows = {(r["parameter"], r["value"], r["method"]): r for r in rep["rows"]}
    assert set(rows) == {("sigma", 2.0, "pvm"), ("sigma", 2.0, "hybrid"), ("sigma", 3.0, "pvm"),
                         ("sigma", 3.0, "hybrid"), ("layers", 4, "pvm"), ("layers", 4, "hybrid"),
                         ("layers", 12, "pvm"), ("layers", 12, "hybrid"), ("tau_var", 0.5, "hybrid"),
                         ("tau_var", 0.04, "hybrid")}
    assert [k for k, r in rows.items() if r["default"]] == [("sigma", 3.0, "pvm"), ("sigma", 3.0, "hybrid"),
                                                             ("layers", 12, "pvm"), ("layers", 12, "hybrid"),
                                                             ("tau_var", 0.04, "hybrid")]
    for r in rows.values():
        assert r["psnr_gain"] > 15 and 0 <= r["dssim"] < 1 and r["wall_seconds"] > 0 and r["cpu_seconds"] > 0, r
        assert (r["pvm"] is None) == (r["method"] == "pvm") and r["psnr_gain_view_dependent"] is not None
    table = (out / "ibr_sweep.md").read_text()
    assert table.count("\n| ") == 2 + len(rows) and "| sigma | **3** | pvm |" in table
    assert (out / "ibr_sweep.png").stat().st_size > 10_000
    # sweep_ibr.parameters: only those parameters' settings, rows and values in the report.
    only = from_mapping(SweepIbrParams, {**dataclasses.asdict(sweep), "parameters": ["tau_var"], "views": 1},
                        "sweep_ibr")
    load_stage("sweep_ibr").main(**files, true_cameras=str(d / "gt" / "cameras.json"), views_json=str(d / "views.json"),
                                 report=str(out / "only.json"), table=str(out / "only.md"),
                                 plot=str(out / "only.png"), photos=str(d / "photos"), truth=str(d / "gt"),
                                 renderer={}, evaluation={}, params=only)
    rep_only = json.loads((out / "only.json").read_text())
    assert [s["parameter"] for s in rep_only["settings"]] == [None, "tau_var"] and list(rep_only["values"]) == [
        "tau_var"] and {r["parameter"] for r in rep_only["rows"]} == {"tau_var"}
    # The default setting's scores are those of a plain render (render_novel_view's frames).
    rnv = load_stage("render_novel_view")
    folder = tmp_path / "plain"
    true_cams = {c.name: c for c in load_cameras(d / "gt" / "cameras.json")}
    base = next(s for s in rep["settings"] if s["parameter"] is None)
    shares = []
    for v in rep["views"]:
        rnv.main(**files, novel_cameras=str(d / "gt" / "cameras.json"), info=str(folder / f"{v}.json"),
                 folder=str(folder), view=v, params=IbrParams())
        mask, reg = heldout_regions(read_ground_truth(d / "gt" / f"{v}.exr", true_cams[v]),
                                    render_depth(_scene(world), true_cams[v]), EvaluateIbrParams())
        photo = read_rgb(d / "photos" / f"{v}.exr", true_cams[v])
        for m in ("pvm", "hybrid"):
            plain = frame_scores(read_rgb(folder / m / f"{v}.exr", true_cams[v]), photo, mask, reg)
            swept = base["methods"][m]["views"][v]
            for k in ("psnr_gain", "dssim", "flip", "psnr_gain_view_dependent", "psnr_gain_geometry_hard"):
                if plain[k] is None:
                    assert swept[k] is None, (v, m, k)
                else:
                    assert swept[k] == pytest.approx(plain[k], rel=1e-6, abs=1e-9), (v, m, k)
        shares.append(json.loads((folder / f"{v}.json").read_text())["methods"]["hybrid"]["share"])
    assert base["methods"]["hybrid"]["share"] == pytest.approx({k: np.mean([s[k] for s in shares]) for k in shares[0]})
    # A swept setting is what a renderer built with that setting renders (the renderer's setup ignores params).
    inputs = load_inputs(files["cameras"], files["images"], files["meshes"], files["tiles"], files["textured"],
                         files["texture"])
    fresh = IbrRenderer(inputs, IbrParams(layers=4))
    v = rep["views"][0]
    mask, reg = heldout_regions(read_ground_truth(d / "gt" / f"{v}.exr", true_cams[v]),
                                render_depth(fresh.scene, true_cams[v]), EvaluateIbrParams())
    img = fresh.render(true_cams[v], ("pvm",))["pvm"]["image"]
    swept = next(s for s in rep["settings"] if s["parameter"] == "layers")["methods"]["pvm"]["views"][v]
    assert swept["psnr_gain"] == pytest.approx(frame_scores(img, read_rgb(d / "photos" / f"{v}.exr"), mask,
                                                            reg)["psnr_gain"], rel=1e-6)


def _scene(w):
    from hybridscene.render.scene import mesh_scene

    return mesh_scene(w["textured"], uv=True)
