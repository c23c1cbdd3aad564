"""Held-out views registered into the finished SfM model (geometry/colmap_utils.py register_images, rules/dense.smk
register_heldout): unit tests of the pieces, and the tiny toy capture run as a photo scene."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re

import numpy as np
import pytest
import yaml
from conftest import REPO
from tiny_pipeline import snakemake


def test_associate_takes_the_nearest_observation_within_the_radius():
    from hybridscene.geometry.colmap_utils import associate

    observed = np.array([[10.0, 10.0], [20.0, 20.0], [30.0, 5.0]])
    ids = np.array([7, 8, 9])
    keypoints = np.array([[10.3, 9.8, 1.0, 0.0], [25.0, 25.0, 1.0, 0.0], [29.5, 5.4, 2.0, 0.0], [20.0, 21.5, 1, 0]])
    assert associate(keypoints, observed, ids, 1.0).tolist() == [7, -1, 9, -1]
    assert associate(keypoints, observed, ids, 2.0).tolist() == [7, -1, 9, 8]
    assert associate(keypoints[:0], observed, ids, 1.0).tolist() == []
    assert associate(keypoints, observed[:0], ids[:0], 1.0).tolist() == [-1] * 4


def test_distorted_camera_guess_keeps_the_focal_length_and_centres_the_principal_point():
    pycolmap = pytest.importorskip("pycolmap")
    from hybridscene.core.cameras import Camera
    from hybridscene.geometry.colmap_utils import camera_record, distorted_camera_guess

    pinhole = Camera("a", 319, 239, [[227.0, 0, 159.5], [0, 227.0, 119.5], [0, 0, 1]], np.eye(3), np.zeros(3))
    cam = distorted_camera_guess(pinhole, 320, 240, "SIMPLE_RADIAL")
    assert camera_record(cam) == {"model": "SIMPLE_RADIAL", "width": 320, "height": 240,
                                  "params": [pytest.approx(227.0 * 320 / 319), 160.0, 120.0, 0.0]}
    # Without distortion COLMAP's undistorter gives back a pinhole camera of the same focal length.
    und = pycolmap.undistort_camera(pycolmap.UndistortCameraOptions(), cam)
    assert und.model_name == "PINHOLE" and und.params[0] == pytest.approx(cam.params[0])
    assert distorted_camera_guess(pinhole, 640, 480, "OPENCV").params[0] == pytest.approx(227.0 * 640 / 319)


def test_registration_record_names_the_reason():
    from hybridscene.geometry.colmap_utils import Registration

    d = Registration("noise", correspondences=4, inliers=1, reason="too few").to_dict()
    assert d["registered"] is False and d["reason"] == "too few" and d["inlier_ratio"] == 0.25


def _checksums(root):
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
@pytest.mark.requires_vectorized
def test_heldout_photos_register_near_the_true_cameras(tiny_run, tmp_path):
    """The tiny capture as a photo scene, two of its views and a noise image held out: the two register within
    0.5 degrees and 1% of the camera extent of their true cameras (after the Sim(3) that aligns the train cameras to
    the truth); the noise image is reported as not registered without failing the run; the SfM model, its points and
    the metric train cameras are untouched and a rerun gives the same cameras; the IBR evaluation plans the two."""
    import shutil

    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.image_io import write_photo
    from hybridscene.geometry.align import align_cameras, camera_errors, transform_cameras

    photos = tmp_path / "photos"
    photos.mkdir()
    for img in sorted((tiny_run / "results/toy_tiny/capture/images").glob("*.png")):
        shutil.copy(img, photos / f"photo_{img.stem}.png")
    size = load_cameras(tiny_run / "results/toy_tiny/capture/gt/cameras.json")[0]
    write_photo(photos / "noise.png", np.random.default_rng(0).integers(0, 256, (size.height, size.width, 3),
                                                                        dtype=np.uint8))
    heldout = ["photo_view_007", "photo_view_015"]
    cfg = tmp_path / "photos.yaml"
    cfg.write_text(yaml.safe_dump({"scenes": {"room": {"kind": "photos", "path": str(photos),
                                                        "heldout": heldout + ["noise"], "metres_per_unit": 2.0}}}))
    args = ("--configfile", str(REPO / "config/config.yaml"), str(cfg))
    snakemake(tmp_path, "--cores", "2", "results/room/mvs/heldout_cameras.json", *args)
    room = tmp_path / "results/room"
    report = json.loads((room / "sfm/heldout/registration.json").read_text())
    assert report["registered"] == heldout and report["not_registered"] == ["noise"]
    assert "min_inliers" in report["views"]["noise"]["reason"]
    assert "noise" in (room / "logs/register_heldout.log").read_text()
    assert sorted(p.stem for p in (room / "sfm/heldout/images").glob("*.png")) == heldout

    truth = {c.name: c for c in load_cameras(tiny_run / "results/toy_tiny/capture/gt/cameras.json")}
    renamed = {f"photo_{k}": dataclasses.replace(v, name=f"photo_{k}") for k, v in truth.items()}
    train = load_cameras(room / "mvs/cameras.json")
    sim = align_cameras(train, [renamed[c.name] for c in train])
    registered = load_cameras(room / "mvs/heldout_cameras.json")
    assert [c.name for c in registered] == heldout
    errors = camera_errors(transform_cameras(sim, registered), list(renamed.values()))
    print("held-out pose errors:", json.dumps(errors["per_view"], indent=1))
    for name, e in errors["per_view"].items():
        assert e["rotation_deg"] < 0.5 and e["position_fraction"] < 0.01, (name, e)
    train_img = load_cameras(room / "sfm/cameras.json")[0]
    for c in load_cameras(room / "sfm/heldout/cameras.json"):  # the train views' undistorted camera
        assert (c.width, c.height) == (train_img.width, train_img.height)
        np.testing.assert_allclose(c.K, train_img.K, rtol=1e-9)

    untouched = {"sfm/model", "sfm/points.ply", "sfm/cameras.json", "mvs/cameras.json", "mvs/points.ply"}
    before = {k: _checksums(room / k) if (room / k).is_dir() else (room / k).read_bytes() for k in untouched}
    first = (room / "mvs/heldout_cameras.json").read_text()
    snakemake(tmp_path, "--cores", "2", "results/room/mvs/heldout_cameras.json", "--forcerun", "register_heldout",
              *args)  # the target first: --forcerun takes every name that follows it
    after = {k: _checksums(room / k) if (room / k).is_dir() else (room / k).read_bytes() for k in untouched}
    assert after == before
    assert (room / "mvs/heldout_cameras.json").read_text() == first

    res = snakemake(tmp_path, "-n", "results/room/report/ibr.json", *args)
    assert "evaluate_ibr_photos" in res.stdout
    planned = re.findall(r"ibr/raw/hybrid/([^/\s]+)\.exr", res.stdout)
    assert set(planned) == set(heldout)

