"""Image files: EXR maps with named float32 channels, 8-bit photographs, sRGB PNG previews.

All through OpenImageIO. Arrays are (H, W, C) with rows top to bottom.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass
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
            raise PipelineError(f"cannot open for writing: {_one_line(oiio.geterror())}", path)
        ok = out.write_image(data)
        out.close()
        if not ok:
            raise PipelineError(f"write failed: {_one_line(oiio.geterror())}", path)


def exr_channel_names(path: str | Path) -> list[str]:
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PipelineError(f"cannot read image: {_one_line(oiio.geterror())}", path)
    names = list(inp.spec().channelnames)
    inp.close()
    return names


def exr_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of an image file, from its header."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PipelineError(f"cannot read image: {_one_line(oiio.geterror())}", path)
    spec = inp.spec()
    inp.close()
    return int(spec.width), int(spec.height)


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
        raise PipelineError(f"cannot read image: {_one_line(oiio.geterror())}", path)
    names = list(inp.spec().channelnames)
    data = inp.read_image(format="float")
    inp.close()
    if data is None:
        raise PipelineError(f"cannot read pixels: {_one_line(oiio.geterror())}", path)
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
            raise PipelineError(f"cannot open for writing: {_one_line(oiio.geterror())}", path)
        ok = out.write_image(np.ascontiguousarray(image_u8))
        out.close()
        if not ok:
            raise PipelineError(f"write failed: {_one_line(oiio.geterror())}", path)
        # OpenImageIO's PNG writer does not report a failed write (disk full): the file is checked instead.
        problem = photo_file_problem(tmp)
        if problem is not None:
            raise PipelineError(f"write failed (disk full?): {problem}", path)


def write_preview(path: str | Path, linear_rgb: np.ndarray) -> None:
    """Write an (H, W, 3) linear image as an sRGB PNG for people to look at."""
    write_photo(path, np.round(linear_to_srgb(linear_rgb) * 255).astype(np.uint8))


def write_grey_preview(path: str | Path, values: np.ndarray, vmax: float = 1.0) -> None:
    """Write an (H, W) map that is not a colour (roughness, counts) as a grey PNG: 0 black, ``vmax`` and above
    white, linear in between (no sRGB transfer: the grey level is the value)."""
    v = np.clip(np.asarray(values, np.float64) / max(float(vmax), 1e-12), 0.0, 1.0)
    write_photo(path, np.repeat(np.round(v * 255).astype(np.uint8)[..., None], 3, axis=-1))


def resize_linear(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Resize an (H, W, C) float32 linear image with a filtered (area/Lanczos) resampler."""
    h, w, c = image.shape
    src = oiio.ImageBuf(oiio.ImageSpec(w, h, c, oiio.FLOAT))
    src.set_pixels(oiio.ROI(), np.ascontiguousarray(image, dtype=np.float32))
    dst = oiio.ImageBufAlgo.resize(src, roi=oiio.ROI(0, width, 0, height, 0, 1, 0, c))
    return np.asarray(dst.get_pixels(oiio.FLOAT), dtype=np.float32).reshape(height, width, c)


# ------------------------------------------------------------------------------------------ EXR kinds
# One reader and one writer per kind of EXR the pipeline stores; stages use these, never channel lists.
# Writers store float32 with the channel names below (docs/conventions.md, "Files"); readers check the names
# and the camera's size (when given) and raise ``PipelineError`` naming the file and the missing channel.

COST = "cost"
CONSISTENT = "consistent"
SEEN = "seen"
KNOWN = "known"
STAT_NAMES = ("min", "median", "max")


def _read_planes(path: str | Path, required: tuple[str, ...], optional: tuple[str, ...] = (),
                 camera=None) -> dict[str, np.ndarray]:
    """{name: (H, W) float32} of the ``required`` channels and of the ``optional`` ones the file has."""
    present = exr_channel_names(path) if optional else []
    names = tuple(required) + tuple(c for c in optional if c in present)
    data = read_exr(path, names, camera)
    return {n: data[..., i] for i, n in enumerate(names)}


def _has(planes: dict, names: tuple[str, ...]) -> bool:
    return all(n in planes for n in names)


def _stack(planes: dict, names: tuple[str, ...]) -> np.ndarray:
    return np.stack([planes[n] for n in names], axis=-1)


def _split(names: tuple[str, ...], image: np.ndarray, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """(H, W, len(names)) or (H, W) for one name -> {name: (H, W)}, zero where ``mask`` is False."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = image[..., None]
    if image.shape[-1] != len(names):
        raise ValueError(f"expected {len(names)} channels {names}, got an array of shape {image.shape}")
    out = {}
    for i, n in enumerate(names):
        out[n] = image[..., i] if mask is None else np.where(mask, image[..., i], 0.0)
    return out


@dataclass(frozen=True)
class DepthMap:
    """A depth map of one view (``mvs/depth_raw``, ``mvs/depth``).

    ``z`` (H, W) float32 metres along the camera axis (not ray length), 0 where invalid (channel ``Z``);
    ``valid`` (H, W) bool (``valid``, 1/0); ``normals`` (H, W, 3) float32 world-space unit normals facing the
    camera, 0 where unknown (``N.X N.Y N.Z``), or None; ``cost`` (H, W) float32 matching cost 1 - ZNCC in
    [0, 2] (``cost``) or None; ``consistent`` (H, W) int32 number of agreeing neighbours (``consistent``,
    after the geometric filter) or None.
    """

    z: np.ndarray
    valid: np.ndarray
    normals: np.ndarray | None = None
    cost: np.ndarray | None = None
    consistent: np.ndarray | None = None


def write_depth(path: str | Path, depth: DepthMap) -> None:
    """Write a :class:`DepthMap`: ``Z`` and ``N.*`` are zeroed where not ``valid``; ``cost`` as given."""
    valid = np.asarray(depth.valid, bool)
    ch = {DEPTH[0]: np.where(valid, depth.z, 0.0), DEPTH[1]: valid.astype(np.float32)}
    if depth.normals is not None:
        ch.update(_split(NORMAL, depth.normals, valid))
    if depth.cost is not None:
        ch[COST] = depth.cost
    if depth.consistent is not None:
        ch[CONSISTENT] = np.asarray(depth.consistent, np.float32)
    write_exr(path, ch)


def read_depth(path: str | Path, camera=None, normals: bool = False, cost: bool = False,
               consistent: bool = False) -> DepthMap:
    """Read a :class:`DepthMap`; ``normals`` / ``cost`` / ``consistent``: require and return those channels
    (else the fields are None). ``z`` is 0 wherever ``valid`` is 0."""
    want = (NORMAL if normals else ()) + ((COST,) if cost else ()) + ((CONSISTENT,) if consistent else ())
    p = _read_planes(path, DEPTH + want, camera=camera)
    valid = p[DEPTH[1]] > 0.5
    return DepthMap(np.where(valid, p[DEPTH[0]], 0.0).astype(np.float32), valid,
                    _stack(p, NORMAL) if normals else None, p[COST] if cost else None,
                    np.rint(p[CONSISTENT]).astype(np.int32) if consistent else None)


@dataclass(frozen=True)
class GroundTruthView:
    """Ground truth of one captured view (``capture/gt/{view}.exr``), all linear float32.

    ``radiance`` (H, W, 3) linear RGB before exposure and white balance (``R G B``); ``depth`` (H, W) z in
    metres (``Z``); ``valid`` (H, W) bool (``valid``: the pixel sees the material surface); ``normals``
    (H, W, 3) world shading normals (``N.X N.Y N.Z``); ``diffuse`` and ``specular`` (H, W, 3) albedos in
    [0, 1] (``diffuse.R/G/B``, ``specular.R/G/B``); ``roughness`` (H, W) in [0, 1] (``roughness.Y``);
    ``known`` (H, W) bool (``known``: the material maps are defined, Mitsuba scenes) or None.
    """

    radiance: np.ndarray
    depth: np.ndarray
    valid: np.ndarray
    normals: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    known: np.ndarray | None = None


def write_ground_truth(path: str | Path, gt: GroundTruthView) -> None:
    """Write a :class:`GroundTruthView`; everything but the radiance is zeroed where not ``valid``."""
    valid = np.asarray(gt.valid, bool)
    ch = _split(RGB, gt.radiance)
    ch[DEPTH[0]] = np.where(valid, gt.depth, 0.0)
    ch[DEPTH[1]] = valid.astype(np.float32)
    for names, image in ((NORMAL, gt.normals), (DIFFUSE, gt.diffuse), (SPECULAR, gt.specular),
                         (ROUGHNESS, gt.roughness)):
        ch.update(_split(names, np.asarray(image).reshape(valid.shape + (len(names),)), valid))
    if gt.known is not None:
        ch[KNOWN] = (np.asarray(gt.known, bool) & valid).astype(np.float32)
    write_exr(path, ch)


def read_ground_truth(path: str | Path, camera=None, known: bool = False) -> GroundTruthView:
    """Read a :class:`GroundTruthView`; ``known``: require the ``known`` channel (else None)."""
    p = _read_planes(path, RGB + DEPTH + NORMAL + DIFFUSE + SPECULAR + ROUGHNESS + ((KNOWN,) if known else ()),
                     camera=camera)
    return GroundTruthView(_stack(p, RGB), p[DEPTH[0]], p[DEPTH[1]] > 0.5, _stack(p, NORMAL), _stack(p, DIFFUSE),
                           _stack(p, SPECULAR), p[ROUGHNESS[0]], p[KNOWN] > 0.5 if known else None)


@dataclass(frozen=True)
class MaterialView:
    """Material maps of one view (``materials/views/{view}.exr``, written by ``predict_materials``; the
    texture-space merge reads them), linear float32.

    ``diffuse`` (H, W, 3) and ``specular`` (H, W, 3) albedos in [0, 1] (``diffuse.R/G/B``,
    ``specular.R/G/B``); ``roughness`` (H, W) in [0, 1] (``roughness.Y``); ``valid`` (H, W) bool (``valid``,
    1/0: the maps are defined at the pixel). The maps are 0 where not ``valid``.
    """

    diffuse: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    valid: np.ndarray

    def channels(self) -> np.ndarray:
        """(H, W, 7) float32: diffuse R G B, specular R G B, roughness."""
        return np.concatenate([np.asarray(self.diffuse, np.float32), np.asarray(self.specular, np.float32),
                               np.asarray(self.roughness, np.float32)[..., None]], axis=-1)


_MATERIAL_MAPS = ((DIFFUSE, "diffuse"), (SPECULAR, "specular"), (ROUGHNESS, "roughness"))


def _material_channels(maps, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
    ch = {}
    for names, field_name in _MATERIAL_MAPS:
        image = np.asarray(getattr(maps, field_name))
        ch.update(_split(names, image.reshape(image.shape[:2] + (len(names),)), mask))
    return ch


def write_material_view(path: str | Path, view: MaterialView) -> None:
    """Write a :class:`MaterialView`; the maps are zeroed where not ``valid``."""
    valid = np.asarray(view.valid, bool)
    write_exr(path, {**_material_channels(view, valid), DEPTH[1]: valid.astype(np.float32)})


def read_material_view(path: str | Path, camera=None) -> MaterialView:
    """Read a :class:`MaterialView` (``PipelineError`` naming the file for a missing channel, NaN or Inf, or
    a size other than ``camera``'s)."""
    p = _read_planes(path, DIFFUSE + SPECULAR + ROUGHNESS + (DEPTH[1],), camera=camera)
    return MaterialView(_stack(p, DIFFUSE), _stack(p, SPECULAR), p[ROUGHNESS[0]], p[DEPTH[1]] > 0.5)


COVERAGE = "coverage"


@dataclass(frozen=True)
class MaterialAtlas:
    """Material maps in texture space (``capture/gt/atlas.exr``; the estimated ``atlas.exr``), linear float32.

    ``diffuse`` (H, W, 3) and ``specular`` (H, W, 3) albedos in [0, 1] (``diffuse.R/G/B``,
    ``specular.R/G/B``); ``roughness`` (H, W) in [0, 1] (``roughness.Y``); ``coverage`` (H, W) int32, the
    number of views that saw the texel, 0 = filled from neighbours (``coverage``; the estimated atlas), or
    None. Texel (row i, column j) has its centre at uv ``((j + 0.5) / W, 1 - (i + 0.5) / H)``
    (:func:`hybridscene.render.scene.sample_atlas`).
    """

    diffuse: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    coverage: np.ndarray | None = None

    def as_dict(self) -> dict[str, np.ndarray]:
        """{"diffuse", "specular", "roughness"}, the form the renderer takes."""
        return {"diffuse": self.diffuse, "specular": self.specular, "roughness": self.roughness}


def write_atlas(path: str | Path, atlas: MaterialAtlas) -> None:
    """Write a :class:`MaterialAtlas`, with its ``coverage`` channel when it has one."""
    ch = _material_channels(atlas)
    if atlas.coverage is not None:
        ch[COVERAGE] = np.asarray(atlas.coverage, np.float32)
    write_exr(path, ch)


def read_atlas(path: str | Path, coverage: bool | None = None) -> MaterialAtlas:
    """``coverage``: True requires the channel, None reads it when present, False ignores it."""
    if coverage:
        p = _read_planes(path, DIFFUSE + SPECULAR + ROUGHNESS + (COVERAGE,))
    else:
        p = _read_planes(path, DIFFUSE + SPECULAR + ROUGHNESS, (COVERAGE,) if coverage is None else ())
    return MaterialAtlas(_stack(p, DIFFUSE), _stack(p, SPECULAR), p[ROUGHNESS[0]],
                         np.rint(p[COVERAGE]).astype(np.int32) if COVERAGE in p else None)


@dataclass(frozen=True)
class Texture:
    """A baked colour texture (``mesh/texture.exr``): ``rgb`` (H, W, 3) linear float32 (``R G B``) and
    ``seen`` (H, W) bool (``seen``: observed by at least one view, else filled from the nearest observed
    texel) or None."""

    rgb: np.ndarray
    seen: np.ndarray | None = None

    def channels(self) -> np.ndarray:
        """(H, W, 3) linear RGB, plus a fourth channel ``seen`` (1/0) when there is one."""
        if self.seen is None:
            return self.rgb
        return np.concatenate([self.rgb, self.seen[..., None].astype(np.float32)], axis=-1)


def write_texture(path: str | Path, texture: Texture) -> None:
    ch = _split(RGB, texture.rgb)
    if texture.seen is not None:
        ch[SEEN] = np.asarray(texture.seen, bool).astype(np.float32)
    write_exr(path, ch)


def read_texture(path: str | Path, seen: bool | None = None) -> Texture:
    """``seen``: True requires the channel, None reads it when present, False ignores it."""
    if seen:
        p = _read_planes(path, RGB + (SEEN,))
    else:
        p = _read_planes(path, RGB, (SEEN,) if seen is None else ())
    return Texture(_stack(p, RGB), p[SEEN] > 0.5 if SEEN in p else None)


def write_rgb(path: str | Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) linear RGB image (channels ``R G B``): decoded photos (``capture/linear``,
    ``mvs/images``) and harmonized images."""
    write_exr(path, _split(RGB, rgb))


def read_rgb(path: str | Path, camera=None) -> np.ndarray:
    """(H, W, 3) linear float32 RGB (channels ``R G B``) of a :func:`write_rgb` image."""
    return read_exr(path, RGB, camera)


# Harmonized images are linear RGB images: one kind, one reader and writer.
HarmonizedImage = np.ndarray
read_harmonized, write_harmonized = read_rgb, write_rgb


VD = "vd"


def write_vd(path: str | Path, vd: np.ndarray) -> None:
    """Write an (H, W) view-dependence map in [0, 1] (channel ``vd``): the per-view masks of harmonization
    (``harmonize/masks/{view}.exr``, 1 = view-dependent) and the view-dependent texture
    (``harmonize/vd_texture.exr``, per texel the weighted mean of the masks). ``ValueError`` outside [0, 1]."""
    vd = np.asarray(vd, np.float32)
    if vd.ndim != 2:
        raise ValueError(f"write_vd {path}: expected an (H, W) map, got shape {vd.shape}")
    if np.any(vd < 0) or np.any(vd > 1):
        raise ValueError(f"write_vd {path}: values outside [0, 1]")
    write_exr(path, {VD: vd})


def read_vd(path: str | Path, camera=None) -> np.ndarray:
    """(H, W) float32 in [0, 1] of a :func:`write_vd` file."""
    return read_exr(path, (VD,), camera)[..., 0]


def write_mask(path: str | Path, mask: np.ndarray, name: str = "mask") -> None:
    """Write an (H, W) bool mask as a single channel ``name`` (1/0)."""
    write_exr(path, {name: np.asarray(mask, bool).astype(np.float32)})


def read_mask(path: str | Path, name: str = "mask", camera=None) -> np.ndarray:
    """(H, W) bool of the channel ``name`` (> 0.5) of a :func:`write_mask` file."""
    return read_exr(path, (name,), camera)[..., 0] > 0.5


@dataclass(frozen=True)
class ViewStatistics:
    """Per-pixel statistics of a view's colour over several observations (``materials/stats/{view}.exr``:
    the pixel itself and the other views that see its surface point, reprojected).

    ``min``, ``median``, ``max`` (H, W, 3) linear RGB float32 (channels ``min.R min.G min.B median.R ...
    max.B``); and, when known (the ``material_stats`` stage writes them): ``normals`` (H, W, 3) world-space
    unit normals of the surface the pixel sees, facing the view's camera, 0 where no surface (``N.X N.Y
    N.Z``); ``depth`` (H, W) z in metres, 0 where no surface (``Z``); ``valid`` (H, W) bool, the pixel sees
    a surface (``valid``); ``count`` (H, W) int32, the number of other views in the statistics (``count``;
    0: the statistics are the pixel's own colour).
    """

    min: np.ndarray
    median: np.ndarray
    max: np.ndarray
    normals: np.ndarray | None = None
    depth: np.ndarray | None = None
    valid: np.ndarray | None = None
    count: np.ndarray | None = None


COUNT = "count"
_STATS_GEOMETRY = NORMAL + DEPTH + (COUNT,)


def _stat_channels(stat: str) -> tuple[str, ...]:
    return tuple(f"{stat}.{c}" for c in RGB)


def write_statistics(path: str | Path, stats: ViewStatistics) -> None:
    """Write a :class:`ViewStatistics`; the geometry (normals, depth, valid, count) all or none; normals and
    depth are zeroed where not ``valid``."""
    ch = {}
    for s in STAT_NAMES:
        ch.update(_split(_stat_channels(s), getattr(stats, s)))
    geometry = (stats.normals, stats.depth, stats.valid, stats.count)
    if any(g is not None for g in geometry):
        if any(g is None for g in geometry):
            raise ValueError("write_statistics: give normals, depth, valid and count together")
        valid = np.asarray(stats.valid, bool)
        ch.update(_split(NORMAL, stats.normals, valid))
        ch[DEPTH[0]] = np.where(valid, stats.depth, 0.0)
        ch[DEPTH[1]] = valid.astype(np.float32)
        ch[COUNT] = np.asarray(stats.count, np.float32)
    write_exr(path, ch)


def read_statistics(path: str | Path, camera=None, geometry: bool | None = None) -> ViewStatistics:
    """Read a :class:`ViewStatistics`; ``geometry``: True requires the normal, depth, valid and count
    channels, None reads them when the file has them, False ignores them."""
    names = sum((_stat_channels(s) for s in STAT_NAMES), ())
    if geometry:
        p = _read_planes(path, names + _STATS_GEOMETRY, camera=camera)
    else:
        p = _read_planes(path, names, _STATS_GEOMETRY if geometry is None else (), camera=camera)
    stats = [_stack(p, _stat_channels(s)) for s in STAT_NAMES]
    if not _has(p, _STATS_GEOMETRY):
        return ViewStatistics(*stats)
    valid = p[DEPTH[1]] > 0.5
    return ViewStatistics(*stats, _stack(p, NORMAL), p[DEPTH[0]], valid, np.rint(p[COUNT]).astype(np.int32))
