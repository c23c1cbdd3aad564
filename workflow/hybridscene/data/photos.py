"""Import of real photographs: the dominant resolution and the resize of each photo to it."""

from __future__ import annotations

import collections
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from ..core.errors import PipelineError
from ..core.image_io import photo_file_problem
from ..core.params import param

log = logging.getLogger(__name__)


@dataclass
class PhotoPlanParams:
    """Parameters of the ``plan_photos`` stage: config section ``photos`` plus the scene's ``heldout``."""

    long_edge: int = param(1024, "long edge in pixels of the dominant resolution every photo is resized to",
                           minimum=16)
    heldout: list[str] = param([], "photo stems kept out of SfM for evaluation (from the scene's config entry)")


def oriented_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of a photo after its EXIF orientation is applied, read from the header only."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PipelineError(f"cannot read image: {oiio.geterror().strip()}", path)
    spec = inp.spec()
    inp.close()
    w, h = spec.width, spec.height
    return (h, w) if spec.get_int_attribute("Orientation", 1) in (5, 6, 7, 8) else (w, h)


def check_photos(files: list[Path], folder: str | Path) -> None:
    """Stop with one line naming every photo in ``files`` that is truncated, corrupt or unreadable.

    Only the file structure and the header are read (:func:`hybridscene.core.image_io.photo_file_problem`),
    not the pixels, so a whole folder is checked in a moment; the import decodes each photo fully.
    """
    bad = []
    for p in files:
        problem = photo_file_problem(p)
        if problem is None:
            inp = oiio.ImageInput.open(str(p))
            if inp is None:
                problem = f"cannot read image: {' '.join(oiio.geterror().split())}"
            else:
                inp.close()
        if problem is not None:
            bad.append(f"{p.name}: {problem}")
    if bad:
        raise PipelineError(f"{len(bad)} of {len(files)} photos are damaged; replace or remove them: "
                            + "; ".join(bad), folder)


def dominant_size(sizes: list[tuple[int, int]], long_edge: int) -> tuple[int, int]:
    """Target (width, height): the aspect of the most common photo size, scaled to ``long_edge``
    (never upscaled beyond that photo's own size)."""
    (w, h), _ = collections.Counter(sizes).most_common(1)[0]
    scale = min(1.0, long_edge / max(w, h))
    return max(1, int(round(w * scale))), max(1, int(round(h * scale)))


def fit_to_size(image_u8: np.ndarray, width: int, height: int) -> np.ndarray:
    """Centre-crop an (H, W, 3) uint8 image to the aspect of (width, height), then resize (filtered).

    Resampling happens in 8-bit sRGB like a camera's own downscaler; the result is (height, width, 3).
    """
    h, w, _ = image_u8.shape
    target_aspect = width / height
    if abs(w / h - target_aspect) > 1e-3:
        if w / h > target_aspect:
            cw, ch = int(round(h * target_aspect)), h
        else:
            cw, ch = w, int(round(w / target_aspect))
        x0, y0 = (w - cw) // 2, (h - ch) // 2
        image_u8 = image_u8[y0:y0 + ch, x0:x0 + cw]
        log.warning("aspect %.3f differs from the dominant %.3f: centre-cropped to %dx%d",
                    w / h, target_aspect, cw, ch)
    h, w, _ = image_u8.shape
    if (w, h) == (width, height):
        return np.ascontiguousarray(image_u8)
    src = oiio.ImageBuf(oiio.ImageSpec(w, h, 3, oiio.UINT8))
    src.set_pixels(oiio.ROI(), np.ascontiguousarray(image_u8))
    dst = oiio.ImageBufAlgo.resize(src, roi=oiio.ROI(0, width, 0, height, 0, 1, 0, 3))
    return np.asarray(dst.get_pixels(oiio.UINT8)).reshape(height, width, 3)
