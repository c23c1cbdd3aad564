"""Meshing of fused-like point clouds: a noisy sphere with outliers and a far blob, an open-sided "room"
seen from inside (inward normals, one wall never observed), cleaning helpers, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hybridscene.core.errors import PipelineError
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from hybridscene.core.mesh_geometry import face_areas
from hybridscene.eval.geometry_metrics import mesh_fscore
from hybridscene.geometry.meshing import (
    MeshingParams,
    clean_faces,
    face_components,
    mesh_from_points,
    remove_small_components,
)

FAST = {"depth": 6, "face_budget": 3000}


def _uv_sphere(radius=1.0, n_lat=48, n_lon=96, center=(0.0, 0.0, 0.0)) -> Mesh:
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    v = np.vstack([[0, 1, 0], ring, [0, -1, 0]]) * radius + np.asarray(center)
    j = np.arange(n_lon)
    j2 = (j + 1) % n_lon
    faces = [np.stack([np.zeros(n_lon, int), 1 + j2, 1 + j], 1)]
    for i in range(n_lat - 2):
        a, b = 1 + i * n_lon + j, 1 + i * n_lon + j2
        faces += [np.stack([a, b, b + n_lon], 1), np.stack([a, b + n_lon, a + n_lon], 1)]
    base = 1 + (n_lat - 2) * n_lon
    faces.append(np.stack([base + j, base + j2, np.full(n_lon, len(v) - 1)], 1))
    return Mesh(v.astype(np.float32), np.concatenate(faces).astype(np.int32))


def _sphere_points(rng, n, radius, center=(0.0, 0.0, 0.0), noise=0.0):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * radius + np.asarray(center) + rng.normal(scale=noise, size=(n, 3)) if noise else \
        d * radius + np.asarray(center), d


@pytest.fixture(scope="module")
def sphere_case(tmp_path_factory):
    """Run the mesh_points stage once on a noisy sphere + 2% uniform outliers + a small far blob."""
    from tests.conftest import load_stage_module

    rng = np.random.default_rng(0)
    p, n = _sphere_points(rng, 4000, 0.5, noise=0.002)
    out = rng.uniform(-0.7, 0.7, size=(80, 3))
    on = rng.normal(size=(80, 3))
    blob_p, blob_n = _sphere_points(rng, 150, 0.06, center=(0.9, 0.0, 0.0))
    pts = np.vstack([p, out, blob_p]).astype(np.float32)
    nrm = np.vstack([n, on / np.linalg.norm(on, axis=1, keepdims=True), blob_n]).astype(np.float32)
    d = tmp_path_factory.mktemp("sphere")
    write_ply(d / "fused.ply", Mesh(pts, normals=nrm, colors_srgb=np.full((len(pts), 3), 200, np.uint8)))
    mod = load_stage_module("mesh_points")
    params = MeshingParams(**FAST, min_component_fraction=0.05)
    mod.main(fused=str(d / "fused.ply"), mesh=str(d / "mesh.ply"), params=params, stats=str(d / "stats.json"))
    return read_ply(d / "mesh.ply"), json.loads((d / "stats.json").read_text())


def test_sphere_surface_recovered(sphere_case):
    mesh, stats = sphere_case
    truth = _uv_sphere(0.5)
    r = mesh_fscore(mesh, truth, threshold_m=0.01, n_samples=20000, seed=0)
    assert r["fscore"] > 0.95, r
    assert stats["points_after_outlier_filter"] < stats["points_in"]


def test_sphere_blob_removed_and_budget(sphere_case):
    mesh, stats = sphere_case
    assert np.linalg.norm(mesh.vertices - np.array([0.9, 0, 0]), axis=1).min() > 0.2  # far blob gone
    assert stats["components_removed"] >= 1
    assert len(np.unique(face_components(mesh.faces, len(mesh.vertices)))) == 1
    assert len(mesh.faces) <= 3000 and stats["faces_out"] == len(mesh.faces)
    # No degenerate or duplicate faces, unit normals, all finite.
    f = mesh.faces
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)
    assert face_areas(mesh.vertices, mesh.faces).min() > 0
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
    assert np.all(np.isfinite(mesh.vertices))


def _box_room_points(rng, size=(2.0, 1.4, 1.6), spacing=0.03, skip_wall="+x"):
    """Points on the inside of a box 'room' with inward normals; the ``skip_wall`` wall is never observed."""
    pts, nrm = [], []
    for axis, extent in enumerate(size):
        for sign in (-1, 1):
            if f"{'+' if sign > 0 else '-'}{'xyz'[axis]}" == skip_wall:
                continue
            u, w = [a for a in range(3) if a != axis]
            nu, nw = int(size[u] / spacing), int(size[w] / spacing)
            gu, gw = np.meshgrid(np.linspace(0, size[u], nu), np.linspace(0, size[w], nw))
            p = np.zeros((gu.size, 3))
            p[:, axis] = extent if sign > 0 else 0.0
            p[:, u], p[:, w] = gu.ravel(), gw.ravel()
            n = np.zeros_like(p)
            n[:, axis] = -sign  # pointing into the room
            pts.append(p)
            nrm.append(n)
    p = np.concatenate(pts)
    return p + rng.normal(scale=0.002, size=p.shape), np.concatenate(nrm)


def _box_walls(size=(2.0, 1.4, 1.6), skip_wall="+x") -> Mesh:
    verts, faces = [], []
    for axis, extent in enumerate(size):
        for sign in (-1, 1):
            if f"{'+' if sign > 0 else '-'}{'xyz'[axis]}" == skip_wall:
                continue
            u, w = [a for a in range(3) if a != axis]
            base = len(verts)
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[w] = (extent if sign > 0 else 0.0), a * size[u], b * size[w]
                verts.append(p)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return Mesh(np.array(verts, np.float32), np.array(faces, np.int32))


def test_room_unseen_wall_trimmed():
    """Poisson closes the unobserved wall of a room seen from inside; trimming removes that closing surface."""
    rng = np.random.default_rng(1)
    p, n = _box_room_points(rng)
    result = mesh_from_points(p, n, MeshingParams(**FAST, trim_distance_factor=4.0))
    mesh = result.mesh
    walls = _box_walls()
    r = mesh_fscore(mesh, walls, threshold_m=0.02, n_samples=20000)
    assert r["precision"] > 0.97 and r["recall"] > 0.95, r
    # Nothing left on the unseen wall x = 2 beyond a trim band next to the seen walls.
    on_wall = np.abs(mesh.vertices[:, 0] - 2.0) < 0.03
    inner = on_wall & (np.abs(mesh.vertices[:, 1] - 0.7) < 0.5) & (np.abs(mesh.vertices[:, 2] - 0.8) < 0.6)
    assert not inner.any()


def test_cleaning_helpers():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [5, 5, 5], [6, 5, 5], [5, 6, 5], [9, 9, 9]],
                 np.float32)
    f = np.array([[0, 1, 2], [1, 3, 2], [2, 1, 0],  # duplicate (same vertex set) of face 0
                  [0, 0, 1],                         # repeated index
                  [0, 1, 1],
                  [4, 5, 6]], np.int32)
    v2, f2 = clean_faces(v, f)
    assert len(f2) == 3 and len(v2) == 7  # vertex 7 unreferenced
    labels = face_components(f2, len(v2))
    assert len(np.unique(labels)) == 2
    v3, f3, removed = remove_small_components(v2, f2, min_fraction=0.6)
    assert removed == 1 and len(f3) == 2 and len(v3) == 4
    # Collinear triangle (zero area) is removed too.
    vc = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], np.float32)
    vk, fc = clean_faces(vc, np.array([[0, 1, 2], [0, 1, 3]], np.int32))
    assert len(fc) == 1
    np.testing.assert_array_equal(vk[fc[0]], vc[[0, 1, 3]])


def test_too_few_points_and_no_normals(tmp_path, load_stage):
    rng = np.random.default_rng(0)
    p, n = _sphere_points(rng, 99, 1.0)
    with pytest.raises(PipelineError, match="too few points"):
        mesh_from_points(p, n, MeshingParams(**FAST))
    mod = load_stage("mesh_points")
    write_ply(tmp_path / "few.ply", Mesh(p.astype(np.float32), normals=n.astype(np.float32)))
    with pytest.raises(PipelineError, match="few.ply.*too few points"):
        mod.main(fused=str(tmp_path / "few.ply"), mesh=str(tmp_path / "m.ply"), params=MeshingParams(**FAST))
    write_ply(tmp_path / "nonormals.ply", Mesh(p.astype(np.float32)))
    with pytest.raises(PipelineError, match="nonormals.ply.*normals"):
        mod.main(fused=str(tmp_path / "nonormals.ply"), mesh=str(tmp_path / "m.ply"), params=MeshingParams(**FAST))
    # NaN normals do not count as usable points.
    p2, n2 = _sphere_points(rng, 150, 1.0)
    n2[:60] = np.nan
    with pytest.raises(PipelineError, match="too few points"):
        mesh_from_points(p2, n2, MeshingParams(**FAST))
    assert not (tmp_path / "m.ply").exists()


def test_empty_after_trim_names_step():
    rng = np.random.default_rng(2)
    p, n = _sphere_points(rng, 500, 0.5, noise=0.001)
    with pytest.raises(PipelineError, match="after trimming"):
        mesh_from_points(p, n, MeshingParams(depth=5, trim_distance_factor=1e-6,
                                             outlier_neighbors=0))


# Run in a fresh interpreter: a noisy sphere meshed while the job asks for 2 threads; prints faces and a hash.
_MESH_IN_A_PROCESS = """
import hashlib
import numpy as np
from hybridscene.core.threads import set_threads
from hybridscene.geometry import meshing
set_threads(2)
rng = np.random.default_rng(0)
d = rng.normal(size=(5000, 3))
d /= np.linalg.norm(d, axis=1, keepdims=True)
p = 0.5 * d + rng.normal(scale=0.002, size=d.shape)
m = meshing.mesh_from_points(p, d, meshing.MeshingParams(depth=6, face_budget=3000)).mesh
print(len(m.faces), hashlib.sha256(m.vertices.tobytes() + m.faces.tobytes() + m.normals.tobytes()).hexdigest())
"""


def test_meshing_is_reproducible_across_processes(repo):
    """Same points and parameters, two processes, 2 job threads: the same mesh, bit for bit. (With the
    Poisson solver on 2 OpenMP threads this cloud gave other vertices in each of 3 runs.)"""
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "2", "PYTHONPATH": str(repo / "workflow")}
    outs = []
    for _ in range(2):
        res = subprocess.run([sys.executable, "-c", _MESH_IN_A_PROCESS], capture_output=True, text=True, env=env,
                             timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        outs.append(res.stdout.split()[-2:])
    assert outs[0] == outs[1], outs
    assert 2900 <= int(outs[0][0]) <= 3000
