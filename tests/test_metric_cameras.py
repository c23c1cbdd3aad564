"""metric_cameras: SfM cameras and points into metres, from the ground-truth alignment or a configured scale."""

from __future__ import annotations

import numpy as np
import pytest

from hybridscene.core.cameras import Camera, intrinsics_from_fov, load_cameras, look_at, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json, write_json
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from hybridscene.geometry.align import Sim3, transform_cameras


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.fixture
def sfm(tmp_path):
    rng = np.random.default_rng(0)
    K = intrinsics_from_fov(64, 48, 60)
    truth = [Camera(f"v{i}", 64, 48, K, *look_at(rng.uniform(-2, 2, 3) + [0, 0, 5], [0, 0, 0])) for i in range(4)]
    points_true = rng.uniform(-1, 1, (50, 3))
    to_sfm = Sim3(0.37, _rotation(rng), rng.normal(size=3))  # the SfM frame: an arbitrary similarity
    save_cameras(tmp_path / "cameras.json", transform_cameras(to_sfm, truth))
    write_ply(tmp_path / "points.ply", Mesh(to_sfm.apply(points_true).astype(np.float32)))
    inv = Sim3(1 / to_sfm.s, to_sfm.R.T, -to_sfm.R.T @ to_sfm.t / to_sfm.s)
    write_json(tmp_path / "sfm.json", {"sim3": inv.to_dict()})
    return tmp_path, truth, points_true


def test_alignment_brings_cameras_and_points_to_the_truth(sfm, load_stage):
    tmp, truth, points_true = sfm
    stage = load_stage("metric_cameras")
    stage.main(str(tmp / "cameras.json"), str(tmp / "points.ply"), str(tmp / "m.json"), str(tmp / "m.ply"),
               str(tmp / "t.json"), stage.Params(), alignment=str(tmp / "sfm.json"))
    for got, want in zip(load_cameras(tmp / "m.json"), truth):
        np.testing.assert_allclose(got.R, want.R, atol=1e-9)
        np.testing.assert_allclose(got.center, want.center, atol=1e-9)
    np.testing.assert_allclose(read_ply(tmp / "m.ply").vertices, points_true, atol=1e-5)
    assert "ground-truth" in read_json(tmp / "t.json")["source"]


def test_configured_scale_and_bad_scale(sfm, load_stage):
    tmp, _, _ = sfm
    stage = load_stage("metric_cameras")
    stage.main(str(tmp / "cameras.json"), str(tmp / "points.ply"), str(tmp / "m.json"), str(tmp / "m.ply"),
               str(tmp / "t.json"), stage.Params(metres_per_unit=2.0))
    before, after = load_cameras(tmp / "cameras.json"), load_cameras(tmp / "m.json")
    np.testing.assert_allclose([c.center for c in after], [2 * c.center for c in before], atol=1e-9)
    assert read_json(tmp / "t.json")["scale"] == 2.0
    with pytest.raises(PipelineError, match="metres_per_unit"):
        stage.main(str(tmp / "cameras.json"), str(tmp / "points.ply"), str(tmp / "x.json"), str(tmp / "x.ply"),
                   str(tmp / "xt.json"), stage.Params(metres_per_unit=0.0))
    assert not (tmp / "x.json").exists()
