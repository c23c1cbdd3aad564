"""Conventions of the core layer: cameras, Mitsuba conversion, colour, EXR/PLY/photo I/O, atomic writes."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

from hybridscene.core import cameras as C
from hybridscene.core.colour import decode_8bit, encode_8bit, linear_to_srgb, luminance, srgb_to_linear
from hybridscene.core.errors import PipelineError
from hybridscene.core.files import atomic_path, write_json
from hybridscene.core.image_io import read_exr, read_photo, write_exr, write_photo
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply


def _camera(rng, name="v", w=64, h=48):
    K = C.intrinsics_from_fov(w, h, 60.0)
    K[0, 2] += rng.uniform(-3, 3)
    K[1, 2] += rng.uniform(-3, 3)
    R, t = C.look_at(rng.uniform(-2, 2, 3) + [0, 0, 4], [0, 0.2, 0])
    return C.Camera(name, w, h, K, R, t)


def test_project_and_unproject_round_trip():
    rng = np.random.default_rng(0)
    cam = _camera(rng)
    pix = rng.uniform(0, [cam.width, cam.height], (100, 2))
    depth = rng.uniform(0.5, 5, 100)
    rays = cam.pixel_rays(pix)
    cos = rays @ cam.forward  # depth is z along the axis: point = centre + ray * z / cos
    pts = cam.center + rays * (depth / cos)[:, None]
    pix2, z = cam.project(pts)
    np.testing.assert_allclose(pix2, pix, atol=1e-9)
    np.testing.assert_allclose(z, depth, atol=1e-9)
    np.testing.assert_allclose(cam.unproject(pix, depth), pts, atol=1e-9)


def test_pixel_centre_convention():
    cam = C.Camera("v", 4, 2, C.intrinsics_from_fov(4, 2, 90), np.eye(3), np.zeros(3))
    # The principal point (2, 1) is the corner between the four central pixels; its ray is the axis.
    np.testing.assert_allclose(cam.pixel_rays(np.array([[2.0, 1.0]]))[0], [0, 0, 1])
    # The centre of the top-left pixel is (0.5, 0.5): left of and above the axis (x right, y down).
    d = cam.pixel_rays(np.array([[0.5, 0.5]]))[0]
    assert d[0] < 0 and d[1] < 0


def test_look_at_up_is_image_up():
    R, t = C.look_at([0, 0, 5], [0, 0, 0], up=(0, 1, 0))
    cam = C.Camera("v", 64, 48, C.intrinsics_from_fov(64, 48, 60), R, t)
    (p_up, _), (p_c, _) = cam.project(np.array([[0, 1.0, 0]])), cam.project(np.zeros((1, 3)))
    assert p_up[0, 1] < p_c[0, 1]  # world +Y appears higher in the image (smaller row)
    np.testing.assert_allclose(p_c[0], [32, 24])


def test_cameras_json_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    cams = [_camera(rng, name) for name in ("b", "a", "c")]
    C.save_cameras(tmp_path / "cameras.json", cams)
    back = C.load_cameras(tmp_path / "cameras.json")
    assert [c.name for c in back] == ["a", "b", "c"]
    for c in back:
        orig = next(o for o in cams if o.name == c.name)
        np.testing.assert_allclose(c.K, orig.K)
        np.testing.assert_allclose(c.R, orig.R)
        np.testing.assert_allclose(c.t, orig.t)


def test_cameras_json_errors(tmp_path):
    with pytest.raises(PipelineError, match="not found"):
        C.load_cameras(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text('{"views": [{"name": "a"}]}')
    with pytest.raises(PipelineError, match="bad.json"):
        C.load_cameras(tmp_path / "bad.json")


def test_find_camera_names_the_views_it_has():
    """A view asked for that a cameras file lacks (e.g. a toy camera name on a photo scene, whose novel views are
    its held-out photos) is an error that lists the views there are (the first 8 and the count)."""
    rng = np.random.default_rng(2)
    cams = [_camera(rng, f"view_{i:03d}") for i in range(10)]
    assert C.find_camera(cams, "view_004", "cameras.json")[0] == 4
    with pytest.raises(PipelineError, match=r"'novel' is not in the cameras file; its views: view_000, .*view_007, "
                                            r"\.\.\. \(10 views\)"):
        C.find_camera(cams, "novel", "cameras.json")
    with pytest.raises(PipelineError, match="its views: view_000, view_001$"):
        C.find_camera(cams[:2], "novel", "cameras.json")
    with pytest.raises(PipelineError, match="its views: none"):
        C.find_camera([], "novel", "cameras.json")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mitsuba_conversion_both_ways(seed):
    mi = pytest.importorskip("mitsuba")
    previous = mi.variant()
    mi.set_variant("scalar_rgb")
    try:
        _check_mitsuba_conversion(mi, seed)
    finally:
        if previous:
            mi.set_variant(previous)


def _check_mitsuba_conversion(mi, seed):
    rng = np.random.default_rng(seed)
    cam = _camera(rng)
    p = C.camera_to_mitsuba(cam)
    sensor = mi.load_dict({
        "type": "perspective", "fov": p["fov"], "fov_axis": "x",
        "principal_point_offset_x": p["principal_point_offset_x"],
        "principal_point_offset_y": p["principal_point_offset_y"],
        "to_world": mi.ScalarTransform4f(p["to_world"]),
        "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height}})
    pix = rng.uniform(0, [cam.width, cam.height], (20, 2))
    for px, ours in zip(pix, cam.pixel_rays(pix)):
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px[0] / cam.width, px[1] / cam.height), mi.Point2f(0.5))
        np.testing.assert_allclose(np.array(ray.d), ours, atol=1e-5)
    back = C.camera_from_mitsuba(cam.name, cam.width, cam.height, p["to_world"], p["fov"],
                                 p["principal_point_offset_x"], p["principal_point_offset_y"])
    np.testing.assert_allclose(back.K, cam.K, atol=1e-9)
    np.testing.assert_allclose(back.R, cam.R, atol=1e-9)
    np.testing.assert_allclose(back.t, cam.t, atol=1e-9)


def test_mitsuba_rejects_non_square_pixels():
    cam = C.Camera("v", 10, 10, [[10, 0, 5], [0, 12, 5], [0, 0, 1]], np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="square pixels"):
        C.camera_to_mitsuba(cam)


def test_points_behind_the_camera_are_flagged_and_masked():
    """project: a point behind the camera gets z < 0 (its pixel is the mirror image, inside the frame here),
    a point in the camera plane z = 0, both with finite pixels; the package's visibility tests drop them."""
    from hybridscene.eval.geometry_metrics import visible_from_cameras
    from hybridscene.geometry.view_selection import visibility

    cam = C.Camera("v", 64, 48, C.intrinsics_from_fov(64, 48, 60), np.eye(3), np.zeros(3))
    pts = np.array([[0.2, 0.1, 2.0], [-0.2, -0.1, -2.0], [0.3, 0.2, 0.0]])
    uv, z = cam.project(pts)
    np.testing.assert_array_equal(z, [2.0, -2.0, 0.0])
    assert np.all(np.isfinite(uv))
    np.testing.assert_allclose(uv[1], uv[0])  # the mirror of the front point: same pixel, only z tells
    back = cam.unproject(uv[:2], z[:2])  # unproject is the inverse on both sides; z carries the side
    np.testing.assert_allclose(back, pts[:2], atol=1e-12)
    vis, depth = visibility([cam], pts)
    assert vis[0].tolist() == [True, False, False] and np.allclose(depth[0], z)
    seen = visible_from_cameras(pts, [cam], [np.full((48, 64), 5.0)], [np.ones((48, 64), bool)])
    assert seen.tolist() == [True, False, False]


@pytest.mark.parametrize("eye, target, up, message", [
    ([1, 2, 3], [1, 2, 3], (0, 1, 0), "coincide"),
    ([0, 0, 0], [0, 5, 0], (0, 1, 0), "parallel to up"),
    ([0, 0, 0], [0, -5, 0], (0, 2, 0), "parallel to up"),  # antiparallel, up not unit length
    ([0, 0, 0], [0, 0, 1], (0, 0, 0), "zero vector"),
    ([0, 0, np.nan], [0, 0, 1], (0, 1, 0), "non-finite"),
])
def test_look_at_degenerate_raises(eye, target, up, message):
    with pytest.raises(ValueError, match=message):
        C.look_at(eye, target, up)


def test_look_at_up_length_does_not_matter():
    R1, t1 = C.look_at([1, 2, 3], [0, 0, 0], (0, 1, 0))
    R2, t2 = C.look_at([1, 2, 3], [0, 0, 0], (0, 1e-6, 0))
    np.testing.assert_allclose(R1, R2, atol=1e-12)
    np.testing.assert_allclose(t1, t2, atol=1e-12)
    np.testing.assert_allclose(R1 @ R1.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R1) == pytest.approx(1.0)


def test_scaled_camera_keeps_pose_and_to_world():
    """A camera of the image resized by 1/2: same centre, rotation, Mitsuba to_world and fov; pixel
    coordinates scale by the size ratio (pixel-centre convention kept)."""
    rng = np.random.default_rng(3)
    cam = _camera(rng, w=64, h=48)
    small = cam.scaled(2)
    assert (small.width, small.height) == (32, 24)
    np.testing.assert_allclose(small.center, cam.center, atol=1e-12)
    np.testing.assert_allclose(small.R, cam.R)
    a, b = C.camera_to_mitsuba(cam), C.camera_to_mitsuba(small)
    np.testing.assert_allclose(b["to_world"], a["to_world"], atol=1e-12)
    np.testing.assert_allclose(b["to_world"][:3, 3], cam.center, atol=1e-12)
    for k in ("fov", "principal_point_offset_x", "principal_point_offset_y"):
        assert b[k] == pytest.approx(a[k], abs=1e-12)
    pts = cam.unproject(rng.uniform(0, [64, 48], (50, 2)), rng.uniform(1, 4, 50))
    (uv, z), (uv_s, z_s) = cam.project(pts), small.project(pts)
    np.testing.assert_allclose(uv_s, uv / 2, atol=1e-9)
    np.testing.assert_allclose(z_s, z, atol=1e-12)
    assert cam.scaled(1) is cam
    # An odd size cannot keep square pixels (65 x 49 -> 32 x 24): Mitsuba refuses it instead of distorting.
    odd = C.Camera("odd", 65, 49, C.intrinsics_from_fov(65, 49, 60), cam.R, cam.t).scaled(2)
    with pytest.raises(ValueError, match="square pixels"):
        C.camera_to_mitsuba(odd)


def test_camera_from_scaled_mitsuba_to_world():
    """A to_world carrying a uniform scale (as Mitsuba scenes may) gives the same rotation, and the centre
    is the to_world translation."""
    rng = np.random.default_rng(4)
    cam = _camera(rng)
    p = C.camera_to_mitsuba(cam)
    scaled = p["to_world"].copy()
    scaled[:3, :3] *= 2.5
    back = C.camera_from_mitsuba(cam.name, cam.width, cam.height, scaled, p["fov"],
                                 p["principal_point_offset_x"], p["principal_point_offset_y"])
    np.testing.assert_allclose(back.R, cam.R, atol=1e-12)
    np.testing.assert_allclose(back.center, scaled[:3, 3], atol=1e-12)
    np.testing.assert_allclose(back.center, cam.center, atol=1e-12)


def test_srgb_round_trip_and_known_values():
    x = np.linspace(0, 1, 1001, dtype=np.float32)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(x)), x, atol=2e-6)
    np.testing.assert_allclose(srgb_to_linear(np.float32(0.5)), 0.21404, atol=1e-5)
    u8 = np.arange(256, dtype=np.uint8).reshape(1, -1, 1).repeat(3, axis=2)
    for transfer in ("srgb", "gamma2.2"):
        assert np.array_equal(encode_8bit(decode_8bit(u8, transfer), transfer), u8)
    with pytest.raises(ValueError):
        decode_8bit(u8, "rec2020")
    with pytest.raises(ValueError):
        decode_8bit(u8.astype(np.uint16))
    np.testing.assert_allclose(luminance(np.ones(3)), 1.0, atol=1e-6)


@pytest.mark.parametrize("transfer", ["srgb", "gamma2.2"])
def test_encode_8bit_clamps_hdr_and_negative_never_wraps(transfer):
    """Values above 1 (HDR highlights, +inf) give 255 and below 0 give 0, in any float dtype; never a wrap
    through the uint8 cast (256 -> 0); NaN is an error, not a silent 0."""
    lin = np.array([-1e9, -np.inf, -1.0, -1e-7, 0.0, 1.0, 1.0 + 1e-6, 1.5, 255.0 / 254, 256.0, 1e9, np.inf])
    expected = np.array([0, 0, 0, 0, 0, 255, 255, 255, 255, 255, 255, 255], np.uint8)
    for dtype in (np.float16, np.float32, np.float64):
        with np.errstate(over="ignore"):  # float16: +-1e9 become +-inf, which must clamp as well
            img = lin.astype(dtype).reshape(1, -1, 1).repeat(3, axis=2)
        got = encode_8bit(img, transfer)
        assert got.dtype == np.uint8
        np.testing.assert_array_equal(got[..., 0], expected[None], err_msg=str(dtype))
    # linear_to_srgb itself clamps too (previews go through it).
    np.testing.assert_allclose(linear_to_srgb(np.array([-5.0, 7.0, np.inf])), [0.0, 1.0, 1.0], atol=1e-6)
    with pytest.raises(ValueError, match="NaN"):
        encode_8bit(np.array([[[0.5, np.nan, 0.5]]], np.float32), transfer)
    # Just below the clamp: the largest values still round to their own codes.
    assert encode_8bit(np.full((1, 1, 3), 0.999, np.float32), transfer)[0, 0, 0] in (254, 255)


def test_exr_round_trip_names_and_errors(tmp_path):
    rng = np.random.default_rng(2)
    chans = {n: rng.random((7, 9)).astype(np.float32) for n in ("diffuse.R", "diffuse.G", "diffuse.B", "roughness.Y")}
    write_exr(tmp_path / "m.exr", chans)
    got = read_exr(tmp_path / "m.exr", ("roughness.Y", "diffuse.R"))
    assert got.shape == (7, 9, 2) and got.dtype == np.float32
    np.testing.assert_array_equal(got[..., 0], chans["roughness.Y"])
    np.testing.assert_array_equal(got[..., 1], chans["diffuse.R"])
    with pytest.raises(PipelineError, match=r"m\.exr.*missing channel.*specular\.R"):
        read_exr(tmp_path / "m.exr", ("specular.R",))
    with pytest.raises(ValueError, match="NaN"):
        write_exr(tmp_path / "nan.exr", {"Z": np.full((2, 2), np.nan)})
    assert not (tmp_path / "nan.exr").exists()
    assert list(tmp_path.iterdir()) == [tmp_path / "m.exr"]  # no temporary left behind


def test_exr_with_nan_on_disk_is_rejected(tmp_path):
    spec = oiio.ImageSpec(2, 2, 1, oiio.FLOAT)
    spec.channelnames = ("Z",)
    out = oiio.ImageOutput.create(str(tmp_path / "nan.exr"))
    out.open(str(tmp_path / "nan.exr"), spec)
    out.write_image(np.array([[[np.nan], [1]], [[1], [1]]], dtype=np.float32))
    out.close()
    with pytest.raises(PipelineError, match="NaN"):
        read_exr(tmp_path / "nan.exr", ("Z",))


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    mesh = Mesh(rng.random((5, 3), dtype=np.float32), np.array([[0, 1, 2], [2, 3, 4]], np.int32),
                normals=rng.random((5, 3), dtype=np.float32),
                colors_srgb=rng.integers(0, 255, (5, 3), dtype=np.uint8), uv=rng.random((5, 2), dtype=np.float32))
    write_ply(tmp_path / "m.ply", mesh)
    header = (tmp_path / "m.ply").read_bytes()[:400].decode("latin-1")
    assert "binary_little_endian" in header
    for prop in ("float x", "float nx", "uchar red", "float s", "float t", "list uchar int vertex_indices"):
        assert f"property {prop}" in header, prop
    back = read_ply(tmp_path / "m.ply")
    for name in ("vertices", "faces", "normals", "colors_srgb", "uv"):
        np.testing.assert_array_equal(getattr(back, name), getattr(mesh, name))
    points = read_ply_points = Mesh(mesh.vertices)
    write_ply(tmp_path / "p.ply", points)
    assert read_ply(tmp_path / "p.ply").faces is None and read_ply_points.uv is None
    with pytest.raises(ValueError, match="out of range"):
        write_ply(tmp_path / "bad.ply", Mesh(mesh.vertices, np.array([[0, 1, 9]])))
    assert not (tmp_path / "bad.ply").exists()
    assert back.face_data is None


def test_ply_face_properties_round_trip(tmp_path):
    v = np.eye(3, dtype=np.float32)
    faces = np.array([[0, 1, 2], [2, 1, 0]], np.int32)
    mesh = Mesh(v, faces, face_data={"bsdf_id": np.array([3, -1]), "material_class": np.array([0, 4], np.uint8)})
    write_ply(tmp_path / "m.ply", mesh)
    header = (tmp_path / "m.ply").read_bytes()[:400].decode("latin-1")
    assert "property int bsdf_id" in header and "property int material_class" in header
    back = read_ply(tmp_path / "m.ply")
    np.testing.assert_array_equal(back.faces, faces)
    assert sorted(back.face_data) == ["bsdf_id", "material_class"]
    np.testing.assert_array_equal(back.face_data["bsdf_id"], [3, -1])
    np.testing.assert_array_equal(back.face_data["material_class"], [0, 4])
    assert back.face_data["bsdf_id"].dtype == np.int32
    with pytest.raises(ValueError, match="bsdf_id"):
        write_ply(tmp_path / "bad.ply", Mesh(v, faces, face_data={"bsdf_id": np.array([1, 2, 3])}))


@pytest.mark.parametrize("text,byte_order,key", [(False, "<", "vertex_indices"), (False, ">", "vertex_index"),
                                                  (True, "=", "vertex_indices")])
def test_ply_faces_of_other_writers(tmp_path, text, byte_order, key):
    """Triangles read by the fast fixed-length path whatever the encoding and list name; a list with a quad among
    the triangles falls back to the general reader and is refused with the triangle message."""
    from plyfile import PlyData, PlyElement

    v = np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)], [("x", "f4"), ("y", "f4"), ("z", "f4")])

    def write(name, faces):
        f = np.empty(len(faces), [(key, "O")])
        f[key] = [np.array(x, np.int32) for x in faces]
        PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")], text=text,
                byte_order=byte_order).write(str(tmp_path / name))
        return tmp_path / name

    back = read_ply(write("tri.ply", [[0, 1, 2], [2, 1, 3]]))
    np.testing.assert_array_equal(back.faces, [[0, 1, 2], [2, 1, 3]])
    assert back.faces.dtype == np.int32
    with pytest.raises(PipelineError, match="triangle"):
        read_ply(write("mixed.ply", [[0, 1, 2], [0, 1, 3, 2]]))


def test_photo_reading_and_bad_photos(tmp_path):
    rng = np.random.default_rng(4)
    img = rng.integers(0, 255, (12, 20, 3), dtype=np.uint8)
    write_photo(tmp_path / "a.png", img)
    assert np.array_equal(read_photo(tmp_path / "a.png"), img)
    # EXIF orientation 6 (rotate 90 clockwise to view) is honoured.
    spec = oiio.ImageSpec(20, 12, 3, oiio.UINT8)
    spec.attribute("Orientation", 6)
    out = oiio.ImageOutput.create(str(tmp_path / "rot.jpg"))
    out.open(str(tmp_path / "rot.jpg"), spec)
    out.write_image(img)
    out.close()
    assert read_photo(tmp_path / "rot.jpg").shape == (20, 12, 3)
    # Grayscale, 16-bit and corrupt files: clear errors naming the file.
    for name, nch, fmt in (("gray.png", 1, oiio.UINT8), ("deep.png", 3, oiio.UINT16)):
        out = oiio.ImageOutput.create(str(tmp_path / name))
        out.open(str(tmp_path / name), oiio.ImageSpec(8, 8, nch, fmt))
        out.write_image(np.zeros((8, 8, nch), dtype=np.uint8 if fmt == oiio.UINT8 else np.uint16))
        out.close()
    with pytest.raises(PipelineError, match=r"gray\.png.*grayscale"):
        read_photo(tmp_path / "gray.png")
    with pytest.raises(PipelineError, match=r"deep\.png.*8-bit"):
        read_photo(tmp_path / "deep.png")
    (tmp_path / "corrupt.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    with pytest.raises(PipelineError, match="corrupt.jpg"):
        read_photo(tmp_path / "corrupt.jpg")


def test_atomic_path_leaves_nothing_on_error(tmp_path):
    final = tmp_path / "out.json"
    with pytest.raises(RuntimeError):
        with atomic_path(final) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="non-finite"):
        write_json(final, {"x": float("nan")})
    assert not final.exists()


def test_cpu_kernels_agree_with_torch():
    """The NumPy kernels used on the CPU (core.torch_ops) give what the torch ones (used on CUDA) give,
    +inf and NaN sorted last."""
    import torch
    from hybridscene.core.torch_ops import kth_smallest, nonzero, smallest_k, sort_rows, take_rows

    g = torch.Generator().manual_seed(0)
    t = torch.rand((500, 13), generator=g)
    t[t < 0.2] = float("inf")
    t[t > 0.95] = float("nan")
    assert torch.equal(sort_rows(t).nan_to_num(-1.0), t.sort(dim=1).values.nan_to_num(-1.0))
    cost = torch.rand((500, 9), generator=g)
    for k in (1, 4, 9):
        got = smallest_k(cost, k).sort(dim=1).values
        assert torch.equal(got, torch.topk(cost, k, dim=1, largest=False).indices.sort(dim=1).values)
        assert torch.equal(kth_smallest(cost, k), torch.kthvalue(cost, k, dim=1).values)
    mask = torch.rand(1000, generator=g) < 0.3
    assert torch.equal(nonzero(mask), torch.nonzero(mask).squeeze(1))
    rows = torch.randint(0, 500, (77,), generator=g)
    assert torch.equal(take_rows(cost, rows), torch.index_select(cost, 0, rows))
