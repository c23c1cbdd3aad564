"""Photometric depth of one view (the ``estimate_depth`` stage), on the CPU (or CUDA when torch sees one).

The multi-view stereo stages: view selection (:mod:`.view_selection`), this depth estimator, geometric
refinement (:mod:`.depth_refinement`), depth-map utilities (:mod:`.depth_maps`: normals, upsampling), geometric
consistency filtering (:mod:`.depth_filter`), fusion (:mod:`.colmap_dense`). The matching cost is in
:mod:`.matching_cost`, PatchMatch propagation in :mod:`.patch_match`.

Everything here works in the metric frame of a ``cameras.json`` (metres, docs/conventions.md cameras) on linear
float32 images. Steps (torch, vectorized):

1. plane sweep at ``1 / (downscale * coarse_factor)`` of the image size: planes uniform in inverse depth
   between the view's ``depth_min`` and ``depth_max``; the fronto-parallel family, plus optionally four families
   tilted by ``slant_deg`` about the camera x and y axes (Gallup et al. 2007); cost ``1 - ZNCC`` aggregated over
   the best ``top_k`` neighbours (:mod:`.matching_cost`); winner-take-all, then a parabola through the costs of
   the neighbouring planes (sub-plane refinement in inverse depth);
2. PatchMatch at the same level (:mod:`.patch_match`): ``propagation_iterations`` rounds of slanted planes
   propagated from pixels ``propagation_distances`` away and coherent perturbations; a pixel changes only when
   its cost drops by more than ``propagation_margin``;
3. inverse depth upsampled to ``1 / downscale``, weighted by the coarse confidence, and refined there with
   ``2 * refine_steps + 1`` per-pixel hypotheses over +-``refine_range`` coarse plane steps, then a parabola;
4. invalid: cost above ``max_cost``, low relative local contrast (textureless), winner at a bound of the
   range (unless propagation moved the pixel).

Depth is brought back to the camera size (bilinear inside smooth regions, nearest across depth edges).
Memory per view is about ``num_planes * h * w`` floats for one plane family's cost volume plus
``(top_k + 5) * plane_chunk * h * w`` floats of work buffers (h, w = working size), the images and a few
(h, w, 3) maps, plus per neighbour its luminance and a (3, h * w) warp term; the cost volumes do not grow
with the number of neighbours (a running top-k) and nothing grows with the number of views.

COLMAP's PatchMatch (CUDA builds of pycolmap only) is the alternative, see :mod:`.colmap_dense`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import param
from ..core.threads import torch_device
from .depth_maps import maps_at_camera_size
from .matching_cost import MatchLevel, parabola_min
from .patch_match import propagate

log = logging.getLogger(__name__)


@dataclass
class DepthParams:
    """Parameters of :func:`estimate_depth` (the ``estimate_depth`` stage)."""

    downscale: int = param(2, "the sweep runs at 1/downscale of the image size (1 = full resolution)", minimum=1)
    num_planes: int = param(64, "depth hypotheses per plane family, uniform in inverse depth (coarse sweep)", minimum=3)
    window: int = param(5, "ZNCC window side (pixels at the working resolution, odd; larger fattens depth edges)",
                        minimum=1)
    top_k: int = param(3, "per pixel and plane, the mean of the best top_k neighbour costs is the cost", minimum=1)
    max_neighbours: int = param(8, "at most this many of the selected neighbours are used", minimum=1)
    slant_deg: float = param(0.0, "> 0: also sweep 4 plane families tilted by this angle about camera x and y")
    max_cost: float = param(0.5, "valid only where the aggregated cost 1 - ZNCC is below this")
    min_rel_std: float = param(0.01, "valid only where local std / local mean of the luminance exceeds this")
    plane_chunk: int = param(16, "planes processed together (memory / speed trade-off)", minimum=1)
    coarse_factor: int = param(2, "the full sweep runs at 1/(downscale * coarse_factor); refinement at 1/downscale",
                               minimum=1)
    refine_steps: int = param(4, "refinement: 2 * refine_steps + 1 per-pixel hypotheses (0 = off)", minimum=0)
    refine_range: float = param(1.5, "refinement hypotheses span +-this many coarse plane steps in inverse depth")
    edge_rel_depth: float = param(0.02, "upsampling and normals: neighbours differing by more are a depth edge")
    normal_radius: int = param(2, "normals from depth differences over +-this many working pixels (box-smoothed)",
                               minimum=1)
    propagation_iterations: int = param(3, "PatchMatch iterations at the sweep's level, before the refinement "
                                        "(0 = plane sweep only)", minimum=0)
    propagation_distances: list[int] = param([2, 8], "PatchMatch: planes propagate from pixels this far in 4 "
                                             "directions (pixels of the sweep's level)",
                                             items={"minimum": 1})
    propagation_delta: float = param(0.02, "PatchMatch: first relative inverse-depth perturbation (halves per "
                                     "iteration)", minimum=0.0, maximum=0.5)
    propagation_margin: float = param(0.05, "PatchMatch: a pixel takes a new hypothesis only when it lowers its cost "
                                      "by more than this (keeps the sweep's sub-plane precision where it holds)",
                                      minimum=0.0)


def _plane_normals(slant_deg: float) -> np.ndarray:
    """(F, 3) plane normals in the reference camera frame, pointing back at the camera (-z first)."""
    ns = [np.array([0.0, 0.0, -1.0])]
    if slant_deg > 0:
        s, c = math.sin(math.radians(slant_deg)), math.cos(math.radians(slant_deg))
        ns += [np.array([s, 0, -c]), np.array([-s, 0, -c]), np.array([0, s, -c]), np.array([0, -s, -c])]
    return np.stack(ns)


def estimate_depth(ref_image: np.ndarray, ref_cam: Camera, src_images: list[np.ndarray],
                   src_cams: list[Camera], depth_min: float, depth_max: float, p: DepthParams) -> dict:
    """Photometric depth of one reference view: sweep, PatchMatch, upsampling, refinement (module doc).

    ``ref_image``/``src_images``: (H, W, 3) linear RGB (or (H, W) luminance) of the cameras' sizes;
    depth range in metres (z). Returns maps of the reference camera size: ``depth`` (H, W) float32 z in
    metres (0 where invalid), ``valid`` bool, ``normal`` (H, W, 3) world-space unit normals facing the
    camera (0 where unknown), ``cost`` (H, W) best aggregated 1 - ZNCC in [0, 2] (2 where no match), and
    ``stats`` (dict of counts for the log).
    """
    import torch
    import torch.nn.functional as F

    if not (0 < depth_min < depth_max) or not np.isfinite(depth_max):
        raise PipelineError(f"view {ref_cam.name}: bad depth range [{depth_min}, {depth_max}]")
    if not src_cams:
        raise PipelineError(f"view {ref_cam.name}: no source views")
    if p.window % 2 != 1 or p.window < 3:
        raise PipelineError(f"window must be odd and >= 3, got {p.window}")
    if p.num_planes < 3:  # the sub-plane parabola needs a plane on each side of the winner
        raise PipelineError(f"num_planes must be >= 3, got {p.num_planes}")
    for img, cam in zip([ref_image] + list(src_images), [ref_cam] + list(src_cams)):
        if np.asarray(img).shape[:2] != (cam.height, cam.width):
            raise PipelineError(f"view {cam.name}: image is {img.shape[1]}x{img.shape[0]}, camera "
                                f"{cam.width}x{cam.height}")
    dev = torch_device()
    src_cams, src_images = list(src_cams)[: p.max_neighbours], list(src_images)[: p.max_neighbours]
    k_top = max(1, min(p.top_k, len(src_cams)))
    coarse_f = max(1, int(p.coarse_factor))
    fine = MatchLevel(ref_image, ref_cam, src_images, src_cams, p.downscale, p.window, dev)
    coarse = fine if coarse_f == 1 else MatchLevel(ref_image, ref_cam, src_images, src_cams, p.downscale * coarse_f,
                                               p.window, dev)

    # 1. Plane sweep at the coarse level.
    lv = coarse
    h, w = lv.h, lv.w
    inv = torch.linspace(1.0 / depth_min, 1.0 / depth_max, p.num_planes, device=dev, dtype=torch.float64)
    step = float(inv[1] - inv[0]) if p.num_planes > 1 else -(1.0 / depth_min - 1.0 / depth_max)
    best_cost = torch.full((h, w), 2.0, device=dev)
    best_depth = torch.full((h, w), float(depth_max), device=dev, dtype=torch.float64)
    best_inner = torch.zeros((h, w), dtype=torch.bool, device=dev)
    for n_cam in _plane_normals(p.slant_deg):
        n_t = torch.from_numpy(n_cam).to(dev)
        # z depth at pixel p of the plane with normal n through z = d0 on the central ray: d0 (n.r_c) / (n.r_p)
        ratio = float(n_cam @ lv.r_c) / (n_t @ lv.rays)  # (N,)
        volume = torch.empty((p.num_planes, h, w), device=dev)
        for c0 in range(0, p.num_planes, p.plane_chunk):
            lam = (1.0 / inv[c0: c0 + p.plane_chunk])[:, None] * ratio[None]  # (nd, N)
            in_range = ((lam >= depth_min * 0.999) & (lam <= depth_max * 1.001)).view(-1, h, w)
            agg = lv.cost(lam.float(), k_top, p.min_rel_std)
            volume[c0: c0 + len(lam)] = torch.where(in_range, agg, torch.full_like(agg, 2.0))
        cmin, fidx, inner = parabola_min(volume)
        del volume
        depth = (1.0 / (inv[0] + fidx * step)) * ratio.view(h, w)
        better = cmin < best_cost
        best_cost = torch.where(better, cmin, best_cost)
        best_depth = torch.where(better, depth, best_depth)
        best_inner = torch.where(better, inner, best_inner)

    # 2. PatchMatch propagation of slanted planes (patch_match.py) at the sweep's level: pixels left at a bound
    # of the sweep become valid when a propagated or perturbed plane scores better.
    if p.propagation_iterations > 0:
        best_depth = best_depth.clamp(depth_min, depth_max)
        best_depth, best_cost, moved = propagate(
            coarse, best_depth, depth_min, depth_max, iterations=p.propagation_iterations,
            distances=tuple(int(d) for d in p.propagation_distances), delta=p.propagation_delta,
            normal_radius=p.normal_radius, k_top=k_top, min_rel_std=p.min_rel_std, margin=p.propagation_margin,
            chunk=p.plane_chunk)
        best_inner = best_inner | moved

    # 3. Upsample inverse depth to the fine level, weighted by the coarse confidence (a low-cost coarse pixel
    # outweighs a high-cost neighbour: edges and weak texture take the better side), then refine with
    # per-pixel hypotheses around it.
    if fine is not coarse:
        def up(x, mode):
            return F.interpolate(x[None, None].double(), size=(fine.h, fine.w), mode=mode,
                                 **({"align_corners": False} if mode == "bilinear" else {}))[0, 0]
        conf = torch.exp(-best_cost.double() / 0.1) + 1e-6
        inv_d = up(conf / best_depth, "bilinear") / up(conf, "bilinear")
        best_inner = up(best_inner, "nearest") > 0.5
        best_cost = up(best_cost, "nearest").float()
    else:
        inv_d = 1.0 / best_depth
    h, w = fine.h, fine.w
    r_n = max(0, int(p.refine_steps))
    if r_n > 0:
        spacing = abs(step) * p.refine_range / r_n
        offs = torch.arange(-r_n, r_n + 1, device=dev, dtype=torch.float64) * spacing
        inv_h = (inv_d.view(1, -1) + offs[:, None]).clamp_min(1e-9)  # (2R+1, N)
        vol = torch.cat([fine.cost((1.0 / inv_h[i: i + p.plane_chunk]).float(), k_top, p.min_rel_std)
                         for i in range(0, len(offs), p.plane_chunk)]).view(len(offs), h, w)
        cmin, fidx, inner = parabola_min(vol)
        del vol
        inv_d = (inv_d + (fidx - r_n) * spacing).clamp_min(1e-9)
        best_cost = cmin
        best_inner = best_inner & inner  # no minimum inside the refinement span: unreliable
    best_depth = 1.0 / inv_d

    cost = best_cost.cpu().numpy()
    depth = best_depth.cpu().numpy()
    textured = fine.rel_std > p.min_rel_std
    ok_cost = cost < p.max_cost
    inner = best_inner.cpu().numpy()
    in_range = (depth >= depth_min) & (depth <= depth_max)
    valid = textured & ok_cost & inner & in_range & np.isfinite(depth)
    stats = {"pixels": int(valid.size), "textureless": int((~textured).sum()),
             "high_cost": int((textured & ~ok_cost).sum()),
             "at_bound": int((textured & ok_cost & ~(inner & in_range)).sum()),
             "valid": int(valid.sum()), "working_size": [w, h], "sweep_size": [coarse.w, coarse.h]}
    full = maps_at_camera_size(np.where(valid, depth, 0.0), valid, cost, fine.cam, ref_cam, p.edge_rel_depth,
                               p.normal_radius)
    return {**full, "stats": stats}
