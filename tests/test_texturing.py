"""Texturing: unwrap, texel rasterization, weighted-median bake, filling, OBJ export, held-out evaluation.

The "known texture" is a smooth colour function of the world position; views are synthesized by G-buffer
lookup of that function, so a correct bake reproduces it at every seen texel.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import RGB, read_exr, write_exr
from hybridscene.core.mesh_io import Mesh, read_ply, write_obj, write_ply

W, H = 96, 72


@pytest.fixture(scope="module")
def mi():
    from hybridscene.render.variant import use_mitsuba

    return use_mitsuba()


def colour_fn(p: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> (N, 3) linear RGB in [0.2, 0.8], smooth (period ~0.8 m)."""
    k = 2 * np.pi / 0.8
    return np.stack([0.5 + 0.3 * np.sin(k * p[:, 0] + 0.3 * p[:, 1]),
                     0.5 + 0.3 * np.cos(k * p[:, 1] - 0.5 * p[:, 2]),
                     0.5 + 0.3 * np.sin(k * (p[:, 2] + 0.4 * p[:, 0]))], axis=1).astype(np.float32)


def cube(n: int = 3) -> Mesh:
    """Cube [-0.5, 0.5]^3, each face an n x n grid of quads (2 triangles), outward winding."""
    verts, faces = [], []
    g = np.linspace(-0.5, 0.5, n + 1)
    for axis in range(3):
        for side in (-0.5, 0.5):
            u, v = [a for a in range(3) if a != axis]
            uu, vv = np.meshgrid(g, g, indexing="ij")
            p = np.zeros(((n + 1) ** 2, 3))
            p[:, axis], p[:, u], p[:, v] = side, uu.ravel(), vv.ravel()
            base = sum(len(x) for x in verts)
            i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            a = (i * (n + 1) + j).ravel() + base
            quads = np.stack([a, a + n + 1, a + n + 2, a + 1], axis=1)
            tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
            nrm = np.zeros(3)
            nrm[axis] = np.sign(side)
            e = np.cross(p[tri[0, 1] - base] - p[tri[0, 0] - base], p[tri[0, 2] - base] - p[tri[0, 0] - base])
            if np.dot(e, nrm) < 0:
                tri = tri[:, [0, 2, 1]]
            verts.append(p)
            faces.append(tri)
    return Mesh(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32))


def ring_cameras(n: int = 6, radius: float = 2.6, elevation_deg: float = 30.0, prefix: str = "view") -> list[Camera]:
    """``n`` cameras around the origin, above it (the cube's bottom face is never seen)."""
    cams = []
    el = np.radians(elevation_deg)
    for k in range(n):
        az = 2 * np.pi * k / n + 0.2
        eye = radius * np.array([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)])
        R, t = look_at(eye, [0.0, 0.0, 0.0])
        cams.append(Camera(f"{prefix}_{k:03d}", W, H, intrinsics_from_fov(W, H, 45.0), R, t))
    return cams


def synth_views(mesh: Mesh, cams: list[Camera], background=(0.0, 0.0, 0.0)) -> dict[str, np.ndarray]:
    """Linear images of the known texture: colour_fn at each pixel's hit point, ``background`` elsewhere."""
    from hybridscene.render.scene import mesh_scene
    from hybridscene.render.gbuffer import render_gbuffer

    scene = mesh_scene(mesh)
    out = {}
    for c in cams:
        g = render_gbuffer(scene, c)
        img = np.tile(np.asarray(background, np.float32), (c.height, c.width, 1))
        img[g["valid"]] = colour_fn(g["position"][g["valid"]])
        out[c.name] = img
    return out


def psnr_of(a, b):
    mse = float(np.mean((np.asarray(a, np.float64) - b) ** 2))
    return 100.0 if mse == 0 else -10 * np.log10(mse)


PARAMS = {"resolution": 128, "padding": 2}


@pytest.fixture(scope="module")
def baked(mi):
    from hybridscene.geometry.texturing import TextureParams, bake_texture

    mesh = cube()
    cams = ring_cameras()
    images = synth_views(mesh, cams)
    textured, result = bake_texture(mesh, cams, images.__getitem__, TextureParams(**PARAMS))
    return mesh, cams, images, textured, result


def test_sample_buffer_weighted_median():
    from hybridscene.geometry.texturing import SampleBuffer

    buf = SampleBuffer(3, 3)
    # Texel 0: values 1, 2, 10 with equal weight -> 2; texel 1: heavy sample wins; texel 2: never seen.
    for val, wt in ((1.0, 1.0), (10.0, 1.0), (2.0, 1.0)):
        buf.add(np.array([0]), np.full((1, 3), val, np.float32), np.array([wt], np.float32))
    buf.add(np.array([1]), np.full((1, 3), 5.0, np.float32), np.array([1.0], np.float32))
    buf.add(np.array([1]), np.full((1, 3), 7.0, np.float32), np.array([3.0], np.float32))
    # A 4th sample for texel 0 with a higher weight evicts a weight-1 one; low weights are ignored when full.
    buf.add(np.array([0]), np.full((1, 3), 2.5, np.float32), np.array([0.5], np.float32))
    med = buf.weighted_median()
    np.testing.assert_allclose(med[0], 2.0)
    np.testing.assert_allclose(med[1], 7.0)
    np.testing.assert_array_equal(buf.seen, [True, True, False])
    np.testing.assert_allclose(med[2], 0.0)


@pytest.mark.requires_vectorized
def test_rasterize_plane_positions(mi):
    """A plane whose uv is its xy: each texel's world position is its (s, t) centre."""
    from hybridscene.geometry.texturing import rasterize_atlas, texel_centres

    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    mesh = Mesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), None, None, v[:, :2].copy())
    tm = rasterize_atlas(mesh, 16, 8)
    assert tm.covered.all()
    st = texel_centres(16, 8).reshape(8, 16, 2)
    np.testing.assert_allclose(tm.position[..., :2], st, atol=1e-5)
    np.testing.assert_allclose(tm.normal[..., 2], 1.0)


@pytest.mark.requires_vectorized
def test_bake_matches_known_texture(baked):
    from hybridscene.geometry.texturing import rasterize_atlas

    mesh, _cams, _images, textured, result = baked
    h, w = result.rgb.shape[:2]
    assert max(h, w) <= 128 and textured.uv is not None and len(textured.vertices) >= len(mesh.vertices)
    tm = rasterize_atlas(textured, w, h)
    seen = result.seen
    assert seen.sum() > 0.4 * tm.covered.sum()
    assert not (seen & ~tm.covered).any()
    truth = colour_fn(tm.position[seen].astype(np.float64))
    assert psnr_of(result.rgb[seen], truth) > 30.0
    # Bottom face (normal -y) is seen by no view: filled (finite, plausible colours) and marked unseen.
    bottom = tm.covered & (tm.normal[..., 1] < -0.9)
    assert bottom.sum() > 0 and not seen[bottom].any()
    assert np.all(np.isfinite(result.rgb)) and result.rgb[bottom].min() >= 0.15 and result.rgb[bottom].max() <= 0.85
    assert all(c > 0 for c in result.contributions.values())


@pytest.mark.requires_vectorized
def test_background_view_and_outlier_view(baked):
    """A view that sees only background adds nothing; one badly exposed view does not move the median."""
    from hybridscene.geometry.texturing import TextureParams, bake, rasterize_atlas

    _mesh, cams, images, textured, result = baked
    h, w = result.rgb.shape[:2]
    tm = rasterize_atlas(textured, w, h)
    R, t = look_at([0.0, 0.0, 3.0], [0.0, 0.0, 10.0])  # looking away from the cube
    away = Camera("view_away", W, H, intrinsics_from_fov(W, H, 45.0), R, t)
    imgs = dict(images)
    imgs["view_away"] = np.full((H, W, 3), 0.9, np.float32)
    bright = cams[0].name
    imgs[bright] = images[bright] * 3.0  # +1.6 EV outlier
    params = TextureParams(**PARAMS)
    base = bake(textured, tm, cams, images.__getitem__, params)
    res = bake(textured, tm, cams + [away], imgs.__getitem__, params)
    assert res.contributions["view_away"] == 0
    np.testing.assert_array_equal(res.seen, base.seen)
    # Texels seen by >= 3 views: the weighted median ignores the outlier view.
    many = base.count >= 3
    assert many.sum() > 0.1 * base.seen.sum()
    truth = colour_fn(tm.position[many].astype(np.float64))
    assert psnr_of(res.rgb[many], truth) > 30.0


def write_case(tmp_path, mesh: Mesh, cams: list[Camera], images: dict[str, np.ndarray]):
    write_ply(tmp_path / "mesh.ply", mesh)
    save_cameras(tmp_path / "cameras.json", cams)
    (tmp_path / "lin").mkdir(exist_ok=True)
    for name, img in images.items():
        write_exr(tmp_path / "lin" / f"{name}.exr", {c: img[..., i] for i, c in enumerate(RGB)})


def run_texture_stage(load_stage, tmp_path, **params):
    mod = load_stage("texture_mesh")
    out = tmp_path / "out"
    mod.main(str(tmp_path / "mesh.ply"), str(tmp_path / "cameras.json"), str(tmp_path / "lin"),
             str(out / "textured.ply"), str(out / "texture.exr"), str(out / "mesh.obj"),
             mod.Params(**{**PARAMS, **params}))
    return out


@pytest.mark.requires_vectorized
def test_stage_outputs_obj_and_evaluation(mi, tmp_path, load_stage):
    mesh = cube()
    cams = ring_cameras()
    held = ring_cameras(2, radius=2.8, elevation_deg=35.0, prefix="held")
    images = synth_views(mesh, cams + held)
    write_case(tmp_path, mesh, cams, {c.name: images[c.name] for c in cams})
    out = run_texture_stage(load_stage, tmp_path)
    tex = read_exr(out / "texture.exr", RGB + ("seen",))
    assert set(np.unique(tex[..., 3])) <= {0.0, 1.0} and tex[..., 3].max() == 1.0
    tm = read_ply(out / "textured.ply")
    assert tm.uv is not None and tm.normals is not None and len(tm.faces) == len(mesh.faces)
    # OBJ: counts and references, 1-based indices in range.
    lines = (out / "mesh.obj").read_text().splitlines()
    counts = {k: sum(1 for ln in lines if ln.split(" ", 1)[0] == k) for k in ("v", "vt", "vn", "f")}
    assert counts == {"v": len(tm.vertices), "vt": len(tm.vertices), "vn": len(tm.vertices), "f": len(tm.faces)}
    assert "mtllib mesh.mtl" in lines and any(ln.startswith("usemtl ") for ln in lines)
    idx = np.array([[int(x) for x in c.split("/")] for ln in lines if ln.startswith("f ") for c in ln.split()[1:]])
    assert idx.min() == 1 and idx.max() == len(tm.vertices)
    assert "map_Kd mesh.png" in (out / "mesh.mtl").read_text() and (out / "mesh.png").stat().st_size > 0

    # Held-out evaluation with the true cameras of all views; the held-out photos have their own exposure and
    # white balance, the truth (capture/gt) is the radiance before them, in the units of the texture x 2.
    from hybridscene.core.image_io import GroundTruthView, write_ground_truth

    (tmp_path / "gt").mkdir()
    for c, wb in zip(held, ([1.25, 1.0, 0.8], [0.8, 1.0, 1.25])):
        write_exr(tmp_path / "lin" / f"{c.name}.exr",
                  {ch: images[c.name][..., i] * wb[i] for i, ch in enumerate(RGB)})
        h, w = images[c.name].shape[:2]
        z3, z1 = np.zeros((h, w, 3), np.float32), np.zeros((h, w), np.float32)
        write_ground_truth(tmp_path / "gt" / f"{c.name}.exr",
                           GroundTruthView(2.0 * images[c.name], z1, np.ones((h, w), bool), z3, z3, z3, z1))
    save_cameras(tmp_path / "all.json", cams + held)
    (tmp_path / "views.json").write_text(json.dumps({"train": [c.name for c in cams],
                                                     "heldout": [c.name for c in held]}))
    ev = load_stage("evaluate_texture")
    ev.main(str(out / "textured.ply"), str(out / "texture.exr"), str(tmp_path / "all.json"),
            str(tmp_path / "views.json"), str(tmp_path / "lin"), str(tmp_path / "report" / "texture.json"),
            str(tmp_path / "previews"), ev.Params(), truth=str(tmp_path / "gt"))
    rep = json.loads((tmp_path / "report" / "texture.json").read_text())
    # The photos' white balance costs raw PSNR; the per-view gain removes it; against the truth one scene gain
    # (x2) does.
    assert rep["mean"]["psnr_gain"] > 30.0 and rep["mean"]["psnr_gain"] > rep["mean"]["psnr"] + 5.0
    assert rep["mean"]["psnr_true"] > 30.0 and rep["mean"]["psnr_true"] > rep["mean"]["psnr"] + 5.0
    assert np.allclose(rep["scene_gain"], 2.0, rtol=0.05)
    # The truth itself pays for the two photos' opposite white balances as the near-perfect texture does.
    oracle = rep["mean"]["psnr_oracle"]
    assert abs(oracle - rep["mean"]["psnr"]) < 2.0 < rep["mean"]["psnr_gain"] - oracle
    # No specular albedo in this truth: every covered pixel is diffuse.
    assert rep["mean"]["glossy_fraction"] == 0.0
    # One gain for the scene over both photos cannot undo their opposite white balances (green: 1.0 in both).
    assert rep["photo_scene_gain"][1] == pytest.approx(1.0, rel=0.02)
    scene_psnr = rep["mean"]["psnr_scene"]
    assert abs(scene_psnr - rep["mean"]["psnr"]) < 1.0 < rep["mean"]["psnr_gain"] - scene_psnr
    for k in ("psnr", "psnr_gain", "psnr_scene", "psnr_oracle"):
        assert rep["mean"][f"{k}_diffuse"] == pytest.approx(rep["mean"][k])
    assert 0.05 < rep["mean"]["coverage"] < 0.9
    assert 0.8 < rep["mean"]["observed"] <= 1.0
    assert sorted(p.name for p in (tmp_path / "previews").iterdir()) == ["held_000.png", "held_001.png"]


def test_gain_compensation(mi):
    from hybridscene.eval.image_metrics import psnr, rgb_gain

    rng = np.random.default_rng(0)
    a = rng.uniform(0.1, 0.6, (8, 8, 3)).astype(np.float32)
    mask = np.ones((8, 8), bool)
    b = a * np.array([1.4, 1.0, 0.7], np.float32)
    g = rgb_gain(a, b, mask)
    np.testing.assert_allclose(g, [1.4, 1.0, 0.7], rtol=1e-5)
    assert psnr(a * g.astype(np.float32), b, mask) > 80 and psnr(a, b, mask) < 25


def test_gain_fitted_view_by_view_equals_the_fit_over_all_views():
    """evaluate_texture fits the scene's gain one view at a time (memory of one view): the same gain as one fit
    over every view's pixels, saturated pixels and masks included."""
    from hybridscene.eval.image_metrics import RGBGainFit, rgb_gain

    rng = np.random.default_rng(1)
    views = [(rng.uniform(0, 1.2, (6, 9, 3)).astype(np.float32), rng.uniform(0, 1.2, (6, 9, 3)).astype(np.float32),
              rng.uniform(size=(6, 9)) < 0.7) for _ in range(4)]
    fit = RGBGainFit()
    for rendered, target, mask in views:
        fit.add(rendered, target, mask)
    whole = rgb_gain(*(np.concatenate([v[i] for v in views]) for i in range(3)))
    np.testing.assert_allclose(fit.gain(), whole, rtol=1e-12)
    assert np.all(RGBGainFit().gain() == 1.0)  # no pixels: gain 1


@pytest.mark.requires_vectorized
def test_holes_degenerate_faces_finite(mi, tmp_path, load_stage):
    mesh = cube(4)
    keep = np.ones(len(mesh.faces), bool)
    keep[5:12] = False  # a hole
    faces = mesh.faces[keep]
    # Degenerate triangles: repeated vertex, and three collinear vertices; plus an unreferenced vertex.
    v = np.concatenate([mesh.vertices, [[0.5, 0.0, 0.0], [0.5, 0.1, 0.0], [0.5, 0.2, 0.0], [9, 9, 9]]])
    n0 = len(mesh.vertices)
    faces = np.concatenate([faces, [[0, 0, 1], [n0, n0 + 1, n0 + 2]]]).astype(np.int32)
    bad = Mesh(v.astype(np.float32), faces)
    cams = ring_cameras(4)
    write_case(tmp_path, bad, cams, synth_views(bad, cams))
    out = run_texture_stage(load_stage, tmp_path, chunk_texels=1000)  # also exercises the chunked paths
    tex = read_exr(out / "texture.exr", RGB + ("seen",))  # read_exr rejects NaN / Inf
    assert tex[..., 3].sum() > 0
    tm = read_ply(out / "textured.ply")
    assert np.all(np.isfinite(tm.uv)) and np.all(np.isfinite(tm.normals)) and len(tm.faces) == len(faces)


@pytest.mark.requires_vectorized
def test_bad_inputs(mi, tmp_path, load_stage):
    mesh = cube(1)
    cams = ring_cameras(2)
    images = synth_views(mesh, cams)
    write_case(tmp_path, mesh, cams, images)
    (tmp_path / "lin" / f"{cams[1].name}.exr").unlink()
    with pytest.raises(PipelineError, match=cams[1].name):
        run_texture_stage(load_stage, tmp_path)
    write_exr(tmp_path / "lin" / f"{cams[1].name}.exr", {c: np.zeros((10, 10)) for c in RGB})
    with pytest.raises(PipelineError, match="camera"):
        run_texture_stage(load_stage, tmp_path)
    write_ply(tmp_path / "mesh.ply", Mesh(mesh.vertices))
    with pytest.raises(PipelineError, match="no faces"):
        run_texture_stage(load_stage, tmp_path)


def test_write_obj_without_normals(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    write_obj(tmp_path / "t.obj", Mesh(v, np.array([[0, 1, 2]], np.int32), None, None, v[:, :2].copy()), "t.png")
    text = (tmp_path / "t.obj").read_text()
    assert "f 1/1 2/2 3/3" in text and (tmp_path / "t.mtl").is_file()
