"""Geometry metrics on analytic cases: depth accuracy fractions, GT depth by ray casting, F-score, visibility,
meshes with holes / degenerate faces; the evaluate_mvs stage end to end on a tiny scene."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
from hybridscene.core.errors import PipelineError
from hybridscene.core.mesh_geometry import face_areas
from hybridscene.core.mesh_io import Mesh
from hybridscene.eval.geometry_metrics import (
    depth_accuracy,
    gt_depth_for_camera,
    mesh_fscore,
    sample_surface,
    scene_extent,
    visible_from_cameras,
)


def _camera(eye, target, w=40, h=30, fov=60.0, name="cam", up=(0.0, 1.0, 0.0)):
    R, t = look_at(eye, target, up)
    return Camera(name, w, h, intrinsics_from_fov(w, h, fov), R, t)


def _plane(size=2.0, z=0.0, n=4):
    """Square grid [-s/2, s/2]^2 at height z (normal +z), n x n quads."""
    g = np.linspace(-size / 2, size / 2, n + 1)
    xs, ys = np.meshgrid(g, g)
    v = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], 1).astype(np.float32)
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    i = i.ravel()
    f = np.concatenate([np.stack([i, i + 1, i + n + 2], 1), np.stack([i, i + n + 2, i + n + 1], 1)])
    return Mesh(v, f.astype(np.int32))


def _sphere(radius=1.0, n_lat=24, n_lon=48, center=(0.0, 0.0, 0.0)):
    """UV sphere, outward winding."""
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    v = np.vstack([[0, 1, 0], ring, [0, -1, 0]]) * radius + np.asarray(center)
    faces = []
    for j in range(n_lon):
        j2 = (j + 1) % n_lon
        faces.append([0, 1 + j2, 1 + j])
        for i in range(n_lat - 2):
            a, b = 1 + i * n_lon + j, 1 + i * n_lon + j2
            c, d = a + n_lon, b + n_lon
            faces += [[a, b, d], [a, d, c]]
        last = len(v) - 1
        base = 1 + (n_lat - 2) * n_lon
        faces.append([base + j, base + j2, last])
    return Mesh(v.astype(np.float32), np.array(faces, np.int32))


def _cube(size=1.0):
    """Cube [0, s]^3 of 12 triangles (per-face vertices)."""
    verts, faces = [], []
    for axis in range(3):
        for side in (0.0, size):
            u, w = [a for a in range(3) if a != axis]
            base = len(verts)
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[w] = side, a * size, b * size
                verts.append(p)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return Mesh(np.array(verts, np.float32), np.array(faces, np.int32))


# ---- depth accuracy ---------------------------------------------------------------------------------------

def test_depth_accuracy_known_fractions():
    gt = np.full((10, 20), 2.0)
    gv = np.ones_like(gt, bool)
    gv[0, :] = False  # 20 GT-invalid pixels
    est = gt.copy()
    est[1:3, :] *= 1.03   # 40 px within 5% but not 1%
    est[3:5, :] *= 1.10   # 40 px beyond 5%
    est[5:6, :] *= 1.005  # 20 px within 1%
    ev = np.ones_like(gv)
    ev[9, :10] = False    # 10 GT-valid pixels without an estimate
    r = depth_accuracy(est, ev, gt, gv)
    n_cmp = 180 - 10
    assert r["n_compared"] == n_cmp and r["n_gt_valid"] == 180 and r["n_est_valid_without_gt"] == 20
    assert r["within_1pct"] == pytest.approx((n_cmp - 80) / n_cmp)
    assert r["within_5pct"] == pytest.approx((n_cmp - 40) / n_cmp)
    assert r["completeness"] == pytest.approx(n_cmp / 180)
    assert r["complete_within_1pct"] == pytest.approx((n_cmp - 80) / 180)
    assert r["mean_abs_rel"] == pytest.approx((40 * 0.03 + 40 * 0.10 + 20 * 0.005) / n_cmp)
    assert all(np.isfinite(v) for v in r.values())


def test_depth_accuracy_empty_and_nonfinite():
    gt = np.zeros((4, 4))
    r = depth_accuracy(np.full((4, 4), np.nan), np.ones((4, 4)), gt, np.zeros((4, 4)))
    assert r["within_1pct"] == 0.0 and r["completeness"] == 0.0 and r["n_compared"] == 0
    assert all(np.isfinite(v) for v in r.values())
    with pytest.raises(ValueError):
        depth_accuracy(np.ones((3, 4)), np.ones((3, 4)), np.ones((4, 4)), np.ones((4, 4)))


# ---- GT depth by ray casting, visibility --------------------------------------------------------------------

@pytest.mark.requires_vectorized
def test_gt_depth_plane_any_camera_size():
    from hybridscene.render.scene import mesh_scene

    plane = _plane(size=20.0, z=0.0, n=2)
    scene = mesh_scene(plane, "gt")
    # Looking straight down from z = 2 (up vector along y): z-depth is 2 at every pixel; odd image size.
    cam = _camera([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], w=39, h=29, up=(0.0, 1.0, 0.0))
    depth, valid = gt_depth_for_camera(scene, cam)
    assert depth.shape == (29, 39) and valid.all()
    np.testing.assert_allclose(depth, 2.0, rtol=1e-4)
    # Tilted camera: z-depth of the hit = camera-frame z of the world hit point.
    cam2 = _camera([1.0, -1.0, 3.0], [0.2, 0.3, 0.0], w=17, h=11)
    depth2, valid2 = gt_depth_for_camera(plane, cam2)  # a Mesh works too
    ys, xs = np.mgrid[0:11, 0:17]
    px = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1)
    dirs = cam2.pixel_rays(px)
    t = -cam2.center[2] / dirs[:, 2]
    hit = cam2.center + t[:, None] * dirs
    np.testing.assert_allclose(depth2.ravel(), cam2.world_to_camera(hit)[:, 2], rtol=1e-4)
    assert valid2.all()


@pytest.mark.requires_vectorized
def test_visibility_of_cube_faces():
    cube = _cube(1.0)
    cam = _camera([3.0, 0.5, 0.5], [0.5, 0.5, 0.5], w=64, h=48, fov=40.0)
    depth, valid = gt_depth_for_camera(cube, cam)
    pts, face = sample_surface(cube, 4000, seed=3)
    seen = visible_from_cameras(pts, [cam], [depth], [valid])
    # Faces 2, 3 are the x = 1 side (facing the camera); faces 0, 1 the x = 0 side (hidden).
    front, back = np.isin(face, [2, 3]), np.isin(face, [0, 1])
    assert seen[front].mean() > 0.97
    assert not seen[back].any()
    assert seen.mean() < 0.5


# ---- F-score ------------------------------------------------------------------------------------------------

def test_fscore_identical_is_one():
    s = _sphere(1.0)
    r = mesh_fscore(s, s, threshold_m=0.02, n_samples=20000, seed=0)
    # The sample spacing (~2.5 cm) exceeds the threshold: only the exact point-to-triangle refinement gives 1.
    assert r["gt_sample_spacing_m"] > 0.02 and r["threshold"] == 0.02
    assert r["precision"] == pytest.approx(1.0, abs=1e-3) and r["recall"] == pytest.approx(1.0, abs=1e-3)
    assert r["fscore"] == pytest.approx(1.0, abs=1e-3) and r["est_to_gt_median_m"] < 1e-6


def test_fscore_offset_beyond_threshold_is_zero():
    r = mesh_fscore(_sphere(1.1), _sphere(1.0), threshold_m=0.05, n_samples=10000)
    assert r["fscore"] < 0.01
    p = _plane(2.0, 0.0)
    q = Mesh(p.vertices + np.array([0, 0, 0.1], np.float32), p.faces)
    r = mesh_fscore(q, p, threshold_m=0.05, n_samples=10000)
    assert r["fscore"] == 0.0 and r["precision"] == 0.0 and r["recall"] == 0.0
    # Within the threshold: perfect.
    assert mesh_fscore(q, p, threshold_m=0.15, n_samples=5000)["fscore"] == pytest.approx(1.0, abs=1e-3)


def test_fscore_partial_and_visible_recall():
    full = _plane(2.0, 0.0, n=4)
    half = Mesh(full.vertices, full.faces[full.vertices[full.faces].mean(1)[:, 0] < 0])  # the x < 0 half
    r = mesh_fscore(half, full, 0.01, 20000)
    assert r["precision"] == pytest.approx(1.0, abs=1e-3)
    assert 0.45 < r["recall"] < 0.56
    # Only the x < 0 half is "visible": recall over visible GT is ~1, recall over all GT stays ~0.5.
    r = mesh_fscore(half, full, 0.01, 20000, gt_visible=lambda p: p[:, 0] < -0.02)
    assert r["recall"] == pytest.approx(1.0, abs=1e-3) and 0.45 < r["recall_all_gt"] < 0.56
    assert 0.45 < r["gt_visible_fraction"] < 0.55


def test_fscore_holes_and_degenerate_faces_finite():
    s = _sphere(1.0)
    rng = np.random.default_rng(0)
    holey = s.faces[rng.random(len(s.faces)) > 0.2]  # 20% of the faces missing
    degenerate = np.array([[0, 0, 1], [1, 2, 2], [3, 3, 3]], np.int32)
    v = np.vstack([s.vertices, [[5, 5, 5], [5, 5, 5], [5, 5, 5]]]).astype(np.float32)
    n = len(s.vertices)
    coincident = np.array([[n, n + 1, n + 2]], np.int32)  # three identical points: zero area
    est = Mesh(v, np.vstack([holey, degenerate, coincident]))
    r = mesh_fscore(est, s, 0.02, 20000)
    assert all(np.isfinite(x) for x in r.values() if isinstance(x, float))
    assert r["precision"] == pytest.approx(1.0, abs=1e-3) and 0.7 < r["recall"] < 0.95
    only_degenerate = Mesh(v, np.vstack([degenerate, coincident]))
    r = mesh_fscore(only_degenerate, s, 0.02, 1000)
    assert r["fscore"] == 0.0 and r["est_area_m2"] == 0.0
    assert np.all(face_areas(only_degenerate.vertices, only_degenerate.faces) == 0.0)
    r = mesh_fscore(s, only_degenerate, 0.02, 1000)
    assert r["fscore"] == 0.0


def test_sampling_seeded_and_area_weighted():
    p = _plane(2.0, 0.0, n=2)
    a, _ = sample_surface(p, 1000, seed=5)
    b, _ = sample_surface(p, 1000, seed=5)
    np.testing.assert_array_equal(a, b)
    big = Mesh(np.array([[0, 0, 0], [3, 0, 0], [0, 3, 0], [10, 0, 0], [11, 0, 0], [10, 1, 0]], np.float32),
               np.array([[0, 1, 2], [3, 4, 5]], np.int32))
    _, f = sample_surface(big, 20000, seed=1)
    assert np.mean(f == 0) == pytest.approx(0.9, abs=0.01)  # areas 4.5 and 0.5


def test_scene_extent():
    assert scene_extent(_cube(2.0)) == pytest.approx(np.sqrt(12.0))
    cams = [_camera([0, 0, 0], [0, 0, 1]), _camera([3, 4, 0], [0, 0, 1])]
    assert scene_extent(cams) == pytest.approx(5.0)


# ---- evaluate_mvs stage ---------------------------------------------------------------------------------------

def _write_case(tmp_path, est_mesh, depth_scale=1.0, size=(48, 36)):
    from hybridscene.core.cameras import save_cameras
    from hybridscene.core.image_io import write_exr
    from hybridscene.core.mesh_io import write_ply

    gt = _cube(1.0)
    w, h = size
    cams = [_camera([3.0, 1.5, 2.0], [0.5, 0.5, 0.5], w, h, name="view_000"),
            _camera([-2.0, 2.0, -1.5], [0.5, 0.5, 0.5], w, h, name="view_001")]
    save_cameras(tmp_path / "cameras.json", cams)
    for cam in cams:
        d, v = gt_depth_for_camera(gt, cam)
        write_exr(tmp_path / "depth" / f"{cam.name}.exr", {"Z": d * depth_scale, "valid": v.astype(np.float32)})
    write_ply(tmp_path / "gt.ply", gt)
    write_ply(tmp_path / "est.ply", est_mesh)
    return {"cameras": str(tmp_path / "cameras.json"), "depths": str(tmp_path / "depth"),
            "gt_mesh": str(tmp_path / "gt.ply"), "mesh": str(tmp_path / "est.ply"),
            "report": str(tmp_path / "report" / "mvs.json")}


@pytest.mark.requires_vectorized
def test_evaluate_mvs_stage(tmp_path, load_stage):
    mod = load_stage("evaluate_mvs")
    paths = _write_case(tmp_path, _cube(1.0), depth_scale=1.03)
    mod.main(**paths, params=mod.EvaluateMvsParams(n_samples=20000))
    rep = json.loads((tmp_path / "report" / "mvs.json").read_text())
    assert rep["scene_extent_m"] == pytest.approx(np.sqrt(3.0), rel=1e-5)
    s = rep["depth"]["summary"]
    assert s["n_views"] == 2 and s["within_1pct"] == 0.0 and s["within_5pct"] == pytest.approx(1.0, abs=1e-3)
    assert s["completeness"] == pytest.approx(1.0, abs=1e-3)
    m = rep["mesh"]
    assert m["fscore"] == pytest.approx(1.0, abs=1e-3)
    assert m["threshold"] == pytest.approx(0.01 * np.sqrt(3.0), rel=1e-5)
    # Two cameras see 3 faces each, together 5 of the 6 faces of the cube (the bottom, y = 0, is hidden).
    # (a band about one pixel wide along the silhouettes of these tiny images may count as seen).
    assert 0.78 < m["gt_visible_fraction"] < 0.9
    assert [c["fraction"] for c in m["curve"]] == sorted(c["fraction"] for c in m["curve"])


@pytest.mark.requires_vectorized
def test_evaluate_mvs_size_mismatch(tmp_path, load_stage):
    mod = load_stage("evaluate_mvs")
    paths = _write_case(tmp_path, _cube(1.0))
    from hybridscene.core.cameras import load_cameras, save_cameras

    cams = load_cameras(paths["cameras"])
    cams[0].width = 33
    save_cameras(paths["cameras"], cams)
    with pytest.raises(PipelineError, match="view_000.exr"):
        mod.main(**paths, params=mod.EvaluateMvsParams(n_samples=1000))
    with pytest.raises(PipelineError, match="faces"):
        paths2 = _write_case(tmp_path / "b", Mesh(np.zeros((3, 3), np.float32), np.zeros((0, 3), np.int32)))
        mod.main(**paths2, params=mod.EvaluateMvsParams(n_samples=1000))


def test_point_triangle_distance_regions():
    from hybridscene.eval.geometry_metrics import point_triangle_distance

    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    pts = np.array([[0.2, 0.2, 0.5],    # above the interior: 0.5
                    [-1.0, -1.0, 0.0],  # vertex a region: sqrt(2)
                    [2.0, 0.0, 0.0],    # vertex b: 1
                    [0.0, 3.0, 1.0],    # vertex c: sqrt(5)
                    [0.5, -2.0, 0.0],   # edge ab: 2
                    [-3.0, 0.5, 0.0],   # edge ac: 3
                    [1.0, 1.0, 0.0]])   # edge bc: sqrt(2) / 2
    n = len(pts)
    d = point_triangle_distance(pts, np.tile(a, (n, 1)), np.tile(b, (n, 1)), np.tile(c, (n, 1)))
    np.testing.assert_allclose(d, [0.5, np.sqrt(2), 1, np.sqrt(5), 2, 3, np.sqrt(2) / 2], atol=1e-12)
    # Brute force against dense samples of the triangle.
    rng = np.random.default_rng(0)
    q = rng.normal(size=(200, 3))
    uv = rng.random((20000, 2))
    uv = np.where(uv.sum(1, keepdims=True) > 1, 1 - uv, uv)
    tri_pts = a + uv[:, :1] * (b - a) + uv[:, 1:] * (c - a)
    brute = np.min(np.linalg.norm(q[:, None] - tri_pts[None], axis=2), axis=1)
    d = point_triangle_distance(q, np.tile(a, (200, 1)), np.tile(b, (200, 1)), np.tile(c, (200, 1)))
    assert np.all(d <= brute + 1e-12) and np.all(brute - d < 0.02)


def test_max_distance_clips_only_far_points():
    p = _plane(2.0, 0.0)
    q = Mesh(p.vertices + np.array([0, 0, 0.3], np.float32), p.faces)
    r = mesh_fscore(q, p, threshold_m=0.05, n_samples=2000, max_distance=0.1)
    assert r["fscore"] == 0.0 and r["est_to_gt_median_m"] == pytest.approx(0.1)
    r = mesh_fscore(q, p, threshold_m=0.5, n_samples=2000, max_distance=1.0)
    assert r["fscore"] == pytest.approx(1.0, abs=1e-3) and r["est_to_gt_median_m"] == pytest.approx(0.3, abs=1e-6)


# ---- per material class -----------------------------------------------------------------------------------

def _two_squares(offset_b=0.0):
    """Unit squares A (x in [0, 1], class diffuse_textured) and B (x in [2, 3], class metal) in z = 0; B raised
    by ``offset_b``."""
    a, b = _plane(1.0, 0.0, 4), _plane(1.0, offset_b, 4)
    va = a.vertices + np.float32([0.5, 0.0, 0.0])
    vb = b.vertices + np.float32([2.5, 0.0, 0.0])
    from hybridscene.core.material_classes import class_index

    cls = np.concatenate([np.full(len(a.faces), class_index("diffuse_textured")),
                          np.full(len(b.faces), class_index("metal"))])
    return Mesh(np.vstack([va, vb]), np.vstack([a.faces, b.faces + len(va)]).astype(np.int32),
                face_data={"material_class": cls, "bsdf_id": (cls > 0).astype(np.int32)})


def test_class_fscores_known_answer():
    """Square A reconstructed exactly, square B 0.5 m off (beyond the 0.2 m search bound): A has precision and
    recall 1, B 0 (its estimated samples are attributed to B, their nearest GT face, by the unbounded
    fallback search); the overall numbers are the area-weighted mix (0.5)."""
    from hybridscene.eval.geometry_metrics import class_fscores, face_classes, fscore_from_distances, mesh_distances

    gt, est = _two_squares(), _two_squares(offset_b=0.5)
    dist = mesh_distances(est, gt, 20000, seed=1, max_distance=0.2, with_faces=True)
    plain = mesh_distances(est, gt, 20000, seed=1, max_distance=0.2)
    np.testing.assert_array_equal(dist["d_est"], plain["d_est"])  # the faces do not change the distances
    np.testing.assert_array_equal(dist["d_gt"], plain["d_gt"])
    by_class = class_fscores(dist, face_classes(gt), [0.01, 0.1], extent=1.0, main_fraction=0.01)
    assert sorted(by_class) == ["diffuse_textured", "metal"]
    a, b = by_class["diffuse_textured"], by_class["metal"]
    assert a["precision"] == a["recall"] == a["fscore"] == 1.0
    assert b["precision"] == b["recall"] == b["fscore"] == 0.0
    assert a["n_gt_samples"] + b["n_gt_samples"] == 20000 and abs(a["n_gt_samples"] - 10000) < 400
    assert a["n_est_samples"] + b["n_est_samples"] == 20000 and abs(b["n_est_samples"] - 10000) < 400
    assert [c["fraction"] for c in a["curve"]] == [0.01, 0.1]
    overall = fscore_from_distances(dist, 0.01)
    assert overall["precision"] == pytest.approx(a["n_est_samples"] / 20000)
    assert face_classes(_plane()) is None


@pytest.mark.requires_vectorized
def test_evaluate_mvs_per_class(tmp_path):
    """Depth maps and mesh recover square A only: per class, A complete (depth and mesh), B empty; the overall
    numbers equal those of the same GT without classes."""
    from hybridscene.core.material_classes import class_index
    from hybridscene.eval.geometry_metrics import EvaluateMvsParams, evaluate_mvs

    gt = _two_squares()
    cams = [_camera([1.5, -0.4, 2.5], [1.5, 0.0, 0.0], name="view_000"),
            _camera([1.3, 0.5, 2.0], [1.5, 0.0, 0.0], name="view_001")]
    metal = class_index("metal")
    a_only = Mesh(gt.vertices, gt.faces[gt.face_data["material_class"] != metal])

    def load_depth(cam):
        d, v, tri = gt_depth_for_camera(gt, cam, with_triangle=True)
        keep = v & (gt.face_data["material_class"][np.maximum(tri, 0)] != metal)
        return np.where(keep, d, 0.0), keep

    params = EvaluateMvsParams(n_samples=20000)
    rep = evaluate_mvs(cams, load_depth, gt, a_only, params)
    plain = evaluate_mvs(cams, load_depth, Mesh(gt.vertices, gt.faces), a_only, params)
    assert "by_class" not in plain["mesh"] and "by_class" not in plain["depth"]
    for key in ("precision", "recall", "fscore", "curve"):
        assert rep["mesh"][key] == plain["mesh"][key]
    assert rep["depth"]["summary"] == plain["depth"]["summary"]
    d, m = rep["depth"]["by_class"], rep["mesh"]["by_class"]
    assert d["diffuse_textured"]["completeness"] == 1.0 and d["metal"]["completeness"] == 0.0
    assert d["diffuse_textured"]["n_gt_valid"] + d["metal"]["n_gt_valid"] == rep["depth"]["summary"]["n_gt_valid"]
    assert d["metal"]["n_gt_valid"] > 100
    assert m["diffuse_textured"]["recall"] == pytest.approx(1.0, abs=1e-3)
    assert m["diffuse_textured"]["precision"] == 1.0 and m["metal"]["recall"] == 0.0
    assert m["metal"]["n_est_samples"] == 0 and m["metal"]["precision"] == 0.0
    assert 0.3 < rep["mesh"]["recall"] < 0.7
