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
