"""Image metrics and renders for evaluation: PSNR, the exposure / white-balance gain, textured-mesh renders.

Images are linear RGB float32 (H, W, 3); metrics clip them to [0, 1] (peak 1) over a (H, W) bool mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.params import param


@dataclass
class EvaluateTextureParams:
    """Parameters of the held-out evaluation of a textured mesh (config section ``evaluate_texture``)."""

    diff_gain: float = param(4.0, "preview: the third panel shows |rendered (gain-compensated) - captured| * this",
                             exclusive_minimum=0)


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR (dB, peak 1) between images clipped to [0, 1], over the (H, W) ``mask`` (None: all pixels);
    100 if identical, 0 for an empty mask."""
    if mask is None:
        mask = np.ones(np.shape(a)[:2], bool)
    if not mask.any():
        return 0.0
    d = np.clip(a[mask], 0, 1).astype(np.float64) - np.clip(b[mask], 0, 1).astype(np.float64)
    mse = float(np.mean(d * d))
    return 100.0 if mse < 1e-10 else float(-10.0 * np.log10(mse))


def rgb_gain(rendered: np.ndarray, target: np.ndarray, mask: np.ndarray, saturation: float = 0.99) -> np.ndarray:
    """(3,) least-squares per-channel gain g minimizing |g * rendered - target|^2 over ``mask``.

    Fitted on the pixels where both images are below ``saturation`` in every channel: clipped highlights, light
    sources and light baked into the texture would bias it. 1 where undefined.
    """
    fit = RGBGainFit(saturation)
    fit.add(rendered, target, mask)
    return fit.gain()


class RGBGainFit:
    """:func:`rgb_gain` over several images added one at a time (its sums, not the images, are kept)."""

    def __init__(self, saturation: float = 0.99):
        self.saturation = saturation
        self.xy, self.xx = np.zeros(3), np.zeros(3)

    def add(self, rendered: np.ndarray, target: np.ndarray, mask: np.ndarray) -> None:
        """``rendered``, ``target`` (H, W, 3) linear RGB, ``mask`` (H, W) bool."""
        use = mask & np.all(target < self.saturation, axis=-1) & np.all(rendered < self.saturation, axis=-1)
        x = rendered[use].astype(np.float64)
        self.xy += (x * target[use]).sum(axis=0)
        self.xx += (x * x).sum(axis=0)

    def gain(self) -> np.ndarray:
        """(3,) gain; 1 for a channel with no usable pixels."""
        return np.where(self.xx > 1e-12, self.xy / np.maximum(self.xx, 1e-12), 1.0)


def render_textured(scene, camera: Camera, texture: np.ndarray, gbuffer: dict | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Emission-free render of a textured mesh: G-buffer uv lookup (:func:`sample_atlas`) of ``texture``
    (H_t, W_t, C) (e.g. linear RGB, optionally more channels). ``scene`` holds the mesh with uv
    (:func:`hybridscene.render.scene.mesh_scene` with ``uv=True``); ``gbuffer``: its :func:`render_gbuffer` for
    ``camera`` when already cast (``scene`` is then unused). Returns ((H, W, C) float32, 0 off the mesh; (H, W)
    bool mesh coverage)."""
    from ..render.gbuffer import render_gbuffer
    from ..render.scene import sample_atlas

    g = render_gbuffer(scene, camera) if gbuffer is None else gbuffer
    mask = g["valid"]
    out = np.zeros((camera.height, camera.width, texture.shape[-1]), np.float32)
    out[mask] = sample_atlas(texture, g["uv"][mask])
    return out, mask


def heldout_view_scores(rendered: np.ndarray, image: np.ndarray, mask: np.ndarray,
                        observed: np.ndarray | None = None) -> tuple[dict, np.ndarray]:
    """Scores of one held-out view: ``rendered`` and ``image`` (H, W, 3) linear RGB, ``mask`` (H, W) bool
    (pixels the mesh covers), ``observed`` (H, W) rendered ``seen`` channel of the texture or None.

    Returns ({"psnr" raw, "psnr_gain" after :func:`rgb_gain`, "gain" (3 floats), "coverage" fraction of the
    image covered, "observed" (with ``observed``) fraction of the covered pixels whose texels a view saw},
    the gain-compensated render (H, W, 3))."""
    gain = rgb_gain(rendered, image, mask)
    comp = rendered * gain.astype(np.float32)
    scores = {"psnr": psnr(rendered, image, mask), "psnr_gain": psnr(comp, image, mask),
              "gain": gain.tolist(), "coverage": float(mask.mean())}
    if observed is not None:
        scores["observed"] = float(np.mean(observed[mask] >= 0.5)) if mask.any() else 0.0
    return scores, comp


def mean_scores(per_view: dict[str, dict], keys=("psnr", "psnr_gain", "coverage", "observed")) -> dict:
    """Mean over views of each of ``keys`` that every view has ({} for no views)."""
    if not per_view:
        return {}
    return {k: float(np.mean([v[k] for v in per_view.values()])) for k in keys
            if all(k in v for v in per_view.values())}


def ssim_map(a: np.ndarray, b: np.ndarray, sigma: float = 1.5) -> np.ndarray:
    """(H, W) SSIM (Wang et al. 2004: Gaussian window of ``sigma`` pixels, K1 0.01, K2 0.03, peak 1) of two
    (H, W, C) images clipped to [0, 1], the mean over their channels."""
    from scipy.ndimage import gaussian_filter

    if np.shape(a) != np.shape(b) or np.ndim(a) != 3:
        raise ValueError(f"ssim: expected two (H, W, C) images of one shape, got {np.shape(a)} and {np.shape(b)}")
    x = np.clip(a, 0, 1).astype(np.float64)
    y = np.clip(b, 0, 1).astype(np.float64)
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    out = np.zeros(x.shape[:2])
    for c in range(x.shape[2]):
        def blur(v):
            return gaussian_filter(v, sigma, mode="reflect", truncate=3.5)
        mx, my = blur(x[..., c]), blur(y[..., c])
        vx, vy = blur(x[..., c] ** 2) - mx ** 2, blur(y[..., c] ** 2) - my ** 2
        cxy = blur(x[..., c] * y[..., c]) - mx * my
        out += (2 * mx * my + c1) * (2 * cxy + c2) / ((mx ** 2 + my ** 2 + c1) * (vx + vy + c2))
    return out / x.shape[2]


def dssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Structural dissimilarity (1 - SSIM) / 2 of :func:`ssim_map`, the mean over the (H, W) ``mask`` (None:
    all pixels); 0 for identical images and for an empty mask."""
    s = ssim_map(a, b)
    m = np.ones(s.shape, bool) if mask is None else np.asarray(mask, bool)
    return float(np.mean((1.0 - s[m]) / 2.0)) if m.any() else 0.0
