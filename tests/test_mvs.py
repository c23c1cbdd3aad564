"""Multi-view stereo: plane-sweep depth on a synthetic textured plane + box (ray-cast G-buffers, shaded in
NumPy with per-view exposure / white balance and a glossy patch), geometric filter, COLMAP array files,
stages select_views -> estimate_depth -> filter_depth -> fuse_depth."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import DEPTH, read_exr, write_exr
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from scipy.ndimage import binary_erosion, gaussian_filter

W, H = 96, 72
FLAT = (0.62, 0.92, 0.55, 0.85)  # (s0, s1, t0, t1) atlas region of constant albedo (textureless)
GLOSSY = (0.08, 0.38, 0.55, 0.85)  # region with a sharp view-dependent highlight on top of the texture
GAINS = [1.0, 0.6, 1.4, 0.8]  # per-view exposure
WB = [(1, 1, 1), (1.1, 1, 0.9), (0.9, 1, 1.2), (1.05, 1, 1)]  # per-view white balance


def _scene_mesh() -> Mesh:
    """Floor square z = 0 (4 m, uv over the whole atlas) and a box [-0.4, 0.4]^2 x [0, 0.5] (uv strips)."""
    v = [[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]]
    f = [[0, 1, 2], [0, 2, 3]]
    uv = [[0, 0], [1, 0], [1, 1], [0, 1]]
    a, b, top = -0.4, 0.4, 0.5
    quads = [([a, a, top], [b, a, top], [b, b, top], [a, b, top]), ([a, a, 0], [b, a, 0], [b, a, top], [a, a, top]),
             ([b, a, 0], [b, b, 0], [b, b, top], [b, a, top]), ([b, b, 0], [a, b, 0], [a, b, top], [b, b, top]),
             ([a, b, 0], [a, a, 0], [a, a, top], [a, b, top])]
    for i, q in enumerate(quads):
        base = len(v)
        v += [list(p) for p in q]
        f += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
        s0, s1 = i / 5 + 0.01, (i + 1) / 5 - 0.01
        uv += [[s0, 0.01], [s1, 0.01], [s1, 0.19], [s0, 0.19]]
    return Mesh(np.array(v, np.float32), np.array(f, np.int32), None, None, np.array(uv, np.float32))


def _cameras(n=4) -> list[Camera]:
    cams = []
    for i in range(n):
        ang = np.radians(-15 + 10 * i)
        R, t = look_at([2.2 * np.sin(ang), -1.6, 2.2 * np.cos(ang) + 0.3], [0, 0, 0.2], up=(0, 0, 1))
        cams.append(Camera(f"view_{i:03d}", W, H, intrinsics_from_fov(W, H, 55), R, t))
    return cams


def _in(uv, box):
    return (uv[..., 0] > box[0]) & (uv[..., 0] < box[1]) & (uv[..., 1] > box[2]) & (uv[..., 1] < box[3])


@pytest.fixture(scope="module")
def synth():
    """Rendered views: dict with cams, images (H, W, 3) linear, gbuffers, the mesh and its Mitsuba scene."""
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_to_mitsuba, sample_atlas
    from hybridscene.render.variant import use_mitsuba

    mi = use_mitsuba()  # ray casting: the tests using this fixture are marked requires_vectorized
    mesh = _scene_mesh()
    scene = mi.load_dict({"type": "scene", "m": mesh_to_mitsuba(mesh)})
    rng = np.random.default_rng(0)
    tex = gaussian_filter(rng.random((256, 256)), 1.5)
    tex = (0.15 + 0.7 * (tex - tex.min()) / (tex.max() - tex.min())).astype(np.float32)
    light = np.array([0.3, -0.9, 0.6]) / np.linalg.norm([0.3, -0.9, 0.6])
    cams, images, gbufs = _cameras(), [], []
    for cam, gain, wb in zip(cams, GAINS, WB):
        g = render_gbuffer(scene, cam)
        uv = g["uv"].reshape(-1, 2)
        alb = np.where(_in(uv, FLAT), 0.5, sample_atlas(tex, uv))
        pos, n = g["position"].reshape(-1, 3), g["normal"].reshape(-1, 3)
        view = pos - cam.center
        view /= np.linalg.norm(view, axis=1, keepdims=True) + 1e-12
        refl = view - 2 * np.sum(view * n, 1, keepdims=True) * n
        spec = 3.0 * np.clip(refl @ light, 0, 1) ** 20 * _in(uv, GLOSSY)
        lum = (0.8 * alb + spec) * g["valid"].ravel() * gain
        images.append(np.stack([lum * c for c in wb], -1).reshape(H, W, 3).astype(np.float32))
        gbufs.append(g)
    return {"cams": cams, "images": images, "gbufs": gbufs, "mesh": mesh, "scene": scene}


def _params(**kw):
    from hybridscene.geometry.plane_sweep import DepthParams

    return DepthParams(**{"downscale": 1, "num_planes": 48, "window": 7, **kw})


@pytest.fixture(scope="module")
def depth1(synth):
    """Depth of view 1 from views 0, 2, 3."""
    from hybridscene.geometry.plane_sweep import estimate_depth

    c, im = synth["cams"], synth["images"]
    return estimate_depth(im[1], c[1], [im[0], im[2], im[3]], [c[0], c[2], c[3]], 1.5, 5.0, _params(top_k=2))


@pytest.mark.requires_vectorized
def test_depth_accuracy_textured(synth, depth1):
    g = synth["gbufs"][1]
    gt, uv = g["depth"], g["uv"]
    r = depth1
    assert r["depth"].shape == (H, W) and r["normal"].shape == (H, W, 3)
    for k in ("depth", "normal", "cost"):
        assert np.all(np.isfinite(r[k]))
    assert np.all(r["depth"][~r["valid"]] == 0) and np.all(r["depth"][r["valid"]] > 0)
    # Textured pixels away from depth edges, image borders and the special patches.
    edges = np.zeros_like(gt, bool)
    edges[1:-1, 1:-1] = np.abs(gt[1:-1, 2:] - gt[1:-1, :-2]) + np.abs(gt[2:, 1:-1] - gt[:-2, 1:-1]) > 0.05
    edges |= g["triangle"] < 0
    interior = binary_erosion(~edges, iterations=4, border_value=0)
    textured = interior & ~_in(uv, FLAT) & ~_in(uv, GLOSSY) & g["valid"]
    rel = np.abs(r["depth"] - gt) / np.maximum(gt, 1e-6)
    good = r["valid"] & (rel < 0.01)
    assert good[textured].mean() > 0.9, (good[textured].mean(), r["valid"][textured].mean())
    # Normals of accurate pixels on the floor point up (world +z), within ~15 degrees mostly.
    floor = good & (g["triangle"] < 2) & (np.abs(r["normal"]).sum(-1) > 0)
    assert (r["normal"][floor][:, 2] > np.cos(np.radians(15))).mean() > 0.8


@pytest.mark.requires_vectorized
def test_textureless_invalid_and_glossy_handled(synth, depth1):
    g = synth["gbufs"][1]
    gt, uv = g["depth"], g["uv"]
    r = depth1
    flat = binary_erosion(_in(uv, FLAT) & g["valid"], iterations=4)  # window (7) fully inside the flat patch
    assert flat.sum() > 50
    assert r["valid"][flat].mean() < 0.05
    assert np.all(r["depth"][flat & ~r["valid"]] == 0)
    glossy = binary_erosion(_in(uv, GLOSSY) & g["valid"], iterations=3)
    rel = np.abs(r["depth"] - gt) / np.maximum(gt, 1e-6)
    ok = ~r["valid"] | (rel < 0.05)  # glossy: invalid or accurate
    assert ok[glossy].mean() > 0.9


@pytest.mark.requires_vectorized
def test_geometric_filter_removes_outlier(synth):
    from hybridscene.geometry.depth_filter import geometric_consistency

    c, gb = synth["cams"], synth["gbufs"]
    depths = [g["depth"].copy() for g in gb]
    ref = depths[1].copy()
    ref[30:36, 40:46] *= 1.2  # an outlier patch: 20% too far
    count = geometric_consistency(c[1], ref, [c[0], c[2], c[3]], [depths[0], depths[2], depths[3]])
    assert np.all(count[30:36, 40:46] == 0)
    inside = binary_erosion(gb[1]["valid"], iterations=3)
    assert (count[inside] >= 2).mean() > 0.9


def test_colmap_array_round_trip(tmp_path):
    from hybridscene.geometry.colmap_dense import read_colmap_array, write_colmap_array

    rng = np.random.default_rng(1)
    a = rng.random((5, 7, 3)).astype(np.float32)
    write_colmap_array(tmp_path / "n.bin", a)
    raw = (tmp_path / "n.bin").read_bytes()
    assert raw.startswith(b"7&5&3&")
    # COLMAP layout: plane by plane, each row-major (Mat::Get index = slice * W * H + row * W + col).
    data = np.frombuffer(raw[len(b"7&5&3&"):], "<f4")
    assert data[2 * 35 + 3 * 7 + 4] == a[3, 4, 2]
    np.testing.assert_array_equal(read_colmap_array(tmp_path / "n.bin"), a)
    d = rng.random((4, 6)).astype(np.float32)
    write_colmap_array(tmp_path / "d.bin", d)
    np.testing.assert_array_equal(read_colmap_array(tmp_path / "d.bin")[..., 0], d)
    (tmp_path / "bad.bin").write_bytes(b"garbage")
    with pytest.raises(PipelineError, match="bad.bin"):
        read_colmap_array(tmp_path / "bad.bin")


def test_select_neighbours_prefers_good_angles():
    from hybridscene.geometry.view_selection import SelectParams, select_neighbours

    rng = np.random.default_rng(0)
    pts = rng.uniform([-1, -1, -0.2], [1, 1, 0.2], (500, 3))
    cams = []
    for name, ang in (("a", 0), ("b", 0.2), ("c", 15), ("d", 30), ("e", 170)):
        a = np.radians(ang)
        R, t = look_at([3 * np.sin(a), 0, 3 * np.cos(a)], [0, 0, 0], up=(0, 1, 0))
        cams.append(Camera(name, 64, 48, intrinsics_from_fov(64, 48, 60), R, t))
    out = select_neighbours(cams, pts, SelectParams(num_neighbours=3))
    assert out["a"]["neighbours"][:2] == ["c", "d"]  # 15 and 30 degrees beat the near-duplicate b
    assert "e" not in out["a"]["neighbours"]  # opposite view
    assert 2.0 < out["a"]["depth_min"] < 2.8 and 3.2 < out["a"]["depth_max"] < 4.5


def _pair_scores_loop(cams, pts, p):
    """The pair scores as select_neighbours computed them before vectorization (one pair at a time)."""
    from hybridscene.geometry.view_selection import angle_weight, visibility

    vis, _ = visibility(cams, pts)
    centers, fwd = np.stack([c.center for c in cams]), np.stack([c.forward for c in cams])
    rays = centers[:, None, :] - pts[None]
    rays /= np.maximum(np.linalg.norm(rays, axis=2, keepdims=True), 1e-12)
    score = np.zeros((len(cams), len(cams)))
    for i in range(len(cams)):
        for j in range(i + 1, len(cams)):
            both = vis[i] & vis[j]
            if fwd[i] @ fwd[j] < np.cos(np.radians(p.max_view_angle_deg)) or not both.any():
                continue
            theta = np.degrees(np.arccos(np.clip(np.einsum("pk,pk->p", rays[i, both], rays[j, both]), -1, 1)))
            score[i, j] = score[j, i] = angle_weight(theta, p.min_angle_deg, p.max_angle_deg, p.angle_sigma_deg).sum()
    return score


@pytest.mark.parametrize("max_block", [1 << 21, 500])  # one block of points, and many small ones
def test_pair_scores_vectorized_equal_the_pairwise_loop(max_block):
    from hybridscene.geometry.view_selection import SelectParams, pair_scores, visibility

    rng = np.random.default_rng(3)
    pts = rng.uniform([-1, -1, -1], [1, 1, 1], (700, 3))
    cams = []
    for k in range(30):  # a ring, with views looking away (view angle gate) and views seeing nothing
        a = 2 * np.pi * k / 30
        target = [0, 0, 0] if k % 7 else [6 * np.sin(a), 0.5, 6 * np.cos(a)]
        R, t = look_at([3 * np.sin(a), 0.3 * (k % 3), 3 * np.cos(a)], target, up=(0, 1, 0))
        cams.append(Camera(f"v{k:02d}", 64, 48, intrinsics_from_fov(64, 48, 50 + k), R, t))
    p = SelectParams()
    vis, _ = visibility(cams, pts)
    got = pair_scores(cams, pts, vis, p, max_block=max_block)
    want = _pair_scores_loop(cams, pts, p)
    assert (want > 0).sum() > 100 and (want == 0).sum() > 30
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got, got.T)


@pytest.mark.requires_vectorized
def test_stages_end_to_end(synth, tmp_path, load_stage):
    """select_views -> estimate_depth (all views) -> refine_depth -> filter_depth -> fuse_depth; the refined
    maps at least as complete and as accurate as the photometric ones; fused points near the mesh."""
    from scipy.spatial import cKDTree

    cams, images = synth["cams"], synth["images"]
    save_cameras(tmp_path / "cameras.json", cams)
    img_dir = tmp_path / "images"
    for c, im in zip(cams, images):
        write_exr(img_dir / f"{c.name}.exr", {"R": im[..., 0], "G": im[..., 1], "B": im[..., 2]})
    # Sparse points: surface samples in the metric frame scaled by 1/2 (an "SfM frame") + the transform back.
    pts = np.concatenate([g["position"][g["valid"]][::7] for g in synth["gbufs"]])
    write_ply(tmp_path / "points.ply", Mesh((pts / 2).astype(np.float32)))
    (tmp_path / "sim3.json").write_text(json.dumps({"scale": 2.0, "R": np.eye(3).tolist(), "t": [0, 0, 0]}))

    sel = load_stage("select_views")
    sel.main(str(tmp_path / "cameras.json"), str(tmp_path / "points.ply"), str(tmp_path / "sim3.json"),
             str(tmp_path / "neighbours.json"), sel.Params(num_neighbours=3))
    nb = json.loads((tmp_path / "neighbours.json").read_text())
    assert set(nb) == {c.name for c in cams} and all(len(v["neighbours"]) == 3 for v in nb.values())
    gt1 = synth["gbufs"][1]["depth"]
    assert nb["view_001"]["depth_min"] < gt1[gt1 > 0].min() and nb["view_001"]["depth_max"] > gt1.max()

    est = load_stage("estimate_depth")
    for c in cams:
        est.main(str(tmp_path / "cameras.json"), str(img_dir), str(tmp_path / "neighbours.json"),
                 str(tmp_path / "depth" / f"{c.name}.exr"), c.name, est.Params(downscale=1, num_planes=32, top_k=2))
    ref = load_stage("refine_depth")
    for c in cams:
        ref.main(str(tmp_path / "cameras.json"), str(img_dir), str(tmp_path / "neighbours.json"),
                 str(tmp_path / "depth"), c.name, str(tmp_path / "geom" / f"{c.name}.exr"),
                 ref.Params(downscale=1, top_k=2))
    geom = read_exr(tmp_path / "geom" / "view_001.exr", DEPTH)
    photo = read_exr(tmp_path / "depth" / "view_001.exr", DEPTH)

    def good(m):  # valid and within 1% of the truth
        return (m[..., 1] > 0) & (np.abs(m[..., 0] - gt1) < 0.01 * np.maximum(gt1, 1e-6))

    # Measured: 4762 of 5700 valid pixels within 1% after refinement, 4615 of 5631 before.
    n_good, n_valid = good(geom).sum(), (geom[..., 1] > 0).sum()
    assert n_good >= good(photo).sum() and n_good / n_valid >= good(photo).sum() / (photo[..., 1] > 0).sum()
    flt = load_stage("filter_depth")
    for c in cams:
        flt.main(str(tmp_path / "cameras.json"), str(tmp_path / "neighbours.json"), str(tmp_path / "geom"), c.name,
                 str(tmp_path / "filtered" / f"{c.name}.exr"), flt.Params(min_consistent=1))
    raw = geom
    filt = read_exr(tmp_path / "filtered" / "view_001.exr", DEPTH + ("consistent",))
    assert filt[..., 1].sum() <= raw[..., 1].sum() and filt[..., 1].sum() > 0.3 * raw[..., 1].sum()
    rel = np.abs(filt[..., 0] - gt1) / np.maximum(gt1, 1e-6)
    assert (rel[filt[..., 1] > 0] < 0.02).mean() > 0.9

    fuse = load_stage("fuse_depth")
    fuse.main(str(tmp_path / "cameras.json"), str(img_dir), str(tmp_path / "filtered"), str(tmp_path / "fused.ply"),
              fuse.Params(min_num_pixels=2))
    cloud = read_ply(tmp_path / "fused.ply")
    assert len(cloud.vertices) > 500 and cloud.normals is not None and cloud.colors_srgb is not None
    # Distance to the true surface, measured against dense samples of the rendered positions.
    surf = np.concatenate([g["position"][g["valid"]] for g in synth["gbufs"]])
    dist, _ = cKDTree(surf).query(cloud.vertices)
    assert np.median(dist) < 0.01 and (dist < 0.03).mean() > 0.9


@pytest.mark.requires_vectorized
def test_bad_inputs(tmp_path, load_stage, synth):
    est = load_stage("estimate_depth")
    save_cameras(tmp_path / "cameras.json", synth["cams"])
    (tmp_path / "nb.json").write_text(json.dumps({"view_000": {"neighbours": ["view_001"], "depth_min": 1,
                                                                "depth_max": 4}}))
    with pytest.raises(PipelineError, match="view_000.exr"):
        est.main(str(tmp_path / "cameras.json"), str(tmp_path / "nope"), str(tmp_path / "nb.json"),
                 str(tmp_path / "d.exr"), "view_000", est.Params())
    with pytest.raises(PipelineError, match="nb.json"):
        est.main(str(tmp_path / "cameras.json"), str(tmp_path), str(tmp_path / "nb.json"), str(tmp_path / "d.exr"),
                 "view_009", est.Params())


# Run in a fresh interpreter: fuse 6 noisy fronto-parallel depth maps of a plane at z = 3 m while the job asks
# for 2 threads; prints the point count and a hash.
_FUSE_IN_A_PROCESS = """
import hashlib, sys, tempfile
from pathlib import Path
import numpy as np
from hybridscene.core.cameras import Camera, intrinsics_from_fov
from hybridscene.core.mesh_io import read_ply
from hybridscene.core.threads import set_threads
from hybridscene.geometry.colmap_dense import run_fusion, write_workspace
set_threads(2)
W, H = 96, 72
rng = np.random.default_rng(0)
cams = [Camera(f"v{i}", W, H, intrinsics_from_fov(W, H, 60), np.eye(3), [-0.3 * (i % 3), -0.3 * (i // 3), 0])
        for i in range(6)]
zs = [(3.0 + 0.003 * rng.standard_normal((H, W))).astype(np.float32) for _ in cams]
ns = [np.broadcast_to(np.float32([0, 0, -1]), (H, W, 3)).copy() for _ in cams]
ws = Path(tempfile.mkdtemp(dir=sys.argv[1]))
views = {c.name: (np.full((H, W, 3), 128, np.uint8), z, n) for c, z, n in zip(cams, zs, ns)}
write_workspace(ws / "dense", cams, lambda c: views[c.name], seed=0)
run_fusion(ws / "dense", ws / "fused.ply")
c = read_ply(ws / "fused.ply")
print(len(c.vertices), hashlib.sha256(c.vertices.tobytes() + c.normals.tobytes()).hexdigest())
"""


def test_fusion_is_reproducible_across_processes(repo, tmp_path):
    """Same depth maps, two processes, 2 job threads: the same fused cloud, bit for bit. (COLMAP's fusion
    on 2 threads gave another cloud in each of 3 runs of this case.)"""
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "2", "PYTHONPATH": str(repo / "workflow")}
    outs = []
    for _ in range(2):
        res = subprocess.run([sys.executable, "-c", _FUSE_IN_A_PROCESS, str(tmp_path)], capture_output=True,
                             text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        outs.append(res.stdout.split()[-2:])
    assert outs[0] == outs[1], outs
    assert int(outs[0][0]) > 1000


def test_overlap_tracks_rank_view_pairs_by_overlap_reading_one_map_at_a_time():
    """8 views along a line over a plane at z = 3 m: each view writes two-view points only with its
    ``max_views`` most overlapping neighbours (the nearest), fewer for less overlap; each depth map is asked
    for twice and never kept (the workspace no longer grows with views squared: 9 million observations at
    175 views before)."""
    from hybridscene.core.cameras import Camera, intrinsics_from_fov
    from hybridscene.geometry.colmap_dense import overlap_tracks

    W, H = 96, 72
    cams = [Camera(f"v{i}", W, H, intrinsics_from_fov(W, H, 60), np.eye(3), [-0.4 * i, 0, 0]) for i in range(8)]
    calls = []

    def depth_of(i):
        calls.append(i)
        return np.full((H, W), 3.0, np.float32)

    points, tracks = overlap_tracks(cams, depth_of, samples=200, max_views=3, points_per_pair=10, seed=0)
    assert sorted(calls) == sorted(list(range(8)) * 2)
    assert len(tracks) == len(points) <= 8 * 3 * 10
    partners: dict[int, dict[int, int]] = {}
    for p, track in zip(points, tracks):
        assert len(track) == 2
        for view, x, y in track:
            uv, z = cams[view].project(p[None])
            assert z[0] == pytest.approx(3.0) and np.allclose(uv[0], [x, y], atol=1e-6)
        partners.setdefault(track[0][0], {}).setdefault(track[1][0], 0)
        partners[track[0][0]][track[1][0]] += 1
    assert set(partners[0]) == {1, 2, 3} and set(partners[4]) in ({2, 3, 5}, {3, 5, 6})
    assert partners[0][1] > partners[0][2] > partners[0][3] >= 1
