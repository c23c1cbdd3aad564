"""Reprojected multi-view statistics (appearance.view_statistics, stage material_stats) against ground truth.

The analytic setup: cameras above the plane z = 0, painted with cells of 0.5 m of known colours (some black,
some saturating); each view's image is the cell colour times a per-view gain (clipped at 1, like a photo), its
depth buffer exact. For a pixel whose bilinear footprints stay inside one cell the statistics are known exactly:
min, median, max of the gains of the views the cost rule selects (computed independently here) times the
colour. The Mitsuba cases (a mesh with a hole, the stage script) ray cast with the pipeline's variant.
"""

from __future__ import annotations

import numpy as np
import pytest
from hybridscene.appearance.view_statistics import SourceView, StatsParams, reproject_statistics, view_statistics
from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import ViewStatistics, read_statistics, write_rgb, write_statistics
from hybridscene.core.mesh_io import Mesh, write_ply
from hybridscene.core.pixels import pixel_grid

W, H = 64, 48
CELL = 0.5
rng = np.random.default_rng(0)
ALBEDO = rng.uniform(0.05, 0.9, (16, 16, 3)).astype(np.float32)  # cells of [-4, 4]^2
ALBEDO[8, 8] = 0.0  # black cell at [0, 0.5]^2
ALBEDO[7, 8] = 3.0  # saturates in every view (gains >= 0.5, images clipped at 1)
ALBEDO[8, 7] = [0.0, 3.0, 0.4]  # black, saturated and ordinary channels in one cell


def camera(name, eye, target, fov=60.0):
    R, t = look_at(eye, target)
    return Camera(name, W, H, intrinsics_from_fov(W, H, fov), R, t)


def plane_hit(cam: Camera):
    """(H, W, 3) world points of the pixel rays on z = 0, and (H, W) bool: hit in front of the camera."""
    d = cam.pixel_rays(pixel_grid(W, H))
    o = cam.center
    t = -o[2] / np.where(np.abs(d[:, 2]) > 1e-12, d[:, 2], 1e-12)
    p = o + t[:, None] * d
    hit = (t > 0) & (np.abs(p[:, :2]) < 4.0).all(axis=1)
    return p.reshape(H, W, 3), hit.reshape(H, W)


def cells(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i = np.clip(np.floor(p[..., 0] / CELL).astype(int) + 8, 0, 15)
    j = np.clip(np.floor(p[..., 1] / CELL).astype(int) + 8, 0, 15)
    return i, j


def render(cam: Camera, gain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image (H, W, 3) = min(gain * albedo, 1), depth (H, W), points (H, W, 3)) of the plane, 0 off it."""
    p, hit = plane_hit(cam)
    image = np.where(hit[..., None], np.minimum(np.asarray(gain, np.float32) * ALBEDO[cells(p)], 1.0), 0.0)
    z = cam.world_to_camera(p.reshape(-1, 3))[:, 2].reshape(H, W)
    return image.astype(np.float32), np.where(hit, z, 0.0).astype(np.float32), p


REF = camera("ref", [0.0, 0.3, 2.5], [0.0, 0.0, 0.0], fov=95.0)
OTHERS = [camera("a", [1.0, 0.0, 2.0], [0.2, 0.0, 0.0]), camera("b", [-1.2, 0.5, 2.8], [-0.2, 0.0, 0.0]),
          camera("c", [0.3, -1.5, 2.2], [0.0, 0.2, 0.0]), camera("d", [0.2, 1.4, 1.8], [0.1, 0.0, 0.0]),
          camera("e", [-0.4, -0.3, 3.5], [0.0, 0.0, 0.0]), camera("f", [0.0, 0.2, 1.6], [0.0, 0.1, 0.0]),
          camera("under", [0.0, 0.0, -2.0], [0.0, 0.1, 0.0])]  # sees the back of the plane: never counts
GAINS = {"ref": [1.0, 0.9, 0.8]}
GAINS.update({c.name: [0.5 + 0.1 * k, 0.55 + 0.09 * k, 0.6 + 0.07 * k] for k, c in enumerate(OTHERS)})


def sources(cams=OTHERS):
    out = []
    for c in cams:
        image, depth, _ = render(c, GAINS[c.name])
        out.append(SourceView(c, depth, image))
    return out


def expected(params: StatsParams):
    """Per ref pixel the selected views, by the rule of the module docstring, computed on the analytic plane:
    (names (H, W) lists, exact (H, W) bool: every footprint stays in the pixel's cell, values (H, W, 3) min,
    median, max)."""
    image, _, p = render(REF, GAINS["ref"])
    _, hit = plane_hit(REF)
    pts = p.reshape(-1, 3)
    n = np.array([0.0, 0.0, 1.0])
    vis, cost, exact = [], [], np.ones(len(pts), bool)
    for cam in OTHERS:
        xy, z = cam.project(pts)
        ray = pts - cam.center
        dist = np.linalg.norm(ray, axis=1)
        cos = ray @ n / dist
        m = params.border_px
        v = (z > 0) & (xy[:, 0] >= m) & (xy[:, 0] <= W - m) & (xy[:, 1] >= m) & (xy[:, 1] <= H - m)
        v &= cos < -params.min_cos
        # the 4 footprint pixel centres see the pixel's own cell (then the bilinear colour is exact)
        ph, _ = plane_hit(cam)
        x0 = np.clip(np.floor(xy[:, 0] - 0.5).astype(int), 0, W - 1)
        y0 = np.clip(np.floor(xy[:, 1] - 0.5).astype(int), 0, H - 1)
        same = np.ones(len(pts), bool)
        ci, cj = cells(pts)
        for yy, xx in ((y0, x0), (y0, np.minimum(x0 + 1, W - 1)), (np.minimum(y0 + 1, H - 1), x0),
                       (np.minimum(y0 + 1, H - 1), np.minimum(x0 + 1, W - 1))):
            fi, fj = cells(ph[yy, xx])
            same &= (fi == ci) & (fj == cj)
        exact &= ~v | same
        vis.append(v)
        cost.append((cos, dist))
    vis = np.array(vis)
    dmax = np.max(np.where(vis, [d for _, d in cost], 0.0), axis=0)
    c = np.where(vis, np.array([cs for cs, _ in cost]) + np.array([d for _, d in cost]) / np.maximum(dmax, 1e-12),
                 np.inf)
    order = np.argsort(c, axis=0, kind="stable")[: params.max_views]
    names = [[OTHERS[j].name for j in order[:, i] if np.isfinite(c[j, i])] for i in range(len(pts))]
    alb = ALBEDO[cells(pts)]
    vals = np.zeros((len(pts), 3, 3), np.float32)
    for i, sel in enumerate(names):
        obs = np.minimum(np.array([GAINS["ref"]] + [GAINS[s] for s in sel]) * alb[i], 1.0)
        vals[i] = [obs.min(axis=0), np.median(obs, axis=0), obs.max(axis=0)]
    exact &= hit.ravel()
    return names, exact.reshape(H, W), vals.reshape(H, W, 3, 3), image


def run(params, srcs=None, image=None):
    img, depth, p = render(REF, GAINS["ref"])
    _, hit = plane_hit(REF)
    normal = np.broadcast_to(np.array([0.0, 0.0, -1.0], np.float32), (H, W, 3))  # flipped: oriented inside
    return reproject_statistics(REF, img if image is None else image, p, normal, hit,
                                sources() if srcs is None else srcs, params)


@pytest.mark.parametrize("max_views", [1, 3, 12])
def test_statistics_match_ground_truth(max_views):
    params = StatsParams(max_views=max_views)
    stats, info = run(params)
    names, exact, vals, image = expected(params)
    count = np.array([len(n) for n in names]).reshape(H, W)
    assert exact.mean() > 0.6  # most pixels are away from cell edges in every view
    np.testing.assert_array_equal(stats.count, count)  # the cost rule selects as many views as expected
    for k, key in enumerate(("min", "median", "max")):
        np.testing.assert_allclose(getattr(stats, key)[exact], vals[exact][:, k], rtol=1e-5, atol=1e-6)
    assert info["selected"]["under"] == 0  # the view from behind never counts
    # pixels seen by no other view (the wide reference sees more than the others): own colour, count 0
    unseen = stats.count == 0
    assert 0.02 < unseen.mean() < 0.5 and info["unseen"] == int(unseen.sum())
    for key in ("min", "median", "max"):
        np.testing.assert_array_equal(getattr(stats, key)[unseen], image[unseen])
    # geometry buffers: normals face the camera, depth is z
    np.testing.assert_allclose(stats.normals[stats.valid], np.tile([0.0, 0.0, 1.0], (int(stats.valid.sum()), 1)))
    _, depth, _ = render(REF, GAINS["ref"])
    np.testing.assert_allclose(stats.depth, depth, rtol=1e-6)
    if max_views == 1:  # the single view is the one of lowest cost; check one pixel by name
        i = np.flatnonzero(exact.ravel() & (count.ravel() == 1))[0]
        assert info["selected"][names[i][0]] > 0


@pytest.mark.parametrize("max_candidates", [2, 3, 6, 48])
def test_candidate_views_keep_those_most_often_selected(max_candidates):
    """Of the views that may see the reference's surface (not the one from behind), at most ``max_candidates``:
    those most often among each point's ``max_views`` of lowest cost (the analytic rule of :func:`expected`, no
    occlusion on the plane), in the cameras' order; all of them when there are not more."""
    from collections import Counter

    from hybridscene.appearance.view_statistics import candidate_views
    from hybridscene.core.image_io import DepthMap

    params = StatsParams(max_views=2, max_candidates=max_candidates)
    _, depth, _ = render(REF, GAINS["ref"])
    _, hit = plane_hit(REF)
    surface = DepthMap(depth, hit, np.broadcast_to(np.array([0.0, 0.0, 1.0], np.float32), (H, W, 3)))
    got = [c.name for c in candidate_views(REF, surface, [REF, *OTHERS], params)]
    seeing = [c.name for c in OTHERS if c.name != "under"]
    if max_candidates >= len(seeing):
        assert got == seeing
        return
    names, _, _, _ = expected(params)
    votes = Counter(n for sel, h in zip(names, hit.ravel()) if h for n in sel)
    ranked = sorted(seeing, key=lambda n: -votes[n])
    assert votes[ranked[max_candidates - 1]] > votes[ranked[max_candidates]]  # no tie at the cut here
    assert got == [n for n in seeing if n in ranked[:max_candidates]]
    # The statistics from those views alone: the pixels whose selection they contain are unchanged.
    full, _ = run(params)
    part, _ = run(params, srcs=[s for s in sources() if s.camera.name in got])
    inside = np.array([all(n in got for n in sel) for sel in names]).reshape(H, W) & hit
    assert inside.mean() > 0.1
    for key in ("min", "median", "max"):
        np.testing.assert_array_equal(getattr(part, key)[inside], getattr(full, key)[inside])


def test_black_and_saturated_pixels_are_observations():
    params = StatsParams(max_views=12)
    stats, _ = run(params)
    _, exact, vals, _ = expected(params)
    _, _, p = render(REF, GAINS["ref"])
    i, j = cells(p)
    for cell, value in (((8, 8), [0.0, 0.0, 0.0]), ((7, 8), [1.0, 1.0, 1.0])):
        m = exact & (i == cell[0]) & (j == cell[1]) & (stats.count > 0)
        assert m.sum() > 10
        for key in ("min", "median", "max"):
            # bilinear weights sum to 1 within float32 rounding
            np.testing.assert_allclose(getattr(stats, key)[m], np.tile(value, (int(m.sum()), 1)), atol=1e-6)
    m = exact & (i == 8) & (j == 7) & (stats.count > 0)
    assert m.sum() > 10
    np.testing.assert_allclose(stats.max[m][:, :2], np.tile([0.0, 1.0], (int(m.sum()), 1)), atol=1e-6)
    np.testing.assert_allclose(stats.median[m], vals[m][:, 1], rtol=1e-6)


def test_view_with_no_neighbours():
    image = render(REF, GAINS["ref"])[0]
    for srcs in ([], sources([OTHERS[-1]])):  # none at all; only one that sees the back of the plane
        stats, info = run(StatsParams(), srcs)
        assert (stats.count == 0).all() and info["mean_count"] == 0.0
        for key in ("min", "median", "max"):
            np.testing.assert_array_equal(getattr(stats, key), image)
        assert stats.valid.any()


def test_nan_in_an_image_is_an_error():
    image = render(REF, GAINS["ref"])[0].copy()
    image[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="image of view ref contains NaN"):
        run(StatsParams(), image=image)
    srcs = sources(OTHERS[:2])
    srcs[1].image[0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="image of view b contains NaN or Inf"):
        run(StatsParams(), srcs)


def test_statistics_file_round_trip(tmp_path):
    stats, _ = run(StatsParams(max_views=3))
    write_statistics(tmp_path / "s.exr", stats)
    got = read_statistics(tmp_path / "s.exr", REF, geometry=True)
    for key in ("min", "median", "max", "normals", "depth", "valid", "count"):
        np.testing.assert_array_equal(getattr(got, key), getattr(stats, key))
    assert read_statistics(tmp_path / "s.exr", geometry=False).count is None
    with pytest.raises(ValueError, match="together"):
        write_statistics(tmp_path / "t.exr", ViewStatistics(stats.min, stats.median, stats.max, stats.normals))


# ------------------------------------------------------------------------------------- with Mitsuba


def _quad(x0, x1, y0, y1, z) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def holed_scene() -> tuple[Mesh, np.ndarray]:
    """A back wall z = 0 ([-0.9, 0.9]^2, 2 triangles) and a front wall z = 0.6 ([-0.7, 0.7]^2) with a square hole
    [-0.3, 0.3]^2 (8 triangles), each with one colour: (mesh, (F, 3) face colours)."""
    parts = [_quad(-0.9, 0.9, -0.9, 0.9, 0.0)]
    for x0, x1, y0, y1 in ((-.7, .7, .3, .7), (-.7, .7, -.7, -.3), (-.7, -.3, -.3, .3), (.3, .7, -.3, .3)):
        parts.append(_quad(x0, x1, y0, y1, 0.6))
    verts, faces = [], []
    for v, f in parts:
        faces.append(f + sum(len(x) for x in verts))
        verts.append(v)
    colours = np.array([[0.2, 0.4, 0.6]] * 2 + [[0.9, 0.1, 0.05]] * 8, np.float32)
    return Mesh(np.concatenate(verts), np.concatenate(faces)), colours


def holed_views():
    ref = camera("v0", [0.0, 0.0, 3.0], [0.0, 0.0, 0.0], fov=40.0)  # sees past both walls at the sides
    others = [camera(f"v{k + 1}", [0.4 * np.cos(a), 0.4 * np.sin(a), 2.8], [0.0, 0.0, 0.0])
              for k, a in enumerate(np.linspace(0, 2 * np.pi, 6, endpoint=False))]
    return [ref] + others


def gbuffer_images(mesh, colours, cams, gains):
    """Each camera's image: its gain times the colour of the face its pixel sees (0 where none)."""
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    scene = mesh_scene(mesh)
    out = {}
    for cam in cams:
        g = render_gbuffer(scene, cam)
        out[cam.name] = np.where(g["valid"][..., None], gains[cam.name] * colours[np.maximum(g["triangle"], 0)],
                                 0.0).astype(np.float32)
    return out


@pytest.mark.requires_vectorized
def test_render_depth_is_the_gbuffer_depth():
    from hybridscene.render.gbuffer import render_depth, render_gbuffer
    from hybridscene.render.scene import mesh_scene

    mesh, _ = holed_scene()
    scene = mesh_scene(mesh)
    for cam in holed_views()[:3]:
        g = render_gbuffer(scene, cam)
        np.testing.assert_allclose(render_depth(scene, cam), g["depth"], rtol=1e-6, atol=1e-6)


@pytest.mark.requires_vectorized
def test_mesh_with_a_hole():
    """Through the hole the pixels see the back wall: its colour only (the occluding front wall never leaks in,
    the depth test rejects it); pixels beside the mesh see nothing: own colour, count 0, valid 0."""
    mesh, colours = holed_scene()
    cams = holed_views()
    gains = {c.name: np.float32(1.0 + 0.1 * k) for k, c in enumerate(cams)}
    images = gbuffer_images(mesh, colours, cams, gains)
    stats, info = view_statistics(mesh, cams, "v0", images.__getitem__, StatsParams())
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    g = render_gbuffer(mesh_scene(mesh), cams[0])
    back = g["valid"] & (g["triangle"] < 2)
    pos = g["position"]
    inner = back & (np.abs(pos[..., 0]) < 0.12) & (np.abs(pos[..., 1]) < 0.12)  # far from the hole's rim
    assert inner.sum() > 20 and (stats.count[inner] >= 3).all()
    assert (stats.count[back] < 6).sum() > 10  # near the rim the front wall hides the back from some views
    obs = np.array([gains[c.name] for c in cams])[:, None] * colours[0]
    for key in ("min", "median", "max"):
        got = getattr(stats, key)[back]
        assert np.all(got >= obs.min(0) - 1e-5) and np.all(got <= obs.max(0) + 1e-5), key  # back wall only
    assert np.all(stats.max[inner] > gains["v0"] * colours[0] + 1e-3)  # other views contributed
    none = ~g["valid"]
    assert none.sum() > 20 and not stats.valid[none].any() and (stats.count[none] == 0).all()
    np.testing.assert_array_equal(stats.median[none], images["v0"][none])
    assert (stats.depth[none] == 0).all() and (stats.normals[none] == 0).all()
    assert np.isfinite(stats.median).all() and info["skipped"] == []


@pytest.mark.requires_vectorized
def test_stages_write_statistics_and_name_a_bad_file(tmp_path, load_stage):
    """render_mesh_depth per view, then material_stats: the same statistics as in one process; a NaN in an image
    is a PipelineError naming the file."""
    mesh, colours = holed_scene()
    cams = holed_views()[:4]
    images = gbuffer_images(mesh, colours, cams, {c.name: 1.0 + 0.2 * k for k, c in enumerate(cams)})
    write_ply(tmp_path / "mesh.ply", mesh)
    save_cameras(tmp_path / "cameras.json", cams)
    for name, im in images.items():
        write_rgb(tmp_path / "images" / f"{name}.exr", im)
    render, stats_stage = load_stage("render_mesh_depth"), load_stage("material_stats")
    for c in cams:
        render.main(str(tmp_path / "mesh.ply"), str(tmp_path / "cameras.json"),
                    str(tmp_path / "surface" / f"{c.name}.exr"), c.name, render.Params())
    out = tmp_path / "stats" / "v0.exr"
    params = StatsParams(max_views=2)

    def run(view, path):
        stats_stage.main(str(tmp_path / "cameras.json"), str(tmp_path / "surface"), str(tmp_path / "images"),
                         str(path), view, params)

    run("v0", out)
    got = read_statistics(out, cams[0], geometry=True)
    direct, _ = view_statistics(mesh, cams, "v0", images.__getitem__, params)
    assert got.count.max() == 2 and (got.count[~got.valid] == 0).all()
    np.testing.assert_array_equal(got.count, direct.count)
    for key in ("min", "median", "max", "normals", "depth"):
        np.testing.assert_allclose(getattr(got, key), getattr(direct, key), rtol=1e-5, atol=1e-6)
    bad = images["v2"].copy()
    bad[5, 5] = np.nan
    import OpenImageIO as oiio  # write_exr refuses NaN: write the file directly

    spec = oiio.ImageSpec(W, H, 3, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B")
    o = oiio.ImageOutput.create(str(tmp_path / "images" / "v2.exr"))
    o.open(str(tmp_path / "images" / "v2.exr"), spec)
    o.write_image(np.ascontiguousarray(bad))
    o.close()
    with pytest.raises(PipelineError, match=r"v2\.exr.*NaN"):
        run("v1", tmp_path / "stats" / "v1.exr")
    with pytest.raises(PipelineError, match="no faces"):
        write_ply(tmp_path / "empty.ply", Mesh(mesh.vertices))
        render.main(str(tmp_path / "empty.ply"), str(tmp_path / "cameras.json"), str(tmp_path / "e.exr"), "v0",
                    render.Params())


def test_stage_command_lines(repo):
    """Both stages run from the command line (no flag of a parameter collides with an input's)."""
    import subprocess
    import sys

    for script in ("render_mesh_depth", "material_stats"):
        res = subprocess.run([sys.executable, str(repo / "workflow" / "scripts" / f"{script}.py"), "--help"],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0 and "--view" in res.stdout, res.stderr


# ------------------------------------------------------- against a slow reference on a random scene


def _random_scene(seed: int):
    """Cameras around a textured ground plane z = 0 ([-2, 2]^2) under a floating textured square (z = 0.7,
    [-0.5, 0.4]^2) that occludes it, seen from above: (ref camera, its image, points, normals, valid; the
    sources, one of them twice (identical: equal costs)). Depth and images by exact ray casting."""
    g = np.random.default_rng(seed)
    tex = g.uniform(0.0, 1.0, (2, 9, 9, 3)).astype(np.float32)
    planes = ((0.0, (-2.0, 2.0, -2.0, 2.0)), (0.7, (-0.5, 0.4, -0.5, 0.4)))

    def cast(cam: Camera, gain):
        d, o = cam.pixel_rays(pixel_grid(W, H)), cam.center
        best = np.full(W * H, np.inf)
        colour = np.zeros((W * H, 3), np.float32)
        for k, (z, (x0, x1, y0, y1)) in enumerate(planes):
            t = (z - o[2]) / np.where(np.abs(d[:, 2]) > 1e-12, d[:, 2], 1e-12)
            p = o + t[:, None] * d
            hit = (t > 0) & (t < best) & (p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1)
            best[hit] = t[hit]
            i = np.clip(((p[hit, 0] - x0) / (x1 - x0) * 9).astype(int), 0, 8)
            j = np.clip(((p[hit, 1] - y0) / (y1 - y0) * 9).astype(int), 0, 8)
            colour[hit] = tex[k, i, j]
        hit = np.isfinite(best)
        p = o + np.where(hit, best, 0.0)[:, None] * d
        z = np.where(hit, cam.world_to_camera(p)[:, 2], 0.0)
        image = np.minimum(colour * np.asarray(gain, np.float32), 1.0).astype(np.float32)
        return image.reshape(H, W, 3), z.reshape(H, W).astype(np.float32), p.reshape(H, W, 3), hit.reshape(H, W)

    cams = []
    for k in range(9):
        a, r = g.uniform(0, 2 * np.pi), g.uniform(0.3, 1.6)
        eye = [r * np.cos(a), r * np.sin(a), g.uniform(1.6, 3.0)]
        cams.append(camera(f"s{k}", eye, [g.uniform(-0.3, 0.3), g.uniform(-0.3, 0.3), 0.0], fov=g.uniform(50, 80)))
    ref = camera("ref", [0.1, -0.2, 2.4], [0.0, 0.0, 0.0], fov=70.0)
    image, _, p, hit = cast(ref, [1.0, 1.0, 1.0])
    normal = np.broadcast_to(np.array([0.0, 0.0, 1.0], np.float32), (H, W, 3))
    srcs = []
    for cam in cams:
        im, z, _, _ = cast(cam, g.uniform(0.5, 1.5, 3))
        srcs.append(SourceView(cam, z, im))
    srcs.insert(3, SourceView(cams[2], srcs[2].depth, srcs[2].image))  # a duplicate: equal costs
    return ref, image, p, normal, hit, srcs


def _reference(ref, image, points, valid, srcs, params: StatsParams):
    """The module docstring's rule per pixel, in float64 NumPy: (count (H, W), min, median, max (H, W, 3),
    decisive (H, W): no test within rounding of its threshold, so float32 must agree)."""
    from hybridscene.core.pixels import bilinear

    pts = points.reshape(-1, 3).astype(np.float64)
    n = np.array([0.0, 0.0, 1.0])  # the ground and the square face up, the reference looks down
    m, eps = params.border_px, 1e-3
    vis, costs, colours, decisive = [], [], [], valid.ravel().copy()
    for s in srcs:
        cam = s.camera
        xy, z = cam.project(pts)
        ray = pts - cam.center
        dist = np.linalg.norm(ray, axis=1)
        cos = ray @ n / dist
        x, y = xy[:, 0], xy[:, 1]
        edge = np.minimum.reduce([x - m, cam.width - m - x, y - m, cam.height - m - y])
        inside = (z > 1e-6) & (edge >= 0)
        front = cos < -params.min_cos
        decisive &= ~(z > 1e-6) | (np.abs(edge) > eps)
        decisive &= ~inside | (np.abs(cos + params.min_cos) > eps)
        x0, y0 = np.floor(x - 0.5), np.floor(y - 0.5)
        xa = np.clip(x0, 0, cam.width - 1).astype(int)
        ya = np.clip(y0, 0, cam.height - 1).astype(int)
        xb, yb = np.minimum(xa + 1, cam.width - 1), np.minimum(ya + 1, cam.height - 1)
        foot = np.stack([s.depth[ya, xa], s.depth[ya, xb], s.depth[yb, xa], s.depth[yb, xb]]).astype(np.float64)
        c = np.clip(-cos, max(params.min_cos, 1e-3), 1.0)
        tol = 1.5 * z * (params.depth_tolerance + np.sqrt(1 - c * c) / c / cam.K[0, 0])
        lo, hi = foot.min(axis=0), foot.max(axis=0)
        depth_ok = (lo > 0) & (lo >= z - tol) & (hi <= z + tol)
        test = inside & front
        frac = np.minimum.reduce([np.abs(x - 0.5 - np.round(x - 0.5)), np.abs(y - 0.5 - np.round(y - 0.5))])
        decisive &= ~test | ((frac > eps) & ((lo == 0) | ((np.abs(lo - z + tol) > eps * z)
                                                         & (np.abs(z + tol - hi) > eps * z))))
        vis.append(test & depth_ok)
        costs.append((cos, dist))
        colours.append(bilinear(s.image, x, y).astype(np.float64))
    vis = np.array(vis)
    d_max = np.where(vis, np.array([d for _, d in costs]), 0.0).max(axis=0)
    cost = np.where(vis, np.array([c + d / np.maximum(d_max, 1e-12) for c, d in costs]), np.inf)
    ordered = np.sort(cost, axis=0)
    k = params.max_views
    count = np.minimum(vis.sum(axis=0), k)
    if k < len(srcs):  # the k-th and (k+1)-th costs apart, or equal (the duplicate: the same colour)
        finite = np.isfinite(ordered[k])
        gap = np.where(finite, ordered[k] - np.where(finite, ordered[k - 1], 0.0), 0.0)
        decisive &= ~finite | (gap == 0) | (gap > 1e-5)
    own = image.reshape(-1, 3).astype(np.float64)
    stats = np.repeat(own[None], 3, axis=0)
    for i in np.flatnonzero(valid.ravel() & (count > 0)):
        chosen = np.argsort(cost[:, i], kind="stable")[: count[i]]
        obs = np.concatenate([own[i][None], np.array([colours[j][i] for j in chosen])])
        stats[:, i] = [obs.min(axis=0), np.median(obs, axis=0), obs.max(axis=0)]
    return (count.reshape(H, W), *(s.reshape(H, W, 3) for s in stats), decisive.reshape(H, W))


@pytest.mark.parametrize("seed,max_views", [(1, 1), (2, 4), (3, 6), (4, 12)])
def test_statistics_match_a_slow_reference(seed, max_views, monkeypatch):
    """Random cameras over an occluded textured plane, one source twice (equal costs at the k-th place: the
    tie path): the statistics equal a per-pixel float64 reference wherever no test is within rounding of its
    threshold (almost every pixel)."""
    import hybridscene.appearance.view_statistics as vs

    ties = []
    breaker = vs._break_ties
    monkeypatch.setattr(vs, "_break_ties", lambda *a: ties.append(1) or breaker(*a))
    ref, image, points, normal, valid, srcs = _random_scene(seed)
    params = StatsParams(max_views=max_views)
    stats, info = reproject_statistics(ref, image, points, normal, valid, srcs, params)
    count, lo, med, hi, decisive = _reference(ref, image, points, valid, srcs, params)
    assert decisive.sum() > 0.9 * valid.sum() and (count[valid] > 0).mean() > 0.8
    assert (count[decisive] < max_views).any()  # pixels with fewer views than max_views (12: all of them)
    assert (count[decisive] == max_views).any() or max_views > len(srcs)  # and pixels with a choice
    np.testing.assert_array_equal(stats.count[decisive], count[decisive])
    for got, want in ((stats.min, lo), (stats.median, med), (stats.max, hi)):  # float32 projection: the
        # bilinear sample moves by about 1e-5 px, the colour by up to 1e-5 across a texture cell's edge
        np.testing.assert_allclose(got[decisive], want[decisive], rtol=1e-5, atol=3e-5)
    if max_views in (4, 6):
        assert ties  # the duplicate source straddles the k-th place somewhere
