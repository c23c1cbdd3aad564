"""Umeyama similarity fit, Sim3 on cameras and points, camera error metrics."""

import numpy as np
import pytest

from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
from hybridscene.geometry.align import (Sim3, align_cameras, camera_errors, rotation_angle_deg, transform_cameras,
                                        transform_points, umeyama)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def random_sim3(rng):
    return Sim3(float(rng.uniform(0.2, 5.0)), random_rotation(rng), rng.normal(size=3) * 3)


def ring_cameras(n=6):
    K = intrinsics_from_fov(64, 48, 60.0)
    cams = []
    for k in range(n):
        a = 2 * np.pi * k / n
        R, t = look_at([3 * np.cos(a), 1.0 + 0.3 * np.sin(2 * a), 3 * np.sin(a)], [0, 0.5, 0])
        cams.append(Camera(f"v{k}", 64, 48, K, R, t))
    return cams


def test_umeyama_recovers_known_sim3():
    rng = np.random.default_rng(0)
    for _ in range(5):
        sim = random_sim3(rng)
        src = rng.normal(size=(20, 3))
        s, R, t = umeyama(src, sim.apply(src))
        assert abs(s - sim.s) < 1e-9
        assert np.allclose(R, sim.R, atol=1e-9) and np.allclose(t, sim.t, atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_umeyama_without_scale_and_minimal_points():
    rng = np.random.default_rng(1)
    R0, t0 = random_rotation(rng), rng.normal(size=3)
    src = rng.normal(size=(3, 3))
    s, R, t = umeyama(src, src @ R0.T + t0, with_scale=False)
    assert s == 1.0 and np.allclose(R, R0, atol=1e-9) and np.allclose(t, t0, atol=1e-9)


def test_umeyama_reflection_gives_a_proper_rotation():
    """Targets that are a mirror image of the sources: the best fit over rotations (det +1), not the
    reflection. Corners of a [-3, 3] x [-2, 2] x [-1, 1] box mirrored in z, then moved by a known rigid
    motion: the cross-covariance is diag(9, 4, -1), so the best rotation is the motion itself (flipping
    the smallest axis), with scale (9 + 4 - 1) / (9 + 4 + 1)."""
    rng = np.random.default_rng(5)
    corners = np.array([[x, y, z] for x in (-3, 3) for y in (-2, 2) for z in (-1, 1)], np.float64)
    Q, t0 = random_rotation(rng), rng.normal(size=3)
    dst = (corners * [1, 1, -1]) @ Q.T + t0
    s, R, t = umeyama(corners, dst)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, Q, atol=1e-9)
    assert s == pytest.approx(12 / 14, abs=1e-12)
    np.testing.assert_allclose(t, t0, atol=1e-9)
    s1, R1, _ = umeyama(corners, dst, with_scale=False)
    assert s1 == 1.0 and np.linalg.det(R1) == pytest.approx(1.0) and np.allclose(R1, Q, atol=1e-9)
    # Planar points: any reflection through their plane fits exactly; the fit is the rotation.
    plane = np.c_[rng.normal(size=(30, 2)), np.zeros(30)]
    s2, R2, t2 = umeyama(plane, 2.0 * plane @ Q.T + t0)
    assert np.linalg.det(R2) == pytest.approx(1.0) and s2 == pytest.approx(2.0)
    np.testing.assert_allclose(s2 * plane @ R2.T + t2, 2.0 * plane @ Q.T + t0, atol=1e-9)


def test_umeyama_rejects_few_or_degenerate_points():
    with pytest.raises(ValueError, match="at least 3"):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="collinear"):
        umeyama(line, line + 1)
    with pytest.raises(ValueError, match="collinear"):
        umeyama(np.ones((4, 3)), np.random.default_rng(2).normal(size=(4, 3)))
    with pytest.raises(ValueError):
        umeyama(np.zeros((4, 3)), np.zeros((4, 2)))


def test_transform_cameras_keeps_projections():
    """A camera moved by a Sim3 sees the moved points at the same pixels (and the same depth times s)."""
    rng = np.random.default_rng(3)
    sim = random_sim3(rng)
    cam = ring_cameras()[0]
    pts = rng.normal(size=(10, 3)) * 0.5 + [0, 0.5, 0]
    (moved,) = transform_cameras(sim, [cam])
    uv0, z0 = cam.project(pts)
    uv1, z1 = moved.project(transform_points(sim, pts))
    assert np.allclose(uv0, uv1, atol=1e-9) and np.allclose(z1, sim.s * z0)
    assert np.allclose(moved.center, sim.apply(cam.center[None])[0])
    assert np.allclose(moved.R, cam.R @ sim.R.T)


def test_align_cameras_round_trip_and_errors():
    rng = np.random.default_rng(4)
    truth = ring_cameras()
    sim = random_sim3(rng)
    # The "estimate" lives in another frame: truth mapped by the inverse similarity; one extra view and one
    # missing view must not matter (matching is by name).
    inverse = Sim3(1 / sim.s, sim.R.T, -sim.R.T @ sim.t / sim.s)
    est = transform_cameras(inverse, truth[1:]) + [Camera("extra", 64, 48, truth[0].K, np.eye(3), np.zeros(3))]
    fitted = align_cameras(est, truth)
    assert fitted.s == pytest.approx(sim.s, rel=1e-9)
    assert np.allclose(fitted.R, sim.R, atol=1e-9) and np.allclose(fitted.t, sim.t, atol=1e-9)
    aligned = transform_cameras(fitted, est[:-1])
    errors = camera_errors(aligned, truth)
    assert set(errors["per_view"]) == {c.name for c in truth[1:]}
    for key in ("rotation_deg", "position_m", "position_fraction", "focal_rel"):
        assert errors["summary"][key]["max"] < 1e-6
    centres = np.stack([c.center for c in truth])
    assert errors["extent"] == pytest.approx(np.linalg.norm(centres.max(0) - centres.min(0)))


def test_camera_errors_values():
    truth = ring_cameras(4)
    c = truth[0]
    angle = np.radians(2.0)
    Rz = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    R = Rz @ c.R
    centre = c.center + [0.1, 0, 0]
    K = c.K.copy()
    K[0, 0] *= 1.1
    K[1, 1] *= 1.1
    est = Camera(c.name, c.width, c.height, K, R, -R @ centre)
    e = camera_errors([est], truth, extent=2.0)["per_view"][c.name]
    assert e["rotation_deg"] == pytest.approx(2.0)
    assert e["position_m"] == pytest.approx(0.1) and e["position_fraction"] == pytest.approx(0.05)
    assert e["focal_rel"] == pytest.approx(0.1)
    assert rotation_angle_deg(R, R) == pytest.approx(0.0, abs=1e-6)


def test_align_cameras_needs_three_shared_views():
    truth = ring_cameras()
    with pytest.raises(ValueError, match="need 3"):
        align_cameras(truth[:2], truth)
