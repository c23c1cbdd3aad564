"""The material networks (method Appendix B): two U-Nets with a global track (Deschaintre et al. 2018).

Each track is a :class:`GlobalUNet`:

* encoder: ``levels`` 4x4 stride-2 convolutions (width ``w, 2w, 4w, 8w, ...``, capped at ``8w``), the method's 4
  levels (half of Deschaintre's 8);
* decoder: per level nearest x2 upsampling, concatenation with the encoder features of that resolution (the input
  itself at the last level), two 4x4 convolutions (stride 1, zero "same" padding: 1 before, 2 after); a final 4x4
  convolution to the outputs, through ``tanh`` mapped to [0, 1];
* instance normalization after every convolution but the first and the last, leaky ReLU 0.2; dropout
  (``dropout``) on the ``dropout_levels`` innermost decoder levels (Deschaintre's choice; the method's text says
  "last three" without saying from which end: we take the innermost, where the features are most global);
* global track: a vector ``g`` starts as FC + SELU of the per-channel mean of the input; every convolution but the
  last takes its output's per-channel mean before normalization, concatenated with ``g``, through FC + SELU as the
  new ``g``; a bias-free FC of ``g`` (the one from before the layer) is added to the layer's normalized features
  before their activation.

:class:`MaterialNets` holds the two tracks: diffuse (image, median, max: 9 channels -> diffuse RGB) and specular
(those plus min, depth, normal: 16 channels -> specular RGB, roughness); the ``no_rp`` ablation feeds both
tracks the image only (3 channels). :func:`network_inputs` builds the inputs from linear colours: log
transformed and mapped to [-1, 1] (:func:`log_normalize`), depth divided by the view's median depth and
mapped to [-1, 1], normals in camera space. Sizes that are not a multiple of ``2**levels`` are zero padded
(:func:`pad_to_multiple`) and the outputs cropped back.

Refinement (``bilateral``, Li et al. 2020): the predicted specular and roughness go through the bilateral solver
(:mod:`.bilateral_solver`) guided by the predicted diffuse, each with a per-pixel confidence from a small
convolutional network (:func:`build_confidence_net`: three 3x3 convolutions on the specular track's inputs and the
three predicted maps, sigmoid); Li et al.'s settings, roughness (bin widths luma/chroma/spatial 8/2/8, lambda 300,
10 CG iterations) for the roughness and albedo (8/2/7, 200, 12) for the specular albedo. Trained in the joint
stage, used at inference. torch is imported inside the functions and classes
are built by :func:`build_networks` (package layering: importing this module does not import torch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.params import param

INPUT_SETS = ("stats", "image")  # stats: the method's inputs; image: the No RP ablation (image only)
PRECISIONS = ("auto", "float32", "bfloat16")


@dataclass
class NetworkParams:
    """Architecture and input encoding of the material networks (config ``train_materials.network``)."""

    width: int = param(32, "channels of the first level (the method: 64, doubling to 512 on a GPU); measured "
                       "here: width 32 trains at about 0.35 s per batch-8 step of 128x128 crops on 2 cores",
                       minimum=4)
    levels: int = param(4, "encoder levels of 4x4 stride-2 convolutions (the method: 4, Deschaintre: 8)",
                        minimum=1, maximum=8)
    dropout: float = param(0.5, "dropout probability on the innermost decoder levels (training only)",
                           minimum=0.0, maximum=0.95)
    dropout_levels: int = param(3, "decoder levels with dropout, innermost first", minimum=0)
    inputs: str = param("stats", "stats: image, min/median/max statistics, depth, normal (the method); image: "
                        "the image only (the No RP ablation)", choices=INPUT_SETS)
    log_epsilon: float = param(0.01, "colours enter as log(c + epsilon), mapped from [log eps, log(1 + eps)] to "
                               "[-1, 1] (linear colours above 1 are clipped)", minimum=1e-6)
    bilateral: bool = param(True, "refine specular and roughness with the bilateral solver guided by the predicted "
                            "diffuse, with learned confidences (joint stage and inference)")
    confidence_width: int = param(16, "channels of the confidence networks' hidden layers", minimum=1)
    bilateral_roughness: tuple[float, float, float, float, float] = param(
        (8.0, 2.0, 8.0, 300.0, 10), "solver for the roughness: bin widths luma, chroma (YCbCr x 255), spatial "
        "(pixels), lambda, CG iterations (Li et al. 2020's roughness setting)")
    bilateral_specular: tuple[float, float, float, float, float] = param(
        (8.0, 2.0, 7.0, 200.0, 12), "solver for the specular albedo, as bilateral_roughness (Li et al. 2020's "
        "albedo setting)")


def log_normalize(linear, epsilon: float):
    """Linear colours (any shape, >= 0; clipped to [0, 1]) -> ``log(c + eps)`` mapped to [-1, 1]."""
    import torch

    lo, hi = math.log(epsilon), math.log(1.0 + epsilon)
    return 2.0 * (torch.log(torch.clamp(linear, 0.0, 1.0) + epsilon) - lo) / (hi - lo) - 1.0


def input_channels(params: NetworkParams) -> tuple[int, int]:
    """Input channels of the (diffuse, specular) tracks."""
    return (9, 16) if params.inputs == "stats" else (3, 3)


def network_inputs(image, stats_min, stats_median, stats_max, depth, normal_cam, valid, params: NetworkParams):
    """The inputs of the two tracks, ``(diffuse (B, Cd, H, W), specular (B, Cs, H, W))`` (:func:`input_channels`).

    image, stats_min, stats_median, stats_max: (B, 3, H, W) linear RGB; depth: (B, 1, H, W) z in metres (0 where
    no surface); normal_cam: (B, 3, H, W) unit normals in camera space (x right, y down, z forward), 0 where no
    surface; valid: (B, 1, H, W) float, 1 where the pixel sees the surface. Pixels without surface get 0 depth and
    normal inputs (their colours are kept: the network sees the whole image)."""
    import torch

    for name, t, c in (("image", image, 3), ("stats_min", stats_min, 3), ("stats_median", stats_median, 3),
                       ("stats_max", stats_max, 3), ("depth", depth, 1), ("normal_cam", normal_cam, 3),
                       ("valid", valid, 1)):
        if t.dim() != 4 or t.shape[1] != c or t.shape[0] != image.shape[0] or t.shape[2:] != image.shape[2:]:
            raise ValueError(f"{name}: expected (B, {c}, H, W) matching image {tuple(image.shape)}, "
                             f"got {tuple(t.shape)}")
    if not all(bool(torch.isfinite(t).all()) for t in (image, stats_min, stats_median, stats_max, depth, normal_cam)):
        raise ValueError("network inputs contain NaN or Inf")
    eps = params.log_epsilon
    im = log_normalize(image, eps)
    if params.inputs == "image":
        return im, im
    med, mx, mn = (log_normalize(t, eps) for t in (stats_median, stats_max, stats_min))
    # depth relative to the view's median depth of valid pixels: 0.5x..2x of it maps to [-1, 1] (log2)
    ref = torch.stack([torch.median(d[v > 0.5]) if bool((v > 0.5).any()) else torch.ones((), device=d.device)
                       for d, v in zip(depth, valid)]).clamp_min(1e-6).view(-1, 1, 1, 1)
    rel = torch.log2(torch.clamp(depth, min=1e-6) / ref).clamp(-1.0, 1.0) * valid
    diffuse_in = torch.cat([im, med, mx], dim=1)
    return diffuse_in, torch.cat([diffuse_in, mn, rel, normal_cam * valid], dim=1)


def pad_to_multiple(x, multiple: int):
    """Zero pad (B, C, H, W) at the bottom and right to a multiple of ``multiple``: (padded, (H, W))."""
    import torch.nn.functional as F

    h, w = x.shape[-2:]
    ph, pw = (-h) % multiple, (-w) % multiple
    return (F.pad(x, (0, pw, 0, ph)) if ph or pw else x), (h, w)


def build_global_unet(in_channels: int, out_channels: int, params: NetworkParams):
    """A :class:`GlobalUNet` (see module doc) as a ``torch.nn.Module``: (B, in, H, W) -> (B, out, H, W) in [0, 1];
    H and W multiples of ``2**levels``."""
    import torch
    from torch import nn

    def conv4(cin, cout, stride):
        if stride == 2:
            return nn.Conv2d(cin, cout, 4, stride=2, padding=1)
        return nn.Sequential(nn.ZeroPad2d((1, 2, 1, 2)), nn.Conv2d(cin, cout, 4))

    class GlobalLayer(nn.Module):
        """conv -> (mean -> global update) -> norm -> + FC(g) -> leaky ReLU -> dropout."""

        def __init__(self, conv, cout, g_in, norm=True, dropout=0.0):
            super().__init__()
            self.conv = conv
            self.norm = nn.InstanceNorm2d(cout, affine=True) if norm else None
            self.to_features = nn.Linear(g_in, cout, bias=False)
            self.update = nn.Sequential(nn.Linear(g_in + cout, cout), nn.SELU())
            self.dropout = nn.Dropout(dropout) if dropout > 0 else None

        def forward(self, x, g):
            y = self.conv(x)
            g_new = self.update(torch.cat([g, y.mean(dim=(2, 3))], dim=1))
            if self.norm is not None:
                y = self.norm(y)
            y = nn.functional.leaky_relu(y + self.to_features(g)[:, :, None, None], 0.2)
            if self.dropout is not None:
                y = self.dropout(y)
            return y, g_new

    class GlobalUNet(nn.Module):
        def __init__(self):
            super().__init__()
            w, L = params.width, params.levels
            widths = [w * 2 ** min(i, 3) for i in range(L)]
            self.multiple = 2 ** L
            self.g0 = nn.Sequential(nn.Linear(in_channels, in_channels), nn.SELU())
            self.encoder = nn.ModuleList()
            g, cin = in_channels, in_channels
            for i, c in enumerate(widths):
                self.encoder.append(GlobalLayer(conv4(cin, c, 2), c, g, norm=i > 0))
                g, cin = c, c
            self.decoder = nn.ModuleList()
            skips = [in_channels] + widths[:-1]  # features at the resolution each decoder level returns to
            outs = [w] + widths[:-1]
            for i in reversed(range(L)):  # innermost first
                inner = L - 1 - i
                drop = params.dropout if inner < params.dropout_levels else 0.0
                a = GlobalLayer(conv4(cin + skips[i], outs[i], 1), outs[i], g, dropout=drop)
                b = GlobalLayer(conv4(outs[i], outs[i], 1), outs[i], outs[i], dropout=drop)
                self.decoder.append(nn.ModuleList([a, b]))
                g, cin = outs[i], outs[i]
            self.to_global_out = nn.Linear(g, out_channels, bias=False)
            self.out = conv4(cin, out_channels, 1)

        def forward(self, x):
            if x.shape[-2] % self.multiple or x.shape[-1] % self.multiple:
                raise ValueError(f"input size {tuple(x.shape[-2:])} is not a multiple of {self.multiple}: pad it")
            g = self.g0(x.mean(dim=(2, 3)))
            feats = [x]
            y = x
            for layer in self.encoder:
                y, g = layer(y, g)
                feats.append(y)
            for level, (a, b) in zip(reversed(range(len(self.decoder))), self.decoder):
                y = nn.functional.interpolate(y, scale_factor=2, mode="nearest")
                y, g = a(torch.cat([y, feats[level]], dim=1), g)
                y, g = b(y, g)
            y = self.out(y) + self.to_global_out(g)[:, :, None, None]
            return 0.5 * (torch.tanh(y) + 1.0)

    return GlobalUNet()


def build_confidence_net(in_channels: int, params: NetworkParams):
    """(B, in, H, W) -> (B, 2, H, W) confidences in (0, 1) of the specular and the roughness prediction."""
    from torch import nn

    w = params.confidence_width
    return nn.Sequential(nn.Conv2d(in_channels, w, 3, padding=1), nn.LeakyReLU(0.2),
                         nn.Conv2d(w, w, 3, padding=1), nn.LeakyReLU(0.2), nn.Conv2d(w, 2, 3, padding=1),
                         nn.Sigmoid())


def build_networks(params: NetworkParams):
    """``torch.nn.ModuleDict`` {"diffuse": (B, Cd, H, W) -> (B, 3, H, W) diffuse RGB, "specular": (B, Cs, H, W)
    -> (B, 4, H, W) specular RGB and roughness, all in [0, 1] (linear); with ``bilateral`` also "confidence":
    (B, Cs + 7, H, W) -> (B, 2, H, W)}."""
    from torch import nn

    cd, cs = input_channels(params)
    nets = {"diffuse": build_global_unet(cd, 3, params), "specular": build_global_unet(cs, 4, params)}
    if params.bilateral:
        nets["confidence"] = build_confidence_net(cs + 7, params)
    return nn.ModuleDict(nets)


def _solver_params(setting):
    from .bilateral_solver import BilateralParams

    luma, chroma, spatial, lam, iterations = setting
    return BilateralParams(sigma_luma=luma, sigma_chroma=chroma, sigma_spatial=spatial, lam=lam,
                           cg_iterations=int(iterations))


def refine(nets, specular_in, diffuse, specular, roughness, params: NetworkParams):
    """Bilateral-solver refinement (module doc) of ``specular`` (B, 3, H, W) and ``roughness`` (B, 1, H, W), guided
    by ``diffuse`` (B, 3, H, W); ``specular_in`` (B, Cs, H, W) the specular track's inputs. Returns the refined
    (specular, roughness), clamped to [0, 1]."""
    import torch

    from .bilateral_solver import bilateral_solve

    conf = nets["confidence"](torch.cat([specular_in, diffuse, specular, roughness], dim=1))
    sp, rp = _solver_params(params.bilateral_specular), _solver_params(params.bilateral_roughness)
    s_out, r_out = [], []
    for b in range(diffuse.shape[0]):
        guide = diffuse[b].detach()
        s_out.append(bilateral_solve(specular[b], conf[b, :1], guide, sp))
        r_out.append(bilateral_solve(roughness[b], conf[b, 1:], guide, rp))
    return torch.stack(s_out).clamp(0.0, 1.0), torch.stack(r_out).clamp(0.0, 1.0)


TRACKS = ("diffuse", "specular")


def predict_maps(nets, diffuse_in, specular_in, params: NetworkParams, refined: bool | None = None,
                 tracks: tuple[str, ...] = TRACKS):
    """Run the ``tracks`` (default both) on unpadded inputs (B, C, H, W): ``(diffuse (B, 3, H, W), specular
    (B, 3, H, W), roughness (B, 1, H, W))`` in [0, 1], None for the maps of a track not run; inputs are zero
    padded to ``2**levels`` and outputs cropped back. ``refined``: apply :func:`refine` (default: when
    ``params.bilateral``; it needs both tracks)."""
    if not tracks or set(tracks) - set(TRACKS):
        raise ValueError(f"tracks must be a non-empty subset of {TRACKS}, got {tracks}")
    multiple = 2 ** params.levels
    d = s = r = None
    if "diffuse" in tracks:
        d_pad, (h, w) = pad_to_multiple(diffuse_in, multiple)
        d = nets["diffuse"](d_pad)[..., :h, :w].float()
    if "specular" in tracks:
        s_pad, (h, w) = pad_to_multiple(specular_in, multiple)
        sr = nets["specular"](s_pad)[..., :h, :w]
        s, r = sr[:, :3].float(), sr[:, 3:4].float()
    if (params.bilateral if refined is None else refined) and d is not None and s is not None:
        import torch

        with torch.autocast(device_type=d.device.type, enabled=False):  # the solver in float32
            s, r = refine(nets, specular_in.float(), d, s, r, params)
    return d, s, r


def has_fast_bfloat16(device) -> bool:
    """Whether ``device`` computes bfloat16 convolutions natively: a CUDA device that supports bfloat16, or a CPU
    with AMX-BF16 or AVX512-BF16 (Linux ``/proc/cpuinfo`` flags)."""
    import torch

    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def autocast(device, precision: str):
    """The context the networks run in: ``bfloat16`` autocast (convolutions and linear layers in bfloat16,
    normalizations and everything outside the networks in float32) for ``precision`` bfloat16, or auto where
    :func:`has_fast_bfloat16`; else a no-op context (float32). Measured here (2 cores with AMX): a training step
    2.1x faster in bfloat16."""
    import contextlib

    import torch

    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    use = precision == "bfloat16" or (precision == "auto" and has_fast_bfloat16(device))
    if not use:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)


def camera_normals(normals_world: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(H, W, 3) world normals -> camera space (x right, y down, z forward) with the world-to-camera
    rotation ``R`` (3, 3)."""
    return np.einsum("ij,hwj->hwi", np.asarray(R, np.float64), normals_world).astype(np.float32)
