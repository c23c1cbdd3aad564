"""IBR (issue 10): per-view meshes, tiles, the rasterizer, blending weights, TM / ULR / PVM-H / PVM / hybrid.

The scene is a cube on a ground plane coloured by a known smooth function of the world position (as in
test_texturing); input views, their depth maps and the truth at novel views are ray cast from the true mesh, so
every renderer is compared with the true image. A global mesh without the cube makes the geometrically hard case.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
from hybridscene.core.mesh_io import Mesh
from hybridscene.ibr import blend
from hybridscene.ibr.novel_view import METHODS
from hybridscene.ibr.pvm import PvmMeshParams, TileParams, build_tiles, depth_mesh, read_tiles, write_tiles
from test_texturing import colour_fn, cube, psnr_of

W, H = 96, 72


def ground(size: float = 3.0, n: int = 12, y: float = -0.5) -> Mesh:
    g = np.linspace(-size / 2, size / 2, n + 1)
    xx, zz = np.meshgrid(g, g, indexing="ij")
    v = np.stack([xx.ravel(), np.full(xx.size, y), zz.ravel()], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    f = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return Mesh(v.astype(np.float32), f.astype(np.int32))


def merge(*meshes: Mesh) -> Mesh:
    off = np.cumsum([0] + [len(m.vertices) for m in meshes])[:-1]
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.faces + o for m, o in zip(meshes, off)]).astype(np.int32))


def cameras(n=8, radius=2.6, elevation=25.0, prefix="view", phase=0.0, w=W, h=H):
    out = []
    el = np.radians(elevation)
    for k in range(n):
        az = 2 * np.pi * k / n + phase
        eye = radius * np.array([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)])
        R, t = look_at(eye, [0.0, -0.2, 0.0])
        out.append(Camera(f"{prefix}_{k:03d}", w, h, intrinsics_from_fov(w, h, 50.0), R, t))
    return out


def interior(depth: np.ndarray, valid: np.ndarray, margin: float = 2.0) -> np.ndarray:
    """Surface pixels at least ``margin`` px from a depth edge (> 5 cm) or the background (silhouettes alias)."""
    from scipy.ndimage import distance_transform_edt

    edge = ~valid.copy()
    edge[:, 1:] |= np.abs(np.diff(depth, axis=1)) > 0.05
    edge[1:, :] |= np.abs(np.diff(depth, axis=0)) > 0.05
    return valid & (distance_transform_edt(~edge) >= margin)


def truth(scene, cam):
    from hybridscene.render.gbuffer import render_gbuffer

    g = render_gbuffer(scene, cam)
    img = np.zeros((cam.height, cam.width, 3), np.float32)
    img[g["valid"]] = colour_fn(g["position"][g["valid"]])
    return img, g


@pytest.fixture(scope="module")
def world():
    from hybridscene.geometry.texturing import TextureParams, bake_texture
    from hybridscene.render.scene import mesh_scene

    mesh = merge(cube(3), ground())
    scene = mesh_scene(mesh)
    cams = cameras()
    images, depths = {}, {}
    for c in cams:
        images[c.name], g = truth(scene, c)
        depths[c.name] = (g["depth"], g["valid"])
    # Stride 1: at these small images a 2-pixel vertex step would blur the cube's silhouettes into a band of
    # uncertain geometry (at the toy's 640x480, stride 2 keeps the hybrid's shares: README, hybrid IBR).
    # The vote's meshes at stride 1 too (not 2 = stride x mask_downscale, as at the toy's size: at 96 x 72 it would
    # blur the silhouettes into uncertain geometry).
    mesh_params = PvmMeshParams(stride=1, vote_stride=1)
    meshes = {c.name: depth_mesh(*depths[c.name], c, mesh_params) for c in cams}
    vote_meshes = {c.name: depth_mesh(*depths[c.name], c, mesh_params.vote()) for c in cams}
    tiles = build_tiles(meshes, TileParams(coarse_resolution=8, fine_factor=4), vote_meshes)
    textured, bake = bake_texture(mesh, cams, images.__getitem__, TextureParams(resolution=192, padding=2))
    no_cube, bake2 = bake_texture(ground(), cams, images.__getitem__, TextureParams(resolution=128, padding=2))
    return {"mesh": mesh, "scene": scene, "cams": cams, "images": images, "depths": depths, "meshes": meshes,
            "vote_meshes": vote_meshes, "tiles": tiles, "textured": textured, "texture": bake.rgb, "no_cube": no_cube,
            "no_cube_texture": bake2.rgb}


def renderer(world, global_mesh="textured", vd=None, images=None, meshes=None, tiles=None, vote_meshes=None,
             **params):
    """An IbrRenderer of the world (its images, per-view meshes and tiles unless given; the vote's meshes: the
    world's of the views of ``meshes`` unless given)."""
    from hybridscene.ibr.novel_view import IbrInputs, IbrParams, IbrRenderer

    tex = world["texture"] if global_mesh == "textured" else world["no_cube_texture"]
    meshes = world["meshes"] if meshes is None else meshes
    vote_meshes = {v: world["vote_meshes"][v] for v in meshes} if vote_meshes is None else vote_meshes
    inputs = IbrInputs(world["cams"], world["images"] if images is None else images, meshes,
                       world["tiles"] if tiles is None else tiles, world[global_mesh], tex, vd, vote_meshes)
    return IbrRenderer(inputs, IbrParams(**params))


@pytest.mark.requires_vectorized
def test_renderers_match_truth(world):
    from hybridscene.render.scene import mesh_scene  # noqa: F401

    r = renderer(world)
    cam = cameras(1, phase=np.pi / 8, prefix="novel")[0]
    ref, g = truth(world["scene"], cam)
    t0 = time.perf_counter()
    out = r.render(cam)
    wall = time.perf_counter() - t0
    # each method's total is its wall time (the shared G-buffer in each): the steps plus what none of them timed
    totals = [out[k]["seconds"]["total"] for k in METHODS]
    assert sum(totals) - (len(METHODS) - 1) * out["tm"]["seconds"]["gbuffer"] <= wall
    for k in METHODS:
        sec = out[k]["seconds"]
        assert sec["other"] >= 0 and sec["total"] == pytest.approx(sum(v for s, v in sec.items() if s != "total"))
    m = interior(g["depth"], g["valid"])
    scores = {k: psnr_of(out[k]["image"][m], ref[m]) for k in ("tm", "ulr", "pvm_h", "pvm", "hybrid")}
    print(scores)
    assert all(v > 24 for v in scores.values()), scores
    share = out["hybrid"]["share"]
    assert share["tm"] > 0.5 and share["computed_pvm"] < 0.5, share  # diffuse, well reconstructed: mostly TM


@pytest.mark.requires_vectorized
def test_reading_only_the_views_used_gives_the_same_frames(world):
    """A renderer built without images and meshes finds the views a frame uses from the cameras, the global mesh
    and the tiles; with only those loaded every method's frame equals the fully loaded renderer's. Capped by
    max_input_views it names that many (ULR's candidates first) and renders from them; with none loaded it refuses."""
    full = renderer(world, ulr_candidates=3, layers=1)
    light = renderer(world, ulr_candidates=3, layers=1, images={}, meshes={})
    # Close to one side of the cube, a narrow field of view: the views behind the cube see none of it.
    R, t = look_at(np.array([2.0, 0.1, 0.3]), [0.0, -0.1, 0.1])
    cam = Camera("close", W, H, intrinsics_from_fov(W, H, 30.0), R, t)
    with pytest.raises(ValueError, match="no input view loaded"):
        light.render(cam)
    used = light.views_used(cam)
    assert 3 <= len(used) < len(world["cams"]), used
    with pytest.raises(ValueError, match="vote meshes of \\[\\]"):  # the vote's meshes of other views
        light.load({v: world["images"][v] for v in used}, {v: world["meshes"][v] for v in used}, {})
    light.load({v: world["images"][v] for v in used}, {v: world["meshes"][v] for v in used},
               {v: world["vote_meshes"][v] for v in used})
    ref, out = full.render(cam), light.render(cam)
    for m in METHODS:
        np.testing.assert_array_equal(out[m]["image"], ref[m]["image"], err_msg=m)
    capped = renderer(world, ulr_candidates=3, layers=1, max_input_views=3, images={}, meshes={})
    few = capped.views_used(cam)
    assert len(few) == 3 and set(few) < set(used), few
    capped.load({v: world["images"][v] for v in few}, {v: world["meshes"][v] for v in few})
    out = capped.render(cam)
    for m in METHODS:
        assert np.isfinite(out[m]["image"]).all(), m
    # With the three candidates, ULR is the full renderer's ULR.
    np.testing.assert_array_equal(out["ulr"]["image"], ref["ulr"]["image"])


@pytest.mark.parametrize("stride", [1, 2])
def test_depth_mesh_cuts_discontinuities_and_drops_islands(stride):
    cam = cameras(1, w=40, h=30)[0]
    z = np.full((30, 40), 2.0, np.float32)
    z[:, 20:] = 3.0  # a step: cut, not bridged
    z[4:8, 4:8] = 1.0  # an island of 2x2 vertices at stride 2 (4x4 at stride 1): dropped
    valid = np.ones_like(z, bool)
    valid[0, 0] = False
    m = depth_mesh(z, valid, cam, PvmMeshParams(depth_jump=0.03, min_island_faces=20, stride=stride))
    # Vertices on every stride-th row and column: (30 / stride) x (40 / stride) pixels, less the invalid corner
    # and the island.
    island = (4 // stride) ** 2
    assert len(m.vertices) == (30 // stride) * (40 // stride) - 1 - island
    zf = cam.world_to_camera(m.vertices[m.faces].reshape(-1, 3))[:, 2].reshape(-1, 3)
    assert np.all(zf.max(1) - zf.min(1) < 0.05)  # no triangle spans the step
    assert not np.any(np.abs(zf - 1.0) < 1e-3)  # the island is gone
    # Every remaining vertex unprojects its own pixel: its s t give back the pixel it came from.
    px = np.stack([m.uv[:, 0] * 40, (1 - m.uv[:, 1]) * 30], 1)
    back, depth = cam.project(m.vertices)
    assert np.allclose(back, px, atol=1e-3) and np.all(depth > 0)
    # Faces are counter-clockwise on screen (positive signed area with y down means clockwise: check one sign).
    p = back[m.faces]
    area = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])
    assert np.all(area < 0) or np.all(area > 0)
    empty = depth_mesh(z, np.zeros_like(valid), cam, PvmMeshParams())
    assert len(empty.vertices) == 0 and len(empty.faces) == 0


def test_tiles_partition_faces_and_round_trip(world, tmp_path):
    t = world["tiles"]
    for i, name in enumerate(t.views):
        n_faces = len(world["meshes"][name].faces)
        sel = t.view == i
        assert t.count[sel].sum() == n_faces
        assert sorted(t.order[name].tolist()) == list(range(n_faces))
    write_tiles(tmp_path / "index.npz", t)
    back = read_tiles(tmp_path / "index.npz")
    assert back.views == t.views and np.array_equal(back.voxel, t.voxel) and np.array_equal(back.start, t.start)
    assert np.allclose(back.grid.origin, t.grid.origin) and back.grid.fine == t.grid.fine
    with np.load(tmp_path / "index.npz", allow_pickle=False) as z:
        assert "order/view_000" in z.files and "vote/order/view_000" in z.files
    # The vote level: coarser meshes (stride 2: a quarter of the triangles) on the same grid, round-tripped.
    coarse = {c.name: depth_mesh(*world["depths"][c.name], c, PvmMeshParams(stride=1, vote_stride=2).vote())
              for c in world["cams"]}
    t2 = build_tiles(world["meshes"], TileParams(coarse_resolution=8, fine_factor=4), coarse)
    write_tiles(tmp_path / "index.npz", t2)
    v = read_tiles(tmp_path / "index.npz").vote
    assert v is not None and np.allclose(v.grid.origin, t.grid.origin) and np.array_equal(v.voxel, t2.vote.voxel)
    n_vote = sum(len(coarse[n].faces) for n in t.views)
    assert int(v.count.sum()) == n_vote and 0.15 < n_vote / int(t.count.sum()) < 0.35
    assert sorted(v.order["view_000"].tolist()) == list(range(len(coarse["view_000"].faces)))
    write_tiles(tmp_path / "fine.npz", build_tiles(world["meshes"], TileParams(coarse_resolution=8)))
    assert read_tiles(tmp_path / "fine.npz").vote is None
    with pytest.raises(ValueError, match="vote meshes"):
        build_tiles(world["meshes"], TileParams(), {"view_000": world["vote_meshes"]["view_000"]})


def test_rasterizer_coverage_and_depth_test():
    import torch
    from hybridscene.ibr.raster import rasterize

    # Two full-screen quads (as 4 triangles) at depths 2 and 1 in layer 0, the far one alone in layer 1.
    quad = torch.tensor([[[0, 0], [8, 0], [0, 6]], [[8, 0], [8, 6], [0, 6]]], dtype=torch.float32)
    xy = torch.cat([quad, quad, quad])
    z = torch.tensor([[2.0] * 3, [2.0] * 3, [1.0] * 3, [1.0] * 3, [2.0] * 3, [2.0] * 3])
    layer = torch.tensor([0, 0, 0, 0, 1, 1])
    r = rasterize(xy, z, layer, 2, 8, 6)
    assert torch.all(r.depth[..., 0] == 1.0) and torch.all(r.depth[..., 1] == 2.0)
    assert torch.all((r.face[..., 0] == 2) | (r.face[..., 0] == 3))
    assert torch.allclose(r.bary.sum(-1), torch.ones(6, 8, 2))
    # A small triangle covers exactly the pixel centres inside it; one behind the near plane is dropped.
    tri = torch.tensor([[[1.0, 1.0], [4.2, 1.0], [1.0, 3.2]], [[0, 0], [8, 0], [0, 6]]])
    r = rasterize(tri, torch.tensor([[1.0] * 3, [-1.0] * 3]), torch.tensor([0, 0]), 1, 8, 6)
    gy, gx = np.mgrid[0:6, 0:8] + 0.5
    inside = (gx >= 1) & (gy >= 1) & ((gx - 1) / 3.2 + (gy - 1) / 2.2 <= 1)
    assert np.array_equal(r.face[..., 0].numpy() >= 0, inside) and inside.sum() == 3
    empty = rasterize(torch.zeros((0, 3, 2)), torch.zeros((0, 3)), torch.zeros(0, dtype=torch.long), 3, 5, 4)
    assert torch.all(empty.face == -1) and torch.all(empty.depth == 0)


def _reference_raster(xy, z, layer, n_layers, width, height):
    """Brute force in float64: per layer and pixel centre the nearest triangle whose closed interior holds it."""
    depth = np.full((n_layers, height, width), np.inf)
    face = np.full((n_layers, height, width), -1)
    for f in range(len(xy)):
        (x0, y0), (x1, y1), (x2, y2) = xy[f]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12 or z[f].min() <= 1e-3:
            continue
        cols = np.arange(max(0, int(np.floor(xy[f, :, 0].min()))), min(width, int(np.ceil(xy[f, :, 0].max())) + 1))
        rows = np.arange(max(0, int(np.floor(xy[f, :, 1].min()))), min(height, int(np.ceil(xy[f, :, 1].max())) + 1))
        cy, cx = np.meshgrid(rows + 0.5, cols + 0.5, indexing="ij")
        w0 = ((x1 - cx) * (y2 - cy) - (x2 - cx) * (y1 - cy)) / area
        w1 = ((x2 - cx) * (y0 - cy) - (x0 - cx) * (y2 - cy)) / area
        w = np.stack([w0, w1, 1 - w0 - w1], -1)
        inside = (w >= -1e-9).all(-1)
        d = 1.0 / (np.clip(w, 0, None) / z[f]).sum(-1)
        r, c = np.nonzero(inside)
        for i, j in zip(r, c):
            y, x = rows[i], cols[j]
            if d[i, j] < depth[layer[f], y, x]:
                depth[layer[f], y, x], face[layer[f], y, x] = d[i, j], f
    return np.where(np.isfinite(depth), depth, 0.0), face


@pytest.mark.parametrize("origin", [0, 3000])
def test_rasterizer_matches_brute_force(origin):
    """Random triangles of every bucket size (sub-pixel to most of the image) in 3 layers, also far from the image
    origin (x near 3000 in float32): the faces of a float64 brute force, depth to float32 precision, weights
    that reproduce each covered pixel centre, 0 on empty cells."""
    import torch
    from hybridscene.ibr.raster import rasterize

    rng = np.random.default_rng(3)
    w = h = 40
    big = rng.uniform(-5, 45, (12, 3, 2))
    small = rng.uniform(0, 40, (300, 1, 2)) + rng.uniform(-1.5, 1.5, (300, 3, 2))
    local = np.concatenate([big, small])
    z = rng.uniform(1, 5, (len(local), 3)).astype(np.float32)
    layer = rng.integers(0, 3, len(local))
    xy = (local + [origin, 0]).astype(np.float32)  # the same triangles at the right end of a wide frame
    ref_depth, ref_face = _reference_raster(xy - np.float64([origin, 0]), z.astype(np.float64), layer, 3, w, h)
    r = rasterize(torch.from_numpy(xy), torch.from_numpy(z), torch.from_numpy(layer), 3, origin + w, h)
    face, depth = (a.permute(2, 0, 1)[:, :, origin:].numpy() for a in (r.face, r.depth))  # (L, H, W) as the reference
    assert (ref_face >= 0).mean() > 0.3 and np.array_equal(face, ref_face)
    np.testing.assert_allclose(depth, ref_depth, rtol=1e-5)
    all_faces = r.face.numpy().ravel()
    cells = np.flatnonzero(all_faces >= 0)
    bary = r.bary_at(torch.from_numpy(cells)).numpy()
    y, x, _ = np.unravel_index(cells, r.face.shape)
    persp = bary * z[all_faces[cells]]
    screen = persp / persp.sum(1, keepdims=True)  # the affine weights back from the perspective-correct ones
    np.testing.assert_allclose(bary.sum(1), 1.0, rtol=1e-5)
    np.testing.assert_allclose((screen[..., None] * xy[all_faces[cells]]).sum(1), np.stack([x + 0.5, y + 0.5], 1),
                               atol=2e-3)
    assert np.all(r.bary_at(torch.from_numpy(np.flatnonzero(all_faces < 0)[:50])).numpy() == 0)


def test_ulr_weights_fewer_views_and_ties():
    import torch

    pen = torch.tensor([[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [0.3, 0.1, 9, 9, 9, 9], [0.2, 9, 9, 9, 9, 9],
                        [0.5, 0.5, 0.5, 0.5, 0.5, 0.5], [1, 1, 1, 1, 1, 1]])
    valid = torch.tensor([[1, 1, 1, 1, 1, 1], [1, 1, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1],
                          [0, 0, 0, 0, 0, 0]], dtype=torch.bool)
    w = blend.ulr_weights(pen, valid, 4)
    assert torch.allclose(w[:4].sum(1), torch.ones(4)) and float(w[4].sum()) == 0.0
    assert (w[0] > 0).sum() == 4 and w[0, 4] == 0 and w[0, 0] > w[0, 3]  # the 4 best, better views weigh more
    assert torch.all(w[1, :2] > 0) and w[1, 1] > w[1, 0]  # 2 candidates: both used
    assert w[2, 0] == 1.0  # a single candidate
    assert torch.allclose(w[3], torch.full((6,), 1 / 6))  # equal penalties (all tied for the best): equal weights
    assert torch.isfinite(w).all()


def test_ulr_penalty_grazing_and_degenerate():
    import torch

    pts = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    novel = torch.tensor([0.0, 0.0, 1.0])
    views = torch.tensor([[0.0, 0.0, 2.0], [5.0, 0.0, 1e-4], [1.0, 0.0, 0.0]])  # same ray; grazing; at the point
    p = blend.ulr_penalty(pts, novel, views)
    assert torch.isfinite(p).all() and p[0, 0] < 1e-3 + 0.1 and p[0, 1] > 1.4


def test_two_means_empty_single_and_identical_clusters():
    import torch

    d = torch.tensor([[2.0, 2.0, 2.0, 0.0], [1.0, 0.0, 0.0, 0.0], [1.0, 1.01, 3.0, 3.02], [0.0, 0.0, 0.0, 0.0]])
    v = torch.tensor([[1, 1, 1, 0], [1, 0, 0, 0], [1, 1, 1, 1], [0, 0, 0, 0]], dtype=torch.bool)
    label, centres, counts = blend.two_means(d, v)
    assert counts[0].tolist() == [3, 0] and centres[0, 0] == 2.0  # identical depths: one cluster, one empty
    assert counts[1].tolist() == [1, 0]  # a single member
    assert counts[2].tolist() == [2, 2] and abs(centres[2, 0] - 1.005) < 1e-5 and abs(centres[2, 1] - 3.01) < 1e-5
    assert counts[3].tolist() == [0, 0] and torch.all(label[3] == -1)
    col = torch.rand(4, 4, 3)
    cc, spread = blend.cluster_colours(col, torch.rand(4, 4), label, spread_floor=0.02)
    assert torch.allclose(cc[1, 0], col[1, 0]) and torch.all(cc[0, 1] == 0) and torch.isfinite(cc).all()
    # A single member or an empty cluster: nothing to compare, spread inf; two or more members: finite.
    assert torch.isinf(spread[1, 0]) and torch.isinf(spread[0, 1]) and torch.isfinite(spread[0, 0])
    plain, none = blend.cluster_colours(col, torch.rand(4, 4), label)  # no spread asked: the same colours
    assert none is None and torch.allclose(plain[1, 0], col[1, 0])
    # Spatial support over a 3x3 frame of one pixel each: empty clusters get none; shares finite and sum to 1.
    cm, nm = torch.zeros(9, 2), torch.zeros(9, 2)
    cm[:4], nm[:4] = centres, counts
    s = blend.support_shares(blend.spatial_support(cm, nm, torch.arange(4), 3, 3, 3.0, 7.0), 7.0)
    assert s[0, 1] == 0 and torch.allclose(s[:3].sum(1), torch.ones(3)) and float(s[3].sum()) == 0
    # The front cluster of pixel 2 (supported by the one behind it, which it may hide) wins.
    assert s[2, 0] > 0.83


@pytest.mark.parametrize("iterations,merge", [(8, 0.0), (8, 0.05), (2, 0.0), (0, 0.0)])
def test_two_means_stopping_converged_pixels_changes_nothing(iterations, merge):
    """Pixels leave the iterations once their assignment is stable: labels, centres and counts equal bit for bit
    those of every pixel running all ``iterations`` (the plain loop here), on seeded layers of up to 12 depths
    (two surfaces, noise, ties, empty and full pixels)."""
    import torch

    g = torch.Generator().manual_seed(3)
    d = 1.0 + torch.rand(4000, 12, generator=g) * 0.05 + (torch.rand(4000, 12, generator=g) > 0.6) * \
        torch.rand(4000, 1, generator=g) * 2.0
    d[:300] = 1.5  # identical depths
    v = torch.rand(4000, 12, generator=g) > 0.25
    v[300:400] = False
    inf = torch.full_like(d, float("inf"))
    c0 = torch.where(v, d, inf).min(1).values.nan_to_num(0.0, posinf=0.0, neginf=0.0)
    c1 = torch.where(v, d, -inf).max(1).values.nan_to_num(0.0, posinf=0.0, neginf=0.0)
    for _ in range(iterations):
        far = v & ((d - c1[:, None]).abs() < (d - c0[:, None]).abs())
        near = v & ~far
        n0, n1 = near.sum(1), far.sum(1)
        c0 = torch.where(n0 > 0, torch.where(near, d, 0).sum(1) / n0.clamp(min=1), c0)
        c1 = torch.where(n1 > 0, torch.where(far, d, 0).sum(1) / n1.clamp(min=1), c1)
    far = v & ((d - c1[:, None]).abs() < (d - c0[:, None]).abs()) & ((c1 - c0).abs() >= merge)[:, None]
    if merge > 0:
        n0 = (v & ~far).sum(1)
        c0 = torch.where(n0 > 0, torch.where(v & ~far, d, 0).sum(1) / n0.clamp(min=1), c0)
    label = torch.where(v, far.long(), -1)
    counts = torch.stack([(label == 0).sum(1), (label == 1).sum(1)], 1).float()
    got = blend.two_means(d, v, iterations, merge)
    assert torch.equal(got[0], label) and torch.equal(got[2], counts)
    assert torch.equal(got[1], torch.stack([c0, c1], 1) * (counts > 0))


@pytest.mark.requires_vectorized
def test_vote_skips_only_pixels_it_cannot_make_uncertain(world):
    """The hybrid runs the vote's spatial filter only where a cluster is off the global depth range of its block or
    the block lacks a surface: the full vote, on every other pixel, is 0 or within the range (never uncertain)."""
    import torch
    from hybridscene.ibr.novel_view import _block_any, _block_range, _Frame
    from hybridscene.render.gbuffer import render_gbuffer

    r = renderer(world, "no_cube")
    cam = cameras(1, phase=np.pi / 8, prefix="novel")[0]
    f = _Frame(r, cam, render_gbuffer(r.scene, cam), r.loaded)
    s, thr = r.p.mask_downscale, r.p.geometry_threshold
    L = f.layers(s, None, {}, r.vote_level)
    _, vote, _, _, _ = f.cluster(L, {}, None, colour=False)
    lo, hi = _block_range(torch.where(f.valid, f.depth, torch.full_like(f.depth, float("nan"))), s)
    _, centres, counts = f.clusters(L)
    c_lo, c_hi = lo.reshape(-1)[L["pix"], None], hi.reshape(-1)[L["pix"], None]
    hole = _block_any(~f.valid, s).reshape(-1)[L["pix"]]
    need = ((counts > 0) & ((centres < c_lo - thr) | (centres > c_hi + thr))).any(1) | torch.isnan(c_lo[:, 0]) | hole
    skipped = ~need
    assert 0.2 < float(skipped.float().mean()) < 1.0  # the filter is skipped on most pixels, not all
    v = vote[skipped]
    assert bool(((v == 0) | ((v >= c_lo[skipped, 0] - thr) & (v <= c_hi[skipped, 0] + thr))).all())
    assert bool((need & (vote > 0)).any())  # where the cube is missing, votes off the global depth are kept


@pytest.mark.requires_vectorized
def test_hybrid_picks_pvm_where_the_global_mesh_is_wrong(world):
    """Global mesh without the cube: TM paints the ground on the cube; the hybrid switches to PVM there."""
    r = renderer(world, "no_cube")
    cam = cameras(1, phase=np.pi / 8, prefix="novel")[0]
    ref, g = truth(world["scene"], cam)
    out = r.render(cam)
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    cube_only = render_gbuffer(mesh_scene(cube(3)), cam)["valid"] & interior(g["depth"], g["valid"])
    scores = {k: psnr_of(out[k]["image"][cube_only], ref[cube_only]) for k in ("tm", "ulr", "pvm", "hybrid")}
    assert scores["hybrid"] > scores["tm"] + 10 and scores["hybrid"] > scores["ulr"] + 10, scores
    assert abs(scores["hybrid"] - scores["pvm"]) < 3, scores
    mask = out["hybrid"]["mask"]
    assert mask[cube_only][:, 0].mean() > 0.9  # red = PVM on the cube
    share = out["hybrid"]["share"]
    assert 0 < share["pvm"] <= share["computed_pvm"] <= 1


@pytest.mark.requires_vectorized
def test_photo_consistency_sends_wrong_per_view_meshes_to_ulr(world):
    """Per-view meshes of a cube 0.25 m off its true place (the depth maps wrong alike in every view), the global
    mesh right: the vote marks the cube's edges uncertain; the method's rule (pvm_consistency 0) sends them to PVM,
    whose layers' colours disagree there; the photo-consistency test keeps the global mesh's ULR there instead."""
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene

    shifted = cube(3)
    shifted = Mesh(shifted.vertices + np.float32([0.25, 0.0, 0.0]), shifted.faces)
    wrong = mesh_scene(merge(shifted, ground()))
    params = PvmMeshParams(stride=1, vote_stride=1)
    meshes = {}
    for c in world["cams"]:
        g = render_gbuffer(wrong, c)
        meshes[c.name] = depth_mesh(g["depth"], g["valid"], c, params)
    tiles = build_tiles(meshes, TileParams(coarse_resolution=8, fine_factor=4), meshes)
    cam = cameras(1, phase=np.pi / 8, prefix="novel")[0]
    ref, g = truth(world["scene"], cam)
    out = {}
    for k in (0.0, 8.0):
        out[k] = renderer(world, meshes=meshes, tiles=tiles, vote_meshes=meshes, pvm_consistency=k).render(
            cam, ("hybrid", "ulr"))
    edges = (out[0.0]["hybrid"]["mask"][..., 0] > 0.5) & g["valid"]  # where the method's rule picks PVM
    assert edges.mean() > 0.02, edges.mean()
    method, ours = (psnr_of(out[k]["hybrid"]["image"][edges], ref[edges]) for k in (0.0, 8.0))
    ulr = psnr_of(out[8.0]["ulr"]["image"][edges], ref[edges])
    pvm_weight = out[8.0]["hybrid"]["mask"][edges][:, 0].mean()
    assert ours > method + 10 and pvm_weight < 0.3, (method, ours, ulr, pvm_weight)  # mostly not PVM any more


@pytest.mark.requires_vectorized
def test_view_dependent_texture_selects_ulr(world):
    r = renderer(world, vd=np.ones((8, 8), np.float32))
    cam = cameras(1, phase=np.pi / 8, prefix="novel")[0]
    share = r.render(cam, ("hybrid",))["hybrid"]["share"]
    assert share["ulr"] > 0.8 and share["tm"] == 0.0


@pytest.mark.requires_vectorized
@pytest.mark.parametrize("case", ["unseen", "outside_grid", "looking_away", "inside_geometry", "grazing"])
def test_hard_cameras(world, case):
    """Pixels no input view sees are holes (marked, filled, counted); odd cameras give finite frames."""
    r = renderer(world)
    k = intrinsics_from_fov(W, H, 50.0)
    eye, target = {"unseen": ([1.2, 0.4, 1.2], [1.45, -0.5, 1.45]), "outside_grid": ([30.0, 10.0, 0.0], [0, -0.2, 0]),
                   "looking_away": ([0.0, 0.0, 3.0], [0.0, 0.0, 10.0]),
                   "inside_geometry": ([0.05, 0.0, 0.05], [1.0, 0.0, 0.0]),
                   "grazing": ([0.0, -0.47, 2.9], [0.0, -0.5, 0.0])}[case]
    R, t = look_at(eye, target)
    cam = Camera("novel", W, H, k, R, t)
    out = r.render(cam)
    for m in ("tm", "ulr", "pvm_h", "pvm", "hybrid"):
        img, hole = out[m]["image"], out[m]["hole"]
        assert img.shape == (H, W, 3) and np.isfinite(img).all() and hole.shape == (H, W)
        if hole.any() and not hole.all():
            assert np.all(img[hole].max(1) > 0)  # filled from the nearest coloured pixel
    if case == "unseen":
        assert out["ulr"]["hole"].sum() > 0
    if case == "looking_away":
        assert all(out[m]["hole"].all() for m in ("tm", "ulr", "pvm", "hybrid"))
    if case == "outside_grid":
        assert out["hybrid"]["share"]["pvm"] < 0.05


@pytest.mark.parametrize("stage", ["render_novel_view", "render_camera_path"])
def test_ibr_scripts_take_every_named_input_of_both_input_sets(load_stage, stage):
    """Snakemake passes every named input and param to main(): the harmonized set adds vd_texture (the rules'
    ibr_inputs), which the scripts once did not take ("unexpected keyword argument")."""
    import inspect

    args = set(inspect.signature(load_stage(stage).main).parameters)
    harmonized = {"images", "textured", "texture", "vd_texture"}  # rules/common.smk ibr_inputs, harmonized
    assert harmonized | {"cameras", "tiles", "novel_cameras", "meshes", "params"} <= args
    assert inspect.signature(load_stage(stage).main).parameters["vd_texture"].default is None  # raw: no such input
