"""A corpus of bad inputs through each reader (photos, EXR maps, PLY meshes, cameras.json, configuration):
truncated and zero-size files, wrong channel names, NaN/Inf, huge dimensions, wrong types. Each must stop with
one ``PipelineError`` line that names the file (or the key) and the problem, never a traceback of a library,
a NaN passed on, or an attempt to allocate the huge image."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from hybridscene.core.cameras import Camera, load_cameras, save_cameras
from hybridscene.core.errors import PipelineError
from hybridscene.core.image_io import read_depth, read_exr, read_photo, write_exr, write_photo
from hybridscene.core.mesh_io import Mesh, read_ply, write_ply
from hybridscene.core.params import from_mapping
from hybridscene.core.stage import run_cli


# ------------------------------------------------------------------------------------------ makers
def _good_png(path: Path) -> Path:
    write_photo(path, np.full((8, 12, 3), 128, np.uint8))
    return path


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png(width: int, height: int, bit_depth: int = 8, colour: int = 2, rows: bytes | None = None) -> bytes:
    """A PNG with valid CRCs; ``rows`` the uncompressed scanlines (default: a few zero bytes)."""
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    idat = zlib.compress(rows if rows is not None else b"\x00" * 16)
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b"")


def _good_exr(path: Path, **override) -> Path:
    z = np.full((6, 8), 2.0, np.float32)
    channels = {"Z": z, "valid": np.ones_like(z)}
    channels.update(override)
    write_exr(path, channels)
    return path


def _patch_exr_window(path: Path, width: int, height: int) -> None:
    """Rewrite the dataWindow and displayWindow of an EXR header to (0, 0)-(width-1, height-1)."""
    data = bytearray(path.read_bytes())
    for name in (b"dataWindow", b"displayWindow"):
        at = data.index(name + b"\x00box2i\x00") + len(name) + 7 + 4
        data[at:at + 16] = struct.pack("<iiii", 0, 0, width - 1, height - 1)
    path.write_bytes(bytes(data))


def _nonfinite_exr(path: Path, value: float) -> Path:
    """An EXR with one NaN/Inf depth (write_exr refuses them: OpenImageIO directly)."""
    import OpenImageIO as oiio

    z = np.full((6, 8, 2), 1.0, np.float32)
    z[2, 3, 0] = value
    spec = oiio.ImageSpec(8, 6, 2, oiio.FLOAT)
    spec.channelnames = ("Z", "valid")
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(z)
    out.close()
    return path


def _truncate(path: Path, keep: float = 0.5) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])
    return path


def _tri_mesh() -> Mesh:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    return Mesh(v, np.array([[0, 1, 2]], np.int32))


def _good_ply(path: Path) -> Path:
    write_ply(path, _tri_mesh())
    return path


def _ply_bytes(vertices: np.ndarray, faces: list[list[int]], vertex_names=("x", "y", "z")) -> bytes:
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vertices)}"]
    header += [f"property float {n}" for n in vertex_names]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header", ""]
    body = np.asarray(vertices, "<f4").tobytes()
    for f in faces:
        body += struct.pack("<B", len(f)) + np.asarray(f, "<i4").tobytes()
    return "\n".join(header).encode() + body


def _cameras(path: Path, **override) -> Path:
    cam = Camera("v000", 32, 24, [[30, 0, 16], [0, 30, 12], [0, 0, 1]], np.eye(3), [0, 0, 1]).to_dict()
    cam.update(override)
    path.write_text(json.dumps({"views": [cam]}))
    return path


# ------------------------------------------------------------------------------------------ corpus
# (reader name, case name, maker(tmp_path) -> path, expected words in the message)
PHOTOS = [
    ("missing", lambda d: d / "none.png", "not found"),
    ("zero_size", lambda d: _write(d / "zero.png", b""), ""),
    ("truncated_png", lambda d: _truncate(_good_png(d / "t.png")), "truncated"),
    ("truncated_jpeg", lambda d: _truncate(_good_png(d / "t.jpg")), "truncated"),
    ("text", lambda d: _write(d / "text.png", b"hello, not an image\n"), ""),
    ("grayscale", lambda d: _write(d / "grey.png", _png(4, 4, 8, 0, b"\x00" + b"\x80" * 4)), "RGB"),
    ("sixteen_bit", lambda d: _write(d / "deep.png", _png(2, 2, 16, 2, (b"\x00" + b"\x80" * 12) * 2)), "8-bit"),
    ("huge", lambda d: _write(d / "huge.png", _png(200_000, 200_000)), "exceeds"),
]
EXRS = [
    ("missing", lambda d: d / "none.exr", "not found"),
    ("zero_size", lambda d: _write(d / "zero.exr", b""), ""),
    ("truncated", lambda d: _truncate(_good_exr(d / "t.exr")), ""),
    ("text", lambda d: _write(d / "text.exr", b"not an exr\n" * 10), ""),
    ("wrong_channels", lambda d: _write_exr_channels(d / "c.exr", ("depth", "valid")), "missing channel"),
    ("nan", lambda d: _nonfinite_exr(d / "nan.exr", np.nan), "NaN"),
    ("inf", lambda d: _nonfinite_exr(d / "inf.exr", np.inf), "NaN or Inf"),
    ("huge", lambda d: _huge_exr(d / "huge.exr"), "exceeds"),
]
PLYS = [
    ("missing", lambda d: d / "none.ply", "not found"),
    ("zero_size", lambda d: _write(d / "zero.ply", b""), "not a readable PLY"),
    ("truncated", lambda d: _truncate(_good_ply(d / "t.ply"), 0.8), "not a readable PLY"),
    ("text", lambda d: _write(d / "text.ply", b"solid cube\nfacet normal 0 0 1\n"), "not a readable PLY"),
    ("nan_vertex", lambda d: _write(d / "nan.ply", _ply_bytes([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]], [[0, 1, 2]])),
     "NaN"),
    ("face_out_of_range", lambda d: _write(d / "far.ply", _ply_bytes(np.eye(3), [[0, 1, 7]])), "out of range"),
    ("negative_face_index", lambda d: _write(d / "neg.ply", _ply_bytes(np.eye(3), [[0, 1, -1]])), "out of range"),
    ("no_xyz", lambda d: _write(d / "uvw.ply", _ply_bytes(np.eye(3), [[0, 1, 2]], ("u", "v", "w"))), "x, y, z"),
    ("quads", lambda d: _write(d / "quad.ply", _ply_bytes(np.eye(4)[:, :3], [[0, 1, 2, 3]])), "triangle"),
]
CAMERAS = [
    ("missing", lambda d: d / "none.json", "not found"),
    ("zero_size", lambda d: _write(d / "zero.json", b""), "not a valid cameras.json"),
    ("truncated", lambda d: _truncate(_cameras(d / "t.json")), "not a valid cameras.json"),
    ("no_views", lambda d: _write(d / "nv.json", b'{"cameras": []}'), "views"),
    ("views_not_a_list", lambda d: _write(d / "nl.json", b'{"views": 3}'), "not a valid cameras.json"),
    ("K_string", lambda d: _cameras(d / "ks.json", K="identity"), "not a valid cameras.json"),
    ("K_shape", lambda d: _cameras(d / "k2.json", K=[[1, 0], [0, 1]]), "not a valid cameras.json"),
    ("K_nan", lambda d: _write(d / "kn.json", _cameras(d / "kn.json").read_bytes().replace(b"30.0", b"NaN", 1)),
     "non-finite"),
    ("width_zero", lambda d: _cameras(d / "w0.json", width=0), "width"),
    ("height_text", lambda d: _cameras(d / "ht.json", height="tall"), "not a valid cameras.json"),
    ("width_fraction", lambda d: _cameras(d / "wf.json", width=32.5), "width"),
    ("huge", lambda d: _cameras(d / "huge.json", width=10**7, height=10**7), "width"),
]


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _write_exr_channels(path: Path, names: tuple[str, ...]) -> Path:
    write_exr(path, {n: np.ones((6, 8), np.float32) for n in names})
    return path


def _huge_exr(path: Path) -> Path:
    _good_exr(path)
    _patch_exr_window(path, 300_000, 300_000)
    return path


def _check(exc: PipelineError, path: Path, words: str) -> None:
    message = str(exc)
    assert "\n" not in message, message
    assert str(path) in message, message
    assert words in message, message


@pytest.mark.parametrize("case,make,words", PHOTOS, ids=[c[0] for c in PHOTOS])
def test_bad_photo(tmp_path, case, make, words):
    path = make(tmp_path)
    with pytest.raises(PipelineError) as e:
        read_photo(path)
    _check(e.value, path, words)


@pytest.mark.parametrize("case,make,words", EXRS, ids=[c[0] for c in EXRS])
def test_bad_exr(tmp_path, case, make, words):
    path = make(tmp_path)
    for read in (lambda: read_exr(path, ("Z", "valid")), lambda: read_depth(path)):
        with pytest.raises(PipelineError) as e:
            read()
        _check(e.value, path, words)


def test_exr_of_the_wrong_size_for_its_camera(tmp_path):
    path = _good_exr(tmp_path / "small.exr")
    cam = load_cameras(_cameras(tmp_path / "c.json"))[0]
    with pytest.raises(PipelineError) as e:
        read_depth(path, cam)
    _check(e.value, path, "camera v000 is 32x24")


@pytest.mark.parametrize("case,make,words", PLYS, ids=[c[0] for c in PLYS])
def test_bad_ply(tmp_path, case, make, words):
    path = make(tmp_path)
    with pytest.raises(PipelineError) as e:
        read_ply(path)
    _check(e.value, path, words)


@pytest.mark.parametrize("case,make,words", CAMERAS, ids=[c[0] for c in CAMERAS])
def test_bad_cameras(tmp_path, case, make, words):
    path = make(tmp_path)
    with pytest.raises(PipelineError) as e:
        load_cameras(path)
    _check(e.value, path, words)


def test_good_files_of_the_corpus_read(tmp_path):
    """The makers' good files read: the corpus's errors come from the damage, not from the makers."""
    assert read_photo(_good_png(tmp_path / "p.png")).shape == (8, 12, 3)
    assert read_exr(_good_exr(tmp_path / "d.exr"), ("Z",)).shape == (6, 8, 1)
    assert read_ply(_good_ply(tmp_path / "m.ply")).faces.shape == (1, 3)
    assert read_ply(_write(tmp_path / "b.ply", _ply_bytes(np.eye(3), [[0, 1, 2]]))).faces.shape == (1, 3)
    assert load_cameras(_cameras(tmp_path / "c.json"))[0].width == 32
    save_cameras(tmp_path / "c2.json", load_cameras(tmp_path / "c.json"))


# ------------------------------------------------------------------------------------------ configuration
from hybridscene.geometry.plane_sweep import DepthParams  # noqa: E402  (a stage's parameter dataclass)

CONFIGS = [
    ("unknown_key", {"num_planez": 3}, "num_planez"),
    ("wrong_type", {"num_planes": "many"}, "num_planes"),
    ("below_minimum", {"num_planes": -4}, "num_planes"),
    ("nan", {"num_planes": float("nan")}, "num_planes"),
    ("list_for_number", {"num_planes": [1, 2]}, "num_planes"),
]


@pytest.mark.parametrize("case,values,words", CONFIGS, ids=[c[0] for c in CONFIGS])
def test_bad_config_section(case, values, words):
    with pytest.raises(PipelineError) as e:
        from_mapping(DepthParams, values, "estimate_depth")
    assert "\n" not in str(e.value) and words in str(e.value) and "estimate_depth" in str(e.value), str(e.value)


PARAM_FILES = [
    ("missing", None, "not found"),
    ("zero_size_is_defaults", b"", None),
    ("truncated_yaml", b"num_planes: [1, 2\n", "invalid YAML"),
    ("not_a_mapping", b"- 1\n- 2\n", "must map"),
    ("binary", b"\x00\xff\xfe\x00", ""),
]


@pytest.mark.parametrize("case,data,words", PARAM_FILES, ids=[c[0] for c in PARAM_FILES])
def test_bad_params_file_of_a_stage(tmp_path, capsys, case, data, words):
    """``--params FILE`` of a stage script: one ``error: <file>: ...`` line and exit status 1."""
    path = tmp_path / "params.yaml"
    if data is not None:
        path.write_bytes(data)
    seen = {}

    def main(out: str, params: DepthParams) -> None:
        seen["params"] = params

    argv = ["--out", str(tmp_path / "x"), "--params", str(path)]
    if words is None:
        run_cli(main, DepthParams, inputs=(), outputs=("out",), argv=argv)
        assert seen["params"] == DepthParams()
        return
    with pytest.raises(SystemExit) as e:
        run_cli(main, DepthParams, inputs=(), outputs=("out",), argv=argv)
    assert e.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith(f"error: {path}: ") and words in err[-1], err


def test_bad_scene_description(tmp_path):
    from hybridscene.data.scenes import resolve_description

    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump({"objects": [1, 2]})[:-3] + ": [")
    with pytest.raises(PipelineError) as e:
        resolve_description(path, None)
    _check(e.value, path, "invalid YAML")
