"""Per-view inference of the material networks (stage ``predict_materials``, method Ch. 4.4.4).

One view's photograph (linear RGB, the colours its statistics were computed from) and its reprojected statistics
(:class:`~hybridscene.core.image_io.ViewStatistics`, with geometry) go through the trained networks
(:func:`~.training.load_weights`) at ``scale`` times the view's resolution (area-averaged inputs; depth and
normals averaged over the pixels that see the surface; zero padded to ``2**levels``, cropped back); the maps are
brought back to the view's resolution bilinearly, kept where the view sees the mesh (``valid``) and zeroed
elsewhere.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.image_io import MaterialView, ViewStatistics
from ..core.params import param
from .networks import PRECISIONS, NetworkParams, autocast, camera_normals, network_inputs, predict_maps

MODELS = ("ours", "no_rp")
WEIGHT_SOURCES = ("shipped", "trained")


@dataclass
class PredictParams:
    """Parameters of the ``predict_materials`` stage."""

    model: str = param("ours", "ours: the method's networks (statistics as inputs); no_rp: the ablation fed the "
                       "image only", choices=MODELS)
    weights: str = param("shipped", "shipped: resources/models/materials_<model>.pt (no training needed); trained: "
                         "results/models/materials/<model>/weights.pt (the train_materials rule)",
                         choices=WEIGHT_SOURCES)
    scale: float = param(0.5, "the networks run at this fraction of the view's resolution (the training views are "
                         "320x192: 0.5 brings a 640x480 view to their pixel scale at a quarter of the time)",
                         exclusive_minimum=0.0, maximum=1.0)
    precision: str = param(
        "float32", "the networks' arithmetic (as train_materials.precision); measured on a 2-core AMX CPU, whole "
        "dataset views at scale 0.5 with the bilateral solver: bfloat16 autocast 8.4-10.6 CPU s per view, float32 "
        "3.6-4.7 s (bfloat16 pays off on training's 128x128 crops only)", choices=PRECISIONS)


def _resample(x, size, valid=None):
    """(B, C, h, w) -> (B, C, H', W') area-averaged (down) or bilinear (up); with ``valid`` (B, 1, h, w) the average
    runs over the valid pixels only (depth, normals)."""
    import torch.nn.functional as F

    if tuple(x.shape[-2:]) == tuple(size):
        return x
    if size[0] > x.shape[-2]:
        return F.interpolate(x, size=size, mode="bilinear", align_corners=False)
    if valid is None:
        return F.interpolate(x, size=size, mode="area")
    return F.interpolate(x * valid, size=size, mode="area") / F.interpolate(valid, size=size, mode="area").clamp_min(
        1e-6)


def predict_view(nets, net_params: NetworkParams, camera: Camera, image: np.ndarray, stats: ViewStatistics,
                 device=None, scale: float = 1.0, precision: str = "float32") -> tuple[MaterialView, float]:
    """(:class:`MaterialView` of ``camera``'s size, seconds). ``image`` (H, W, 3) linear RGB; ``stats`` with
    its geometry (normals, depth, valid); ``scale``, ``precision``: see :class:`PredictParams`."""
    import torch

    if stats.valid is None or stats.normals is None or stats.depth is None:
        raise ValueError(f"view {camera.name}: the statistics have no geometry (normals, depth, valid)")
    h, w = camera.height, camera.width
    if image.shape != (h, w, 3):
        raise ValueError(f"view {camera.name}: image expected ({h}, {w}, 3), got {image.shape}")
    device = device or next(nets.parameters()).device
    t0 = time.perf_counter()

    def t(a):
        a = np.asarray(a, np.float32)
        return torch.as_tensor((a[..., None] if a.ndim == 2 else a).transpose(2, 0, 1)[None].copy(), device=device)

    size = (max(1, round(h * scale)), max(1, round(w * scale)))
    with torch.no_grad():
        v = _resample(t(stats.valid.astype(np.float32)), size)
        colours = [_resample(t(a), size) for a in (image, stats.min, stats.median, stats.max)]
        depth = _resample(t(stats.depth), size, t(stats.valid.astype(np.float32)))
        normal = _resample(t(camera_normals(stats.normals, camera.R)), size, t(stats.valid.astype(np.float32)))
        normal = normal / normal.norm(dim=1, keepdim=True).clamp_min(1e-6)
        valid = (v > 0.5).float()
        d_in, s_in = network_inputs(*colours, depth, normal, valid, net_params)
        with autocast(device, precision):
            maps = predict_maps(nets, d_in, s_in, net_params)
        d, s, r = (_resample(x, (h, w)).clamp(0.0, 1.0) for x in maps)
    m = stats.valid[..., None]

    def back(x):
        return np.where(m, x[0].cpu().numpy().transpose(1, 2, 0), 0.0).astype(np.float32)

    return MaterialView(back(d), back(s), back(r)[..., 0], stats.valid.copy()), time.perf_counter() - t0
