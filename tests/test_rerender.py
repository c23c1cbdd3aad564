"""Re-rendering with edits (issue 12): edit files and their errors, the design card, the hard cases, the XML.

A tiny closed room (2 m, one closed box, atlas 128 texels, one area light) rendered at 24x18 to 48x36 pixels.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import REPO
from hybridscene.core.errors import PipelineError

pytestmark = pytest.mark.requires_vectorized

DESCRIPTION = {
    "room": {"size": [2.0, 2.0, 2.0], "materials": {
        "floor": {"diffuse": [0.6, 0.5, 0.4]}, "ceiling": {"diffuse": [0.7, 0.7, 0.7]},
        "wall_back": {"diffuse": [0.2, 0.6, 0.2]}, "wall_front": {"diffuse": [0.6, 0.2, 0.2]},
        "wall_left": {"diffuse": [0.2, 0.2, 0.7]}, "wall_right": {"diffuse": [0.7, 0.7, 0.2]}}},
    "objects": [{"name": "box", "type": "box", "center": [0.0, 0.25, 0.0], "size": [0.5, 0.5, 0.5],
                 "material": {"diffuse": [0.5, 0.5, 0.5]}}],
    "light": {"center": [0.0, 1.99, 0.0], "size": [0.6, 0.6], "radiance": [10.0, 10.0, 10.0]},
    "atlas": {"resolution": 128, "padding_px": 2, "object_density": 1.0},
}
CAMERA = {"width": 24, "height": 18, "fov_x_deg": 80,
          "views": [{"name": "v", "position": [0.0, 1.2, 0.95], "target": [0.0, 0.3, -0.2]}]}


@pytest.fixture(scope="module")
def room():
    from hybridscene.data.toy_scene import build_toy_scene

    s = build_toy_scene(DESCRIPTION, 0)
    return s.mesh, s.atlas, s.lights


def write_edit(tmp_path, name="e", **sections):
    data = {"cameras": CAMERA, **sections}
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def prepared(tmp_path, room, params=None, **sections):
    from hybridscene.render.edits import edit_cameras, load_edit
    from hybridscene.render.simulate import RerenderParams, prepare_edit

    params = params or RerenderParams(pilot_spp=2, min_spp=4, max_spp=16)
    mesh, atlas, lights = room
    e = load_edit(write_edit(tmp_path, **sections))
    cams = edit_cameras(e, None)
    return e, cams, prepare_edit(mesh, atlas, e, lights, cams, params), params


def render(prep, cam, params, facts):
    from hybridscene.render.simulate import pilot_settings, render_view

    s = pilot_settings(prep.scene, cam, prep.settings, params, facts)
    img, t = render_view(prep.scene, cam, s, 0)
    # wall and process CPU seconds (the comparison's speed-up), the pilots in both
    assert s.black or (t["total"] >= t["pilot"] == s.pilot_seconds > 0 and t["cpu"] >= s.pilot_cpu_seconds > 0)
    return img, s


def test_example_edits_validate_and_name_their_views():
    from hybridscene.render.edits import load_edit, path_frames, view_names

    for name in ("relight", "insert_objects", "camera_path"):
        e = load_edit(REPO / "config" / "edits" / f"{name}.yaml")
        assert view_names(e)
    assert path_frames(load_edit(REPO / "config/edits/camera_path.yaml")) == [f"frame_{i:04d}" for i in range(9)]


def test_shipped_objects_are_the_generator_output_and_closed():
    from hybridscene.core.mesh_io import read_ply
    from hybridscene.render.edits import example_objects

    for name, mesh in example_objects().items():
        shipped = read_ply(REPO / "resources" / "objects" / f"{name}.ply")
        np.testing.assert_array_equal(shipped.faces, mesh.faces)
        np.testing.assert_allclose(shipped.vertices, mesh.vertices)
        v, f = mesh.vertices.astype(np.float64), mesh.faces
        volume = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
        assert volume > 0  # outward winding (dielectrics need it)
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2)  # closed: every edge has two faces


def test_missing_object_file_is_an_error_naming_it(tmp_path):
    from hybridscene.render.edits import load_edit

    p = write_edit(tmp_path, objects=[{"name": "cup", "file": "nowhere/cup.ply", "bsdf": {"type": "diffuse"}}])
    with pytest.raises(PipelineError) as e:
        load_edit(p)
    assert "nowhere/cup.ply" in str(e.value) and "cup" in str(e.value) and str(p) in str(e.value)


def test_missing_environment_map_is_an_error_naming_it(tmp_path):
    from hybridscene.render.edits import load_edit

    p = write_edit(tmp_path, lights={"add": [{"type": "environment", "file": "sky.exr"}]})
    with pytest.raises(PipelineError, match="sky.exr"):
        load_edit(p)


def test_schema_violation_names_the_key(tmp_path):
    from hybridscene.render.edits import load_edit

    p = write_edit(tmp_path, lights={"add": [{"type": "point", "position": [0, 1, 0], "intensity": [1, 1]}]})
    with pytest.raises(PipelineError, match=r"lights\.add\.0"):
        load_edit(p)
    p = write_edit(tmp_path, lightz={})
    with pytest.raises(PipelineError, match="lightz"):
        load_edit(p)


def test_unknown_bsdf_is_an_error_naming_it(tmp_path, room):
    with pytest.raises(PipelineError) as e:
        prepared(tmp_path, room, objects=[{"name": "cup", "shape": "sphere", "translate": [0.5, 0.2, 0.5],
                                           "scale": 0.1, "bsdf": {"type": "glas"}}])
    assert "'glas'" in str(e.value) and "cup" in str(e.value) and "e.yaml" in str(e.value)


def test_emitter_inside_geometry_is_dropped(tmp_path, room):
    e, cams, prep, params = prepared(tmp_path, room, lights={"add": [
        {"type": "point", "position": [0.0, 0.25, 0.0], "intensity": [50.0, 50.0, 50.0]}]})
    assert prep.settings.dropped == ["light_1"]
    assert any("inside geometry" in r for r in prep.settings.reasons)
    img, _ = render(prep, cams[0], params, prep.facts)
    assert np.all(np.isfinite(img)) and img.mean() > 0  # the ceiling light still lights the room


def test_zero_radiance_scene_is_black_without_simulation(tmp_path, room):
    e, cams, prep, params = prepared(tmp_path, room, lights={"capture": False, "add": [
        {"type": "point", "position": [0.5, 1.0, 0.5], "intensity": [0.0, 0.0, 0.0]},
        {"type": "constant", "radiance": [0.0, 0.0, 0.0]}]})
    assert prep.settings.black and "no emitter" in prep.settings.reasons[-1]
    img, s = render(prep, cams[0], params, prep.facts)
    assert s.spp == 0 and img.shape == (18, 24, 3) and np.all(img == 0)


def test_roughness_zero_region_is_finite_without_fireflies(tmp_path, room):
    from hybridscene.render.simulate import Settings, full_integrator, render_raw

    e, cams, prep, params = prepared(tmp_path, room, materials=[
        {"box_min": [-1.1, -0.01, -1.1], "box_max": [1.1, 0.01, 1.1], "specular": [1.0, 1.0, 1.0],
         "roughness": 0.0, "diffuse": [0.0, 0.0, 0.0]}])
    assert any("texels edited" in n for n in prep.notes)
    assert float(prep.atlas["roughness"].min()) == 0.0
    assert isinstance(prep.settings, Settings)
    img, s = render(prep, cams[0], params, prep.facts)
    ref = render_raw(prep.scene, cams[0], full_integrator(params), 256, 7)
    assert np.all(np.isfinite(img)) and np.all(np.isfinite(ref))
    assert img.max() <= 1.5 * ref.max() + 1e-6  # nothing brighter than the reference's own highlights
    # The mirror floor reflects the light onto the ceiling: a caustic that the path tracer finds by BSDF sampling
    # only, heavy-tailed noise that OIDN partly removes at low spp (measured: 27% darker at 16 spp, see the report).
    assert abs(img.mean() - ref.mean()) < 0.35 * ref.mean()
    assert any("caustics" in r for r in s.reasons)
    assert params.min_spp <= s.spp <= params.max_spp  # the caustic factor stays within the OIDN threshold


def test_extreme_exposure_and_radiance_stay_finite(tmp_path, room):
    from hybridscene.render.simulate import display

    e, cams, prep, params = prepared(tmp_path, room, lights={"scale": 1e8})
    img, _ = render(prep, cams[0], params, prep.facts)
    assert np.all(np.isfinite(img)) and img.max() > 1e6
    for ev in (-60.0, 0.0, 60.0):
        d = display(img, ev)
        assert np.all(np.isfinite(d)) and d.min() >= 0 and d.max() <= 1
    assert display(img, 60.0).min() == 1.0 or display(img, 60.0).mean() > 0.99
    assert display(img, -60.0).max() < 1e-3


def test_design_card_depth_and_integrator():
    from hybridscene.render.simulate import RerenderParams, choose_settings, noise_spp

    p = RerenderParams()
    base = {"lights": [{"key": "light_0", "type": "area", "positive": True, "enclosed": 0.0}], "escape": 0.0,
            "environment": False, "atlas_depth": 5, "atlas_depth_reason": "test", "objects": {}}
    assert choose_settings(base, p).integrator == {"type": "path", "max_depth": 5, "rr_depth": 5}
    glass = choose_settings({**base, "objects": {"cup": "dielectric", "ring": "mirror"}}, p)
    assert glass.integrator["max_depth"] == 5 + p.dielectric_depth
    assert glass.integrator["rr_depth"] == 5  # Russian roulette past the atlas depth only
    shallow = choose_settings({**base, "atlas_depth": 2}, p)
    assert shallow.integrator == {"type": "direct"}
    env = choose_settings({**base, "environment": True, "environment_positive": True}, p)
    assert "environment" in env.dropped  # a closed room: no camera ray reaches the sky
    assert noise_spp(0.01, 2, 30.0, 4, 64)[0] == 20
    assert noise_spp(1.0, 2, 30.0, 4, 64)[0] == 64
    assert noise_spp(0.0, 2, 30.0, 4, 64)[0] == 4
    s = choose_settings(base, p)
    assert (s.sampler, s.guide_grid) == (p.sampler, p.guide_grid)


def test_stratified_samplers_take_a_square_spp_within_max_spp():
    from hybridscene.render.simulate import square_spp

    assert [square_spp(n, 64) for n in (1, 4, 5, 20, 49, 56, 64, 65, 1000)] == [1, 4, 9, 25, 49, 64, 64, 64, 64]
    assert square_spp(20, 30) == 25 and square_spp(30, 30) == 25  # at most the largest square <= max_spp
    assert square_spp(0, 0) == 1


def test_guide_offsets_are_a_centred_grid():
    from hybridscene.render.capture import AUX_OFFSETS, aux_offsets

    assert AUX_OFFSETS == ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75))  # the captures' guides
    g = np.array(aux_offsets(4))
    assert g.shape == (16, 2) and np.all((g > 0) & (g < 1)) and np.allclose(g.mean(0), 0.5)
    assert len(set(map(tuple, g))) == 16
    with pytest.raises(ValueError, match="got 0"):
        aux_offsets(0)


def test_multijitter_chosen_render_is_less_noisy_than_independent(tmp_path, room):
    """The chosen setting's sampler: at the same spp, multijitter's render is closer to a 1024-spp reference than
    independent samples (seeded), and the pilot settings round its spp to a square."""
    from hybridscene.render.simulate import RerenderParams, pilot_settings, render_raw

    params = RerenderParams(pilot_spp=2, min_spp=4, max_spp=30, sampler="multijitter")
    e, cams, prep, params = prepared(tmp_path, room, params)
    s = pilot_settings(prep.scene, cams[0], prep.settings, params, prep.facts)
    assert s.sampler == "multijitter" and s.spp in (4, 9, 16, 25)
    assert any("multijitter sampler" in r for r in s.reasons)
    integ = prep.settings.integrator
    ref = render_raw(prep.scene, cams[0], integ, 1024, 99)
    err = {smp: float(np.mean([np.mean((render_raw(prep.scene, cams[0], integ, 16, seed, smp) - ref) ** 2)
                               for seed in range(3)])) for smp in ("independent", "multijitter")}
    assert err["multijitter"] < 0.8 * err["independent"], err


def test_region_edit_changes_only_the_region(tmp_path, room):
    from hybridscene.render.edits import apply_material_edits

    mesh, atlas, _ = room
    out, notes = apply_material_edits(mesh, atlas, [{"box_min": [-0.3, 0.0, -0.3], "box_max": [0.3, 0.51, 0.3],
                                                     "diffuse": [1.0, 0.0, 0.0]}])
    changed = np.any(out["diffuse"] != atlas["diffuse"], axis=-1)
    assert changed.any() and np.all(out["diffuse"][changed] == [1.0, 0.0, 0.0])
    assert changed.mean() < 0.2 and np.array_equal(out["specular"], atlas["specular"])


def test_camera_path_interpolates_keys(tmp_path):
    from hybridscene.render.edits import edit_cameras, load_edit

    p = write_edit(tmp_path, cameras={"width": 8, "height": 6, "path": {"frames_between": 1, "keys": [
        {"position": [0, 1, 1], "target": [0, 0, 0]}, {"position": [1, 1, 1], "target": [0, 0, 0]}]}})
    cams = edit_cameras(load_edit(p), None)
    assert [c.name for c in cams] == ["frame_0000", "frame_0001", "frame_0002"]
    np.testing.assert_allclose(cams[1].center, [0.5, 1, 1], atol=1e-9)


def test_scene_xml_renders_like_the_dict(tmp_path, room):
    from hybridscene.render.edits import write_scene_xml
    from hybridscene.render.scene import load_scene_file
    from hybridscene.render.simulate import render_raw

    e, cams, prep, params = prepared(tmp_path, room, objects=[
        {"name": "ball", "shape": "sphere", "translate": [0.5, 0.15, 0.5], "scale": 0.15,
         "bsdf": {"type": "roughconductor", "material": "Au", "alpha": 0.2}}],
        lights={"add": [{"type": "spot", "position": [0.5, 1.5, 0.5], "target": [0, 0, 0],
                         "intensity": [5.0, 5.0, 5.0]}]})
    mesh = room[0]
    integ = {"type": "path", "max_depth": 4, "rr_depth": 4}
    xml = write_scene_xml(tmp_path / "scene", mesh, prep.atlas, params.a_min, e, prep.lights, None, None, cams[0],
                          integ, 64)
    for f in ("mesh.obj", "mesh.mtl", "diffuse.png", "diffuse.exr", "specular.exr", "roughness.exr"):
        assert (xml.parent / f).is_file()
    scene = load_scene_file(xml)
    a = render_raw(scene, cams[0], integ, 256, 0)
    b = render_raw(prep.scene, cams[0], integ, 256, 1)
    err = np.abs(a - b).mean() / b.mean()
    assert err < 0.12, err  # two independent 256-spp renders of the same scene (noise only)


def test_from_view_camera_of_another_aspect_ratio_keeps_square_pixels(tmp_path):
    """The toy's undistorted views are 638x478 and the edits render them at 320x240: one scale for both axes
    (Mitsuba's pixels are square), the source's pose, field of view along x and principal-point offset; the
    estimated asset's re-rendering failed on the per-axis scale."""
    from hybridscene.core.cameras import Camera, camera_to_mitsuba
    from hybridscene.render.edits import edit_cameras, load_edit

    K = np.array([[460.0, 0.0, 318.0], [0.0, 460.0, 240.0], [0.0, 0.0, 1.0]])
    src = Camera("view_012", 638, 478, K, np.eye(3), np.array([0.1, 0.2, 0.3]))
    e = load_edit(write_edit(tmp_path, cameras={"width": 320, "height": 240,
                                                "views": [{"name": "front", "from_view": "view_012"}]}))
    (cam,) = edit_cameras(e, [src])
    assert (cam.width, cam.height) == (320, 240)
    assert cam.K[0, 0] == pytest.approx(cam.K[1, 1]) and cam.K[0, 0] == pytest.approx(460.0 * 320 / 638)
    assert cam.K[0, 2] - 160 == pytest.approx((318 - 319) * 320 / 638)
    assert cam.K[1, 2] - 120 == pytest.approx((240 - 239) * 320 / 638)
    assert np.allclose(cam.R, src.R) and np.allclose(cam.t, src.t)
    assert camera_to_mitsuba(cam)["fov"] == pytest.approx(camera_to_mitsuba(src)["fov"])
