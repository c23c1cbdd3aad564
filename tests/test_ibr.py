"""IBR (issue 10): per-view meshes, tiles, the rasterizer, blending weights, TM / ULR / PVM-H / PVM / hybrid.

The scene is a cube on a ground plane coloured by a known smooth function of the world position (as in
test_texturing); input views, their depth maps and the truth at novel views are ray cast from the true mesh, so
every renderer is compared with the true image. A global mesh without the cube makes the geometrically hard case.
"""

from __future__ import annotations

import numpy as np
import pytest
from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
from hybridscene.core.mesh_io import Mesh
from hybridscene.ibr.pvm import PvmMeshParams, TileParams, build_tiles, depth_mesh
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
    meshes = {c.name: depth_mesh(*depths[c.name], c, PvmMeshParams()) for c in cams}
    tiles = build_tiles(meshes, TileParams(coarse_resolution=8, fine_factor=4))
    textured, bake = bake_texture(mesh, cams, images.__getitem__, TextureParams(resolution=192, padding=2))
    no_cube, bake2 = bake_texture(ground(), cams, images.__getitem__, TextureParams(resolution=128, padding=2))
    return {"mesh": mesh, "scene": scene, "cams": cams, "images": images, "depths": depths, "meshes": meshes,
            "tiles": tiles, "textured": textured, "texture": bake.rgb, "no_cube": no_cube, "no_cube_texture": bake2.rgb}


def renderer(world, global_mesh="textured", vd=None, **params):
    from hybridscene.ibr.novel_view import IbrInputs, IbrParams, IbrRenderer

    tex = world["texture"] if global_mesh == "textured" else world["no_cube_texture"]
    inputs = IbrInputs(world["cams"], world["images"], world["meshes"], world["tiles"], world[global_mesh], tex, vd)
    return IbrRenderer(inputs, IbrParams(**params))


@pytest.mark.requires_vectorized
def test_renderers_match_truth(world):
    from hybridscene.render.scene import mesh_scene  # noqa: F401

    r = renderer(world)
    cam = cameras(1, phase=np.pi / 8, prefix="novel")[0]
    ref, g = truth(world["scene"], cam)
    out = r.render(cam)
    m = interior(g["depth"], g["valid"])
    scores = {k: psnr_of(out[k]["image"][m], ref[m]) for k in ("tm", "ulr", "pvm_h", "pvm", "hybrid")}
    print(scores)
    assert all(v > 24 for v in scores.values()), scores
    assert out["hybrid"]["share"]["tm"] > 0.5  # diffuse and well reconstructed: mostly TM
