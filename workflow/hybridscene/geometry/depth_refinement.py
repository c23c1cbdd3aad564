"""Geometric refinement of one view's depth map (the ``refine_depth`` stage): PatchMatch propagation
(:mod:`.patch_match`) with the photometric cost plus COLMAP's geometric consistency term (forward-backward
reprojection error through the neighbours' photometric depth maps, :mod:`.matching_cost`), the second pass of
COLMAP's PatchMatch stereo. Consistency thus shapes the depth itself; the ``filter_depth`` stage still checks it.

Depth is z along the camera axis in metres, 0 where invalid (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import param
from .depth_maps import maps_at_camera_size
from .matching_cost import MatchLevel
from .patch_match import propagate


@dataclass
class RefineParams:
    """Parameters of :func:`refine_depth` (the ``refine_depth`` stage)."""

    iterations: int = param(2, "PatchMatch iterations with the geometric term (0 = pass the photometric map on)",
                            minimum=0)
    geom_weight: float = param(0.3, "weight of the reprojection error term (cost per working pixel of error)",
                               minimum=0.0)
    geom_max_px: float = param(2.0, "the reprojection error term is capped at this (working pixels)", minimum=0.0)
    downscale: int = param(2, "works at 1/downscale of the image size", minimum=1)
    window: int = param(5, "ZNCC window side (working pixels, odd, >= 3)", minimum=3)
    top_k: int = param(3, "per pixel, the mean of the best top_k neighbour costs is the cost", minimum=1)
    max_neighbours: int = param(8, "at most this many of the selected neighbours are used", minimum=1)
    distances: list[int] = param([2, 8], "planes propagate from pixels this far in 4 directions (working pixels)",
                                 items={"minimum": 1})
    delta: float = param(0.01, "first relative inverse-depth perturbation (halves per iteration)", minimum=0.0,
                         maximum=0.5)
    margin: float = param(0.05, "a pixel takes a new hypothesis only when it lowers its cost by more than this",
                          minimum=0.0)
    max_cost: float = param(0.5, "valid only where the photometric cost 1 - ZNCC is below this")
    min_support: int = param(2, "a pixel invalid in the photometric map becomes valid only if this many neighbours' "
                             "maps agree with it within 1 working pixel", minimum=0)
    min_rel_std: float = param(0.01, "valid only where local std / local mean of the luminance exceeds this")
    plane_chunk: int = param(16, "hypothesis layers processed together (memory / speed trade-off)", minimum=1)
    edge_rel_depth: float = param(0.02, "upsampling and normals: neighbours differing by more are a depth edge")
    normal_radius: int = param(2, "normals from depth differences over +-this many working pixels", minimum=1)


def _fill_invalid(z: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(h, w) z with every invalid pixel given the depth of the nearest valid one (the hypothesis propagation
    starts from); all invalid: the caller's problem (raises)."""
    from scipy.ndimage import distance_transform_edt

    if not valid.any():
        raise PipelineError("no valid depth to refine")
    idx = distance_transform_edt(~valid, return_distances=False, return_indices=True)
    return z[idx[0], idx[1]]


def refine_depth(ref_image: np.ndarray, ref_cam: Camera, src_images: list[np.ndarray], src_cams: list[Camera],
                 src_depths: list[np.ndarray], depth: np.ndarray, valid: np.ndarray, depth_min: float,
                 depth_max: float, p: RefineParams) -> dict:
    """Refine the photometric ``depth`` (H, W) z in metres with ``valid`` (H, W) bool of ``ref_cam`` (module doc).

    ``ref_image``/``src_images``: (H, W, 3) linear RGB of the cameras' sizes; ``src_depths``: the sources'
    photometric (H, W) z maps (0 = invalid). Returns the maps of :func:`.depth_maps.maps_at_camera_size` (cost:
    the photometric 1 - ZNCC of the refined depth) and ``stats``."""
    from ..core.threads import torch_device

    if len(src_cams) != len(src_images) or len(src_cams) != len(src_depths) or not src_cams:
        raise PipelineError(f"view {ref_cam.name}: {len(src_cams)} source cameras, {len(src_images)} images, "
                            f"{len(src_depths)} depth maps")
    import torch

    dev = torch_device()
    n = min(p.max_neighbours, len(src_cams))
    level = MatchLevel(ref_image, ref_cam, src_images[:n], src_cams[:n], p.downscale, p.window, dev,
                       src_depths=src_depths[:n])
    h, w = level.h, level.w
    ys = ((np.arange(h) + 0.5) * depth.shape[0] / h).astype(int)
    xs = ((np.arange(w) + 0.5) * depth.shape[1] / w).astype(int)
    z0, v0 = depth[np.ix_(ys, xs)].astype(np.float64), valid[np.ix_(ys, xs)] & (depth[np.ix_(ys, xs)] > 0)
    z0 = np.clip(_fill_invalid(z0, v0), depth_min, depth_max)
    k_top = max(1, min(p.top_k, n))
    z, _, moved = propagate(level, torch.from_numpy(z0).to(dev), depth_min, depth_max, iterations=p.iterations,
                            distances=tuple(int(d) for d in p.distances), delta=p.delta,
                            normal_radius=p.normal_radius, k_top=k_top, min_rel_std=p.min_rel_std, margin=p.margin,
                            geom_weight=p.geom_weight, geom_max_px=p.geom_max_px, chunk=p.plane_chunk)
    photo = level.cost(z.view(1, -1).float(), k_top, p.min_rel_std)[0].cpu().numpy()
    z = z.cpu().numpy()
    textured = level.rel_std > p.min_rel_std
    ok = textured & (photo < p.max_cost) & (z >= depth_min) & (z <= depth_max) & np.isfinite(z)
    # A pixel the photometric pass left invalid is kept only with geometric support (not invented).
    support = level.consistent_sources(torch.from_numpy(z).to(dev), 1.0).cpu().numpy()
    new = ok & ~v0
    ok &= v0 | (support >= p.min_support)
    stats = {"pixels": int(ok.size), "valid_before": int(v0.sum()), "valid": int(ok.sum()),
             "new": int((ok & new).sum()), "new_rejected": int((new & ~ok).sum()),
             "moved": int(moved.sum().item()), "working_size": [w, h]}
    full = maps_at_camera_size(np.where(ok, z, 0.0), ok, photo, level.cam, ref_cam, p.edge_rel_depth,
                               p.normal_radius)
    return {**full, "stats": stats}
