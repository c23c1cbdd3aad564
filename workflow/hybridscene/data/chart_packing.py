"""Packing of atlas charts: texel sizes from metric sizes, a shelf packer, the largest density that fits."""

from __future__ import annotations

import math

from ..core.errors import PipelineError
from .primitives import Chart


def chart_px(chart: Chart, scale: float) -> tuple[int, int]:
    """Interior (w, h) in texels of ``chart`` at ``scale`` px/m (times its density), at least 4 x 4."""
    return (max(4, int(math.ceil(chart.size_m[0] * scale * chart.density))),
            max(4, int(math.ceil(chart.size_m[1] * scale * chart.density))))


def shelf_pack(sizes: list[tuple[int, int]], width: int, height: int, pad: int):
    """Place rectangles (w, h) + ``pad`` on every side in shelves, tallest first, each on the first shelf
    with room left (first fit). Returns interior origins [(x0, y0)] or None when they do not fit."""
    order = sorted(range(len(sizes)), key=lambda i: (-sizes[i][1], -sizes[i][0]))
    origins: list = [None] * len(sizes)
    shelves: list[list[int]] = []  # [y, shelf height, x used]
    for i in order:
        w, h = sizes[i][0] + 2 * pad, sizes[i][1] + 2 * pad
        if w > width:
            return None
        shelf = next((s for s in shelves if s[1] >= h and s[2] + w <= width), None)
        if shelf is None:
            y = shelves[-1][0] + shelves[-1][1] if shelves else 0
            if y + h > height:
                return None
            shelf = [y, h, 0]
            shelves.append(shelf)
        origins[i] = (shelf[2] + pad, shelf[0] + pad)
        shelf[2] += w
    return origins


def pack_charts(charts: list[Chart], resolution: int, pad: int) -> float:
    """Set ``chart.rect`` for all charts in a square ``resolution`` atlas; returns the texel density (px/m)
    of density-1 charts, the largest (bisection, 1% steps) that fits."""
    lo, hi = 1.0, float(resolution)
    if shelf_pack([chart_px(c, lo) for c in charts], resolution, resolution, pad) is None:
        raise PipelineError(f"atlas of {resolution}^2 texels cannot hold {len(charts)} charts")
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        if shelf_pack([chart_px(c, mid) for c in charts], resolution, resolution, pad) is None:
            hi = mid
        else:
            lo = mid
    sizes = [chart_px(c, lo) for c in charts]
    for c, (x0, y0), (w, h) in zip(charts, shelf_pack(sizes, resolution, resolution, pad), sizes):
        c.rect = (x0, y0, w, h)
    return lo
