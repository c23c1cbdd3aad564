"""Depth-map utilities: back-projection, normals from depth, edge-aware upsampling.

Depth is z along the camera axis in metres, 0 where invalid (docs/conventions.md).
"""

from __future__ import annotations

import numpy as np

from ..core.cameras import Camera
from ..core.pixels import pixel_grid


def _backproject(depth: np.ndarray, cam: Camera) -> np.ndarray:
    """(H, W) z (m) -> (H, W, 3) camera-frame points."""
    h, w = depth.shape
    pix = np.concatenate([pixel_grid(w, h), np.ones((h * w, 1))], axis=1).reshape(h, w, 3)
    return (pix @ np.linalg.inv(cam.K).T) * depth[..., None]


def normals_from_depth(depth: np.ndarray, valid: np.ndarray, cam: Camera, edge_rel: float = 0.02,
                       radius: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """World-space unit normals (H, W, 3) facing the camera, and their (H, W) validity, from the depth map.

    The back-projected points are averaged over a (2 radius + 1)^2 box (valid pixels only; the depth noise of
    stereo makes single-pixel differences useless), then differenced over +-radius pixels. A normal is valid
    where the pixel and its four +-radius neighbours are valid and their depths differ by at most
    ``edge_rel`` (relative) per pixel of distance (no depth edge in between).
    """
    from scipy.ndimage import uniform_filter

    h, w = depth.shape
    r = max(1, int(radius))
    d = np.where(valid, depth, 0.0).astype(np.float64)
    P = _backproject(d, cam)
    k = 2 * r + 1
    wsum = uniform_filter(valid.astype(np.float64), k, mode="constant")
    Ps = np.stack([uniform_filter(P[..., i], k, mode="constant") for i in range(3)], -1)
    Ps = Ps / np.maximum(wsum, 1e-12)[..., None]
    ok = np.zeros((h, w), bool)
    if h <= 2 * r or w <= 2 * r:
        return np.zeros((h, w, 3), np.float32), ok
    c = (slice(r, h - r), slice(r, w - r))
    xa, xb = (slice(r, h - r), slice(2 * r, None)), (slice(r, h - r), slice(None, w - 2 * r))
    ya, yb = (slice(2 * r, None), slice(r, w - r)), (slice(None, h - 2 * r), slice(r, w - r))
    good = valid[c].copy()
    for sa in (xa, xb, ya, yb):
        good &= valid[sa] & (np.abs(d[sa] - d[c]) <= edge_rel * r * d[c])
    ok[c] = good
    n = np.zeros((h, w, 3))
    n[c] = np.cross(Ps[xa] - Ps[xb], Ps[ya] - Ps[yb])
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok &= norm[..., 0] > 1e-12
    n = np.where(ok[..., None], n / np.maximum(norm, 1e-12), 0.0)
    flip = np.einsum("hwk,hwk->hw", n, P) > 0  # must face the camera: n . (point - centre) < 0
    n[flip] *= -1
    n_world = n @ cam.R  # R^T n
    return np.where(ok[..., None], n_world, 0.0).astype(np.float32), ok


def upsample_depth(depth: np.ndarray, valid: np.ndarray, width: int, height: int,
                   edge_rel: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(h, w) depth at a working resolution -> (height, width): bilinear where the four source pixels are
    valid and within ``edge_rel`` of each other, else the nearest source pixel. Returns (depth, valid,
    (height, width, 2) int nearest source pixel indices (row, col)) for carrying other maps along."""
    h, w = depth.shape
    ys = (np.arange(height) + 0.5) * h / height - 0.5
    xs = (np.arange(width) + 0.5) * w / width - 0.5
    y0 = np.clip(np.floor(ys).astype(int), 0, h - 1)
    x0 = np.clip(np.floor(xs).astype(int), 0, w - 1)
    y1, x1 = np.clip(y0 + 1, 0, h - 1), np.clip(x0 + 1, 0, w - 1)
    fy = np.clip(ys - y0, 0, 1)[:, None]
    fx = np.clip(xs - x0, 0, 1)[None, :]
    d = np.where(valid, depth, 0.0)
    corners = [d[np.ix_(y0, x0)], d[np.ix_(y0, x1)], d[np.ix_(y1, x0)], d[np.ix_(y1, x1)]]
    cv = [valid[np.ix_(y0, x0)], valid[np.ix_(y0, x1)], valid[np.ix_(y1, x0)], valid[np.ix_(y1, x1)]]
    bil = (corners[0] * (1 - fx) * (1 - fy) + corners[1] * fx * (1 - fy) + corners[2] * (1 - fx) * fy
           + corners[3] * fx * fy)
    stack = np.stack(corners)
    all_valid = cv[0] & cv[1] & cv[2] & cv[3]
    smooth = all_valid & (stack.max(0) <= (1 + edge_rel) * stack.min(0))
    yn = np.clip(np.round(ys).astype(int), 0, h - 1)
    xn = np.clip(np.round(xs).astype(int), 0, w - 1)
    near_idx = np.stack(np.meshgrid(yn, xn, indexing="ij"), axis=-1)
    near_d = d[near_idx[..., 0], near_idx[..., 1]]
    near_v = valid[near_idx[..., 0], near_idx[..., 1]]
    out = np.where(smooth, bil, np.where(near_v, near_d, 0.0))
    out_valid = smooth | near_v
    return out.astype(np.float32), out_valid, near_idx


def maps_at_camera_size(depth: np.ndarray, valid: np.ndarray, cost: np.ndarray, work_cam: Camera, cam: Camera,
                        edge_rel: float, normal_radius: int) -> dict:
    """Working-resolution maps of a depth estimator -> the camera's size: ``depth`` (H, W) float32 z in metres
    (0 where invalid), ``valid`` bool, ``normal`` (H, W, 3) float32 world-space normals facing the camera (0 where
    unknown), ``cost`` (H, W) float32 (2 where not finite). ``depth``/``valid``/``cost``: (h, w) at the size of
    ``work_cam`` (the same camera scaled); depth is upsampled by :func:`upsample_depth`, the rest by nearest."""
    n_w, n_ok = normals_from_depth(depth, valid, work_cam, edge_rel, normal_radius)
    full_d, full_v, near = upsample_depth(depth, valid, cam.width, cam.height, edge_rel)
    ny, nx = near[..., 0], near[..., 1]
    full_n = np.where((full_v & n_ok[ny, nx])[..., None], n_w[ny, nx], 0.0)
    full_c = np.where(np.isfinite(cost), cost, 2.0)[ny, nx]
    return {"depth": full_d, "valid": full_v, "normal": full_n.astype(np.float32), "cost": full_c.astype(np.float32)}
