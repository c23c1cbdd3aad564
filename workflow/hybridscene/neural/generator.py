"""The neural renderer: a per-pixel MLP after Diolatzis et al. 2022, its inputs and its loss.

Per pixel the network reads the G-buffer channels of :attr:`GeneratorParams.inputs` (by name, see
:data:`hybridscene.neural.aov.CHANNELS`; the position goes through a learned linear embedding of
``position_embedding`` features instead of its 3 raw values) and the scene vector u (P,), and predicts
``log1p`` of the radiance reflected towards the camera, linear RGB. Layers: ``depth`` hidden layers of ``width``
units with LeakyReLU (slope ``leaky_slope``); the raw inputs are concatenated again to the input of every layer
after the first (Diolatzis et al.'s 8 x 512; the CPU default is smaller, config ``neural.generator``).

Emission passes through: the radiance of a pixel is ``emission + (1 - emitter) * expm1(max(out, 0))`` with the
G-buffer's ``emission`` and ``emitter`` coverage, so a directly seen light or environment keeps its exact value
whatever the network says. The training target is accordingly ``log1p(max(L - emission, 0))`` of the path-traced
radiance ``L``.

Loss (:func:`generator_loss`): ``2 L1 + (1 - SSIM)`` of the predicted and target ``log1p`` images, as
(B, 3, H, W) tensors: SSIM (Gaussian window 11, sigma 1.5, C1 = 0.01^2, C2 = 0.03^2 for unit data range) is
computed per channel with grouped convolutions over H and W and averaged over channels and pixels. (Diolatzis
et al.'s code passes channels-last tensors where NCHW is expected, so their window runs over the width and the
channels; here the tensors are NCHW as the convolution expects.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.params import param

SSIM_WINDOW, SSIM_SIGMA = 11, 1.5


@dataclass
class GeneratorParams:
    """Architecture and inputs of the per-pixel MLP (config ``neural.generator``)."""

    width: int = param(64, "hidden units per layer (Diolatzis et al.: 512); measured on 2 busy cores at 256x256: "
                       "4x64 0.017 s, 4x128 0.10 s, 6x256 0.36 s, 8x512 1.42 s per frame", minimum=4)
    depth: int = param(4, "hidden layers (Diolatzis et al.: 8)", minimum=1)
    leaky_slope: float = param(0.01, "negative slope of the LeakyReLU", minimum=0.0, maximum=1.0)
    position_embedding: int = param(16, "features of the learned linear embedding of the normalized position "
                                    "(0: the raw position)", minimum=0)
    inputs: list[str] = param(["normal", "position", "view", "diffuse", "roughness", "specular"],
                              "G-buffer channels the network reads, by name (hybridscene.neural.aov.CHANNELS)")


def input_layout(params: GeneratorParams) -> tuple[list[str], int]:
    """(channel names, number of G-buffer values per pixel) of the network's G-buffer input."""
    from .aov import CHANNELS, check_channels

    names = check_channels(params.inputs)
    for name in ("emission", "emitter"):
        if name in names:
            from ..core.errors import PipelineError

            raise PipelineError(f"neural.generator.inputs: {name} is passed through, not a network input")
    return names, sum(CHANNELS[n] for n in names)


def build_generator(params: GeneratorParams, scene_dim: int):
    """The MLP as a ``torch.nn.Module``: ``forward(gbuffer (B, C, H, W), u (B, P)) -> (B, 3, H, W)`` log1p
    reflected radiance (unclamped)."""
    import torch
    from torch import nn

    from .aov import CHANNELS

    names, n_in = input_layout(params)
    pos = None
    if "position" in names and params.position_embedding > 0:
        k = 0
        for n in names:
            if n == "position":
                pos = k
            k += CHANNELS[n]

    class PixelMLP(nn.Module):
        def __init__(self):
            super().__init__()
            self.pos = pos
            self.embed = nn.Linear(3, params.position_embedding) if pos is not None else None
            raw = n_in - (3 if pos is not None else 0) + (params.position_embedding if pos is not None else 0)
            raw += scene_dim
            self.raw = raw
            layers = [nn.Linear(raw, params.width)]
            layers += [nn.Linear(params.width + raw, params.width) for _ in range(params.depth - 1)]
            self.layers = nn.ModuleList(layers)
            self.out = nn.Linear(params.width + raw, 3)
            self.act = nn.LeakyReLU(params.leaky_slope)

        def pixels(self, g, u):
            """(N, C) G-buffer values and (N, P) scene vectors -> (N, 3)."""
            if self.pos is not None:
                p = g[:, self.pos:self.pos + 3]
                g = torch.cat([g[:, :self.pos], g[:, self.pos + 3:], self.embed(p)], dim=1)
            x = torch.cat([g, u], dim=1)
            h = self.act(self.layers[0](x))
            for layer in self.layers[1:]:
                h = self.act(layer(torch.cat([h, x], dim=1)))
            return self.out(torch.cat([h, x], dim=1))

        def forward(self, gbuffer, u):
            b, c, h, w = gbuffer.shape
            g = gbuffer.permute(0, 2, 3, 1).reshape(-1, c)
            uu = u[:, None, :].expand(b, h * w, u.shape[1]).reshape(-1, u.shape[1])
            return self.pixels(g, uu).reshape(b, h, w, 3).permute(0, 3, 1, 2)

    return PixelMLP()


def compose(pred_log, emission, emitter):
    """Radiance (B, 3, H, W) from the network's log1p output and the pass-through ``emission`` (B, 3, H, W),
    ``emitter`` coverage (B, 1, H, W): ``emission + (1 - emitter) * expm1(max(pred, 0))``."""
    import torch

    return emission + (1.0 - emitter) * torch.expm1(torch.clamp(pred_log, min=0.0))


def target_log(radiance, emission):
    """Training target ``log1p(max(radiance - emission, 0))`` (B, 3, H, W) (torch or NumPy)."""
    if isinstance(radiance, np.ndarray):
        return np.log1p(np.maximum(radiance - emission, 0.0))
    import torch

    return torch.log1p(torch.clamp(radiance - emission, min=0.0))


def _window(device, dtype):
    import torch

    x = torch.arange(SSIM_WINDOW, device=device, dtype=dtype) - (SSIM_WINDOW - 1) / 2
    g = torch.exp(-x * x / (2 * SSIM_SIGMA ** 2))
    return g / g.sum()


def ssim(x, y, reduce: bool = True):
    """SSIM of (B, C, H, W) tensors (data range 1, 'valid' windows): the mean over channels and pixels, per
    image (B,) when ``reduce`` is False, else the batch mean. H and W must be >= the window (11)."""
    import torch.nn.functional as F

    if x.dim() != 4 or x.shape != y.shape:
        raise ValueError(f"ssim: expected two (B, C, H, W) tensors of one shape, got {tuple(x.shape)}, "
                         f"{tuple(y.shape)}")
    c = x.shape[1]
    g = _window(x.device, x.dtype)
    kx, ky = g.view(1, 1, 1, -1).repeat(c, 1, 1, 1), g.view(1, 1, -1, 1).repeat(c, 1, 1, 1)

    def blur(t):
        return F.conv2d(F.conv2d(t, kx, groups=c), ky, groups=c)

    c1, c2 = 0.01 ** 2, 0.03 ** 2
    mx, my = blur(x), blur(y)
    sxx, syy, sxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    per = s.mean(dim=(1, 2, 3))
    return per.mean() if reduce else per


def generator_loss(pred_log, target, reduce: bool = True):
    """``2 L1 + (1 - SSIM)`` of (B, 3, H, W) log1p images: a scalar, or per sample (B,) when not ``reduce``."""
    l1 = (pred_log - target).abs().mean(dim=(1, 2, 3))
    per = 2.0 * l1 + (1.0 - ssim(pred_log, target, reduce=False))
    return per.mean() if reduce else per


def count_parameters(model) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def flops_per_pixel(params: GeneratorParams, scene_dim: int) -> int:
    """Multiply-adds per pixel of the MLP (for the report)."""
    _, n_in = input_layout(params)
    raw = n_in + scene_dim + (params.position_embedding - 3 if params.position_embedding else 0)
    return int(raw * params.width + (params.depth - 1) * (params.width + raw) * params.width
               + (params.width + raw) * 3 + (3 * params.position_embedding))


def log_radiance_psnr(pred: np.ndarray, ref: np.ndarray) -> float:
    """PSNR (dB) of log1p radiance images (peak: the reference's maximum)."""
    a, b = np.log1p(np.maximum(pred, 0)), np.log1p(np.maximum(ref, 0))
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else 10 * math.log10(float(b.max()) ** 2 / mse)
