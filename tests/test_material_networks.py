"""The material networks, their loss and their training (issue 11, parts 1 and 2)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hybridscene.core.errors import PipelineError  # noqa: E402
from hybridscene.materials.losses import (MAPS, LossParams, draw_lights, material_loss, ms_ssim,  # noqa: E402
                                          render_maps)
from hybridscene.materials.networks import (NetworkParams, build_networks, input_channels,  # noqa: E402
                                            log_normalize, network_inputs, predict_maps)

SMALL = NetworkParams(width=8, levels=3, dropout=0.0, bilateral=False)


def _inputs(b, h, w, seed=0):
    g = torch.Generator().manual_seed(seed)
    rgb = [torch.rand(b, 3, h, w, generator=g) for _ in range(4)]
    depth = 1.0 + torch.rand(b, 1, h, w, generator=g)
    n = torch.nn.functional.normalize(torch.randn(b, 3, h, w, generator=g), dim=1)
    return (*rgb, depth, n, torch.ones(b, 1, h, w))


@pytest.mark.parametrize("inputs", ["stats", "image"])
def test_shapes_range_and_odd_sizes(inputs):
    """Both tracks give maps in [0, 1] of the input's size, odd sizes padded and cropped back."""
    p = replace(SMALL, inputs=inputs)
    torch.manual_seed(0)
    nets = build_networks(p).eval()
    d_in, s_in = network_inputs(*_inputs(2, 37, 53), p)
    assert (d_in.shape[1], s_in.shape[1]) == input_channels(p)
    assert float(d_in.abs().max()) <= 1.0 and float(s_in.abs().max()) <= 1.0
    d, s, r = predict_maps(nets, d_in, s_in, p)
    assert d.shape == (2, 3, 37, 53) and s.shape == (2, 3, 37, 53) and r.shape == (2, 1, 37, 53)
    for t in (d, s, r):
        assert torch.isfinite(t).all() and float(t.detach().min()) >= 0.0 and float(t.detach().max()) <= 1.0
    with pytest.raises(ValueError, match="multiple"):
        nets["diffuse"](torch.zeros(1, d_in.shape[1], 37, 53))


def test_bilateral_refinement_smooths_and_trains_the_confidences():
    """With ``bilateral`` the specular and roughness outputs are the solver's (smoother within regions of one
    diffuse colour than the raw prediction), in [0, 1], and the loss reaches the confidence network."""
    p = replace(SMALL, bilateral=True)
    torch.manual_seed(0)
    nets = build_networks(p)
    d_in, s_in = network_inputs(*_inputs(1, 32, 48), p)
    raw = predict_maps(nets, d_in, s_in, p, refined=False)
    d, s, r = predict_maps(nets, d_in, s_in, p)
    assert torch.equal(d, raw[0]) and float(s.detach().min()) >= 0 and float(r.detach().max()) <= 1

    def tv(x):
        return float((x[..., 1:, :] - x[..., :-1, :]).abs().mean() + (x[..., 1:] - x[..., :-1]).abs().mean())

    assert tv(r.detach()) < tv(raw[2].detach())
    (s.mean() + r.mean()).backward()
    assert all(q.grad is not None and torch.isfinite(q.grad).all() for q in nets["confidence"].parameters())


def test_global_track_carries_information_across_the_image():
    """A change confined to one corner changes the output at the opposite corner (beyond the receptive field of
    the convolutions of a 3-level U-Net at 128 pixels), through the global track."""
    torch.manual_seed(0)
    nets = build_networks(replace(SMALL, levels=2)).eval()
    x = torch.rand(1, 9, 128, 128)
    y = x.clone()
    y[:, :, :16, :16] = 1.0
    with torch.no_grad():
        a, b = nets["diffuse"](x), nets["diffuse"](y)
    assert float((a - b)[..., -8:, -8:].abs().max()) > 1e-4


def test_black_saturated_and_nan_inputs():
    """Black and saturated colours give finite inputs in [-1, 1]; NaN is a ValueError; shapes are checked."""
    assert float(log_normalize(torch.zeros(1), 0.01)) == pytest.approx(-1.0)
    assert float(log_normalize(torch.tensor([1.0, 50.0]), 0.01).max()) == pytest.approx(1.0)
    args = list(_inputs(1, 16, 16))
    args[0][..., 0, 0] = 0.0
    args[0][..., 1, 1] = 1e6
    d_in, s_in = network_inputs(*args, SMALL)
    assert torch.isfinite(s_in).all()
    args[1] = args[1].clone()
    args[1][0, 0, 3, 3] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        network_inputs(*args, SMALL)
    with pytest.raises(ValueError, match="expected"):
        network_inputs(args[0], args[1][:, :2], *args[2:], SMALL)


def _maps(b=2, h=32, w=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"diffuse": torch.rand(b, 3, h, w, generator=g), "specular": 0.2 * torch.rand(b, 3, h, w, generator=g),
            "roughness": torch.rand(b, 1, h, w, generator=g)}


def test_loss_zero_for_the_truth_and_finite_gradients_at_roughness_zero():
    lp = LossParams()
    true = _maps()
    lights = draw_lights(2, lp, torch.Generator().manual_seed(1), "cpu")
    valid = torch.ones(2, 1, 32, 32)
    loss, terms = material_loss(true, true, valid, lights, lp)
    assert float(loss) == pytest.approx(0.0, abs=1e-5)
    pred = {k: torch.zeros_like(v).requires_grad_() for k, v in true.items()}  # black, roughness 0
    loss, terms = material_loss(pred, true, valid, lights, lp)
    loss.backward()
    assert float(loss.detach()) > 0.1 and all(np.isfinite(v) for v in terms.values())
    assert all(torch.isfinite(p.grad).all() and float(p.grad.abs().sum()) > 0 for p in pred.values())


def test_loss_ignores_pixels_without_surface():
    lp = LossParams()
    true, pred = _maps(seed=0), _maps(seed=1)
    valid = torch.zeros(2, 1, 32, 32)
    valid[..., :16] = 1.0
    mixed = {k: torch.where(valid > 0, pred[k], torch.rand_like(pred[k])) for k in MAPS}
    lights = draw_lights(2, lp, torch.Generator().manual_seed(2), "cpu")
    a = material_loss(pred, true, valid, lights, lp)[1]
    b = material_loss(mixed, true, valid, lights, lp)[1]
    assert a == pytest.approx(b, rel=1e-5)


def test_renderings_a_white_diffuse_plane_is_about_one():
    """Under both light kinds a white Lambertian square renders at about 1 (the lights' normalization), and a
    smooth mirror-like material shows a highlight brighter than a rough one of the same albedo."""
    lp = LossParams(point_renders=2, sg_renders=2)
    lights = draw_lights(4, lp, torch.Generator().manual_seed(3), "cpu")
    one = torch.ones(4, 3, 32, 32)
    img = render_maps(one, torch.zeros(4, 3, 32, 32), torch.ones(4, 1, 32, 32), lights, lp)
    assert 0.3 < float(img.mean()) < 1.5
    smooth = render_maps(0 * one, 0.5 * one, 0.05 * one[:, :1], lights, lp)[:2]
    rough = render_maps(0 * one, 0.5 * one, 0.9 * one[:, :1], lights, lp)[:2]
    assert float(smooth.amax(dim=(2, 3, 4)).mean()) > 3 * float(rough.amax(dim=(2, 3, 4)).mean())


def test_ms_ssim_identity_and_order():
    x = _maps()["diffuse"]
    assert float(ms_ssim(x, x).min()) == pytest.approx(1.0, abs=1e-5)
    noisy = (x + 0.1 * torch.randn_like(x)).clamp(0, 1)
    noisier = (x + 0.3 * torch.randn_like(x)).clamp(0, 1)
    assert float(ms_ssim(noisy, x).mean()) > float(ms_ssim(noisier, x).mean())


def _train_params(**kw):
    from hybridscene.materials.training import TrainParams

    base = dict(batch=4, crop=32, diffuse_steps=6, specular_steps=4, diffuse_refine_steps=0, joint_steps=2,
                learning_rate=2e-3, validate_every=4, checkpoint_every=2, log_every=2, compile_loss=False, cache_mb=100)
    base.update(kw)
    return TrainParams(**base)


@pytest.mark.requires_vectorized
def test_dataset_statistics_and_views(tiny_dataset):
    from hybridscene.materials.training import LAYOUT, N_CHANNELS, dataset_views, load_view

    views = dataset_views(tiny_dataset / "train_000")
    assert [v.name for v in views] == ["train_000/view_000", "train_000/view_001", "train_000/view_002"]
    arr = load_view(views[0]).astype(np.float32)
    assert arr.shape == (N_CHANNELS, 40, 64) and np.isfinite(arr).all()
    valid = arr[slice(*LAYOUT["valid"])][0] > 0.5
    assert valid.mean() > 0.5
    lo, med, hi = (arr[slice(*LAYOUT[k])] for k in ("min", "median", "max"))
    assert np.all(lo <= med + 1e-3) and np.all(med <= hi + 1e-3)
    n = arr[slice(*LAYOUT["normal_cam"])][:, valid]
    assert np.allclose(np.linalg.norm(n, axis=0), 1.0, atol=1e-2)
    K = views[0].camera.K
    ys, xs = np.nonzero(valid)
    rays = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0], (ys + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(xs))])
    assert np.all((n * rays).sum(axis=0) < 1e-3)  # camera-space normals face the camera


def test_learning_rate_schedule_and_settings_added_later():
    """Cosine decay per stage; the joint stage starts at joint_lr_fraction of the rate; a checkpoint written
    before a setting existed compares equal when the setting is at its default, not otherwise."""
    from hybridscene.materials.training import TrainParams, _comparable, learning_rate, total_steps

    p = TrainParams(learning_rate=1e-3, final_lr_fraction=0.05, joint_lr_fraction=0.1)
    assert learning_rate(0, 100, p, "specular") == pytest.approx(1e-3)
    assert learning_rate(100, 100, p, "specular") == pytest.approx(5e-5)
    assert learning_rate(0, 100, p, "joint") == pytest.approx(1e-4)
    assert learning_rate(100, 100, p, "joint") == pytest.approx(5e-6)
    assert learning_rate(0, 100, p, "diffuse_refine") == pytest.approx(1e-3 * p.refine_lr_fraction)
    now = {"train": vars(TrainParams()), "network": {}, "loss": {}}
    old = {**now, "train": {k: v for k, v in now["train"].items() if k != "joint_lr_fraction"}}
    end = total_steps(TrainParams()) - 1  # in the joint stage
    assert _comparable(old, end) == _comparable(now, end)
    assert _comparable(old, end) != _comparable({**now, "train": {**now["train"], "joint_lr_fraction": 1.0}}, end)


def test_a_run_extends_after_its_step_only():
    """Weights at the end of the specular stage continue under a schedule with a diffuse_refine stage added (and the
    joint stage changed), not under one whose first stages differ; stage_at follows STAGES."""
    from hybridscene.materials.training import STAGES, TrainParams, _comparable, stage_at, total_steps

    def settings(**kw):
        return {"train": vars(TrainParams(**kw)), "network": {"width": 32}, "loss": {}}

    shipped = settings(diffuse_steps=20, specular_steps=20, diffuse_refine_steps=0, joint_steps=10)
    longer = settings(diffuse_steps=20, specular_steps=20, diffuse_refine_steps=15, joint_steps=0,
                      refine_lr_fraction=0.3, joint_lr_fraction=1.0)
    assert _comparable(shipped, 40) == _comparable(longer, 40)
    assert _comparable(shipped, 39) == _comparable(longer, 39)
    assert _comparable(shipped, 41) != _comparable(longer, 41)  # step 40 was joint, now diffuse_refine
    other = settings(diffuse_steps=20, specular_steps=25, diffuse_refine_steps=0, joint_steps=10)
    assert _comparable(shipped, 40) != _comparable(other, 40)
    assert _comparable(shipped, 40) != _comparable({**longer, "network": {"width": 64}}, 40)
    p = TrainParams(diffuse_steps=2, specular_steps=3, diffuse_refine_steps=2, joint_steps=1)
    assert [stage_at(i, p)[0] for i in range(total_steps(p) + 1)] == \
        ["diffuse"] * 2 + ["specular"] * 3 + ["diffuse_refine"] * 2 + ["joint", "done"]
    assert STAGES.index("diffuse_refine") == 2 and stage_at(5, p) == ("diffuse_refine", 0, 2)


@pytest.mark.requires_vectorized
def test_training_lowers_the_loss_and_resumes_exactly(tiny_dataset, tmp_path):
    """A few steps on dataset_tiny lower the training loss of each stage; a run stopped and resumed from its
    checkpoint ends with the same weights as one run straight through; the saved weights load for inference."""
    from hybridscene.materials.training import dataset_views, export_checkpoint, load_weights, train

    tr = dataset_views(tiny_dataset / "train_000")
    va = dataset_views(tiny_dataset / "eval_000")
    p, lp, net = _train_params(), LossParams(), replace(SMALL, bilateral=True)
    rep = train(tr, va, tmp_path / "a", p, net, lp, device=torch.device("cpu"))
    hist = rep["history"]["train"]
    assert rep["finished"] and rep["step"] == 12
    first = {s: [h["total"] for h in hist if h["stage"] == s] for s in ("diffuse", "specular")}
    assert first["diffuse"][-1] < first["diffuse"][0]
    assert all(np.isfinite(rep["validation"][m]) for m in MAPS)
    assert (tmp_path / "a" / "curves.png").stat().st_size > 1000

    train(tr, va, tmp_path / "b", p, net, lp, device=torch.device("cpu"), stop_after=5)
    exported = export_checkpoint(tmp_path / "b" / "checkpoint.pt", tmp_path / "x.pt", tmp_path / "x.json", "x")
    assert exported["step"] == 5 and not exported["finished"] and exported["training_views"] == 3
    assert load_weights(tmp_path / "x.pt")[2]["step"] == 5
    rep_b = train(tr, va, tmp_path / "b", p, net, lp, device=torch.device("cpu"))
    assert rep_b["step"] == 12
    wa = load_weights(tmp_path / "a" / "weights.pt")[0].state_dict()
    wb = load_weights(tmp_path / "b" / "weights.pt")[0].state_dict()
    assert all(torch.allclose(wa[k], wb[k]) for k in wa)
    with pytest.raises(PipelineError, match="other settings"):
        train(tr, va, tmp_path / "b", replace(p, learning_rate=1e-3), net, lp, device=torch.device("cpu"))
    # a finished run extended by a stage after its last step continues from its checkpoint
    short = replace(p, joint_steps=0)
    assert train(tr, va, tmp_path / "e", short, net, lp, device=torch.device("cpu"))["step"] == 10
    rep_e = train(tr, va, tmp_path / "e", replace(short, diffuse_refine_steps=2), net, lp, device=torch.device("cpu"))
    assert rep_e["finished"] and rep_e["step"] == 12
    assert rep_e["history"]["stage_starts"][-1] == {"step": 10, "stage": "diffuse_refine"}

    # warm start from the exported step-5 weights (no checkpoint): continues at step 5 with a fresh optimizer
    warm = replace(p, warm_start=True)
    rep_c = train(tr, va, tmp_path / "c", warm, net, lp, device=torch.device("cpu"), name="x",
                  start_weights=tmp_path / "x.pt")
    assert rep_c["step"] == 12 and rep_c["history"]["warm_starts"] == [{"step": 5, "from": str(tmp_path / "x.pt")}]
    assert [h["step"] for h in rep_c["history"]["train"]][:3] == [2, 4, 6]  # the exported history carries on
    with pytest.raises(PipelineError, match="of model 'x', not 'y'"):
        train(tr, va, tmp_path / "d", warm, net, lp, device=torch.device("cpu"), name="y",
              start_weights=tmp_path / "x.pt")
    with pytest.raises(PipelineError, match="other settings"):
        train(tr, va, tmp_path / "d", replace(warm, batch=2), net, lp, device=torch.device("cpu"), name="x",
              start_weights=tmp_path / "x.pt")


def test_weights_file_errors(tmp_path):
    from hybridscene.materials.training import load_weights

    with pytest.raises(PipelineError, match="not found"):
        load_weights(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    torch.save({"something": 1}, bad)
    with pytest.raises(PipelineError, match="not a material network"):
        load_weights(bad)


@pytest.mark.requires_vectorized
def test_predict_view_from_saved_weights(tiny_dataset, tmp_path, load_stage):
    """The predict_materials stage on a dataset view (64x40: padded to the network's multiple and cropped back)
    with weights from a short training: maps of the view's size in [0, 1], zero where the view sees no surface,
    a preview strip; statistics without geometry are a clear error."""
    import subprocess
    import sys

    from conftest import REPO

    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.colour import decode_8bit
    from hybridscene.core.image_io import read_material_view, read_photo, read_statistics, write_rgb
    from hybridscene.materials.inference import PredictParams, predict_view
    from hybridscene.materials.training import dataset_views, load_weights, train

    tr, va = dataset_views(tiny_dataset / "train_000"), dataset_views(tiny_dataset / "eval_000")
    net = replace(SMALL, bilateral=True)
    train(tr, va, tmp_path / "model", _train_params(diffuse_steps=2, specular_steps=2, joint_steps=2), net,
          LossParams(), device=torch.device("cpu"))
    cams = tiny_dataset / "eval_000/capture/gt/cameras.json"
    cam = load_cameras(cams)[1]
    image = tmp_path / "image.exr"
    write_rgb(image, decode_8bit(read_photo(tiny_dataset / f"eval_000/capture/images/{cam.name}.png")))
    stats = tiny_dataset / f"eval_000/stats/{cam.name}.exr"
    stage = load_stage("predict_materials")
    stage.main(cameras=str(cams), image=str(image), stats=str(stats), network=str(tmp_path / "model/weights.pt"),
               maps=str(tmp_path / "maps.exr"), preview=str(tmp_path / "preview.png"), view=cam.name,
               params=PredictParams())
    out = read_material_view(tmp_path / "maps.exr", cam)
    st = read_statistics(stats, cam, geometry=True)
    assert np.array_equal(out.valid, st.valid)
    for m in (out.diffuse, out.specular, out.roughness):
        assert np.isfinite(m).all() and m.min() >= 0 and m.max() <= 1
        assert not m[~out.valid].any()
    assert read_photo(tmp_path / "preview.png").shape == (40, 4 * 64, 3)
    res = subprocess.run([sys.executable, str(REPO / "workflow/scripts/predict_materials.py"), "--help"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and "--network" in res.stdout
    nets, net_params, _ = load_weights(tmp_path / "model/weights.pt")
    full = predict_view(nets, net_params, cam, read_photo(tmp_path / "preview.png")[:, :64].astype(np.float32) / 255,
                        st, scale=1.0)[0]
    assert full.diffuse.shape == (40, 64, 3) and np.isfinite(full.diffuse).all()
    with pytest.raises(ValueError, match="geometry"):
        predict_view(nets, net_params, cam, np.zeros((40, 64, 3), np.float32), replace(st, normals=None))


@pytest.mark.requires_vectorized
def test_training_stopped_by_a_signal_checkpoints_and_fails(tiny_dataset, tmp_path, monkeypatch):
    """SIGTERM during training (Snakemake's shutdown): a checkpoint at the current step, a clear error (the job is
    not complete), and the rerun continues from there."""
    import os
    import signal

    from hybridscene.materials import training

    tr, va = training.dataset_views(tiny_dataset / "train_000"), training.dataset_views(tiny_dataset / "eval_000")
    p = _train_params(checkpoint_every=100)
    calls = {"n": 0}
    real = training.sample_batch

    def sample_then_signal(cache, params, step):
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return real(cache, params, step)

    monkeypatch.setattr(training, "sample_batch", sample_then_signal)
    with pytest.raises(PipelineError, match="stopped by signal"):
        training.train(tr, va, tmp_path, p, SMALL, LossParams(), device=torch.device("cpu"))
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=False)["step"] == 3
    monkeypatch.setattr(training, "sample_batch", real)
    assert training.train(tr, va, tmp_path, p, SMALL, LossParams(), device=torch.device("cpu"))["step"] == 12


SHIPPED = {m: Path(__file__).resolve().parents[1] / "resources" / "models" / f"materials_{m}.pt"
           for m in ("ours", "no_rp")}


@pytest.mark.requires_vectorized
@pytest.mark.parametrize("model", sorted(SHIPPED))
def test_shipped_weights_give_their_documented_validation_error(model, tiny_dataset):
    """The shipped weights load, and on the fixed tiny set (dataset_tiny's eval_000, rebuilt here) give the MSE
    their report documents (written by ``python -m hybridscene.materials.export --tiny``)."""
    import json

    from hybridscene.materials.export import TINY_CONFIGURATION
    from hybridscene.materials.training import ViewCache, dataset_views, load_weights, validate

    path = SHIPPED[model]
    assert path.is_file(), f"{path}: the shipped weights are missing"
    report = json.loads(path.with_suffix(".json").read_text())
    nets, net_params, info = load_weights(path, torch.device("cpu"))
    assert info["step"] == report["step"]
    views = dataset_views(tiny_dataset / TINY_CONFIGURATION)
    mse = validate(nets, ViewCache(views, 1000), net_params, torch.device("cpu"), None, "float32")
    for m in MAPS:
        assert mse[m] == pytest.approx(report["tiny_validation"]["mse"][m], rel=0.05, abs=2e-4), m
