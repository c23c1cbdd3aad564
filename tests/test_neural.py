"""Neural rendering for training data (issue 14): variable scenes, AOV integrator, generator, exploration, worker.

The hard cases of the issue's section 4: a scene vector outside [0, 1], a parameter with zero range, an emitter
seen directly (emission passed through), a worker that crashes or hangs mid-render (restarted, the sample
retried, nothing lost), NaN in a rendered patch (dropped and counted). Scenes are tiny (32x32 frames, 16x16
patches, a few spp) so the file runs in about a minute on 2 busy cores.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from conftest import REPO
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_yaml
from hybridscene.neural.exploration import Chains, ExplorationParams, ReplayBuffer, reuse_probability
from hybridscene.neural.variable_scene import load_variable_scene, parse_variable_scene

CORNELL = REPO / "resources/variable_scenes/cornell.yaml"
SIZE, PATCH = 32, 16


def cornell_source(**changes) -> dict:
    data = copy.deepcopy(read_yaml(CORNELL))
    data["scene"]["atlas"]["resolution"] = 128
    data.update(changes)
    return data


# ---- variable scenes (no Mitsuba) ---------------------------------------------------------------------------

def test_example_scenes_parse():
    for name, dim in (("cornell", 8), ("dataset_room", 6)):
        scene = load_variable_scene(REPO / f"resources/variable_scenes/{name}.yaml")
        assert scene.dim == dim
        values = scene.values(np.full(dim, 0.5))
        assert set(values) == {p.name for p in scene.parameters}


@pytest.mark.parametrize("u, match", [
    ([0.5] * 7 + [1.2], r"component 7 \(camera_x\) = 1\.2 is outside \[0, 1\]"),
    ([-0.1] + [0.5] * 7, r"component 0 \(box_x\) = -0\.1 is outside"),
    ([float("nan")] + [0.5] * 7, "component 0"),
    ([0.5] * 3, "has 3 components, the variable scene declares 8"),
])
def test_scene_vector_outside_unit_cube_is_a_clear_error(u, match):
    scene = load_variable_scene(CORNELL)
    with pytest.raises(PipelineError, match=match) as e:
        scene.check_vector(u)
    assert "cornell.yaml" in str(e.value) and "\n" not in str(e.value)


def test_value_is_min_plus_u_times_range_and_texture_index():
    scene = load_variable_scene(CORNELL)
    v = scene.values([0.25] * 8)
    assert v["light_intensity"][0] == pytest.approx(0.3 + 0.25 * 1.2)
    assert np.allclose(v["box_x"], [0.1375, 0.4005, -0.35])
    room = load_variable_scene(REPO / "resources/variable_scenes/dataset_room.yaml")
    k = [p.name for p in room.parameters].index("floor_texture")
    for x, idx in ((0.0, 0), (0.34, 1), (0.99, 2), (1.0, 2)):
        u = np.full(room.dim, 0.5)
        u[k] = x
        assert room.values(u)["floor_texture"] == idx


@pytest.mark.parametrize("change, match", [
    ({"kind": "bogus"}, "unknown kind"),
    ({"target": "nothing"}, "not an object"),
    ({"min": [0, 0]}, "must be 3 finite"),
])
def test_bad_parameters_name_the_entry(change, match):
    data = cornell_source()
    data["parameters"][0].update(change)
    with pytest.raises(PipelineError, match=match):
        parse_variable_scene(data, "x.yaml")


# ---- exploration (no Mitsuba) ---------------------------------------------------------------------------------

def test_small_steps_wrap_and_the_acceptance_rule():
    params = ExplorationParams(large_step=0.0)
    chains = Chains(2, 4, params, np.random.default_rng(0))
    chains.state[0] = [0.98, 0.01, 0.5, 0.5]
    for _ in range(50):
        prop, large = chains.propose(0)
        assert not large and np.all((prop >= 0) & (prop < 1))
        d = np.abs(prop - chains.state[0])
        d = np.minimum(d, 1 - d)  # distance round the wrap
        assert np.all((d >= 0.04 - 1e-12) & (d <= 0.05 + 1e-12))
    assert chains.update(0, np.full(4, 0.1), 1.0)  # the first proposal is always accepted
    assert not chains.update(0, np.full(4, 0.2), 0.5)  # lower value: stays
    assert chains.update(0, np.full(4, 0.3), 1.0)  # equal value: moves
    assert np.allclose(chains.state[0], 0.3) and chains.accepted[0] == 2 and chains.proposed[0] == 3


def test_uniform_ablation_takes_only_large_steps():
    chains = Chains(1, 3, ExplorationParams(large_step=1.0), np.random.default_rng(1))
    assert all(chains.propose(0)[1] for _ in range(20))


def test_reuse_probability_and_loss_weighted_replay():
    assert reuse_probability(None, None, 4.6) == pytest.approx(0.990, abs=1e-3)
    assert reuse_probability(0.0, 4.6, 4.6) == pytest.approx(0.5)
    buf = ReplayBuffer(3)
    for i, loss in enumerate((0.0, 1.0, 3.0, 0.0)):  # the 4th replaces the oldest
        buf.add({"i": i}, loss)
    assert len(buf) == 3 and buf.items[0]["i"] == 3
    rng = np.random.default_rng(0)
    draws = np.bincount([buf.draw(rng) for _ in range(4000)], minlength=3)
    assert draws[0] == 0 and draws[2] / draws[1] == pytest.approx(3.0, rel=0.15)


def test_ssim_is_per_channel_on_nchw_and_loss_zero_for_equal_images():
    torch = pytest.importorskip("torch")
    from hybridscene.neural.generator import generator_loss, ssim

    g = torch.Generator().manual_seed(0)
    x, y = torch.rand(2, 3, 20, 24, generator=g), torch.rand(2, 3, 20, 24, generator=g)
    assert float(ssim(x, x)) == pytest.approx(1.0, abs=1e-5)
    per_channel = [ssim(x[:, c:c + 1], y[:, c:c + 1], reduce=False) for c in range(3)]
    assert torch.allclose(ssim(x, y, reduce=False), torch.stack(per_channel).mean(0), atol=1e-6)
    assert float(generator_loss(x, x)) == pytest.approx(0.0, abs=1e-5)
    with pytest.raises(ValueError, match="B, C, H, W"):
        ssim(x[0], y[0])


# ---- Mitsuba: scenes, AOVs, pass-through ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def loaded():
    from hybridscene.neural.aov import Renderer
    from hybridscene.neural.variable_scene import LoadedScene

    scene = parse_variable_scene(cornell_source(), CORNELL)
    ls = LoadedScene(scene, SIZE, SIZE, PATCH)
    return Renderer(ls, ["normal", "position", "view", "diffuse", "roughness", "specular", "valid"], 2)


@pytest.mark.requires_vectorized
def test_edits_change_the_render_and_patches_are_frame_windows(loaded):
    u0, u1 = np.full(8, 0.5), np.full(8, 0.5)
    u1[5] = 0.0  # darker left wall
    g0, g1 = loaded.gbuffer(u0, seed=1), loaded.gbuffer(u1, seed=1)
    assert not np.allclose(g0["diffuse"], g1["diffuse"])
    assert np.all(g1["diffuse"] <= g0["diffuse"] + 1e-6)
    # a patch is the matching window of the frame (same pose; pixel centres up to the sub-pixel jitter)
    gp = loaded.gbuffer(u0, (8, 12), seed=1)
    window = g0["position"][12:12 + PATCH, 8:8 + PATCH]
    assert gp["position"].shape == (PATCH, PATCH, 3)
    assert np.median(np.abs(gp["position"] - window)) < 0.01
    pos = g0["position"][g0["valid"][..., 0] > 0.99]
    assert pos.min() >= -1e-4 and pos.max() <= 1 + 1e-4  # normalized to the scene box


@pytest.mark.requires_vectorized
def test_zero_range_parameter_is_constant():
    from hybridscene.neural.aov import Renderer
    from hybridscene.neural.variable_scene import LoadedScene

    data = cornell_source()
    data["parameters"][5]["max"] = data["parameters"][5]["min"]  # left wall multiplier: zero range
    scene = parse_variable_scene(data, "zero.yaml")
    assert scene.constant_parameters() == ["left_wall_diffuse"]
    r = Renderer(LoadedScene(scene, SIZE, SIZE, PATCH), ["diffuse"], 1)
    a, b = np.full(8, 0.5), np.full(8, 0.5)
    a[5], b[5] = 0.0, 1.0
    assert np.array_equal(r.gbuffer(a, seed=3)["diffuse"], r.gbuffer(b, seed=3)["diffuse"])


@pytest.mark.requires_vectorized
def test_directly_seen_emitter_passes_through():
    torch = pytest.importorskip("torch")
    from hybridscene.neural.aov import Renderer
    from hybridscene.neural.generator import GeneratorParams, build_generator, compose
    from hybridscene.neural.variable_scene import LoadedScene

    data = cornell_source(camera={"eye": [0.0, 1.0, 0.0], "target": [0.0, 2.0, 0.001], "fov_x_deg": 40})
    scene = parse_variable_scene(data, "up.yaml")
    r = Renderer(LoadedScene(scene, SIZE, SIZE, PATCH), ["normal", "position", "view", "diffuse", "roughness",
                                                             "specular"], 2)
    u = np.full(8, 0.5)
    g = r.gbuffer(u, seed=0)
    full = g["emitter"][..., 0] > 0.999
    assert full.sum() > 20  # the light fills the middle of the view
    radiance = np.array([17.0, 12.0, 4.0]) * scene.values(u)["light_intensity"] * scene.values(u)["light_colour"]
    assert np.allclose(g["emission"][full], radiance, rtol=1e-5)
    # whatever the network says, a pixel that sees only the emitter gets the emission
    torch.manual_seed(0)
    net = build_generator(GeneratorParams(width=8, depth=2), 8)
    from hybridscene.neural.aov import stack_channels
    gb = torch.from_numpy(stack_channels(g, GeneratorParams().inputs))[None]
    with torch.no_grad():
        pred = net(gb, torch.from_numpy(u.astype(np.float32))[None]) + 5.0  # a large wrong prediction
    out = compose(pred, torch.from_numpy(np.moveaxis(g["emission"], -1, 0))[None],
                  torch.from_numpy(np.moveaxis(g["emitter"], -1, 0))[None])[0].numpy()
    assert np.allclose(np.moveaxis(out, 0, -1)[full], g["emission"][full], rtol=1e-5)
    pt = r.path_traced(u, 4, seed=0)
    inner = full.copy()  # away from the light's edge (the two passes jitter their samples differently)
    inner[1:-1, 1:-1] &= full[:-2, 1:-1] & full[2:, 1:-1] & full[1:-1, :-2] & full[1:-1, 2:]
    inner[[0, -1], :] = inner[:, [0, -1]] = False
    assert inner.sum() > 10 and np.allclose(pt[inner], radiance, rtol=1e-3)


# ---- the worker and the trainer -------------------------------------------------------------------------------

def _tiny_params(**kw):
    from hybridscene.neural.settings import NeuralParams

    base = dict(width=SIZE, height=SIZE, patch=PATCH, gbuffer_spp=1, target_spp=2, validation_patches=2,
                reference_spp=4, steps=3, log_every=1, validate_every=100, checkpoint_every=1, render_timeout_s=40,
                learning_rate=1e-3)
    base.update(kw)
    return NeuralParams(**base)


@pytest.fixture(scope="module")
def worker():
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.training import worker_settings
    from hybridscene.neural.worker import RenderWorker

    p = _tiny_params()
    w = RenderWorker(cornell_source(), str(CORNELL), worker_settings(p, GeneratorParams()), timeout_s=40,
                     start_timeout_s=300, max_retries=2)
    yield w
    w.close()


@pytest.mark.requires_vectorized
def test_worker_crash_and_hang_are_restarted_and_retried(worker):
    from hybridscene.neural.worker import SampleRequest

    def reqs(faults):
        return [SampleRequest(i, [0.1 * (i + 1)] * 8, 0.3, 0.6, seed=100 + i, fault=faults.get(i)) for i in range(3)]

    clean = worker.render(reqs({}))
    before = worker.stats.as_dict()
    got = worker.render(reqs({1: "crash"}))
    after = worker.stats.as_dict()
    assert after["crashes"] == before["crashes"] + 1 and after["restarts"] == before["restarts"] + 1
    assert after["retries"] >= before["retries"] + 1
    for a, b in zip(clean, got):  # nothing lost; seeded renders: the same samples
        assert np.allclose(a["target"], b["target"]) and np.allclose(a["gbuffer"]["normal"], b["gbuffer"]["normal"])
    worker.timeout_s = 8.0  # a hang is noticed after the time-out; the cached kernels make the retry quick
    got = worker.render(reqs({0: "hang"}))
    assert worker.stats.timeouts == 1 and worker.stats.restarts == before["restarts"] + 2
    assert np.allclose(got[0]["target"], clean[0]["target"])
    worker.timeout_s = 40.0


@pytest.mark.requires_vectorized
def test_nan_patch_is_dropped_and_counted(worker, tmp_path):
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.training import GeneratorTrainer

    scene = parse_variable_scene(cornell_source(), CORNELL)
    tr = GeneratorTrainer(scene, _tiny_params(), GeneratorParams(width=16, depth=2),
                          ExplorationParams(chains=3, warmup=100), tmp_path, worker=worker)
    state0 = tr.chains.state[1].copy()
    out = tr.train_step(faults={1: "nan"})
    assert tr.counts["dropped_nan"] == 1 and out["new"] == 2 and np.isfinite(out["loss"])
    assert np.array_equal(tr.chains.state[1], state0) and tr.chains.proposed[1] == 0
    assert len(tr.buffer) == 2


@pytest.mark.requires_vectorized
@pytest.mark.parametrize("average", [0.0, 0.5])
def test_training_resumes_from_its_checkpoint(worker, tmp_path, average):
    """A run stopped after 2 steps and resumed to 4 ends where a straight run of 4 ends: the network, its weights'
    average (weight_average), the chains and the counts."""
    torch = pytest.importorskip("torch")
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.training import GeneratorTrainer

    scene = parse_variable_scene(cornell_source(), CORNELL)
    gen, expl = GeneratorParams(width=16, depth=2), ExplorationParams(chains=3, warmup=3)
    GeneratorTrainer(scene, _tiny_params(steps=2, weight_average=average), gen, expl, tmp_path / "a",
                     worker=worker).run()
    resumed = GeneratorTrainer(scene, _tiny_params(steps=4, weight_average=average), gen, expl, tmp_path / "a",
                               worker=worker)
    assert resumed.step == 2
    resumed.run()
    straight = GeneratorTrainer(scene, _tiny_params(steps=4, weight_average=average), gen, expl, tmp_path / "b",
                                worker=worker)
    straight.run()
    for net in ("model", "average"):
        for (k, a), b in zip(getattr(resumed, net).state_dict().items(),
                             getattr(straight, net).state_dict().values()):
            assert torch.allclose(a, b, atol=1e-6), (net, k)
    assert (resumed.average is resumed.model) == (average == 0.0)
    assert np.array_equal(resumed.chains.state, straight.chains.state)
    assert resumed.counts == straight.counts


@pytest.mark.requires_vectorized
def test_cosine_learning_rate_follows_the_runs_progress(worker, tmp_path):
    """``learning_rate_decay: cosine`` lowers Adam's rate from learning_rate to 0 over the run, by steps or by the
    time budget, whichever is further along; ``constant`` keeps it; a step trains at the rate of its start."""
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.training import GeneratorTrainer

    scene = parse_variable_scene(cornell_source(), CORNELL)
    gen, expl = GeneratorParams(width=16, depth=2), ExplorationParams(chains=2, warmup=100)
    constant = GeneratorTrainer(scene, _tiny_params(steps=10), gen, expl, tmp_path / "c", worker=worker)
    constant.step = 5
    assert constant.learning_rate() == 1e-3
    tr = GeneratorTrainer(scene, _tiny_params(steps=10, time_budget_s=100.0, learning_rate_decay="cosine"), gen,
                          expl, tmp_path / "d", worker=worker)
    assert tr.learning_rate() == pytest.approx(1e-3)
    tr.step = 5
    assert tr.learning_rate() == pytest.approx(0.5e-3)
    tr.seconds = 75.0  # the time budget is further along than the steps
    assert tr.learning_rate() == pytest.approx(1e-3 * 0.5 * (1 + np.cos(0.75 * np.pi)))
    tr.seconds, tr.step = 200.0, 12
    assert tr.learning_rate() == 0.0
    tr.seconds, tr.step = 0.0, 2
    expected = tr.learning_rate()
    tr.train_step()
    assert tr.opt.param_groups[0]["lr"] == pytest.approx(expected) and expected < 1e-3


def test_eta_is_bounded_by_the_time_budget(worker, tmp_path):
    """The progress line's ETA: the steps left at the seconds per step so far, at most the time budget left."""
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.training import GeneratorTrainer

    scene = parse_variable_scene(cornell_source(), CORNELL)
    gen, expl = GeneratorParams(width=16, depth=2), ExplorationParams(chains=2, warmup=100)
    tr = GeneratorTrainer(scene, _tiny_params(steps=1000, time_budget_s=100.0), gen, expl, tmp_path / "e",
                          worker=worker)
    tr.step, tr.seconds = 10, 20.0
    assert tr.eta_seconds() == pytest.approx(80.0)  # 990 steps at 2 s would be 1980 s
    tr.seconds = 150.0
    assert tr.eta_seconds() == 0.0
    untimed = GeneratorTrainer(scene, _tiny_params(steps=1000), gen, expl, tmp_path / "f", worker=worker)
    untimed.step, untimed.seconds = 10, 20.0
    assert untimed.eta_seconds() == pytest.approx(1980.0)


def test_timer_does_not_charge_a_block_for_threads_still_spinning_before_it():
    """A thread that burns 40 ms of CPU (as Dr.Jit's workers do after a launch) before a timed block: the block
    starts once the process is idle (neural.measure.settle), so its CPU seconds are its own: a block that sleeps
    then costs about nothing, and a block's own work is counted."""
    import threading
    import time

    from hybridscene.neural.measure import Timer

    def spin(cpu_seconds):  # busy until this thread has used cpu_seconds (a descheduled thread spins longer)
        t0 = time.thread_time()
        while time.thread_time() - t0 < cpu_seconds:
            pass

    thread = threading.Thread(target=spin, args=(0.04,))
    thread.start()
    with Timer() as idle:
        time.sleep(0.01)  # without the settling the spinning thread's 10 ms were charged here
    thread.join()
    assert idle.cpu < 0.004
    with Timer() as busy:
        spin(0.03)
    assert busy.cpu >= 0.03 and busy.wall >= 0.03


def test_weight_average_is_an_ema_and_is_what_the_weights_file_holds(worker, tmp_path):
    """weight_average d: each step moves the average towards the trained weights by 1 - min(d, (1 + t) / (10 + t));
    weights.pt holds the average, not the last step's weights."""
    torch = pytest.importorskip("torch")
    from hybridscene.neural.generator import GeneratorParams
    from hybridscene.neural.training import GeneratorTrainer, load_generator

    scene = parse_variable_scene(cornell_source(), CORNELL)
    gen, expl = GeneratorParams(width=16, depth=2), ExplorationParams(chains=2, warmup=100)
    tr = GeneratorTrainer(scene, _tiny_params(weight_average=0.99), gen, expl, tmp_path / "w", worker=worker)
    with torch.no_grad():
        for a, w in zip(tr.average.parameters(), tr.model.parameters()):
            a.fill_(1.0)
            w.fill_(3.0)
    tr.step = 90  # d_t = min(0.99, 91 / 100) = 0.91
    tr._update_average()
    first = next(tr.average.parameters())
    assert torch.allclose(first, torch.full_like(first, 1.0 + 0.09 * 2.0))
    tr.save_weights(tmp_path / "weights.pt")
    model, _, _ = load_generator(tmp_path / "weights.pt")
    assert torch.allclose(next(model.parameters()), first)  # the average (1.18), not the trained weights (3)
