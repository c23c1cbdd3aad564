"""Multi-view geometric consistency of depth maps (the ``filter_depth`` stage).

Depth is z along the camera axis in metres, 0 where invalid (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.params import param


@dataclass
class FilterParams:
    """Parameters of :func:`geometric_consistency` (the ``filter_depth`` stage)."""

    max_rel_depth: float = param(0.01, "|z_back - z| / z below this (forward-backward depth agreement)")
    max_reproj_px: float = param(1.0, "forward-backward reprojection error below this (pixels, reference image)")
    min_consistent: int = param(3, "keep pixels consistent with at least this many neighbours (3 measured against 2 "
                                "after refine_depth: toy 95.1% within 1% vs 93.9%, toy_lowtex 90.8% vs 88.1%)",
                                minimum=0)
    max_neighbours: int = param(8, "at most this many of the selected neighbours are checked", minimum=1)


def geometric_consistency(ref_cam: Camera, ref_depth: np.ndarray, src_cams: list[Camera],
                          src_depths: list[np.ndarray], max_rel_depth: float = 0.01,
                          max_reproj_px: float = 1.0) -> np.ndarray:
    """(H, W) int32: for each reference pixel with depth > 0, the number of source views whose depth map
    agrees with it.

    Per source: the reference pixel's 3D point projects to (u, v) in the source; the source depth at the
    nearest pixel (0 = none) back-projects (u, v) to a 3D point, which projects back into the reference at
    (x', y') with depth z'. Consistent when |(x', y') - (x, y)| < ``max_reproj_px`` and
    |z' - z| / z < ``max_rel_depth``. ``ref_depth``/``src_depths``: z in metres of each camera's size.
    """
    h, w = ref_depth.shape
    ys, xs = np.nonzero(ref_depth > 0)
    count = np.zeros((h, w), np.int32)
    if len(ys) == 0:
        return count
    px = np.stack([xs + 0.5, ys + 0.5], axis=1).astype(np.float64)
    z = ref_depth[ys, xs].astype(np.float64)
    world = ref_cam.unproject(px, z)
    for sc, sd in zip(src_cams, src_depths):
        uv, zs = sc.project(world)
        col, row = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
        inside = (zs > 1e-9) & (col >= 0) & (row >= 0) & (col < sd.shape[1]) & (row < sd.shape[0])
        ds = np.zeros(len(z))
        ds[inside] = sd[row[inside], col[inside]]
        has = inside & (ds > 0)
        uv2, z2 = ref_cam.project(sc.unproject(uv, ds))
        err = np.linalg.norm(uv2 - px, axis=1)
        ok = has & (err < max_reproj_px) & (np.abs(z2 - z) < max_rel_depth * z)
        count[ys[ok], xs[ok]] += 1
    return count
