"""MVS view selection: per reference view, the source views and a depth range, from the sparse SfM points.

Works in the metric frame of a ``cameras.json`` (metres, docs/conventions.md cameras).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import param

log = logging.getLogger(__name__)


@dataclass
class SelectParams:
    """Parameters of :func:`select_neighbours` (the ``select_views`` stage)."""

    num_neighbours: int = param(8, "source views kept per reference view", minimum=1)
    min_angle_deg: float = param(5.0, "triangulation angles (at shared points) below this are down-weighted")
    max_angle_deg: float = param(40.0, "triangulation angles above this are down-weighted")
    angle_sigma_deg: float = param(5.0, "width of the Gaussian fall-off outside [min_angle_deg, max_angle_deg]")
    max_view_angle_deg: float = param(80.0, "pairs whose viewing directions differ by more are never neighbours")
    depth_percentiles: tuple[float, float] = param((1.0, 99.0), "percentiles of sparse point depths -> depth range")
    depth_margin: float = param(0.25, "range widened to [p_lo / (1 + m), p_hi * (1 + m)]", minimum=0)
    min_points: int = param(20, "fewer visible sparse points: range from all points in front of the camera", minimum=0)


def angle_weight(theta_deg: np.ndarray, lo: float, hi: float, sigma: float) -> np.ndarray:
    """Weight in [0, 1] of triangulation angles (degrees): 1 inside [lo, hi], Gaussian fall-off outside."""
    th = np.asarray(theta_deg, np.float64)
    below = np.exp(-0.5 * ((th - lo) / sigma) ** 2)
    above = np.exp(-0.5 * ((th - hi) / sigma) ** 2)
    return np.where(th < lo, below, np.where(th > hi, above, 1.0))


def visibility(cameras: list[Camera], points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, P) bool: point in front of camera and inside its image; (V, P) float64 depths z (m)."""
    vis = np.zeros((len(cameras), len(points)), bool)
    depth = np.zeros((len(cameras), len(points)))
    for i, c in enumerate(cameras):
        uv, z = c.project(points)
        vis[i] = (z > 1e-6) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] < c.height)
        depth[i] = z
    return vis, depth


def pair_scores(cameras: list[Camera], points: np.ndarray, vis: np.ndarray, p: SelectParams,
                max_block: int = 1 << 21) -> np.ndarray:
    """(V, V) symmetric pair scores: per pair of views, the sum over the points both see (``vis``: (V, P)
    bool) of :func:`angle_weight` of the triangulation angle at the point; 0 on the diagonal and for pairs whose
    viewing directions differ by more than ``p.max_view_angle_deg``.

    Vectorized per view over all its partners and the points it sees, in blocks of points of at most
    ``max_block`` (view, point) unit rays (memory bounded at hundreds of views); the arc cosine and the fall-off
    are evaluated only at co-visible entries outside [min_angle_deg, max_angle_deg] (weight 1 inside)."""
    v = len(cameras)
    centers = np.stack([c.center for c in cameras])
    fwd = np.stack([c.forward for c in cameras])
    usable = np.triu(fwd @ fwd.T >= math.cos(math.radians(p.max_view_angle_deg)), 1)  # (V, V), i < j
    cos_lo, cos_hi = math.cos(math.radians(p.min_angle_deg)), math.cos(math.radians(p.max_angle_deg))
    score = np.zeros((v, v))
    step = max(1, max_block // v)
    for start in range(0, len(points), step):
        rays = centers[:, None, :] - points[None, start:start + step]  # (V, C, 3) unit rays point -> camera
        rays /= np.maximum(np.linalg.norm(rays, axis=2, keepdims=True), 1e-12)
        seen = vis[:, start:start + step]
        for i in range(v):
            partners, cols = np.nonzero(usable[i])[0], np.nonzero(seen[i])[0]
            if not len(partners) or not len(cols):
                continue
            cos = np.clip(np.einsum("pk,jpk->jp", rays[i, cols], rays[partners][:, cols]), -1.0, 1.0)
            both = seen[partners][:, cols]  # (J, Pi)
            weight = both.astype(np.float64)
            outside = both & ((cos > cos_lo) | (cos < cos_hi))
            weight[outside] = angle_weight(np.degrees(np.arccos(cos[outside])), p.min_angle_deg, p.max_angle_deg,
                                           p.angle_sigma_deg)
            score[i, partners] += weight.sum(axis=1)
    return score + score.T


def select_neighbours(cameras: list[Camera], points: np.ndarray, p: SelectParams) -> dict:
    """Per view: the best ``p.num_neighbours`` source views and a depth range.

    ``points``: (P, 3) sparse points in the cameras' (metric) frame. Pair score = sum over points visible in
    both views of :func:`angle_weight` (triangulation angle at the point), 0 for pairs whose viewing
    directions differ by more than ``max_view_angle_deg``. Returns ``{view: {"neighbours": [names, best
    first], "scores": [...], "depth_min": m, "depth_max": m, "num_points": visible sparse points}}``.
    """
    if len(cameras) < 2:
        raise PipelineError(f"multi-view stereo needs at least 2 views, got {len(cameras)}")
    points = np.asarray(points, np.float64).reshape(-1, 3)
    vis, depth = visibility(cameras, points)
    score = pair_scores(cameras, points, vis, p)
    out = {}
    lo_pct, hi_pct = p.depth_percentiles
    for i, c in enumerate(cameras):
        order = [j for j in np.argsort(-score[i], kind="stable") if j != i and score[i, j] > 0]
        order = order[: p.num_neighbours]
        z = depth[i, vis[i]]
        if len(z) < p.min_points:
            z = depth[i, depth[i] > 1e-6]
            log.warning("view %s sees %d sparse points (< %d): depth range from all %d points in front",
                        c.name, int(vis[i].sum()), p.min_points, len(z))
        if len(z) == 0:
            raise PipelineError(f"view {c.name}: no sparse point in front of the camera, no depth range")
        zlo, zhi = np.percentile(z, [lo_pct, hi_pct])
        dmin, dmax = zlo / (1.0 + p.depth_margin), zhi * (1.0 + p.depth_margin)
        if not order:
            log.warning("view %s: no neighbour shares sparse points at a usable angle", c.name)
        out[c.name] = {"neighbours": [cameras[j].name for j in order],
                       "scores": [float(score[i, j]) for j in order],
                       "depth_min": float(dmin), "depth_max": float(dmax), "num_points": int(vis[i].sum())}
    return out
