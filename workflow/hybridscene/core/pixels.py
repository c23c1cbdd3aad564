"""The pixel convention in code: pixel grids and bilinear sampling of images.

Images are indexed ``[row, col]`` = ``[y, x]``; the centre of the top-left pixel is at (x, y) = (0.5, 0.5)
(docs/conventions.md, "Geometry"). Texture lookups by uv (``hybridscene.render.scene.sample_atlas``) and
image lookups at projected pixels (texture baking) both go through :func:`bilinear`.
"""

from __future__ import annotations

import numpy as np


def pixel_grid(width: int, height: int, offset=(0.5, 0.5)) -> np.ndarray:
    """(H * W, 2) float64 pixel coordinates (x, y), row-major; ``offset`` (0.5, 0.5) gives pixel centres."""
    ys, xs = np.mgrid[0:height, 0:width]
    return np.stack([xs.ravel() + offset[0], ys.ravel() + offset[1]], axis=1).astype(np.float64)


def bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear sample of an (H, W) or (H, W, C) ``image`` at (N,) pixel coordinates ``x``, ``y`` (pixel
    centres at +0.5), clamped to the border. Returns (N,) or (N, C) in the image's dtype promotion with
    float64 weights (cast as needed)."""
    h, w = image.shape[:2]
    xf, yf = np.asarray(x) - 0.5, np.asarray(y) - 0.5
    x0, y0 = np.floor(xf), np.floor(yf)
    fx, fy = xf - x0, yf - y0
    if image.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    xa, xb = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
    ya, yb = np.clip(y0, 0, h - 1) * w, np.clip(y0 + 1, 0, h - 1) * w
    image = np.asarray(image)
    if image.flags.c_contiguous:  # rows of the flattened image: np.take is 3-4x faster than image[y, x] (measured)
        flat = image.reshape((h * w,) + image.shape[2:])

        def at(i):
            return np.take(flat, i, axis=0)
    else:  # a view (e.g. some channels of a larger array): indexed in place, not copied

        def at(i):
            return image[i // w, i % w]

    gx, gy = 1 - fx, 1 - fy
    return at(ya + xa) * gx * gy + at(ya + xb) * fx * gy + at(yb + xa) * gx * fy + at(yb + xb) * fx * fy
