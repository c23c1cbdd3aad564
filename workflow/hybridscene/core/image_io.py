"""Image files: EXR maps with named float32 channels, 8-bit photographs, sRGB PNG previews.

All through OpenImageIO. Arrays are (H, W, C) with rows top to bottom.
"""

from __future__ import annotations

import re
import zlib
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from .colour import linear_to_srgb
from .errors import PipelineError
from .files import atomic_path

RGB = ("R", "G", "B")
DEPTH = ("Z", "valid")
NORMAL = ("N.X", "N.Y", "N.Z")
DIFFUSE = ("diffuse.R", "diffuse.G", "diffuse.B")
SPECULAR = ("specular.R", "specular.G", "specular.B")
ROUGHNESS = ("roughness.Y",)


def write_exr(path: str | Path, channels: dict[str, np.ndarray], half: bool = False) -> None:
    """Write named (H, W) float channels to an OpenEXR file, atomically.

    Raises ``ValueError`` on NaN/Inf, mismatched shapes or an empty channel dict.
    """
    if not channels:
        raise ValueError("write_exr: no channels")
    names = list(channels)
    planes = [np.asarray(channels[n], dtype=np.float32) for n in names]
    shape = planes[0].shape
    for n, p in zip(names, planes):
        if p.ndim != 2 or p.shape != shape:
            raise ValueError(f"write_exr {path}: channel {n} has shape {p.shape}, expected (H, W) = {shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"write_exr {path}: channel {n} contains NaN or Inf")
    data = np.ascontiguousarray(np.stack(planes, axis=-1))
    spec = oiio.ImageSpec(shape[1], shape[0], len(names), oiio.HALF if half else oiio.FLOAT)
    spec.channelnames = tuple(names)
    spec.attribute("compression", "zip")
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise PipelineError(f"cannot open for writing: {oiio.geterror()}", path)
        ok = out.write_image(data)
        out.close()
        if not ok:
            raise PipelineError(f"write failed: {oiio.geterror()}", path)


def exr_channel_names(path: str | Path) -> list[str]:
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PipelineError(f"cannot read image: {oiio.geterror().strip()}", path)
    names = list(inp.spec().channelnames)
    inp.close()
    return names


def read_exr(path: str | Path, channels: tuple[str, ...] | list[str], camera=None) -> np.ndarray:
    """Read the named channels of an EXR -> (H, W, len(channels)) float32, in the order asked.

    Raises ``PipelineError`` naming the file when it is missing, unreadable, lacks a channel or holds
    NaN/Inf, or, when a ``camera`` (core.cameras.Camera) is given, is not that camera's size.
    """
    path = Path(path)
    if not path.exists():
        raise PipelineError("file not found", path)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PipelineError(f"cannot read image: {oiio.geterror().strip()}", path)
    names = list(inp.spec().channelnames)
    data = inp.read_image(format="float")
    inp.close()
    if data is None:
        raise PipelineError(f"cannot read pixels: {oiio.geterror().strip()}", path)
    data = np.asarray(data, dtype=np.float32)
    if data.ndim == 2:
        data = data[..., None]
    missing = [c for c in channels if c not in names]
    if missing:
        raise PipelineError(f"missing channel(s) {missing}; file has {names}", path)
    out = np.stack([data[..., names.index(c)] for c in channels], axis=-1)
    if not np.all(np.isfinite(out)):
        raise PipelineError("contains NaN or Inf values", path)
    if camera is not None and out.shape[:2] != (camera.height, camera.width):
        raise PipelineError(f"image is {out.shape[1]}x{out.shape[0]}, camera {camera.name} is "
                            f"{camera.width}x{camera.height}", path)
    return out


def read_photo(path: str | Path) -> np.ndarray:
    """Read an 8-bit RGB photograph (JPEG/PNG/...) -> (H, W, 3) uint8, EXIF orientation applied.

    Grayscale, alpha-only, 16-bit or float images, unreadable files and truncated or corrupt files
    (:func:`photo_file_problem`, or any error the decoder reports) raise ``PipelineError``.
    An alpha channel on an RGB image is dropped.
    """
    path = Path(path)
    if not path.is_file():
        raise PipelineError("file not found", path)
    problem = photo_file_problem(path)
    if problem is not None:
        raise PipelineError(problem, path)
    # ImageInput, not ImageBuf: the ImageBuf path drops libjpeg's "Premature end of JPEG file" and returns
    # the missing part grey; ImageInput keeps it in its error state.
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PipelineError(f"cannot read image: {_one_line(oiio.geterror())}", path)
    try:
        spec = inp.spec()
        if spec.format != oiio.UINT8:
            raise PipelineError(f"expected an 8-bit image, got pixel format {spec.format}", path)
        if spec.nchannels < 3:
            raise PipelineError(f"expected an RGB image, got {spec.nchannels} channel(s) (grayscale?)", path)
        pixels = inp.read_image(format=oiio.UINT8)
        if pixels is None or inp.has_error:
            raise PipelineError(f"cannot decode pixels: {_one_line(inp.geterror())}", path)
        orientation = spec.get_int_attribute("Orientation", 1)
    finally:
        inp.close()
    pixels = np.ascontiguousarray(np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)[..., :3])
    if orientation != 1:
        oriented = oiio.ImageSpec(spec.width, spec.height, 3, oiio.UINT8)
        oriented.attribute("Orientation", orientation)
        buf = oiio.ImageBuf(oriented)
        buf.set_pixels(oiio.ROI(), pixels)
        pixels = np.ascontiguousarray(oiio.ImageBufAlgo.reorient(buf).get_pixels(oiio.UINT8))
    return pixels


def photo_file_problem(path: str | Path) -> str | None:
    """What is structurally wrong with a JPEG or PNG file, without decoding it, or None.

    JPEG: the markers are walked to the end-of-image marker (FFD9) after the last scan; a file that ends
    before it is truncated. PNG: every chunk's CRC is checked up to the IEND chunk. Other formats -> None.
    """
    data = Path(path).read_bytes()
    if data[:2] == b"\xff\xd8":
        return _jpeg_problem(data)
    if data[:8] == _PNG_SIGNATURE:
        return _png_problem(data)
    return None


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# The first marker after entropy-coded data: FF followed by neither 00 (stuffing), FF (fill) nor RST0-7.
_JPEG_MARKER_AFTER_SCAN = re.compile(rb"\xff[^\x00\xff\xd0-\xd7]")


def _jpeg_problem(data: bytes) -> str | None:
    n, pos = len(data), 2
    truncated = f"truncated JPEG ({n} bytes): it ends before the end-of-image marker (file cut short?)"
    while True:
        while pos + 1 < n and data[pos] == 0xFF and data[pos + 1] == 0xFF:  # fill bytes
            pos += 1
        if pos + 2 > n:
            return truncated
        if data[pos] != 0xFF:
            return f"corrupt JPEG: no marker at byte {pos}"
        marker = data[pos + 1]
        if marker == 0xD9:  # end of image
            return None
        if marker == 0x01 or 0xD0 <= marker <= 0xD7:  # markers without a length
            pos += 2
            continue
        if pos + 4 > n:
            return truncated
        length = int.from_bytes(data[pos + 2:pos + 4], "big")
        if length < 2:
            return f"corrupt JPEG: segment length {length} at byte {pos}"
        pos += 2 + length
        if pos > n:
            return truncated
        if marker == 0xDA:  # start of scan: entropy-coded data runs to the next marker
            found = _JPEG_MARKER_AFTER_SCAN.search(data, pos)
            if found is None:
                return truncated
            pos = found.start()


def _png_problem(data: bytes) -> str | None:
    n, pos, view = len(data), 8, memoryview(data)
    while pos + 12 <= n:
        length = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8].decode("latin-1")
        end = pos + 12 + length
        if end > n:
            break
        if zlib.crc32(view[pos + 4:end - 4]) != int.from_bytes(data[end - 4:end], "big"):
            return f"corrupt PNG: CRC error in the {kind} chunk at byte {pos}"
        if kind == "IEND":
            return None
        pos = end
    return f"truncated PNG ({n} bytes): it ends before the IEND chunk (file cut short?)"


def _one_line(message: str) -> str:
    """An OpenImageIO error message (often several repeated lines) as one line."""
    lines = [line.strip() for line in message.splitlines() if line.strip()]
    return "; ".join(dict.fromkeys(lines)) or "unknown error"


def write_photo(path: str | Path, image_u8: np.ndarray, quality: int = 95) -> None:
    """Write an (H, W, 3) uint8 sRGB image (PNG or JPEG by suffix), atomically."""
    if image_u8.dtype != np.uint8 or image_u8.ndim != 3 or image_u8.shape[2] != 3:
        raise ValueError(f"write_photo expects (H, W, 3) uint8, got {image_u8.shape} {image_u8.dtype}")
    spec = oiio.ImageSpec(image_u8.shape[1], image_u8.shape[0], 3, oiio.UINT8)
    spec.attribute("Compression", f"jpeg:{quality}")
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise PipelineError(f"cannot open for writing: {oiio.geterror()}", path)
        ok = out.write_image(np.ascontiguousarray(image_u8))
        out.close()
        if not ok:
            raise PipelineError(f"write failed: {oiio.geterror()}", path)


def write_preview(path: str | Path, linear_rgb: np.ndarray) -> None:
    """Write an (H, W, 3) linear image as an sRGB PNG for people to look at."""
    write_photo(path, np.round(linear_to_srgb(linear_rgb) * 255).astype(np.uint8))


def resize_linear(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Resize an (H, W, C) float32 linear image with a filtered (area/Lanczos) resampler."""
    h, w, c = image.shape
    src = oiio.ImageBuf(oiio.ImageSpec(w, h, c, oiio.FLOAT))
    src.set_pixels(oiio.ROI(), np.ascontiguousarray(image, dtype=np.float32))
    dst = oiio.ImageBufAlgo.resize(src, roi=oiio.ROI(0, width, 0, height, 0, 1, 0, c))
    return np.asarray(dst.get_pixels(oiio.FLOAT), dtype=np.float32).reshape(height, width, c)
