"""G-buffer by ray casting against analytic cases; uv / texture conventions against Mitsuba's own lookup."""

from __future__ import annotations

import numpy as np
import pytest

from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
from hybridscene.core.mesh_io import Mesh

pytestmark = pytest.mark.requires_vectorized  # every test here ray casts


@pytest.fixture(scope="module")
def mi():
    from hybridscene.render.variant import use_mitsuba

    return use_mitsuba()


def _camera(eye, target, w=64, h=48, fov=60.0, name="cam"):
    R, t = look_at(eye, target)
    return Camera(name, w, h, intrinsics_from_fov(w, h, fov), R, t)


def _plane(size=4.0, z=0.0):
    """Square [-s/2, s/2]^2 in the plane z = ``z``, normal +z, uv = (x, y) mapped to [0, 1] (t up)."""
    s = size / 2
    v = np.array([[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    uv = (v[:, :2] + s) / size
    return Mesh(v, f, np.tile([0, 0, 1], (4, 1)).astype(np.float32), None, uv.astype(np.float32))


def _cube():
    """Unit cube [0, 1]^3, 12 outward-wound triangles, per-face vertices (flat normals)."""
    verts, faces, normals = [], [], []
    for axis in range(3):
        for side in (0.0, 1.0):
            u, v = [a for a in range(3) if a != axis]
            quad = []
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[v] = side, a, b
                quad.append(p)
            n = np.zeros(3)
            n[axis] = 1.0 if side else -1.0
            base = len(verts)
            tri = [[0, 1, 2], [0, 2, 3]]
            if np.dot(np.cross(quad[1] - quad[0], quad[2] - quad[0]), n) < 0:
                tri = [[0, 2, 1], [0, 3, 2]]
            verts += quad
            normals += [n] * 4
            faces += [[base + i for i in t] for t in tri]
    return Mesh(np.array(verts, np.float32), np.array(faces, np.int32), np.array(normals, np.float32))


def test_plane_depth_normals_triangles_uv(mi):
    from hybridscene.core.pixels import pixel_grid
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_to_mitsuba

    mesh = _plane(size=6.0, z=-0.5)
    scene = mi.load_dict({"type": "scene", "plane": mesh_to_mitsuba(mesh)})
    cam = _camera([0.3, -0.2, 2.5], [0.1, 0.2, -0.5])  # oblique view
    g = render_gbuffer(scene, cam)
    assert g["depth"].shape == (48, 64) and g["valid"].all()
    # Analytic: ray o + t d meets z = -0.5; depth = z in the camera frame of the hit point.
    d = cam.pixel_rays(pixel_grid(64, 48))
    o = cam.center
    t = (-0.5 - o[2]) / d[:, 2]
    p = o + t[:, None] * d
    z_true = cam.world_to_camera(p)[:, 2].reshape(48, 64)
    np.testing.assert_allclose(g["depth"], z_true, atol=1e-4)
    np.testing.assert_allclose(g["position"].reshape(-1, 3), p, atol=1e-4)
    np.testing.assert_allclose(g["normal"].reshape(-1, 3), np.tile([0, 0, 1], (64 * 48, 1)), atol=1e-6)
    # Triangle 0 = (v0, v1, v2) holds the points below the diagonal y = x, triangle 1 those above.
    tri_true = np.where(p[:, 1] > p[:, 0], 1, 0).reshape(48, 64)
    away = np.abs(p[:, 1] - p[:, 0]).reshape(48, 64) > 1e-3
    np.testing.assert_array_equal(g["triangle"][away], tri_true[away])
    # Barycentrics rebuild the hit point: p = (1 - b1 - b2) v0 + b1 v1 + b2 v2.
    tris = mesh.faces[g["triangle"].ravel()]
    b = g["barycentric"].reshape(-1, 2)
    v = mesh.vertices
    rebuilt = (1 - b.sum(1))[:, None] * v[tris[:, 0]] + b[:, :1] * v[tris[:, 1]] + b[:, 1:] * v[tris[:, 2]]
    np.testing.assert_allclose(rebuilt, p, atol=1e-4)
    # uv in the project's (s, t up) convention: s = (x + 3) / 6, t = (y + 3) / 6.
    np.testing.assert_allclose(g["uv"].reshape(-1, 2), (p[:, :2] + 3.0) / 6.0, atol=1e-5)
    assert (g["shape"] == 0).all()


def _ray_box(o, d, lo=0.0, hi=1.0):
    """Slab test: (N,) entry distance (inf on a miss) and (N,) axis of the entry face."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - o) / d, (hi - o) / d
    tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
    t_in, axis = tmin.max(1), tmin.argmax(1)
    hit = (t_in <= tmax.min(1)) & (t_in > 0)
    return np.where(hit, t_in, np.inf), axis


def test_unit_cube(mi):
    from hybridscene.core.pixels import pixel_grid
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_to_mitsuba

    scene = mi.load_dict({"type": "scene", "cube": mesh_to_mitsuba(_cube())})
    cam = _camera([2.2, 1.9, 2.6], [0.5, 0.5, 0.5], w=80, h=60, fov=50)
    g = render_gbuffer(scene, cam)
    d = cam.pixel_rays(pixel_grid(80, 60))
    t, axis = _ray_box(cam.center[None], d)
    hit = np.isfinite(t)
    # Compare away from silhouette and face edges, where float32 rounding may flip the answer.
    p = cam.center + np.where(hit, t, 0)[:, None] * d
    frac = np.abs(p - 0.5)
    edge_dist = np.sort(0.5 - frac, axis=1)[:, 1]  # distance to the nearest edge of the hit face
    safe = (~hit) | (edge_dist > 1e-3)
    valid = g["valid"].ravel()
    np.testing.assert_array_equal(valid[safe], hit[safe])
    assert 0.15 < hit.mean() < 0.9
    z_true = cam.world_to_camera(p)[:, 2]
    m = hit & safe
    np.testing.assert_allclose(g["depth"].ravel()[m], z_true[m], atol=1e-4)
    assert np.all(g["depth"].ravel()[~valid] == 0) and np.all(g["triangle"].ravel()[~valid] == -1)
    n_true = np.zeros((len(d), 3))
    n_true[np.arange(len(d)), axis] = np.sign(p[np.arange(len(d)), axis] - 0.5)
    np.testing.assert_allclose(g["normal"].reshape(-1, 3)[m], n_true[m], atol=1e-5)
    # Triangle ids: faces 2k, 2k+1 belong to the quad of axis k // 2 (see _cube); check the axis.
    tri = g["triangle"].ravel()[m]
    assert np.all(tri // 4 == axis[m])
    # Only the three faces towards the camera are seen.
    seen = set(map(tuple, np.unique(n_true[m].round().astype(int), axis=0).tolist()))
    assert seen == {(1, 0, 0), (0, 1, 0), (0, 0, 1)}


def test_shape_index_and_misses(mi):
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_to_mitsuba

    scene = mi.load_dict({"type": "scene", "a": mesh_to_mitsuba(_plane(1.0, 0.0), "a"),
                          "b": {"type": "sphere", "center": [0.0, 0.0, 1.0], "radius": 0.2}})
    cam = _camera([0.0, 0.0, 3.0], [0.0, 0.0, 0.0])
    g = render_gbuffer(scene, cam)
    ids = [s.id() for s in scene.shapes()]
    centre = g["shape"][24, 32]
    assert ids[centre] == "b"
    # Analytic sphere hit of the ray through pixel centre (32.5, 24.5), depth = t * cos(angle to axis).
    d = cam.pixel_rays(np.array([[32.5, 24.5]]))[0]
    oc = cam.center - np.array([0.0, 0.0, 1.0])
    b = -d @ oc
    t = b - np.sqrt(b * b - (oc @ oc - 0.04))
    assert np.isclose(g["depth"][24, 32], t * (d @ cam.forward), atol=1e-4)
    assert ids[g["shape"][24, 40]] == "a"
    assert g["shape"][0, 0] == -1 and not g["valid"][0, 0] and g["depth"][0, 0] == 0
    for key in ("depth", "normal", "uv", "barycentric", "position"):
        assert np.all(np.isfinite(g[key]))


def test_sample_atlas_convention(mi):
    """mesh_to_mitsuba (t flip in) + G-buffer uv (flip out) + sample_atlas == Mitsuba's bilinear bitmap."""
    from hybridscene.core.pixels import pixel_grid
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import bitmap_texture, mesh_to_mitsuba, sample_atlas

    rng = np.random.default_rng(3)
    img = rng.random((9, 7, 3)).astype(np.float32)
    tex = mi.load_dict(bitmap_texture(img))
    scene = mi.load_dict({"type": "scene", "plane": mesh_to_mitsuba(_plane(2.0, 0.0))})
    cam = _camera([0.1, 0.05, 2.0], [0.0, 0.0, 0.0], w=40, h=30, fov=45)
    d = cam.pixel_rays(pixel_grid(40, 30)).astype(np.float32)
    o = np.repeat(cam.center[None].astype(np.float32), len(d), axis=0)
    ray = mi.Ray3f(mi.Point3f(o[:, 0], o[:, 1], o[:, 2]), mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))
    si = scene.ray_intersect(ray)
    mitsuba_rgb = np.array(tex.eval(si))
    if mitsuba_rgb.shape[0] == 3 and mitsuba_rgb.shape[-1] != 3:
        mitsuba_rgb = mitsuba_rgb.T
    g = render_gbuffer(scene, cam)
    ours = sample_atlas(img, g["uv"].reshape(-1, 2))
    np.testing.assert_allclose(ours, mitsuba_rgb, atol=1e-5)
    # The texel of row 0 (top of the image) is at t close to 1.
    top = sample_atlas(img, np.array([[0.5 / 7, 1 - 0.5 / 9]]))
    np.testing.assert_allclose(top[0], img[0, 0], atol=1e-6)
