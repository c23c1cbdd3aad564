"""Photo folders: planning the dominant resolution, importing each photo, decoding to linear."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from hybridscene.core.errors import PipelineError
from hybridscene.core.files import read_json
from hybridscene.core.image_io import read_exr, read_photo, write_photo
from hybridscene.core.stage import params_from_dict
from hybridscene.data.photos import dominant_size


@pytest.fixture
def photo_dir(tmp_path):
    rng = np.random.default_rng(0)
    d = tmp_path / "photos"
    d.mkdir()
    for i in range(3):
        write_photo(d / f"img{i}.jpg", rng.integers(0, 255, (300, 400, 3), dtype=np.uint8))
    # A portrait photo stored landscape with EXIF orientation 6, and one of another aspect ratio.
    spec = oiio.ImageSpec(400, 300, 3, oiio.UINT8)
    spec.attribute("Orientation", 6)
    out = oiio.ImageOutput.create(str(d / "rotated.jpg"))
    out.open(str(d / "rotated.jpg"), spec)
    out.write_image(rng.integers(0, 255, (300, 400, 3), dtype=np.uint8))
    out.close()
    write_photo(d / "wide.png", rng.integers(0, 255, (200, 400, 3), dtype=np.uint8))
    (d / "notes.txt").write_text("not a photo")
    return d


def test_plan_and_import(load_stage, tmp_path, photo_dir):
    plan_photos, import_photo = load_stage("plan_photos"), load_stage("import_photo")
    plan, views = tmp_path / "plan.json", tmp_path / "views.json"
    plan_photos.main(str(photo_dir), str(plan), str(views), plan_photos.Params(long_edge=200, heldout=["img2"]))
    p = read_json(plan)
    assert (p["width"], p["height"]) == (200, 150)
    assert read_json(views) == {"train": ["img0", "img1", "rotated", "wide"], "heldout": ["img2"]}
    for view in ("img0", "rotated", "wide"):
        out = tmp_path / "images" / f"{view}.png"
        import_photo.main(str(plan), str(out), view, import_photo.Params())
        assert read_photo(out).shape == (150, 200, 3)


def test_decode_to_linear(load_stage, tmp_path):
    decode = load_stage("decode_image")
    img = np.full((4, 5, 3), 128, np.uint8)
    write_photo(tmp_path / "a.png", img)
    decode.main(str(tmp_path / "a.png"), str(tmp_path / "a.exr"), decode.Params(transfer="srgb"))
    np.testing.assert_allclose(read_exr(tmp_path / "a.exr", ("R", "G", "B")), 0.2158605, atol=1e-6)


def test_dominant_size_never_upscales():
    assert dominant_size([(640, 480)] * 3 + [(100, 100)], 1024) == (640, 480)
    assert dominant_size([(4000, 3000)], 1000) == (1000, 750)


def test_bad_folders(load_stage, tmp_path, photo_dir):
    plan_photos = load_stage("plan_photos")
    (tmp_path / "empty").mkdir()
    with pytest.raises(PipelineError, match="no photos"):
        plan_photos.main(str(tmp_path / "empty"), str(tmp_path / "p.json"), str(tmp_path / "v.json"),
                         plan_photos.Params())
    with pytest.raises(PipelineError, match="not in the folder"):
        plan_photos.main(str(photo_dir), str(tmp_path / "p.json"), str(tmp_path / "v.json"),
                         plan_photos.Params(heldout=["nope"]))
    assert not (tmp_path / "p.json").exists() and not (tmp_path / "v.json").exists()
    with pytest.raises(PipelineError, match="unknown parameter"):
        params_from_dict(plan_photos.Params, {"long_edge": 10, "bogus": 1})


def test_cli_failure_is_one_line_and_nonzero(repo, tmp_path):
    (tmp_path / "corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    out = tmp_path / "out.exr"
    res = subprocess.run([sys.executable, str(repo / "workflow/scripts/decode_image.py"), "--image",
                          str(tmp_path / "corrupt.png"), "--linear", str(out)], capture_output=True, text=True)
    assert res.returncode == 1
    errors = [line for line in res.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "corrupt.png" in errors[0]
    assert not out.exists()
    res = subprocess.run([sys.executable, str(repo / "workflow/scripts/decode_image.py"), "--help"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and "--transfer" in res.stdout


def _textured(rng, h=300, w=400):
    """A photo-like 8-bit image: smooth gradients plus noise, so JPEG and PNG files have real content."""
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([x / w, y / h, (x + y) / (w + h)], axis=-1) * 200
    return np.clip(base + rng.normal(0, 25, (h, w, 3)), 0, 255).astype(np.uint8)


def _damaged_copies(good, out_dir):
    """Damaged copies of the photo file ``good``: cut to a fraction of its bytes, and, for PNG, a flipped
    byte inside IDAT (CRC error) and a file missing only its IEND chunk; for JPEG, a cut file given back
    its end marker (only the decoder notices)."""
    data = good.read_bytes()
    copies = {f"cut{int(f * 100)}": data[:int(len(data) * f)] for f in (0.02, 0.3, 0.9)}
    if good.suffix == ".png":
        flipped = bytearray(data)
        flipped[data.index(b"IDAT") + 100] ^= 0xFF
        copies["flipped"] = bytes(flipped)
        copies["no_iend"] = data[:-12]
    else:
        copies["cut_then_end_marker"] = data[:len(data) // 2] + b"\xff\xd9"
        copies["no_end_marker"] = data[:-2]
    paths = []
    for name, content in copies.items():
        paths.append(out_dir / f"{good.stem}_{name}{good.suffix}")
        paths[-1].write_bytes(content)
    return paths


@pytest.mark.parametrize("suffix", [".jpg", ".png"])
def test_truncated_or_corrupt_photos_are_refused(tmp_path, suffix):
    img = _textured(np.random.default_rng(1))
    good = tmp_path / f"good{suffix}"
    write_photo(good, img)
    assert good.stat().st_size > 50_000
    decoded = read_photo(good)
    assert decoded.shape == img.shape
    if suffix == ".png":
        assert np.array_equal(decoded, img)
    for bad in _damaged_copies(good, tmp_path):
        with pytest.raises(PipelineError) as err:
            read_photo(bad)
        message = str(err.value)
        assert bad.name in message and "\n" not in message, message
        assert any(w in message for w in ("truncated", "corrupt", "Corrupt")), message


def test_import_refuses_a_truncated_photo(load_stage, tmp_path, photo_dir):
    plan_photos, import_photo = load_stage("plan_photos"), load_stage("import_photo")
    plan, views = tmp_path / "plan.json", tmp_path / "views.json"
    plan_photos.main(str(photo_dir), str(plan), str(views), plan_photos.Params(long_edge=200))
    data = (photo_dir / "img1.jpg").read_bytes()
    (photo_dir / "img1.jpg").write_bytes(data[:len(data) // 5])  # damaged after planning
    out = tmp_path / "images" / "img1.png"
    with pytest.raises(PipelineError, match=r"img1\.jpg: truncated JPEG"):
        import_photo.main(str(plan), str(out), "img1", import_photo.Params())
    assert not out.exists()


def test_plan_stops_at_damaged_photos_naming_each(load_stage, tmp_path, photo_dir):
    plan_photos = load_stage("plan_photos")
    data = (photo_dir / "img1.jpg").read_bytes()
    (photo_dir / "img1.jpg").write_bytes(data[:len(data) // 5])
    png = bytearray((photo_dir / "wide.png").read_bytes())
    png[png.index(b"IDAT") + 100] ^= 0xFF
    (photo_dir / "wide.png").write_bytes(bytes(png))
    plan, views = tmp_path / "plan.json", tmp_path / "views.json"
    with pytest.raises(PipelineError) as err:
        plan_photos.main(str(photo_dir), str(plan), str(views), plan_photos.Params())
    message = str(err.value)
    assert "2 of 5 photos are damaged" in message and "\n" not in message
    assert "img1.jpg: truncated JPEG" in message and "wide.png: corrupt PNG: CRC error" in message
    assert "img0.jpg" not in message and "rotated.jpg" not in message
    assert not plan.exists() and not views.exists()
