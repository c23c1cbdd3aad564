"""Structure from motion on small images rendered here in numpy: a textured box room seen from 8 cameras.

Hard cases: an unrelated photo, a blank photo, exact duplicates, too few images, and the stage scripts
end to end (including failing without partial outputs).
"""

from __future__ import annotations

import json
import logging
import shutil

import numpy as np
import pytest

from hybridscene.core.cameras import Camera, intrinsics_from_fov, load_cameras, look_at, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import read_photo, write_photo
from hybridscene.core.mesh_io import read_ply
from hybridscene.geometry.align import align_cameras, camera_errors, transform_cameras
from hybridscene.geometry.colmap_utils import (SfmParams, find_duplicates, ladder_steps, model_summary, run_ladder,
                                                 run_sfm)



class FakeRunner:
    """Stands in for one SfM step: registers ``counts[k]`` images at step k (None: builds no model), with
    ``densities[k]`` observations per image and megapixel (default 5000, above the ladder's target)."""

    def __init__(self, counts, densities=None):
        self.counts, self.calls, self.discarded = counts, [], []
        self.densities = densities or [5000.0] * len(counts)

    def __call__(self, k, peak, features):
        self.calls.append((k, peak, features))
        if self.counts[k] is None:
            raise PipelineError("COLMAP could not initialise a reconstruction")
        return self.counts[k], self.densities[k], f"model{k}"

    def discard(self, payload):
        self.discarded.append(payload)


STEPS = [(0.0067, 8192), (0.004, 8192), (0.002, 16384), (0.001, 16384)]


def test_ladder_stops_at_the_first_step_that_reaches_the_target(caplog):
    run = FakeRunner([2, None, 20, 21])
    with caplog.at_level(logging.INFO, logger="hybridscene.geometry.colmap_utils"):
        chosen, payload, attempts = run_ladder(STEPS, run, 21, 0.9, 1500, discard=run.discard)
    assert (chosen, payload) == (2, "model2")
    assert run.calls == [(0, 0.0067, 8192), (1, 0.004, 8192), (2, 0.002, 16384)]  # step 3 never runs
    assert [(a.step, a.registered, a.total) for a in attempts] == [(0, 2, 21), (1, 0, 21), (2, 20, 21)]
    assert "could not initialise" in attempts[1].error and attempts[0].error == "" and attempts[2].seconds >= 0
    assert run.discarded == ["model0"]  # the fresh state of a step replaces the worse one
    steps_logged = [r.getMessage() for r in caplog.records if "feature ladder step" in r.getMessage()]
    assert len(steps_logged) == 3 and "step 0 (configured setting)" in steps_logged[0]
    assert "step 2 (retry 2 of 3): peak_threshold 0.002, max_num_features 16384: 20 of 21" in steps_logged[2]
    assert attempts[2].to_dict() == {"step": 2, "peak_threshold": 0.002, "max_num_features": 16384,
                                     "registered": 20, "observations_per_mpx": 5000.0, "total": 21,
                                     "seconds": round(attempts[2].seconds, 3), "error": ""}


def test_ladder_goes_on_while_the_registered_views_are_sparsely_observed():
    # toy_lowtex at 640x480 (measured): 0.002 registers every view with 490 observations per image and
    # megapixel and 0.35 deg rotation error, 0.001 with 6100 and 0.038 deg.
    run = FakeRunner([3, 15, 42, 42], [100.0, 300.0, 490.0, 6100.0])
    chosen, payload, attempts = run_ladder(STEPS, run, 42, 0.9, 1500, discard=run.discard)
    assert (chosen, payload) == (3, "model3") and len(run.calls) == 4
    assert attempts[2].registered == 42 and attempts[2].observations_per_mpx == 490.0
    run = FakeRunner([42, 42, 42, 42], [400.0, 900.0, 700.0, 300.0])  # none dense enough: the densest of the most
    assert run_ladder(STEPS, run, 42, 0.9, 1500, discard=run.discard)[:2] == (1, "model1")
    assert run_ladder(STEPS, FakeRunner([42, 42, 42, 42], [400.0] * 4), 42, 0.9, 0.0)[0] == 0  # criterion off


def test_ladder_first_step_success_runs_nothing_else():
    run = FakeRunner([21, 21, 21, 21])
    chosen, payload, attempts = run_ladder(STEPS, run, 21, 0.9, 1500, discard=run.discard)
    assert chosen == 0 and payload == "model0" and len(run.calls) == 1 and len(attempts) == 1 and not run.discarded


def test_ladder_keeps_the_best_when_none_reaches_the_target(caplog):
    run = FakeRunner([5, 12, 12, 9])
    with caplog.at_level(logging.WARNING, logger="hybridscene.geometry.colmap_utils"):
        chosen, payload, attempts = run_ladder(STEPS, run, 21, 0.9, 1500, discard=run.discard)
    assert (chosen, payload) == (1, "model1")  # the most registered, the earliest on equal counts and density
    assert len(attempts) == 4 and sorted(run.discarded) == ["model0", "model2", "model3"]
    assert any("keeping step 1 (peak_threshold 0.004" in r.getMessage() for r in caplog.records)
    run = FakeRunner([None, None, None, None])
    assert run_ladder(STEPS, run, 21, 0.9)[:2] == (None, None)


def test_ladder_steps_from_the_config():
    assert ladder_steps(SfmParams()) == [(0.02 / 3, 8192), (0.004, 8192), (0.002, 16384), (0.001, 16384)]
    assert ladder_steps(SfmParams(adapt_peak_thresholds=[], adapt_max_num_features=[])) == [(0.02 / 3, 8192)]
    with pytest.raises(PipelineError, match="same length"):
        ladder_steps(SfmParams(adapt_peak_thresholds=[0.001], adapt_max_num_features=[]))
    with pytest.raises(PipelineError, match="must be > 0"):
        ladder_steps(SfmParams(adapt_peak_thresholds=[0.0], adapt_max_num_features=[100]))


pycolmap = pytest.importorskip("pycolmap")

ROOM_MIN = np.array([-2.0, 0.0, -2.0])
ROOM_MAX = np.array([2.0, 3.0, 2.0])
WIDTH, HEIGHT, N_VIEWS = 240, 180, 8


def value_noise(u, v, lattice, freq):
    """Smooth value noise (smoothstep-interpolated random lattice, wrapping) at (u, v) metres -> (N, 3)."""
    n = lattice.shape[0]
    x, y = u * freq, v * freq
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    fx, fy = (fx * fx * (3 - 2 * fx))[:, None], (fy * fy * (3 - 2 * fy))[:, None]

    def g(a, b):
        return lattice[a % n, b % n]

    top = g(x0, y0) * (1 - fx) + g(x0 + 1, y0) * fx
    bottom = g(x0, y0 + 1) * (1 - fx) + g(x0 + 1, y0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def render_room(cam: Camera, seed: int, supersample: int = 2) -> np.ndarray:
    """(H, W, 3) uint8 view of the inside of ROOM with multi-scale coloured noise on each of its 6 walls.

    Rays go through the pixel positions (j + o, i + o) with o in (0, 1): the centre of pixel [0, 0] is
    (0.5, 0.5), as in docs/conventions.md.
    """
    rng = np.random.default_rng(seed)
    freqs, weights = (1.5, 4.0, 10.0, 24.0), (0.35, 0.3, 0.22, 0.13)
    lattices = [[rng.random((64, 64, 3)) for _ in freqs] for _ in range(6)]
    jj, ii = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    image = np.zeros((cam.height * cam.width, 3))
    for oy in (np.arange(supersample) + 0.5) / supersample:
        for ox in (np.arange(supersample) + 0.5) / supersample:
            d = cam.pixel_rays(np.stack([jj.ravel() + ox, ii.ravel() + oy], axis=1))
            bound = np.where(d > 0, ROOM_MAX, ROOM_MIN)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_axis = np.where(np.abs(d) > 1e-12, (bound - cam.center) / d, np.inf)
            axis = np.argmin(t_axis, axis=1)  # inside a box the first wall hit is the nearest one
            rows = np.arange(len(d))
            p = cam.center + t_axis[rows, axis][:, None] * d
            face = 2 * axis + (d[rows, axis] > 0)
            for f in range(6):
                m = face == f
                if m.any():
                    u, v = (p[m, k] for k in range(3) if k != f // 2)
                    image[m] += sum(w * value_noise(u, v, lat, fr) for w, lat, fr in zip(weights, lattices[f], freqs))
    image = (image / supersample**2 - 0.5) * 2.2 + 0.5  # stretch the contrast
    return np.clip(np.round(image * 255), 0, 255).astype(np.uint8).reshape(cam.height, cam.width, 3)


def room_cameras() -> list[Camera]:
    """N_VIEWS cameras on an arc looking at the far corner region of the room (several walls in view)."""
    K = intrinsics_from_fov(WIDTH, HEIGHT, 70.0)
    cams = []
    for k in range(N_VIEWS):
        a = np.radians(-35 + 70 * k / (N_VIEWS - 1))
        eye = [0.6 * np.sin(a), 1.4 + 0.1 * np.cos(3 * a), -0.6 + 0.3 * np.cos(a)]
        R, t = look_at(eye, [np.sin(a) + 0.4, 1.3, 2.0])
        cams.append(Camera(f"v{k:03d}", WIDTH, HEIGHT, K, R, t))
    return cams


@pytest.fixture(scope="session")
def room(tmp_path_factory):
    """Folder with v000..v007.png (the room), odd.png (another room), blank.png; and the true cameras."""
    folder = tmp_path_factory.mktemp("room")
    cams = room_cameras()
    for c in cams:
        write_photo(folder / f"{c.name}.png", render_room(c, seed=1))
    write_photo(folder / "odd.png", render_room(cams[3], seed=99))
    write_photo(folder / "blank.png", np.full((HEIGHT, WIDTH, 3), 128, np.uint8))
    return folder, cams


@pytest.fixture(scope="session")
def room_sfm(room, tmp_path_factory):
    folder, cams = room
    result = run_sfm(folder, [f"{c.name}.png" for c in cams], tmp_path_factory.mktemp("work"), SfmParams())
    return result


def aligned_errors(result, truth):
    sim = align_cameras(result.cameras, truth)
    return camera_errors(transform_cameras(sim, result.cameras), truth)


def test_full_registration(room, room_sfm):
    _, truth = room
    r = room_sfm
    assert [c.name for c in r.cameras] == [c.name for c in truth] and r.unregistered == []
    assert r.matcher == "exhaustive"
    errors = aligned_errors(r, truth)
    assert errors["summary"]["rotation_deg"]["max"] < 0.5
    assert errors["summary"]["position_fraction"]["max"] < 0.01
    assert errors["summary"]["focal_rel"]["max"] < 0.01
    assert 0 < r.mean_reprojection_error < 1.0
    assert len(r.points) > 200 and r.points.shape[1] == 3
    assert r.colors.dtype == np.uint8 and r.colors.shape == r.points.shape
    assert r.track_lengths.min() >= 2 and len(r.track_lengths) == len(r.points)
    for c in r.cameras:  # undistorted pinhole cameras with the principal point at the image centre
        assert c.K[0, 2] == pytest.approx(c.width / 2) and c.K[1, 2] == pytest.approx(c.height / 2)
        assert abs(c.width - WIDTH) <= 4 and abs(c.height - HEIGHT) <= 4
    assert r.reconstruction.camera(1).model_name in ("PINHOLE", "SIMPLE_PINHOLE")


def test_deterministic_and_sequential_matcher(room, room_sfm, tmp_path):
    folder, truth = room
    names = [f"{c.name}.png" for c in truth]
    again = run_sfm(folder, names, tmp_path / "again", SfmParams())
    for a, b in zip(again.cameras, room_sfm.cameras):
        assert np.array_equal(a.R, b.R) and np.array_equal(a.t, b.t) and np.array_equal(a.K, b.K)
    assert np.array_equal(again.points, room_sfm.points)
    seq = run_sfm(folder, names, tmp_path / "seq", SfmParams(exhaustive_max_images=4, sequential_overlap=3))
    assert seq.matcher == "sequential" and seq.unregistered == []
    assert aligned_errors(seq, truth)["summary"]["rotation_deg"]["max"] < 0.5


def test_colmap_pixel_centre_convention():
    """COLMAP's SIFT puts a blob centred at (x0, y0) in our convention (pixel [0, 0] centre at (0.5, 0.5))
    at (x0, y0): no half-pixel offset between COLMAP keypoints and our intrinsics."""
    x0, y0 = 30.0, 22.0
    jj, ii = np.meshgrid(np.arange(64) + 0.5, np.arange(64) + 0.5)
    blob = 1 - np.exp(-((jj - x0) ** 2 + (ii - y0) ** 2) / (2 * 2.5**2))
    options = pycolmap.FeatureExtractionOptions()
    options.num_threads = 1
    extractor = pycolmap.FeatureExtractor.create(options, pycolmap.Device.cpu)
    keypoints, _ = extractor.extract_from_uint8_array(np.round(255 * blob).astype(np.uint8))
    xy = np.asarray(pycolmap.keypoints_to_matrix(keypoints))[:, :2]
    assert len(xy) >= 1 and np.allclose(xy, [x0, y0], atol=0.05)


def test_unrelated_and_blank_photos_are_unregistered(room, tmp_path):
    folder, cams = room
    names = [f"{c.name}.png" for c in cams] + ["odd.png", "blank.png"]
    r = run_sfm(folder, names, tmp_path / "work", SfmParams(max_unregistered_fraction=0.2))
    assert r.unregistered == ["blank", "odd"]
    assert [c.name for c in r.cameras] == [c.name for c in cams]
    assert aligned_errors(r, cams)["summary"]["rotation_deg"]["max"] < 0.5
    # 8 of 10 is below the ladder's 90% target: every step ran, none registered more; the densest is kept.
    assert [a.registered for a in r.attempts] == [8, 8, 8, 8]
    densest = max(range(4), key=lambda k: (r.attempts[k].observations_per_mpx, -k))
    assert r.chosen == densest
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == [f"step{densest}", "undistorted"]
    no_ladder = SfmParams(max_unregistered_fraction=0.0, adapt_peak_thresholds=[], adapt_max_num_features=[])
    with pytest.raises(PipelineError, match=r"2 of 10 images not registered.*\['blank', 'odd'\]; best of 1 SIFT"):
        run_sfm(folder, names, tmp_path / "work", no_ladder)


def test_blank_images_only(tmp_path):
    # Different grey levels: identical blank images would be caught earlier, as duplicates.
    for k in range(3):
        write_photo(tmp_path / f"b{k}.png", np.full((HEIGHT, WIDTH, 3), 60 + 40 * k, np.uint8))
    with pytest.raises(PipelineError, match="could not initialise a reconstruction"):
        run_sfm(tmp_path, [f"b{k}.png" for k in range(3)], tmp_path / "work", SfmParams())


def test_exact_duplicates_get_the_pose_of_their_original(room, room_sfm, tmp_path):
    folder, cams = room
    # Same pixels, other file: the duplicate is found by content (PNG bytes may differ).
    write_photo(tmp_path / "v003_copy.png", read_photo(folder / "v003.png"))
    for c in cams:
        shutil.copyfile(folder / f"{c.name}.png", tmp_path / f"{c.name}.png")
    names = [f"{c.name}.png" for c in cams] + ["v003_copy.png"]
    assert find_duplicates(tmp_path, names) == {"v003_copy.png": "v003.png"}
    r = run_sfm(tmp_path, names, tmp_path / "work", SfmParams())
    assert r.duplicates == {"v003_copy": "v003"} and r.unregistered == []
    by_name = {c.name: c for c in r.cameras}
    assert np.array_equal(by_name["v003_copy"].R, by_name["v003"].R)
    assert np.array_equal(by_name["v003_copy"].t, by_name["v003"].t)
    assert (tmp_path / "work" / "undistorted" / "images" / "v003_copy.png").is_file()
    # The rest of the reconstruction is unaffected (same images through COLMAP as without the copy).
    assert aligned_errors(r, cams)["summary"]["rotation_deg"]["max"] < 0.5


def test_too_few_images(room, tmp_path):
    folder, cams = room
    with pytest.raises(PipelineError, match="at least 3 images, got 1"):
        run_sfm(folder, ["v000.png"], tmp_path / "work", SfmParams())
    with pytest.raises(PipelineError, match="at least 3 distinct images"):
        for k in range(3):
            shutil.copyfile(folder / "v000.png", tmp_path / f"same{k}.png")
        run_sfm(tmp_path, [f"same{k}.png" for k in range(3)], tmp_path / "work", SfmParams())
    with pytest.raises(PipelineError, match="not found"):
        run_sfm(folder, ["v000.png", "v001.png", "missing.png"], tmp_path / "work", SfmParams())


def test_stages_end_to_end(room, tmp_path, load_stage):
    folder, cams = room
    views = tmp_path / "views.json"
    views.write_text(json.dumps({"train": [c.name for c in cams[:7]], "heldout": [cams[7].name]}))
    truth = tmp_path / "gt" / "cameras.json"
    save_cameras(truth, cams)
    out = tmp_path / "sfm"
    run_stage, eval_stage = load_stage("run_sfm"), load_stage("evaluate_sfm")
    run_stage.main(images=str(folder), views=str(views), cameras=str(out / "cameras.json"),
                   points=str(out / "points.ply"), model=str(out / "model"), params=SfmParams(),
                   attempts=str(out / "attempts.json"))
    est = load_cameras(out / "cameras.json")
    assert [c.name for c in est] == [c.name for c in cams[:7]]
    ply = read_ply(out / "points.ply")
    assert len(ply.vertices) > 100 and ply.colors_srgb is not None
    assert {"cameras.bin", "images.bin", "points3D.bin", "images"} <= {p.name for p in (out / "model").iterdir()}
    assert model_summary(out / "model")["num_registered"] == 7
    assert sorted(p.name for p in out.iterdir()) == ["attempts.json", "cameras.json", "model", "points.ply"]
    ladder = json.loads((out / "attempts.json").read_text())
    assert [a["step"] for a in ladder["attempts"]] == [0] and ladder["chosen"]["registered"] == 7
    assert ladder["chosen"]["peak_threshold"] == pytest.approx(0.02 / 3) and ladder["target_fraction"] == 0.9

    report, aligned = tmp_path / "report" / "sfm.json", out / "cameras_aligned.json"
    eval_stage.main(cameras=str(out / "cameras.json"), truth=str(truth), views=str(views), report=str(report),
                    aligned=str(aligned), params=eval_stage.EvalSfmParams(), model=str(out / "model"),
                    attempts=str(out / "attempts.json"))
    rep = json.loads(report.read_text())
    assert rep["sift_setting"] == ladder["chosen"] and rep["sift_attempts"] == ladder["attempts"]
    assert rep["registered"] == 7 and rep["total"] == 7 and rep["unregistered"] == []
    assert rep["rotation_error_deg"]["max"] < 0.5 and rep["position_error_fraction"]["max"] < 0.01
    assert rep["metric_scale_source"] == "ground-truth alignment" and rep["metres_per_sfm_unit"] > 0
    assert 0 < rep["reprojection_error_px"] < 1
    moved = {c.name: c for c in load_cameras(aligned)}
    assert sorted(moved) == [c.name for c in cams]
    assert np.allclose(moved["v007"].R, cams[7].R) and np.allclose(moved["v007"].t, cams[7].t)  # held out: truth
    assert np.linalg.norm(moved["v000"].center - cams[0].center) < 0.02

    # A failing run (too many unregistered views) leaves no partial outputs at the final paths.
    views.write_text(json.dumps({"train": [c.name for c in cams] + ["odd", "blank"], "heldout": []}))
    fail = tmp_path / "fail"
    with pytest.raises(PipelineError, match="not registered"):
        run_stage.main(images=str(folder), views=str(views), cameras=str(fail / "cameras.json"),
                       points=str(fail / "points.ply"), model=str(fail / "model"), params=SfmParams())
    assert not fail.exists() or list(fail.iterdir()) == []


# ------------------------------------------------------------------ the low-contrast toy room (Mitsuba)

LOWTEX_ARC = ["view_000", "view_001", "view_002", "view_003", "view_004", "view_005", "view_006", "view_008",
              "view_009", "view_010"]  # consecutive train views of the 48-view ring, 7.5 degrees apart


@pytest.fixture(scope="module")
def lowtex_arc(tmp_path_factory):
    """toy_lowtex at its tiny configuration (config/config.yaml: 320x240, 8 spp), rendered through the
    build_toy_scene and render_view stages for the 10 views of LOWTEX_ARC; and their true cameras."""
    import yaml

    from conftest import REPO, load_stage_module
    from hybridscene.data.scenes import resolve_description

    scene = yaml.safe_load((REPO / "config/config.yaml").read_text())["scenes"]["toy_lowtex_tiny"]
    root = tmp_path_factory.mktemp("lowtex")
    desc_path = root / "description.yaml"
    desc_path.write_text(yaml.safe_dump(resolve_description(REPO / scene["description"], scene["overrides"])))
    build, render = load_stage_module("build_toy_scene"), load_stage_module("render_view")
    gt = {k: str(root / "gt" / f) for k, f in (("mesh", "mesh.ply"), ("atlas", "atlas.exr"),
                                                 ("cameras", "cameras.json"))}
    build.main(description=str(desc_path), views=str(root / "views.json"), params=build.Params(), **gt)
    assert set(LOWTEX_ARC) <= set(json.loads((root / "views.json").read_text())["train"])
    render.main(description=str(desc_path), view=list(LOWTEX_ARC), params=render.Params(), **gt,  # one batch
                image=[str(root / "images" / f"{v}.png") for v in LOWTEX_ARC],
                gt=[str(root / "gt" / f"{v}.exr") for v in LOWTEX_ARC],
                meta=[str(root / "meta" / f"{v}.json") for v in LOWTEX_ARC])
    truth = {c.name: c for c in load_cameras(gt["cameras"])}
    return root, [truth[v] for v in LOWTEX_ARC]


def relative_rotation_errors_deg(est, truth):
    """Angle (degrees) of R_i R_j^T (estimated) against the truth for consecutive views: no alignment."""
    out = []
    for (a, b), (ta, tb) in zip(zip(est, est[1:]), zip(truth, truth[1:])):
        d = (a.R @ b.R.T) @ (ta.R @ tb.R.T).T
        out.append(np.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1, 1))))
    return np.array(out)


@pytest.mark.requires_vectorized
def test_lowtex_scene_registers_through_the_ladder(lowtex_arc, tmp_path):
    """Faint textures: the default SIFT threshold registers too few views, a lower step of the ladder all.

    Measured (10 views 320x240, 8 spp; 50 s to 2 min on 2 shared cores, nearly all of it rendering):
    default 0.0067 registers 6 of 10, 0.004 7, 0.002 all 10 but with 904 observations per image and
    megapixel (below the 1500 target: rotation max 1.44 deg, position max 0.52% of the extent), 0.001 all 10
    with 2372 (the winner; 5 s for the four steps): after the Sim3 on the centres rotation error mean
    0.57 deg, max 0.69 (a short arc: the relative rotations of consecutive views are off by 0.14 deg on
    average, 0.28 at most), position max 0.28% of the extent."""
    root, truth = lowtex_arc
    r = run_sfm(root / "images", [f"{v}.png" for v in LOWTEX_ARC], tmp_path / "work", SfmParams())
    steps = [(a.step, a.registered) for a in r.attempts]
    assert r.attempts[0].registered < 9, steps  # the default alone fails (max_unregistered_fraction 0.1)
    assert r.chosen > 0 and r.attempts[r.chosen].registered == 10 and len(r.attempts) == r.chosen + 1, steps
    assert r.attempts[r.chosen].peak_threshold < SfmParams().sift_peak_threshold
    assert [c.name for c in r.cameras] == LOWTEX_ARC and r.unregistered == []
    errors = aligned_errors(r, truth)["summary"]
    assert r.attempts[r.chosen].observations_per_mpx >= SfmParams().adapt_min_observations_per_mpx
    assert errors["rotation_deg"]["max"] < 1.2 and errors["position_fraction"]["max"] < 0.006, errors
    assert relative_rotation_errors_deg(r.cameras, truth).max() < 0.5
