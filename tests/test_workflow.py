"""The Snakemake workflow: lint, config validation, the tiny toy scene end to end, and reruns."""

from __future__ import annotations

import json
import re
import subprocess

import pytest
import yaml
from conftest import REPO
from tiny_pipeline import TARGET, TARGETS, snakemake

# Thresholds of the tiny configuration (14 train views 320x240, 8 spp, depth at 160x120), measured with
# margin: within 1% 0.60, within 5% 0.96, completeness 0.23, F-score 0.54 (precision 0.99, recall 0.37),
# held-out PSNR 22.1 dB raw / 23.8 dB with gain. The default toy scene does much better (closing notes).
MVS_WITHIN_1PCT = 0.5
MVS_WITHIN_5PCT = 0.9
MVS_COMPLETENESS = 0.15
MESH_FSCORE = 0.45
TEXTURE_PSNR_GAIN_DB = 21.0


def planned_jobs(res: subprocess.CompletedProcess) -> dict[str, int]:
    """Rule -> job count from the 'Job stats' table of a dry run."""
    jobs = {}
    text = res.stdout + res.stderr
    table = text[text.index("Job stats:"):] if "Job stats:" in text else ""
    for line in table.splitlines()[3:]:
        m = re.match(r"^(\w+)\s+(\d+)$", line.strip())
        if m and m.group(1) != "total":
            jobs[m.group(1)] = int(m.group(2))
    return jobs


def test_lint_is_clean(tmp_path):
    res = snakemake(tmp_path, "--lint", check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Lints for" not in res.stdout + res.stderr, res.stdout + res.stderr


def test_unknown_config_key_is_an_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"sfm": {"max_num_feature": 100}}))
    res = snakemake(tmp_path, "-n", "--configfile", str(REPO / "config/config.yaml"), str(bad), check=False)
    assert res.returncode != 0
    assert "max_num_feature" in res.stdout + res.stderr


def test_dry_run_plans_one_job_per_batch_of_views(tmp_path):
    res = snakemake(tmp_path, "-n", TARGET)
    jobs = planned_jobs(res)
    # 16 views, every 8th held out: SfM needs the 14 training views, rendered 8 per job (render.views_per_job):
    # view_000-view_007 and view_008-view_015.
    renders = {k: v for k, v in jobs.items() if k.startswith("render_toy_views_")}
    assert renders == {"render_toy_views_toy_tiny_000": 1, "render_toy_views_toy_tiny_001": 1}, jobs
    assert jobs["run_sfm"] == 1 and jobs["evaluate_sfm"] == 1, jobs


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_tiny_toy_end_to_end(tiny_run):
    report = json.loads((tiny_run / TARGET).read_text())
    views = json.loads((tiny_run / "results/toy_tiny/capture/views.json").read_text())
    assert report["registered"] == len(views["train"])
    # Measured on this configuration (14 views 320x240, 8 spp): rotation max ~0.47 deg, mean ~0.25 deg,
    # position max ~0.25% of the extent (the default 48-view 640x480 scene reaches 0.04 deg / 0.03%).
    assert report["rotation_error_deg"]["max"] < 1.0
    assert report["rotation_error_deg"]["mean"] < 0.5
    assert report["position_error_fraction"]["max"] < 0.01
    assert report["focal_error_rel"]["max"] < 0.01
    assert report["reprojection_error_px"] < 0.5
    # The rich toy textures register with the configured SIFT setting: the feature ladder adds no step.
    assert report["sift_setting"]["step"] == 0 and len(report["sift_attempts"]) == 1
    aligned = json.loads((tiny_run / "results/toy_tiny/sfm/cameras_aligned.json").read_text())
    assert {v["name"] for v in aligned["views"]} == set(views["train"] + views["heldout"])


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_tiny_toy_dense_geometry_and_texture(tiny_run):
    mvs = json.loads((tiny_run / "results/toy_tiny/report/mvs.json").read_text())
    depth = mvs["depth"]["summary"]
    assert depth["n_views"] == 14
    # Measured on this configuration (see the closing notes), with margin.
    assert depth["within_1pct"] > MVS_WITHIN_1PCT
    assert depth["within_5pct"] > MVS_WITHIN_5PCT
    assert depth["completeness"] > MVS_COMPLETENESS
    assert mvs["mesh"]["fscore"] > MESH_FSCORE
    texture = json.loads((tiny_run / "results/toy_tiny/report/texture.json").read_text())
    assert len(texture["views"]) == 2
    assert texture["mean"]["psnr_gain"] > TEXTURE_PSNR_GAIN_DB
    mesh = tiny_run / "results/toy_tiny/mesh"
    assert (mesh / "textured.obj").read_text().count("\nvt ") > 100
    assert (mesh / "textured.png").stat().st_size > 1000


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_tiny_toy_material_atlas(tiny_run, tmp_path):
    """The headline target on the tiny run (in a copy: the shared run stays as it is): statistics, per-view
    prediction with the shipped weights and the texture-space merge -> atlas.exr and mesh.ply with uv; maps in
    [0, 1], most texels seen, the atlas's diffuse on the order of the true views' diffuse."""
    import shutil

    import numpy as np

    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.image_io import read_atlas, read_ground_truth
    from hybridscene.core.mesh_io import read_ply

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run, symlinks=True)
    res = snakemake(run, "--cores", "2", "results/toy_tiny/atlas.exr")
    assert "merge_materials" in res.stdout + res.stderr
    atlas = read_atlas(run / "results/toy_tiny/atlas.exr", coverage=True)
    for m in (atlas.diffuse, atlas.specular, atlas.roughness):
        assert np.isfinite(m).all() and m.min() >= 0 and m.max() <= 1
    assert (atlas.coverage > 0).mean() > 0.3
    mesh = read_ply(run / "results/toy_tiny/mesh.ply")
    assert mesh.uv is not None and len(mesh.faces) > 100
    truth = [read_ground_truth(run / f"results/toy_tiny/capture/gt/{c.name}.exr", c)
             for c in load_cameras(run / "results/toy_tiny/capture/gt/cameras.json")[:4]]
    true_d = np.median(np.concatenate([t.diffuse[t.valid] for t in truth]))
    est_d = np.median(atlas.diffuse[atlas.coverage > 0])
    assert 0.5 * true_d < est_d < 2.0 * true_d, (est_d, true_d)


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_parameter_change_reruns_only_dependents(tiny_run, tmp_path):
    res = snakemake(tiny_run, "-n", *TARGETS)
    assert planned_jobs(res) == {}, "a finished run should plan nothing"
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump({"sfm": {"max_num_features": 4096}}))
    res = snakemake(tiny_run, "-n", TARGET, "--configfile", str(REPO / "config/config.yaml"), str(changed))
    assert planned_jobs(res) == {"run_sfm": 1, "evaluate_sfm": 1}
    changed.write_text(yaml.safe_dump({"texture_mesh": {"max_samples": 8}}))
    res = snakemake(tiny_run, "-n", *TARGETS, "--configfile", str(REPO / "config/config.yaml"), str(changed))
    assert planned_jobs(res) == {"texture_mesh": 1, "evaluate_texture": 1}


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_photo_folder_to_atlas(tiny_run, tmp_path):
    """A `photos` scene (here: the tiny capture's PNGs as if they were photos) runs import -> SfM -> metres, then on
    to the material atlas (MVS, global mesh, textured mesh, statistics, the shipped networks, merge): the user's
    headline target on their own photos, without any ground truth."""
    import shutil

    photos = tmp_path / "photos"
    photos.mkdir()
    images = sorted((tiny_run / "results/toy_tiny/capture/images").glob("*.png"))[:10]
    for img in images:
        shutil.copy(img, photos / f"photo_{img.stem}.png")
    cfg = tmp_path / "photos.yaml"
    cfg.write_text(yaml.safe_dump({"scenes": {"room": {"kind": "photos", "path": str(photos),
                                                        "heldout": [f"photo_{images[-1].stem}"],
                                                        "metres_per_unit": 2.0}}}))
    import hashlib

    def checksums():  # the photo folder is an input: never modified
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(photos.iterdir())}

    before = checksums()
    snakemake(tmp_path, "--cores", "2", "results/room/mvs/cameras.json", "--configfile",
              str(REPO / "config/config.yaml"), str(cfg))
    assert checksums() == before
    cameras = json.loads((tmp_path / "results/room/sfm/cameras.json").read_text())["views"]
    assert len(cameras) == 9 and all(v["name"].startswith("photo_") for v in cameras)
    transform = json.loads((tmp_path / "results/room/mvs/transform.json").read_text())
    assert transform["scale"] == 2.0 and "configured" in transform["source"]

    import numpy as np
    from hybridscene.core.image_io import read_atlas, read_texture
    from hybridscene.core.mesh_io import read_ply

    snakemake(tmp_path, "--cores", "2", "results/room/atlas.exr", "--configfile", str(REPO / "config/config.yaml"),
              str(cfg))
    assert checksums() == before
    atlas = read_atlas(tmp_path / "results/room/atlas.exr", coverage=True)
    texture = read_texture(tmp_path / "results/room/mesh/texture.exr", seen=True)
    assert atlas.diffuse.shape == texture.rgb.shape  # the textured mesh's charts, the same texels
    seen = atlas.coverage > 0
    assert 0.3 < seen.mean() and np.array_equal(seen, seen & texture.seen)
    for m in (atlas.diffuse, atlas.specular, atlas.roughness):
        assert np.isfinite(m).all() and m.min() >= 0.0 and m.max() <= 1.0
    assert atlas.diffuse[seen].std() > 0.01 and atlas.roughness[seen].std() > 0.01  # maps, not constants
    assert read_ply(tmp_path / "results/room/mesh.ply").uv is not None


def test_photo_scene_novel_views_need_cameras(tmp_path):
    """A photo scene has no true cameras: its novel views default to the held-out photos registered into the SfM
    model (register_heldout is planned); with render_novel_view.cameras ('{scene}' replaced) those cameras are
    rendered instead and nothing is registered."""
    import numpy as np
    from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at, save_cameras
    from hybridscene.core.image_io import write_photo

    photos = tmp_path / "photos"
    photos.mkdir()
    rng = np.random.default_rng(0)
    for i in range(4):
        write_photo(photos / f"p{i}.png", rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
    cfg = tmp_path / "photos.yaml"
    cfg.write_text(yaml.safe_dump({"scenes": {"room": {"kind": "photos", "path": str(photos), "heldout": ["p3"]}}}))
    target = "results/room/ibr/raw/hybrid/novel.exr"
    res = snakemake(tmp_path, "-n", target, "--configfile", str(REPO / "config/config.yaml"), str(cfg), check=False)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "register_heldout" in res.stdout
    R, t = look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0])
    save_cameras(tmp_path / "room_novel.json", [Camera("novel", 64, 48, intrinsics_from_fov(64, 48, 60.0), R, t)])
    (tmp_path / "novel.yaml").write_text(yaml.safe_dump(
        {"render_novel_view": {"cameras": str(tmp_path / "{scene}_novel.json")}}))
    res = snakemake(tmp_path, "-n", target, "--configfile", str(REPO / "config/config.yaml"), str(cfg),
                    str(tmp_path / "novel.yaml"), check=False)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "render_novel_view" in res.stdout and "register_heldout" not in res.stdout
