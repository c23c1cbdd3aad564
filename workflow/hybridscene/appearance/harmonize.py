"""Harmonization of one view (method Ch. 3.4, App. A.1): consistent diffuse colour, view-dependent regions kept.

All images are linear RGB float32 (H, W, 3) of one camera; ``colour_range`` (default 1: the range of a decoded
8-bit photograph) is the unit of every colour threshold.

1. :func:`diffuse_harmonize` - per channel ``I_out = (G * T) / (G * I) * I`` with ``T`` the textured mesh
   rendered into the view and ``G`` a Gaussian of ``sigma_fraction`` of the larger image side. The convolutions
   are normalized convolutions over the *used* pixels: on the mesh, observed by the texture, not saturated, not
   in the darkest / brightest ``trim_fraction`` of the view's luminance, not of high back-projected colour
   spread (the vertex standard deviation of the variance mesh above ``variance_threshold`` * range) and, with
   ``bright_ratio``, not brighter than that ratio times the texture after the view's global gain. The ratio
   carries a prior towards the view's global gain ``g0`` (``sum T / sum I`` over the used pixels) with weight
   ``prior_weight``: ``gain = (G*(wT) + b g0 m) / (G*(wI) + b m)``, ``m`` the mean used intensity, so pixels far
   from any used pixel (no mesh, a hole, all black) take ``g0`` and nothing divides by zero. Gains are clamped to
   ``[min_gain, max_gain]`` (the clamped fraction is reported).
2. :func:`view_dependent_mask` - a binary graph cut (PyMaxflow) with labels {diffuse, view-dependent} on the
   4-neighbourhood grid (optionally a grid ``cut_downscale`` times smaller). With ``x = (s + lambda d) / (1 +
   lambda)`` in [0, 1], ``s`` the colour spread and ``d`` the luminance of the harmonized image minus the
   rendered texture (how much brighter the view is than the multi-view diffuse estimate; the issue's "original
   minus harmonized" is about ``(1 - gain) I`` because the smooth gain keeps a highlight, so it cannot tell one),
   each divided by its scale and clipped to [0, 1]: the view-dependent label costs ``exp(1 - x)`` inside the
   confidence region R (on the mesh, ``border_fraction`` of the larger side away from the image border) and is
   forbidden outside it, the diffuse label costs ``exp(x)``. (The issue writes the two exponentials the other
   way round; as written a large spread and a bright view would favour *diffuse*, so they are swapped.) Pairwise:
   ``exp(c)`` for equal labels and ``exp(1 - c)`` for different ones, ``c = |c_p - c_q|^2 / contrast^2``
   clipped to [0, 1]; only the difference ``max(exp(1 - c) - exp(c), 0)`` (times ``pairwise_weight``) matters
   for a binary cut (the constant of equal labels cancels; the clip keeps the energy submodular). The cut is ANDed
   with the pixels step 1 left out for being saturated, of high spread, among the brightest ``trim_fraction`` or
   brighter than the texture (grown by ``grow_px``), and regions
   smaller than ``min_region_px`` are dropped.
3. :func:`poisson_blend` - inside the mask the original's gradients, on its boundary the diffuse-harmonized
   image: one sparse solve (SciPy SuperLU) for all regions together (the system is block-diagonal, one block
   per region), three right-hand sides.

:func:`tone_curve_harmonize` is the baseline (after Huang et al. 2017): per image and channel a parametric tone
curve ``out = a * I^b`` fitted to the rendered texture in log space (least squares, one pass of outlier
rejection), applied to the whole image.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core.colour import luminance
from ..core.params import param

FORBIDDEN = 1e9  # unary cost standing for infinity (PyMaxflow needs finite capacities)


IMAGE_SOURCES = ("raw", "baseline", "ours")


@dataclass
class HarmonizedImagesParams:
    """The ``harmonize`` config section (read by the rules): which images the later stages read as harmonized."""

    images: str = param("ours", "images that material_stats.image_source: harmonized and the rebaked texture "
                        "(mesh/textured_harmonized.*) read: raw = mvs/images, baseline = harmonize_baseline/images, "
                        "ours = harmonize/images", choices=IMAGE_SOURCES)
    passes: int = param(2, "1 = harmonize towards mesh/texture.exr (baked from the raw views); 2 = first scale "
                        "each view by one global gain per channel towards it (harmonize/normalized), rebake the "
                        "texture from those and harmonize towards that (the variance mesh too from them)",
                        minimum=1, maximum=2)


@dataclass
class HarmonizeParams:
    """Parameters of the ``harmonize_view`` stage (diffuse harmonization, view-dependent mask, re-injection)."""

    mode: str = param("local", "local = the Gaussian gain field; global = one gain per channel for the whole view "
                      "(the ratio of the sums of T and I over the used pixels; the first pass of harmonize.passes 2)",
                      choices=("local", "global"))
    sigma_fraction: float = param(0.03, "Gaussian G: sigma as a fraction of the larger image side (0.03: 19 px "
                                  "at 640x480)", exclusive_minimum=0.0)
    trim_fraction: float = param(0.02, "the darkest and the brightest fraction of the view's mesh pixels "
                                 "(luminance) are left out of the convolutions", minimum=0.0, maximum=0.45)
    saturation: float = param(0.99, "pixels at or above this * colour_range in a channel are saturated (left out)",
                              exclusive_minimum=0.0)
    variance_threshold: float = param(0.1, "pixels whose back-projected colour standard deviation (largest "
                                      "channel) exceeds this * colour_range are left out", exclusive_minimum=0.0)
    colour_range: float = param(1.0, "the colour range of the images (linear; 1 for decoded 8-bit photos)",
                                exclusive_minimum=0.0)
    prior_weight: float = param(0.05, "weight of the view's global gain in the local gain ratio (pixels without "
                                "used neighbours take the global gain)", exclusive_minimum=0.0)
    min_gain: float = param(0.25, "gains are clamped to [min_gain, max_gain] (clamped fraction logged)",
                            exclusive_minimum=0.0)
    max_gain: float = param(4.0, "upper gain clamp", exclusive_minimum=0.0)
    vd_mask: bool = param(True, "find view-dependent regions (graph cut) and re-inject their gradients")
    cut_lambda: float = param(2.0, "graph cut: weight lambda of the intensity difference d against the spread s",
                              minimum=0.0)
    spread_scale: float = param(0.2, "graph cut: the spread s (largest channel std) is divided by this * "
                                "colour_range and clipped to [0, 1]", exclusive_minimum=0.0)
    difference_scale: float = param(0.1, "graph cut: d = luminance(original - harmonized) is divided by this * "
                                    "colour_range and clipped to [0, 1]", exclusive_minimum=0.0)
    contrast: float = param(0.1, "graph cut pairwise: colour differences are divided by this * colour_range",
                            exclusive_minimum=0.0)
    pairwise_weight: float = param(1.0, "graph cut: weight of the pairwise term", minimum=0.0)
    border_fraction: float = param(0.02, "confidence region R: at least this fraction of the larger side away "
                                   "from the image border", minimum=0.0, maximum=0.5)
    cut_downscale: int = param(1, "graph cut on a grid this many times smaller (block means), upsampled "
                               "(nearest)", minimum=1)
    bright_ratio: float = param(0.0, "pixels whose luminance after the view's global gain exceeds this x the "
                                "rendered texture's are left out of the convolutions and may be view-dependent (as the "
                                "saturated, high-spread and brightest ones); 0: off", minimum=0.0)
    grow_px: int = param(2, "the saturated / high-spread region the cut is ANDed with is grown by this many pixels",
                         minimum=0)
    min_region_px: int = param(16, "view-dependent regions smaller than this many pixels are dropped", minimum=0)


def _check_rgb(image: np.ndarray, what: str) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"{what}: expected an (H, W, 3) linear RGB image, got shape {image.shape}")
    if not np.all(np.isfinite(image)):
        raise ValueError(f"{what}: contains NaN or Inf (shape {image.shape})")
    return image.astype(np.float32, copy=False)


def _check_map(values: np.ndarray, shape: tuple[int, int], what: str, dtype=None) -> np.ndarray:
    values = np.asarray(values, dtype)
    if values.shape != shape:
        raise ValueError(f"{what}: expected shape {shape}, got {values.shape}")
    if values.dtype.kind == "f" and not np.all(np.isfinite(values)):
        raise ValueError(f"{what}: contains NaN or Inf (shape {values.shape})")
    return values


def gaussian_sigma(shape: tuple[int, int], params: HarmonizeParams) -> float:
    """Sigma (pixels) of G for an (H, W) image."""
    return float(params.sigma_fraction * max(shape))


def used_pixels(image: np.ndarray, target: np.ndarray, valid: np.ndarray, spread: np.ndarray,
                params: HarmonizeParams) -> dict:
    """Which pixels enter the convolutions: (H, W) bool maps ``used``, ``saturated`` (a channel at or above
    ``saturation``), ``high_spread`` (spread above the threshold), ``trimmed`` (darkest / brightest
    ``trim_fraction`` of the ``valid`` pixels' luminance), ``brighter`` (with ``bright_ratio``: luminance after
    the view's global gain above ``bright_ratio`` x that of ``target``, the global gain taken over the other
    used pixels)."""
    rng = params.colour_range
    saturated = np.any(image >= params.saturation * rng, axis=-1)
    high = spread > params.variance_threshold * rng
    lum = luminance(image)
    trimmed = np.zeros(valid.shape, bool)
    if valid.any() and params.trim_fraction > 0:
        lo, hi = np.quantile(lum[valid], [params.trim_fraction, 1.0 - params.trim_fraction])
        trimmed = (lum < lo) | (lum > hi)
    used = valid & ~saturated & ~high & ~trimmed
    brighter = np.zeros(valid.shape, bool)
    if params.bright_ratio > 0 and used.any():
        g0 = global_gain(image, target, used, params)
        brighter = valid & (luminance(image * g0.astype(np.float32)) > params.bright_ratio * luminance(target))
        used &= ~brighter
    return {"used": used, "saturated": saturated, "high_spread": high, "trimmed": trimmed, "brighter": brighter}


def global_gain(image: np.ndarray, target: np.ndarray, used: np.ndarray, params: HarmonizeParams) -> np.ndarray:
    """(3,) per-channel ``sum T / sum I`` over the ``used`` pixels, clamped to [min_gain, max_gain]; 1 where a
    channel's image sum is 0."""
    w = used.astype(np.float32)[..., None]
    sum_i = (image * w).reshape(-1, 3).sum(0).astype(np.float64)
    sum_t = (target * w).reshape(-1, 3).sum(0).astype(np.float64)
    g0 = np.where(sum_i > 1e-12, sum_t / np.maximum(sum_i, 1e-12), 1.0)
    return np.clip(g0, params.min_gain, params.max_gain)


def gain_field(image: np.ndarray, target: np.ndarray, used: np.ndarray, sigma: float, params: HarmonizeParams
               ) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) per-channel gain ``(G*(wT) + b g0 m) / (G*(wI) + b m)`` (clamped) and (3,) global gain ``g0``;
    ``w`` = ``used``. Without used pixels the gain is 1."""
    from scipy import ndimage

    w = used.astype(np.float32)
    n = float(w.sum())
    if n == 0:
        return np.ones_like(image), np.ones(3)
    sum_i = (image * w[..., None]).reshape(-1, 3).sum(0).astype(np.float64)
    g0 = global_gain(image, target, used, params)
    gain = np.empty_like(image)
    for c in range(3):
        m = max(sum_i[c] / n, 1e-6)
        num = ndimage.gaussian_filter(target[..., c] * w, sigma, mode="nearest", truncate=3.0)
        den = ndimage.gaussian_filter(image[..., c] * w, sigma, mode="nearest", truncate=3.0)
        b = params.prior_weight * m
        gain[..., c] = (num + b * g0[c]) / (den + b)
    return gain, g0


def diffuse_harmonize(image: np.ndarray, target: np.ndarray, valid: np.ndarray, spread: np.ndarray,
                      params: HarmonizeParams) -> tuple[np.ndarray, dict]:
    """Step 1. ``image`` (H, W, 3) linear RGB; ``target`` (H, W, 3) the textured mesh rendered into the view;
    ``valid`` (H, W) bool pixels where ``target`` is defined (on the mesh, observed texels); ``spread`` (H, W)
    back-projected colour std (largest channel, linear; 0 where unknown).

    Returns ((H, W, 3) float32 harmonized image, finite everywhere; info dict: ``gain`` (H, W, 3) clamped gain,
    ``global_gain`` (3,), ``clamped_fraction``, the masks of :func:`used_pixels`, ``sigma_px``)."""
    image = _check_rgb(image, "image")
    target = _check_rgb(target, "rendered texture")
    shape = image.shape[:2]
    if target.shape != image.shape:
        raise ValueError(f"rendered texture has shape {target.shape}, image {image.shape}")
    valid = _check_map(valid, shape, "valid", bool)
    spread = _check_map(spread, shape, "spread", np.float32)
    masks = used_pixels(image, target, valid, spread, params)
    sigma = gaussian_sigma(shape, params)
    gain, g0 = gain_field(image, target, masks["used"], sigma, params)
    if params.mode == "global":
        gain = np.broadcast_to(g0.astype(np.float32), image.shape).copy()
    lo, hi = params.min_gain, max(params.max_gain, params.min_gain)
    clamped = (gain < lo) | (gain > hi)
    gain = np.clip(gain, lo, hi).astype(np.float32)
    out = (gain * image).astype(np.float32)
    return out, {"gain": gain, "global_gain": g0, "clamped_fraction": float(np.any(clamped, -1).mean()),
                 "sigma_px": sigma, **masks}


def _block_mean(values: np.ndarray, k: int) -> np.ndarray:
    """(H, W, ...) -> (ceil(H/k), ceil(W/k), ...) means of k x k blocks (edge blocks padded by replication)."""
    if k == 1:
        return values
    h, w = values.shape[:2]
    ph, pw = (-h) % k, (-w) % k
    pad = [(0, ph), (0, pw)] + [(0, 0)] * (values.ndim - 2)
    v = np.pad(values.astype(np.float32), pad, mode="edge")
    hh, ww = v.shape[0] // k, v.shape[1] // k
    return v.reshape((hh, k, ww, k) + v.shape[2:]).mean(axis=(1, 3))


def graph_cut(x: np.ndarray, allowed: np.ndarray, colour: np.ndarray, params: HarmonizeParams) -> np.ndarray:
    """Binary cut on an (h, w) grid: ``x`` in [0, 1] evidence of view-dependence, ``allowed`` (h, w) bool (the
    confidence region), ``colour`` (h, w, 3) divided by the contrast. Returns (h, w) bool view-dependent."""
    import maxflow

    h, w = x.shape
    cost_vd = np.where(allowed, np.exp(1.0 - x), FORBIDDEN)
    cost_diffuse = np.exp(x)
    g = maxflow.Graph[float]()
    ids = g.add_grid_nodes((h, w))
    if params.pairwise_weight > 0:
        for axis, structure in ((1, np.array([[0, 0, 0], [0, 0, 1], [0, 0, 0]])),
                                (0, np.array([[0, 0, 0], [0, 0, 0], [0, 1, 0]]))):
            diff = np.diff(colour, axis=axis)
            c = np.clip((diff * diff).sum(-1), 0.0, 1.0)
            wgt = params.pairwise_weight * np.maximum(np.exp(1.0 - c) - np.exp(c), 0.0)
            full = np.zeros((h, w))
            if axis == 1:
                full[:, :-1] = wgt
            else:
                full[:-1, :] = wgt
            g.add_grid_edges(ids, weights=full, structure=structure, symmetric=True)
    # A node on the sink side pays its source capacity: source = cost of view-dependent, sink = cost of diffuse.
    g.add_grid_tedges(ids, cost_vd, cost_diffuse)
    g.maxflow()
    return np.asarray(g.get_grid_segments(ids), bool) & allowed


def view_dependent_mask(image: np.ndarray, harmonized: np.ndarray, target: np.ndarray, spread: np.ndarray,
                        valid: np.ndarray, candidates: np.ndarray, params: HarmonizeParams) -> np.ndarray:
    """Step 2. (H, W) bool view-dependent pixels of ``image`` (H, W, 3): ``harmonized`` its diffuse-harmonized
    version, ``target`` the rendered texture (the multi-view diffuse estimate), ``spread`` (H, W) colour std,
    ``valid`` (H, W) bool on the mesh, ``candidates`` (H, W) bool the pixels step 1 left out for being saturated,
    of high spread, among the brightest or brighter than the texture (the result is a subset of them, grown by
    ``grow_px``)."""
    from scipy import ndimage

    image = _check_rgb(image, "image")
    harmonized = _check_rgb(harmonized, "harmonized image")
    target = _check_rgb(target, "rendered texture")
    shape = image.shape[:2]
    spread = _check_map(spread, shape, "spread", np.float32)
    valid = _check_map(valid, shape, "valid", bool)
    candidates = _check_map(candidates, shape, "candidates", bool)
    rng = params.colour_range
    s = np.clip(spread / (params.spread_scale * rng), 0.0, 1.0)
    d = np.clip(luminance(harmonized - target) / (params.difference_scale * rng), 0.0, 1.0)
    x = (s + params.cut_lambda * d) / (1.0 + params.cut_lambda)
    margin = int(round(params.border_fraction * max(shape)))
    region = valid.copy()
    if margin > 0:
        region[:margin], region[-margin:], region[:, :margin], region[:, -margin:] = False, False, False, False
    if params.grow_px > 0:
        candidates = ndimage.binary_dilation(candidates, iterations=params.grow_px)
    allowed = region & candidates
    if not allowed.any():
        return np.zeros(shape, bool)
    k = params.cut_downscale
    colour = image / (params.contrast * rng)
    cut = graph_cut(_block_mean(x, k), _block_mean(allowed.astype(np.float32), k) > 0.5, _block_mean(colour, k),
                    params)
    if k > 1:
        cut = np.repeat(np.repeat(cut, k, axis=0), k, axis=1)[:shape[0], :shape[1]]
    mask = cut & allowed
    if params.min_region_px > 0 and mask.any():
        labels, n = ndimage.label(mask)
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        keep = sizes >= params.min_region_px
        keep[0] = False
        mask = keep[labels]
    return mask


def poisson_blend(source: np.ndarray, boundary: np.ndarray, mask: np.ndarray, anchor: float = 1e-6) -> np.ndarray:
    """Step 3. (H, W, C) image equal to ``boundary`` outside ``mask`` (H, W bool) and, inside, the solution of
    the Poisson equation with the gradients of ``source`` and the values of ``boundary`` on the mask's border
    (4-neighbourhood; zero-flux at the image border). ``anchor`` ties every unknown weakly to ``boundary`` so a
    mask covering the whole image stays solvable. One sparse LU factorization, C right-hand sides."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    source = np.asarray(source, np.float64)
    boundary = np.asarray(boundary, np.float64)
    if source.shape != boundary.shape or source.ndim != 3 or mask.shape != source.shape[:2]:
        raise ValueError(f"poisson_blend: source {source.shape}, boundary {boundary.shape}, mask {mask.shape}")
    out = boundary.copy()
    mask = np.asarray(mask, bool)
    n = int(mask.sum())
    if n == 0:
        return out.astype(np.float32)
    h, w = mask.shape
    index = np.full((h, w), -1, np.int64)
    index[mask] = np.arange(n)
    ys, xs = np.nonzero(mask)
    diag = np.full(n, anchor)
    rhs = anchor * boundary[ys, xs]
    rows, cols = [], []
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        qy, qx = ys + dy, xs + dx
        inside = (qy >= 0) & (qy < h) & (qx >= 0) & (qx < w)
        p = np.nonzero(inside)[0]
        qy, qx = qy[p], qx[p]
        diag[p] += 1.0
        rhs[p] += source[ys[p], xs[p]] - source[qy, qx]
        q = index[qy, qx]
        unknown = q >= 0
        rows.append(p[unknown])
        cols.append(q[unknown])
        known = ~unknown
        rhs[p[known]] += boundary[qy[known], qx[known]]
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    a = sp.csc_matrix((np.concatenate([diag, -np.ones(len(rows))]),
                       (np.concatenate([np.arange(n), rows]), np.concatenate([np.arange(n), cols]))), shape=(n, n))
    solution = splu(a).solve(rhs)
    out[ys, xs] = solution
    return out.astype(np.float32)


def harmonize_image(image: np.ndarray, target: np.ndarray, valid: np.ndarray, spread: np.ndarray,
                    params: HarmonizeParams) -> tuple[np.ndarray, np.ndarray, dict]:
    """Steps 1-3 for one view (arguments as :func:`diffuse_harmonize`). Returns ((H, W, 3) float32 harmonized
    image, (H, W) bool view-dependent mask, info: ``global_gain``, ``clamped_fraction``, ``used_fraction``,
    ``vd_fraction``, ``sigma_px``, ``seconds`` per step (wall), ``cpu_seconds`` (process CPU time, all steps))."""
    t0, c0 = time.perf_counter(), time.process_time()
    diffuse, info = diffuse_harmonize(image, target, valid, spread, params)
    t1 = time.perf_counter()
    mask = np.zeros(diffuse.shape[:2], bool)
    if params.vd_mask:
        bright = info["trimmed"] & (luminance(image) > np.median(luminance(image)[valid]) if valid.any() else False)
        candidates = info["saturated"] | info["high_spread"] | bright | info["brighter"]
        mask = view_dependent_mask(image, diffuse, target, spread, valid, candidates, params)
    t2 = time.perf_counter()
    out = poisson_blend(image, diffuse, mask) if mask.any() else diffuse
    t3 = time.perf_counter()
    out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
    summary = {"global_gain": [float(g) for g in info["global_gain"]], "clamped_fraction": info["clamped_fraction"],
               "used_fraction": float(info["used"].mean()), "vd_fraction": float(mask.mean()),
               "sigma_px": info["sigma_px"],
               "seconds": {"diffuse": t1 - t0, "mask": t2 - t1, "poisson": t3 - t2},
               "cpu_seconds": time.process_time() - c0}
    return out, mask, summary


@dataclass
class BaselineParams:
    """Parameters of the ``harmonize_baseline`` stage: a per-image, per-channel tone curve (after Huang et al.
    2017) fitted to the rendered texture."""

    saturation: float = param(0.99, "pixels at or above this in a channel are left out of the fit",
                              exclusive_minimum=0.0)
    trim_fraction: float = param(0.02, "the darkest and brightest fraction of the mesh pixels are left out of the "
                                 "fit", minimum=0.0, maximum=0.45)
    min_value: float = param(0.005, "pixels below this (image or texture) are left out of the log-space fit",
                             exclusive_minimum=0.0)
    min_exponent: float = param(0.5, "the curve's exponent b is clamped to [min_exponent, max_exponent]",
                                exclusive_minimum=0.0)
    max_exponent: float = param(2.0, "upper exponent clamp", exclusive_minimum=0.0)
    outlier_mad: float = param(3.0, "after a first fit, residuals beyond this many median absolute deviations are "
                               "dropped and the curve refitted", exclusive_minimum=0.0)


def tone_curve_harmonize(image: np.ndarray, target: np.ndarray, valid: np.ndarray, params: BaselineParams
                         ) -> tuple[np.ndarray, dict]:
    """Baseline: per channel ``out = a * I^b``, (a, b) by least squares of ``log T = log a + b log I`` over the
    ``valid`` pixels (H, W bool) that are neither saturated, trimmed nor darker than ``min_value``. Returns
    ((H, W, 3) float32, {"a": 3 floats, "b": 3 floats, "pixels": fitted pixel count}); identity (a = b = 1) for a
    channel with fewer than 16 usable pixels."""
    image = _check_rgb(image, "image")
    target = _check_rgb(target, "rendered texture")
    if target.shape != image.shape:
        raise ValueError(f"rendered texture has shape {target.shape}, image {image.shape}")
    valid = _check_map(valid, image.shape[:2], "valid", bool)
    use = valid & np.all(image < params.saturation, -1) & np.all(target < params.saturation, -1)
    if use.any() and params.trim_fraction > 0:
        lum = luminance(image)
        lo, hi = np.quantile(lum[use], [params.trim_fraction, 1.0 - params.trim_fraction])
        use &= (lum >= lo) & (lum <= hi)
    out = image.copy()
    a_all, b_all, counts = [], [], []
    for c in range(3):
        ok = use & (image[..., c] > params.min_value) & (target[..., c] > params.min_value)
        x, y = np.log(image[..., c][ok].astype(np.float64)), np.log(target[..., c][ok].astype(np.float64))
        a, b = 1.0, 1.0
        if len(x) >= 16:
            keep = np.ones(len(x), bool)
            for _ in range(2):
                xs, ys = x[keep], y[keep]
                b = float(np.polyfit(xs, ys, 1)[0]) if np.ptp(xs) > 1e-6 else 1.0
                b = float(np.clip(b, params.min_exponent, params.max_exponent))
                loga = float(np.mean(ys - b * xs))
                r = y - (loga + b * x)
                mad = float(np.median(np.abs(r[keep] - np.median(r[keep])))) + 1e-9
                new_keep = np.abs(r - np.median(r[keep])) <= params.outlier_mad * 1.4826 * mad
                if new_keep.sum() < 16:
                    break
                keep = new_keep
            a = float(np.exp(loga))
        out[..., c] = a * np.power(np.maximum(image[..., c], 0.0), b)
        a_all.append(a)
        b_all.append(b)
        counts.append(int(ok.sum()))
    out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
    return out, {"a": a_all, "b": b_all, "pixels": counts}


def vertex_spread(colours: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Colour statistics of samples per point (vertex): ``colours`` (N, K, 3) linear RGB, ``weights`` (N, K)
    (0 = empty slot; e.g. :class:`hybridscene.geometry.texturing.SampleBuffer`). Returns (mean (N, 3), unweighted
    per-channel standard deviation (N, 3), sample count (N,) int32); mean and std 0 without samples."""
    kept = np.asarray(weights) > 0
    count = kept.sum(axis=1)
    c = np.where(kept[..., None], np.asarray(colours, np.float64), 0.0)
    n = np.maximum(count, 1)[:, None]
    mean = c.sum(axis=1) / n
    var = np.maximum((c * c).sum(axis=1) / n - mean * mean, 0.0)
    return mean.astype(np.float32), np.sqrt(var).astype(np.float32), count.astype(np.int32)


def interpolate_vertex_values(values: np.ndarray, faces: np.ndarray, triangle: np.ndarray, barycentric: np.ndarray
                              ) -> np.ndarray:
    """Per-pixel barycentric interpolation of per-vertex ``values`` (V, C) over a G-buffer: ``triangle`` (H, W)
    int (-1 none), ``barycentric`` (H, W, 2) (weights of vertices 1 and 2). Returns (H, W, C) float32, 0 off the
    mesh."""
    values = np.asarray(values, np.float32)
    out = np.zeros(triangle.shape + values.shape[1:], np.float32)
    hit = triangle >= 0
    f = np.asarray(faces)[triangle[hit]]
    b1, b2 = barycentric[hit][:, 0:1], barycentric[hit][:, 1:2]
    out[hit] = (1 - b1 - b2) * values[f[:, 0]] + b1 * values[f[:, 1]] + b2 * values[f[:, 2]]
    return out
