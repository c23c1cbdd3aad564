"""The training loss of the material networks (method Ch. 4.4.3): rendering loss, per-map L1, structural term.

Rendering loss (after Deschaintre et al. 2018): the predicted and the true maps of a crop are rendered the same
way and compared as ``L1(log(0.1 + I_pred), log(0.1 + I_true))``. The crop is laid on a flat square of side 2
(``z = 0``, normal ``+z``, pixel centres spread over ``[-1, 1]^2``); per crop and rendering a viewer is drawn at
distance ``distance`` in a direction of the cap of :func:`~.sg_lighting.point_light_directions`, and

* ``point_renders`` point lights: at the shifted mirror direction of the viewer (so the highlight falls in or
  near the crop), at the same distance; intensity ``pi * distance^2`` (irradiance about ``pi`` at the centre, so
  a white diffuse surface facing the light is about 1);
* ``sg_renders`` spherical-Gaussian environments of ``sg_lobes`` lobes each: axes uniform over the upper
  hemisphere, sharpness log-uniform in ``sg_sharpness``, colours ``1 + U(-0.3, 0.3)`` per channel; amplitudes
  scaled so that the sum of their integrals is ``pi`` (a white diffuse surface about 1 again).

Per-pixel viewer and light directions follow from the positions, so both the highlight shape and the
roughness matter. Per-map L1 (``map_weight``) on diffuse, specular and roughness, and a structural term
(``ssim_weight`` times ``1 - MS-SSIM`` per map, 3 scales, Gaussian window 11 sigma 1.5, no learned weights:
LPIPS/E-LPIPS need downloaded weights, which this project cannot fetch). Every term is over the pixels with
surface (``valid``); for MS-SSIM the prediction takes the true value elsewhere, so those pixels add nothing.
Maps are (B, C, H, W): diffuse, specular (B, 3, H, W) linear RGB in [0, 1], roughness (B, 1, H, W) in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.params import param
from .sg_lighting import point_light_directions, shade_point, shade_sg

MAPS = ("diffuse", "specular", "roughness")


@dataclass
class LossParams:
    """Weights and lights of the training loss (config ``train_materials.loss``)."""

    point_renders: int = param(3, "point-light renderings per crop (the method: 3)", minimum=0)
    sg_renders: int = param(3, "spherical-Gaussian environment renderings per crop (the method: 3)", minimum=0)
    sg_lobes: int = param(5, "lobes per SG environment (the method: 5)", minimum=1)
    sg_sharpness: tuple[float, float] = param((2.0, 200.0), "SG sharpness range (log-uniform); 2 is a broad "
                                              "sky, 200 a small lamp (about 6 degrees)", items={"minimum": 0.1})
    distance: float = param(2.5, "viewer and point-light distance from the crop's centre, in half crop sides",
                            minimum=0.5)
    log_offset: float = param(0.1, "renderings compared as log(offset + I) (the method: 0.1)", minimum=1e-4)
    render_weight: float = param(1.0, "weight of the rendering loss", minimum=0.0)
    map_weight: float = param(0.1, "weight of the per-map L1 (the method: 0.1)", minimum=0.0)
    ssim_weight: float = param(0.1, "weight of 1 - MS-SSIM per map", minimum=0.0)
    a_min: float = param(0.001, "Beckmann a_min (as ground_truth.a_min)", minimum=1e-6)


def _plane(h: int, w: int, device, dtype):
    """(H, W, 3) positions of the pixel centres on the square [-1, 1]^2 at z = 0 (aspect kept: the longer side
    spans [-1, 1])."""
    import torch

    s = max(h, w)
    ys = (torch.arange(h, device=device, dtype=dtype) + 0.5 - h / 2) * (2.0 / s)
    xs = (torch.arange(w, device=device, dtype=dtype) + 0.5 - w / 2) * (2.0 / s)
    yy, xx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([xx, yy, torch.zeros_like(xx)], dim=-1)


def _unit(v):
    import torch

    return v / torch.linalg.vector_norm(v, dim=-1, keepdim=True).clamp_min(1e-12)


@dataclass
class Lights:
    """The lights of one loss evaluation, drawn once and used for the predicted and the true maps.

    ``viewers`` (R, B, 1, 1, 3) positions; ``point`` (P, B, 1, 1, 3) positions of the point lights (the first P of
    the R viewers go with them); ``sg_axis`` (S, B, 1, 1, K, 3), ``sg_sharpness`` (S, B, 1, 1, K),
    ``sg_amplitude`` (S, B, 1, 1, K, 3) linear RGB radiance; R = P + S."""

    viewers: object
    point: object
    sg_axis: object
    sg_sharpness: object
    sg_amplitude: object


def draw_lights(batch: int, params: LossParams, generator, device, dtype=None) -> Lights:
    """Random lights for ``batch`` crops (:class:`Lights`), from the seeded ``generator``."""
    import torch

    dtype = dtype or torch.float32
    P, S, K = params.point_renders, params.sg_renders, params.sg_lobes
    up = torch.zeros(P + S, batch, 1, 1, 3, device=device, dtype=dtype)
    up[..., 2] = 1.0
    wi, wo = point_light_directions(up, generator)
    viewers = wo * params.distance
    point = wi[:P] * params.distance
    kw = dict(generator=generator, device=device, dtype=dtype)
    u = torch.rand(S, batch, 1, 1, K, 2, **kw)
    cos_t, phi = u[..., 0], 2.0 * math.pi * u[..., 1]  # uniform over the upper hemisphere
    sin_t = torch.sqrt(1.0 - cos_t * cos_t)
    axis = torch.stack([sin_t * torch.cos(phi), sin_t * torch.sin(phi), cos_t], dim=-1)
    lo, hi = (math.log(x) for x in params.sg_sharpness)
    sharp = torch.exp(lo + (hi - lo) * torch.rand(S, batch, 1, 1, K, **kw))
    colour = 1.0 + 0.6 * (torch.rand(S, batch, 1, 1, K, 3, **kw) - 0.5)
    integral = -2.0 * math.pi * torch.expm1(-2.0 * sharp) / sharp  # of an SG of amplitude 1 over the sphere
    weight = torch.rand(S, batch, 1, 1, K, **kw) + 0.1
    weight = weight / weight.sum(-1, keepdim=True)
    amplitude = colour * (math.pi * weight / integral)[..., None]
    return Lights(viewers, point, axis, sharp, amplitude)


def render_maps(diffuse, specular, roughness, lights: Lights, params: LossParams):
    """Renderings (R, B, H, W, 3) linear RGB of maps (B, C, H, W) on the flat square under ``lights``."""
    import torch

    b, _, h, w = diffuse.shape
    d, s = diffuse.permute(0, 2, 3, 1), specular.permute(0, 2, 3, 1)
    r = roughness[:, 0]
    pos = _plane(h, w, diffuse.device, diffuse.dtype)
    n = torch.zeros_like(pos)
    n[..., 2] = 1.0
    out = []
    for k in range(params.point_renders):
        wo = _unit(lights.viewers[k] - pos)
        to_light = lights.point[k] - pos
        dist2 = (to_light * to_light).sum(-1, keepdim=True)
        irradiance = math.pi * params.distance ** 2 / dist2
        out.append(shade_point(_unit(to_light), wo, n, d, s, r, params.a_min, irradiance))
    for k in range(params.sg_renders):
        wo = _unit(lights.viewers[params.point_renders + k] - pos)
        out.append(shade_sg(n, wo, d, s, r, params.a_min, lights.sg_axis[k], lights.sg_sharpness[k],
                            lights.sg_amplitude[k]))
    return torch.stack(out) if out else torch.zeros((0, b, h, w, 3), device=diffuse.device)


def _gaussian_window(size: int, sigma: float, device, dtype):
    import torch

    x = torch.arange(size, device=device, dtype=dtype) - (size - 1) / 2
    g = torch.exp(-x * x / (2 * sigma * sigma))
    return g / g.sum()


def ms_ssim(x, y, scales: int = 3, window: int = 11, sigma: float = 1.5):
    """Multi-scale SSIM (Wang et al. 2003) of (B, C, H, W) images in [0, 1] (data range 1), per image (B,);
    the scale weights of the paper's first ``scales`` entries, renormalized; the window shrinks to the image at
    coarse scales. Contrast-structure terms are clamped at 0 before the product (no NaN for negative values)."""
    import torch
    import torch.nn.functional as F

    weights = torch.tensor([0.0448, 0.2856, 0.3001, 0.2363, 0.1333][:scales], device=x.device, dtype=x.dtype)
    weights = weights / weights.sum()
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    vals = []
    for i in range(scales):
        size = min(window, x.shape[-2], x.shape[-1])
        g = _gaussian_window(size, sigma, x.device, x.dtype)
        c = x.shape[1]
        kx, ky = g.view(1, 1, 1, -1).repeat(c, 1, 1, 1), g.view(1, 1, -1, 1).repeat(c, 1, 1, 1)

        def blur(t):
            return F.conv2d(F.conv2d(t, kx, groups=c), ky, groups=c)

        mx, my = blur(x), blur(y)
        sxx, syy, sxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
        cs = ((2 * sxy + c2) / (sxx + syy + c2)).clamp_min(0.0).mean(dim=(1, 2, 3))
        if i == scales - 1:
            lum = ((2 * mx * my + c1) / (mx * mx + my * my + c1)).clamp_min(0.0).mean(dim=(1, 2, 3))
            vals.append(cs * lum)
        else:
            vals.append(cs)
            x, y = F.avg_pool2d(x, 2), F.avg_pool2d(y, 2)
    stack = torch.stack(vals, dim=-1).clamp_min(1e-6)
    return torch.exp((torch.log(stack) * weights).sum(-1))


def material_loss(pred: dict, true: dict, valid, lights: Lights, params: LossParams,
                  maps: tuple[str, ...] = MAPS, render=None) -> tuple[object, dict]:
    """The loss (scalar tensor) and its terms {name: float}. ``pred``, ``true``: {"diffuse", "specular",
    "roughness"} maps (module doc); ``valid`` (B, 1, H, W) float in {0, 1}; ``maps``: those with map terms. The
    maps of ``pred`` not in ``maps`` may be the true ones (the staged training fixes the maps of the other track to
    the truth: they enter the renderings only). ``render``: :func:`render_maps` or a compiled version of it."""
    import torch

    render = render or render_maps
    m = valid
    n_valid = m.sum().clamp_min(1.0)
    terms = {}
    total = torch.zeros((), device=valid.device)
    if params.render_weight > 0 and params.point_renders + params.sg_renders > 0:
        ip = render(pred["diffuse"], pred["specular"], pred["roughness"], lights, params)
        with torch.no_grad():
            it = render(true["diffuse"], true["specular"], true["roughness"], lights, params)
        diff = (torch.log(params.log_offset + ip) - torch.log(params.log_offset + it)).abs()  # (R, B, H, W, 3)
        render = (diff * m.permute(0, 2, 3, 1)).sum() / (n_valid * 3 * diff.shape[0])
        terms["render"] = float(render.detach())
        total = total + params.render_weight * render
    for name in maps:
        p, t = pred[name], true[name]
        l1 = ((p - t).abs() * m).sum() / (n_valid * p.shape[1])
        terms[f"l1_{name}"] = float(l1.detach())
        total = total + params.map_weight * l1
        if params.ssim_weight > 0:
            s = 1.0 - ms_ssim(p * m + t * (1 - m), t).mean()
            terms[f"ssim_{name}"] = float(s.detach())
            total = total + params.ssim_weight * s
    terms["total"] = float(total.detach())
    return total, terms
