"""Plane-sweep depth (geometry/plane_sweep.py) on analytic scenes rendered here in NumPy (no Mitsuba): one
textured plane, fronto-parallel or slanted, seen by a reference camera and four sources; exact depth and
normal truth from ray-plane intersection. The rendered box scene and the stages are in test_mvs.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter, map_coordinates

from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
from hybridscene.core.errors import PipelineError
from hybridscene.geometry.plane_sweep import DepthParams, estimate_depth

W, H = 96, 72
K = intrinsics_from_fov(W, H, 55)
CENTRE = np.array([0.0, 0.0, 3.0])  # the plane passes through this point on the reference axis
_TEX = gaussian_filter(np.random.default_rng(0).random((256, 256)), 1.2)
TEX = 0.2 + 0.6 * (_TEX - _TEX.min()) / np.ptp(_TEX)


def _plane(tilt_deg: float):
    """Unit normal (facing the reference camera at the origin, which looks along +z) of the plane through
    CENTRE tilted by ``tilt_deg`` about the camera x axis, and two in-plane unit axes."""
    n = np.array([0.0, -math.sin(math.radians(tilt_deg)), -math.cos(math.radians(tilt_deg))])
    a = np.cross(n, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    return n, a, np.cross(n, a)


def _render(cam: Camera, plane, ss: int = 3):
    """(H, W) luminance of the textured plane (ss x ss supersampled) and the (H, W) true depth z."""
    n, a, b = plane
    ys, xs = np.mgrid[0:H, 0:W]

    def hit(ox, oy):
        d = cam.pixel_rays(np.stack([xs.ravel() + ox, ys.ravel() + oy], 1))
        return cam.center + (((CENTRE - cam.center) @ n) / (d @ n))[:, None] * d

    acc = np.zeros((H, W))
    for oy in (np.arange(ss) + 0.5) / ss:
        for ox in (np.arange(ss) + 0.5) / ss:
            rel = hit(ox, oy) - CENTRE
            coords = [(rel @ b).reshape(H, W) * 40 + 128, (rel @ a).reshape(H, W) * 40 + 128]
            acc += map_coordinates(TEX, coords, order=1, mode="wrap")
    _, z = cam.project(hit(0.5, 0.5))
    return (acc / ss ** 2).astype(np.float32), z.reshape(H, W)


def _case(tilt_deg: float):
    plane = _plane(tilt_deg)
    ref = Camera("ref", W, H, K, np.eye(3), np.zeros(3))
    srcs = []
    for i, c in enumerate([(0.35, 0, 0), (-0.35, 0, 0), (0, 0.3, 0), (0, -0.3, 0)]):
        R, t = look_at(c, CENTRE, up=(0, -1, 0))
        srcs.append(Camera(f"src{i}", W, H, K, R, t))
    img, truth = _render(ref, plane)
    return ref, img, srcs, [_render(c, plane)[0] for c in srcs], truth, plane[0]


@pytest.fixture(scope="module")
def slanted():
    return _case(30.0)


def _errors(result, truth, normal):
    inner = np.zeros((H, W), bool)
    inner[6:-6, 6:-6] = True  # away from the image border (ZNCC window 7, normal radius 2)
    rel = np.abs(result["depth"] - truth) / truth
    good = result["valid"] & (rel < 0.01)
    cos = result["normal"] @ normal  # the reference camera's R is the identity: world = camera frame
    return {"good": good[inner].mean(), "median_rel": float(np.median(rel[result["valid"] & inner])),
            "normal_ok": (cos[good & inner] > math.cos(math.radians(10))).mean()}


def test_slanted_plane_sweep_recovers_a_slanted_plane(slanted):
    """A plane tilted 30 degrees, swept with the 30-degree families (slant_deg = 30): depth within 1% almost
    everywhere and normals within 10 degrees; more accurate than the fronto-parallel sweep alone (measured:
    median relative error 0.07% with the slanted families, 0.13% without)."""
    ref, img, srcs, simgs, truth, normal = slanted
    rng_ = (0.7 * truth.min(), 1.3 * truth.max())
    params = {"downscale": 1, "num_planes": 48, "window": 7}
    with_slant = estimate_depth(img, ref, simgs, srcs, *rng_, DepthParams(**params, slant_deg=30.0))
    fronto = estimate_depth(img, ref, simgs, srcs, *rng_, DepthParams(**params, slant_deg=0.0))
    for r in (with_slant, fronto):
        assert all(np.all(np.isfinite(r[k])) for k in ("depth", "normal", "cost"))
    e, e0 = _errors(with_slant, truth, normal), _errors(fronto, truth, normal)
    assert e["good"] > 0.99 and e["median_rel"] < 0.001 and e["normal_ok"] > 0.95, e
    assert e["median_rel"] < 0.8 * e0["median_rel"], (e, e0)


@pytest.mark.parametrize("num_planes", [0, 1, 2])
def test_too_few_depth_planes_is_a_clear_error(slanted, num_planes):
    """The sub-plane parabola needs a plane on each side of the winner: fewer than 3 planes is refused
    (before: an index error from torch, for 1 and 2 planes)."""
    ref, img, srcs, simgs, truth, _ = slanted
    with pytest.raises(PipelineError, match="num_planes"):
        estimate_depth(img, ref, simgs, srcs, 2.0, 4.0, DepthParams(downscale=1, num_planes=num_planes))


def test_three_depth_planes_give_finite_maps(slanted):
    """The smallest sweep accepted: finite maps, zero where invalid, and the refinement still lands on
    the plane (3 coarse planes + 9 refinement hypotheses)."""
    ref, img, srcs, simgs, truth, _ = slanted
    r = estimate_depth(img, ref, simgs, srcs, 0.7 * truth.min(), 1.3 * truth.max(),
                       DepthParams(downscale=1, num_planes=3))
    assert all(np.all(np.isfinite(r[k])) for k in ("depth", "normal", "cost"))
    assert np.all(r["depth"][~r["valid"]] == 0)
    v = r["valid"]
    if v.any():  # whatever is valid is on the plane (3 planes may leave much of it invalid)
        assert np.median(np.abs(r["depth"][v] - truth[v]) / truth[v]) < 0.05
