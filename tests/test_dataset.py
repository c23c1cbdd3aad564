"""The synthetic training dataset: configurations, base rooms, material library, environment, rendering, report."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml

from hybridscene.core.errors import PipelineError
from hybridscene.data import dataset as D
from hybridscene.data.material_library import KINDS, material_maps, sample_material
from hybridscene.data.primitives import footprint_room_charts, point_in_polygon, quad_chart
from hybridscene.data.rooms import BASE_ROOMS
from hybridscene.data.textures import environment_image
from hybridscene.data.toy_scene import build_toy_scene

TINY = D.DatasetParams(count=2, eval_count=1, views=3, width=64, height=40, spp=2, max_depth=4,
                       denoise_quality="fast", atlas_resolution=256, objects=(2, 3))


def test_names_and_split_disjoint_by_base_room():
    params = replace(D.DatasetParams(), count=20, eval_count=6)
    names = D.configuration_names(params)
    assert names["train"][:2] == ["train_000", "train_001"] and names["eval"][-1] == "eval_005"
    rooms = {split: {D.make_configuration(params, n)["dataset"]["base_room"] for n in names[split]}
             for split in ("train", "eval")}
    assert rooms["eval"] == {"bedroom"} and not rooms["train"] & rooms["eval"]
    assert rooms["train"] == set(params.train_rooms) and len(rooms["train"]) >= 5
    other = replace(params, eval_rooms=["loft", "corridor"], train_rooms=["studio", "office", "hall"])
    train = [D.make_configuration(other, n)["dataset"]["base_room"] for n in names["train"]]
    assert train[:4] == ["studio", "office", "hall", "studio"]  # the training rooms in their order
    seeds = {split: {D.make_configuration(params, n)["dataset"]["seed"] for n in names[split]} for split in rooms}
    assert not seeds["train"] & seeds["eval"] and len(seeds["train"]) == 20


def test_configuration_seeded_and_independent_of_count():
    a = D.make_configuration(TINY, "train_001")
    assert a == D.make_configuration(replace(TINY, count=50, eval_count=0, contact_sheet=2), "train_001")
    assert a != D.make_configuration(TINY, "train_000")
    assert a != D.make_configuration(replace(TINY, seed=1), "train_001")
    assert yaml.safe_load(yaml.safe_dump(a)) == a  # plain YAML, no numpy values
    assert a["camera_rig"]["n_views"] == 3 and a["render"]["spp"] == 2


@pytest.mark.parametrize("change, message", [
    ({"eval_rooms": ["attic"]}, "unknown base room"),
    ({"train_rooms": ["studio", "attic"]}, "train_rooms: unknown base room"),
    ({"eval_rooms": ["bedroom", "loft"]}, "share \\['loft'\\]"),
    ({"train_rooms": []}, "at least one room in dataset.train_rooms"),
    ({"eval_rooms": []}, "needs at least one room"),
    ({"objects": (5, 2)}, "min <= max"),
    ({"count": 0, "eval_count": 0}, "no configuration"),
])
def test_degenerate_parameters_are_clear_errors(change, message):
    with pytest.raises(PipelineError, match=message):
        D.configuration_names(replace(TINY, **change))


def test_bad_names_and_rooms_are_clear_errors():
    for name in ("test_000", "train_x", "train"):
        with pytest.raises(PipelineError, match="train_<n> or eval_<n>"):
            D.make_configuration(TINY, name)
    with pytest.raises(PipelineError, match="too small for a camera path"):
        D._camera_rig({"base_room": "tiny", "height": 2.5}, [0, 0, 1.0, 1.0], TINY, np.random.default_rng(0))
    with pytest.raises(ValueError, match="does not fit wall 0"):
        footprint_room_charts([(0, 0), (2, 0), (2, 2), (0, 2)], 2.5, [{"wall": 0, "a": [1.5, 2.5], "y": [1, 2]}])
    with pytest.raises(ValueError, match="walls 0..3"):
        footprint_room_charts([(0, 0), (2, 0), (2, 2), (0, 2)], 2.5, [{"wall": 4, "a": [0.5, 1], "y": [1, 2]}])
    desc = D.make_configuration(TINY, "train_000")
    desc["room"]["openings"][0]["y"] = [0.5, 99.0]
    with pytest.raises(PipelineError, match="scene description: room: opening"):
        build_toy_scene(desc, 0)
    with pytest.raises(PipelineError, match="lights\\[0\\] must have type area or point"):
        build_toy_scene({**D.make_configuration(TINY, "train_000"), "lights": [{"type": "spot"}]}, 0)
    with pytest.raises(PipelineError, match="no light"):
        build_toy_scene({**D.make_configuration(TINY, "train_000"), "lights": [], "environment": None}, 0)


def _room_faces(scene):
    m = scene.mesh
    v, f = m.vertices.astype(np.float64), m.faces
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return v, f, fn


@pytest.mark.parametrize("room", sorted(BASE_ROOMS))
def test_every_base_room_builds_closed_inward_geometry(room):
    """Each base room: consistent winding, room surfaces facing inwards, objects inside, cameras in free space."""
    rooms = [r for r in BASE_ROOMS if r != "bedroom"]  # training configurations cycle through them in order
    params = replace(TINY, count=len(rooms), train_rooms=rooms)
    name = "eval_000" if room == "bedroom" else f"train_{rooms.index(room):03d}"
    desc = D.make_configuration(params, name)
    assert desc["dataset"]["base_room"] == room
    scene = build_toy_scene(desc, 0)
    v, f, fn = _room_faces(scene)
    n = scene.mesh.normals.astype(np.float64)
    assert np.all(np.einsum("ij,ij->i", fn, n[f].sum(1)) > 0), "winding disagrees with vertex normals"
    P = np.asarray(desc["room"]["footprint"])
    H = desc["room"]["height"]
    room_parts = [i for i, p in enumerate(scene.parts) if p in ("floor", "ceiling") or p.startswith("wall_")]
    sel = np.isin(scene.face_part, room_parts)
    c = v[f[sel]].mean(1) + 0.01 * fn[sel] / np.linalg.norm(fn[sel], axis=1, keepdims=True)
    assert all(point_in_polygon(x, z, P) for x, z in c[:, [0, 2]]) and np.all((c[:, 1] > 0) & (c[:, 1] < H))
    assert np.all(v[:, 1] >= -1e-6) and np.all(v[:, 1] <= H + 1e-6)
    from hybridscene.data.camera_rig import toy_cameras

    for cam in toy_cameras(desc):
        x, y, z = cam.center
        assert point_in_polygon(x, z, P) and 0.8 < y < H - 0.2
        for obj in desc["objects"]:  # no camera inside an object's footprint circle
            r = obj.get("radius", 0.5 * np.hypot(*np.asarray(obj.get("size", [0, 0, 0]))[[0, 2]]))
            assert np.hypot(x - obj["center"][0], z - obj["center"][2]) > r


@pytest.mark.requires_vectorized
def test_openings_are_holes_to_the_environment():
    """Rays from inside the room through the middle of every window and door leave the room."""
    from hybridscene.render.gbuffer import cast_rays
    from hybridscene.render.scene import mesh_scene

    for name in ("train_000", "train_001", "train_004"):
        desc = {**D.make_configuration(TINY, name), "objects": []}  # the room alone
        scene = build_toy_scene(desc, 0)
        sc = mesh_scene(scene.mesh)
        P = np.asarray(desc["room"]["footprint"], float)
        origins, dirs, solid = [], [], []
        for op in desc["room"]["openings"]:
            p, q = P[op["wall"]], P[(op["wall"] + 1) % len(P)]
            u = (q - p) / np.linalg.norm(q - p)
            for along, hit_expected in ((0.5 * sum(op["a"]), False), (op["a"][0] - 0.05, True)):
                at = p + u * along
                target = np.array([at[0], 0.5 * sum(op["y"]), at[1]])
                inward = np.array([-u[1], 0, u[0]])
                if not point_in_polygon(*(at + 1e-3 * inward[[0, 2]]), P):
                    inward = -inward
                origin = target + 0.3 * inward
                origins.append(origin)
                dirs.append((target - origin) / 0.3)
                solid.append(hit_expected)
        hits = cast_rays(sc, np.array(origins), np.array(dirs))
        through = ~hits["valid"] | (hits["t"] > 0.35)
        assert np.all(through[~np.array(solid)]), f"{name}: an opening is closed"
        solid = np.array(solid)
        assert np.all(hits["valid"][solid] & (np.abs(hits["t"][solid] - 0.3) < 1e-3)), f"{name}: wall missing"


def _chart(size=(1.0, 0.6), rect=(0, 0, 48, 30)):
    c = quad_chart("c", "p", (0.2, 0.3, -0.4), (size[0], 0, 0), (0, size[1], 0), (0, 0, 1))
    c.rect = rect
    return c


@pytest.mark.parametrize("kind", KINDS)
def test_material_library_kinds_vary_spatially_and_stay_in_range(kind):
    spec = sample_material(kind, np.random.default_rng(3))
    d, s, r = material_maps(spec, _chart(), seed=5)
    assert d.shape == (30, 48, 3) and s.shape == (30, 48, 3) and r.shape == (30, 48)
    for m in (d, s, r):
        assert np.all(np.isfinite(m)) and m.min() >= 0 and m.max() <= 1
    assert d.std() > 1e-3 or r.std() > 1e-3, "a library material must vary over the surface"
    if kind == "metal":
        assert d.max() <= 0.03 and s.max() > 0.5
    else:
        assert s.max() <= 0.1 and d.mean() > 0.01
    d2, s2, r2 = material_maps(spec, _chart(), seed=5)
    assert np.array_equal(d, d2) and np.array_equal(r, r2)
    assert not np.array_equal(r, material_maps(spec, _chart(), seed=6)[2]) or r.std() == 0


def test_material_library_errors():
    with pytest.raises(PipelineError, match="unknown library material"):
        sample_material("glass", np.random.default_rng(0))
    with pytest.raises(PipelineError, match="unknown library material"):
        material_maps({"library": "glass"}, _chart(), 0)
    with pytest.raises(PipelineError, match="roughness must be"):
        material_maps({"library": "plastic", "roughness": [0.2, 1.5]}, _chart(), 0)
    with pytest.raises(PipelineError, match="palette"):
        material_maps({"library": "plastic", "palette": [[2, 0, 0]]}, _chart(), 0)


def test_dataset_material_mix_covers_the_library():
    kinds = set()
    for i in range(12):
        desc = D.make_configuration(replace(TINY, count=12), f"train_{i:03d}")
        mats = list(desc["room"]["materials"].values()) + [o["material"] for o in desc["objects"]]
        kinds |= {m["library"] for m in mats}
        assert desc["lights"] and desc["environment"]
    assert kinds == set(KINDS)


def test_environment_image_convention():
    """The sun is drawn at the documented direction of its pixel; sky above, ground below; finite, >= 0."""
    sun = np.array([0.3, 0.5, -0.7])
    sun /= np.linalg.norm(sun)
    img = environment_image({"sun_direction": sun.tolist(), "sun_radiance": [100, 100, 100], "seed": 1}, 128)
    assert img.shape == (64, 128, 3) and np.all(np.isfinite(img)) and img.min() >= 0
    i, j = np.unravel_index(np.argmax(img.sum(-1)), img.shape[:2])
    theta, phi = (i + 0.5) / 64 * np.pi, (j + 0.5) / 128 * 2 * np.pi
    d = np.array([np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta)])
    assert np.degrees(np.arccos(d @ sun)) < 4
    assert img[:32].mean() > img[32:].mean()


@pytest.mark.requires_vectorized
def test_environment_emitter_direction_matches_mitsuba():
    """Mitsuba's envmap shows the sun where data.textures.environment_image puts it."""
    from hybridscene.core.cameras import Camera, intrinsics_from_fov, look_at
    from hybridscene.render.scene import environment_emitter, sensor_dict
    from hybridscene.render.variant import use_mitsuba

    mi = use_mitsuba()
    sun = np.array([-0.6, 0.4, 0.5])
    sun /= np.linalg.norm(sun)
    img = environment_image({"sun_direction": sun.tolist(), "sun_radiance": [500] * 3, "sun_radius_deg": 3}, 256)
    R, t = look_at(np.zeros(3), sun, up=np.array([0.0, 1.0, 0.0]))
    cam = Camera("c", 33, 33, intrinsics_from_fov(33, 33, 40.0), R, t)
    scene = mi.load_dict({"type": "scene", "env": environment_emitter(img), "integrator": {"type": "path"}})
    out = np.array(mi.render(scene, sensor=mi.load_dict(sensor_dict(cam, 4)), seed=0))[..., :3].sum(-1)
    i, j = np.unravel_index(np.argmax(out), out.shape)
    assert abs(i - 16) <= 2 and abs(j - 16) <= 2


@pytest.fixture(scope="module")
def tiny_render(tmp_path_factory):
    """dataset_config + render_dataset_config of TINY's train_000, twice (determinism)."""
    from conftest import load_stage_module

    from hybridscene.core.material_classes import GroundTruthParams

    make, render = load_stage_module("dataset_config"), load_stage_module("render_dataset_config")
    root = tmp_path_factory.mktemp("dataset")
    config = root / "configs" / "train_000.yaml"
    make.main(configuration=str(config), name="train_000", dataset="dataset_tiny", params=TINY)
    runs = []
    for tag in ("a", "b"):
        out = root / tag
        render.main(configuration=str(config), mesh=str(out / "capture/gt/mesh.ply"),
                    cameras=str(out / "capture/gt/cameras.json"), stats=str(out / "stats.json"),
                    capture=str(out / "capture"), params=GroundTruthParams())
        runs.append(out)
    return config, runs


@pytest.mark.requires_vectorized
def test_render_configuration_outputs_and_ground_truth(tiny_render):
    """Every view is written as a toy capture; its ground truth matches the geometry (depth and normals of the
    written true mesh ray-cast at the written cameras) and the atlas (the NumPy bilinear twin at the hit uv)."""
    from hybridscene.core.cameras import load_cameras
    from hybridscene.core.colour import encode_8bit
    from hybridscene.core.image_io import read_ground_truth, read_photo
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.render.gbuffer import render_gbuffer
    from hybridscene.render.scene import mesh_scene, sample_atlas

    config, (run, _) = tiny_render
    desc = yaml.safe_load(config.read_text())
    scene = build_toy_scene(desc, desc["dataset"]["seed"])
    cams = load_cameras(run / "capture/gt/cameras.json")
    mesh = read_ply(run / "capture/gt/mesh.ply")
    assert len(cams) == 3 and {"bsdf_id", "material_class"} <= set(mesh.face_data)
    sc = mesh_scene(mesh, uv=True)
    for index, cam in enumerate(cams):
        gt = read_ground_truth(run / f"capture/gt/{cam.name}.exr", camera=cam)
        meta = json.loads((run / f"capture/meta/{cam.name}.json").read_text())
        photo = read_photo(run / f"capture/images/{cam.name}.png")
        expected = encode_8bit(gt.radiance * 2.0 ** meta["exposure_ev"] * np.array(meta["white_balance"], np.float32))
        assert np.abs(photo.astype(int) - expected.astype(int)).max() <= 1
        assert meta["view_index"] == index and meta["spp"] == 2 and meta["denoised"]
        g = render_gbuffer(sc, cam)
        # Windows and doors show the environment: neither the GT nor the mesh has a surface there.
        assert np.mean(gt.valid == g["valid"]) > 0.995 and gt.valid.mean() > 0.5
        both = gt.valid & g["valid"]
        np.testing.assert_allclose(gt.depth[both], g["depth"][both], rtol=1e-4, atol=1e-4)
        # mesh_scene has face normals, the GT the smooth shading normals (equal on planes, within a few degrees on
        # the tessellated spheres and cylinders).
        cos = np.sum(gt.normals[both] * g["normal"][both], -1)
        assert cos.min() > 0.99 and np.mean(cos > 0.9999) > 0.8
        uv = g["uv"][both]
        for key, mine in (("diffuse", gt.diffuse), ("specular", gt.specular), ("roughness", gt.roughness)):
            twin = sample_atlas(scene.atlas[key], uv).reshape(mine[both].shape)
            assert np.mean(np.abs(twin - mine[both]).reshape(len(uv), -1).max(-1) < 2e-3) > 0.99, key
        assert np.all(gt.radiance >= 0) and gt.radiance[gt.valid].mean() > 1e-3
    stats = json.loads((run / "stats.json").read_text())
    tally = stats["tally"]
    assert sum(tally["kinds"].values()) + tally["other_pixels"] == 3 * 64 * 40
    assert sum(tally["classes"].values()) == sum(tally["kinds"].values())
    assert all(sum(h) == sum(tally["kinds"].values()) for h in tally["histograms"].values())
    assert stats["views"] == 3 and stats["seconds"]["views"] > 0


@pytest.mark.requires_vectorized
def test_render_configuration_seeded(tiny_render):
    from hybridscene.core.image_io import RGB, read_exr, read_photo

    _, (a, b) = tiny_render
    for view in ("view_000", "view_002"):
        image = f"capture/images/{view}.png"
        assert np.array_equal(read_photo(a / image), read_photo(b / image))
        assert np.array_equal(read_exr(a / f"capture/gt/{view}.exr", RGB), read_exr(b / f"capture/gt/{view}.exr", RGB))
    assert (a / "capture/gt/mesh.ply").read_bytes() == (b / "capture/gt/mesh.ply").read_bytes()


@pytest.mark.requires_vectorized
def test_report_from_stats(tiny_render, tmp_path):
    from conftest import load_stage_module

    from hybridscene.core.image_io import read_photo

    _, (a, b) = tiny_render
    report = load_stage_module("report_dataset")
    out = {k: tmp_path / f for k, f in (("report", "dataset.json"), ("plot", "dataset.png"),
                                       ("contact", "contact.png"))}
    report.main(stats=[str(a / "stats.json"), str(b / "stats.json")], params=replace(TINY, contact_sheet=2),
                **{k: str(v) for k, v in out.items()})
    data = json.loads(out["report"].read_text())
    assert data["configurations"] == 2 and data["views"] == 6 and data["images_per_second"] > 0
    for key in ("kinds", "classes"):
        assert abs(sum(data["material_mix"][key].values()) - 1) < 1e-3
    assert len(data["histograms"]["roughness"]) == 32
    sheet = read_photo(out["contact"])
    assert sheet.shape == (2 * 40 + 2, 6 * 64 + 5 * 2, 3)
    assert out["plot"].stat().st_size > 1000


def test_contact_configurations():
    names = [f"train_{i:03d}" for i in range(10)] + ["eval_000", "eval_001"]
    picked = D.contact_configurations(names, 4)
    assert picked[0] == "train_000" and picked[-1] == "eval_001" and len(picked) == 4
    assert D.contact_configurations(names[:2], 6) == names[:2] and D.contact_configurations([], 3) == []


@pytest.mark.slow
def test_snakemake_dataset_tiny_end_to_end_and_resumable(tmp_path):
    """dataset_tiny through Snakemake (3 configurations x 3 views); one more configuration plans only its jobs."""
    from conftest import REPO
    from test_workflow import planned_jobs, snakemake

    snakemake(tmp_path, "--cores", "2", "results/dataset_tiny/report/dataset.json")
    report = json.loads((tmp_path / "results/dataset_tiny/report/dataset.json").read_text())
    assert report["configurations"] == 3 and report["views"] == 9
    assert report["splits"] == {"eval": ["eval_000"], "train": ["train_000", "train_001"]}
    assert (tmp_path / "results/dataset_tiny/eval_000/capture/gt/view_002.exr").is_file()
    more = tmp_path / "more.yaml"
    more.write_text(yaml.safe_dump({"dataset_tiny": {"count": 3}}))
    res = snakemake(tmp_path, "-n", "results/dataset_tiny/report/dataset.json", "--configfile",
                    str(REPO / "config/config.yaml"), str(more))
    assert planned_jobs(res) == {"dataset_config": 1, "render_dataset_tiny_config": 1, "report_dataset": 1}


def test_render_needs_a_dataset_configuration(tmp_path, load_stage):
    """A scene description that is not a dataset configuration (no 'dataset' section) is a clear error naming
    the file, before anything is rendered."""
    from hybridscene.core.material_classes import GroundTruthParams

    render = load_stage("render_dataset_config")
    desc = D.make_configuration(TINY, "train_000")
    del desc["dataset"]
    path = tmp_path / "not_a_configuration.yaml"
    path.write_text(yaml.safe_dump(desc))
    with pytest.raises(PipelineError, match="not_a_configuration.yaml: configuration: the 'dataset' section needs"):
        render.main(configuration=str(path), mesh=str(tmp_path / "m.ply"), cameras=str(tmp_path / "c.json"),
                    stats=str(tmp_path / "s.json"), capture=str(tmp_path / "capture"), params=GroundTruthParams())
    assert not (tmp_path / "capture").exists()
