"""Per-view inference of the material networks (stage ``predict_materials``, method Ch. 4.4.4).

One view's photograph (linear RGB, the colours its statistics were computed from) and its reprojected statistics
(:class:`~hybridscene.core.image_io.ViewStatistics`, with geometry) go through the trained networks
(:func:`~.training.load_weights`) at the view's resolution (zero padded to ``2**levels``, cropped back); the maps
are kept where the view sees the mesh (``valid``) and zeroed elsewhere.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.image_io import MaterialView, ViewStatistics
from ..core.params import param
from .networks import NetworkParams, camera_normals, network_inputs, predict_maps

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


def predict_view(nets, net_params: NetworkParams, camera: Camera, image: np.ndarray, stats: ViewStatistics,
                 device=None) -> tuple[MaterialView, float]:
    """(:class:`MaterialView` of ``camera``'s size, seconds). ``image`` (H, W, 3) linear RGB; ``stats`` with
    its geometry (normals, depth, valid)."""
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

    valid = stats.valid.astype(np.float32)
    with torch.no_grad():
        d_in, s_in = network_inputs(t(image), t(stats.min), t(stats.median), t(stats.max), t(stats.depth),
                                    t(camera_normals(stats.normals, camera.R)), t(valid), net_params)
        d, s, r = predict_maps(nets, d_in, s_in, net_params)
    m = stats.valid[..., None]

    def back(x):
        return np.where(m, x[0].cpu().numpy().transpose(1, 2, 0), 0.0).astype(np.float32)

    return MaterialView(back(d), back(s), back(r)[..., 0], stats.valid.copy()), time.perf_counter() - t0
