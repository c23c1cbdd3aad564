"""Blending weights of the IBR renderers (method Ch. 3.6), on torch tensors (CPU or GPU).

* ULR (Buehler et al. 2001): per pixel and input view the penalty ``acos(cos angle) + w_res * max(1e-4,
  (d_i - d_n) / d_i)`` (angle between the rays of the input view and of the novel view through the surface point,
  d_i / d_n their lengths); the ``k`` best views are blended with ``1 - penalty / threshold``.
* Clustered depth filtering of PVM layers: 2-means on the layers' depths per pixel, a ULR-weighted colour per
  cluster, spatial support ``W_ik = sum_j G_sigma(i - j) sum_k' exp(-alpha max(0, d_ik - d_jk')) #N_jk'`` (depths in
  metres) and the colour ``sum_k W_ik^gamma c_ik / sum_k W_ik^gamma``. The method writes the exponent
  ``-alpha (d_jk' - d_ik)``: taken literally it grows without bound for neighbour clusters in front of cluster k and
  so favours the farther, occluded cluster (measured on the tests' cube: the background won at 9% of the cube's
  pixels). Read here as visibility-consistent support: clusters at or behind cluster k support it fully (they may be
  hidden by it), clusters in front of it (that would hide it) by exp(-alpha x gap).
* The PVM-H heuristic: ULR blend of the layers within a relative tolerance of the front-most layer.
"""

from __future__ import annotations

import math

from ..core.colour import REC709_WEIGHTS as REC709
from ..core.torch_ops import sort_rows


def ulr_penalty(points, novel_centre, view_centres, resolution_weight: float = 0.1):
    """(P, K) ULR penalty of the input views with centres ``view_centres`` ((K, 3) or (P, K, 3)) at surface
    ``points`` (P, 3) seen from ``novel_centre`` (3,) (metres)."""
    import torch

    to_n = points - novel_centre  # (P, 3)
    if view_centres.dim() == 3:
        to_p = points[:, None, :] - view_centres
        d_i, d_n = to_p.norm(dim=2), to_n.norm(dim=1, keepdim=True)
        dot = (to_p * to_n[:, None, :]).sum(2)
    else:  # one matrix product, relative to the novel centre: (p - c) . (p - n) = |p - n|^2 - (p - n) . (c - n)
        c = view_centres - novel_centre  # (K, 3)
        d_n2 = (to_n * to_n).sum(1, keepdim=True)
        pc = to_n @ c.T  # (P, K)
        d_i = torch.clamp(d_n2 - 2 * pc + (c * c).sum(1), min=0).sqrt()
        d_n, dot = d_n2.sqrt(), d_n2 - pc
    cos = dot / torch.clamp(d_i * d_n, min=1e-12)
    angle = torch.acos(cos.clamp(-1.0, 1.0))
    return angle + resolution_weight * torch.clamp((d_i - d_n) / torch.clamp(d_i, min=1e-12), min=1e-4)


def ulr_weights(penalty, valid, k: int = 4):
    """(P, K) weights summing to 1 over the ``k`` best (lowest ``penalty``) of the ``valid`` (P, K) views per row,
    0 elsewhere and on rows without a valid view. Threshold: the (k+1)-th best penalty, or, with k or fewer valid
    views, 1.001 x the worst of them (so that each of them gets a weight); equal penalties give equal weights."""
    import torch

    p = torch.where(valid, penalty, torch.full_like(penalty, float("inf")))
    n = p.shape[1]
    kk = min(k, n)
    sv = sort_rows(p)
    kth = sv[:, kk - 1:kk]
    last_valid = torch.where(torch.isfinite(sv), sv, torch.zeros_like(sv)).max(1, keepdim=True).values
    thresh = sv[:, kk:kk + 1] if n > kk else torch.full_like(kth, float("inf"))
    thresh = torch.where(torch.isfinite(thresh), thresh, last_valid * 1.001 + 1e-6)
    best = valid & (p <= kth)
    w = torch.where(best, torch.clamp(1.0 - p / torch.clamp(thresh, min=1e-12), min=0.0), torch.zeros_like(p))
    # Ties at the threshold give all-zero rows: blend the best views equally there.
    flat = (w.sum(1, keepdim=True) <= 1e-12) & best.any(1, keepdim=True)
    w = torch.where(flat & best, torch.ones_like(w), w)
    return w / torch.clamp(w.sum(1, keepdim=True), min=1e-12)


def two_means(depth, valid, iterations: int = 8, merge: float = 0.0):
    """2-means of the (P, L) layer depths per pixel (``valid`` (P, L)): returns (label (P, L) int64, 0 the nearer
    cluster, -1 invalid; centres (P, 2) metres, 0 for an empty cluster; counts (P, 2) float32). Starts from the
    nearest and farthest depth, at most ``iterations`` updates of the centres; identical depths, or centres closer
    than ``merge`` metres, give one cluster (the other empty), a pixel with one layer one single-member cluster.
    A pixel whose assignment no longer changes is at its fixed point (the same centres ever after) and leaves the
    iterations: the result is that of every pixel running all of them."""
    import torch

    inf = torch.full_like(depth, float("inf"))
    c0 = torch.where(valid, depth, inf).min(1).values
    c1 = torch.where(valid, depth, -inf).max(1).values
    c0 = torch.where(torch.isfinite(c0), c0, torch.zeros_like(c0))
    c1 = torch.where(torch.isfinite(c1), c1, torch.zeros_like(c1))
    far = valid & ((depth - c1[:, None]).abs() < (depth - c0[:, None]).abs())
    active = torch.arange(len(depth), device=depth.device)  # the pixels still changing
    d, v, f, a0, a1 = depth, valid, far, c0, c1
    for _ in range(iterations):
        near = v & ~f
        n0, n1 = near.sum(1), f.sum(1)
        a0 = torch.where(n0 > 0, torch.where(near, d, 0).sum(1) / n0.clamp(min=1), a0)
        a1 = torch.where(n1 > 0, torch.where(f, d, 0).sum(1) / n1.clamp(min=1), a1)
        c0[active], c1[active] = a0, a1
        f_new = v & ((d - a1[:, None]).abs() < (d - a0[:, None]).abs())
        moved = torch.nonzero((f_new != f).any(1)).squeeze(1)
        far[active] = f_new
        if len(moved) == 0:
            break
        active = active[moved]
        d, v, f, a0, a1 = d[moved], v[moved], f_new[moved], a0[moved], a1[moved]
    far &= ((c1 - c0).abs() >= merge)[:, None]
    if merge > 0:
        n0 = (valid & ~far).sum(1)
        c0 = torch.where(n0 > 0, torch.where(valid & ~far, depth, 0).sum(1) / n0.clamp(min=1), c0)
    label = torch.where(valid, far.long(), torch.full_like(far, -1, dtype=torch.int64))
    counts = torch.stack([(label == 0).sum(1), (label == 1).sum(1)], 1).float()
    centres = torch.stack([c0, c1], 1) * (counts > 0)
    return label, centres, counts


def cluster_colours(colour, penalty, label, k: int = 4, spread_floor: float | None = None):
    """ULR-weighted colour of each cluster (``k`` best layers of the cluster by ``penalty`` (P, L)) from layer
    colours (P, L, 3) (linear RGB) and ``label`` (P, L) of :func:`two_means`: ((P, 2, 3) colours, 0 for an empty
    cluster; with ``spread_floor``, (P, 2) their :func:`colour_spread`, inf for a cluster of fewer than two
    layers, else None)."""
    import torch

    out, spread = [], []
    for c in (0, 1):
        w = ulr_weights(penalty, label == c, k)
        if spread_floor is None:
            out.append((w[..., None] * colour).sum(1))
        else:
            mean, s = colour_spread(colour, w, spread_floor)
            out.append(mean)
            spread.append(s)
    return torch.stack(out, 1), (torch.stack(spread, 1) if spread else None)


def colour_spread(colour, weights, floor: float = 0.02):
    """Weighted mean (P, 3) of the (P, K, 3) linear RGB ``colour`` (``weights`` (P, K), rows summing to 1 or 0) and
    its photo-consistency: the weighted RMS distance of the colours to the mean (mean over RGB) over the mean's
    Rec. 709 luminance (at least ``floor``), (P,); inf where fewer than two colours have a weight (nothing to compare).
    """
    import torch

    mean = (weights[..., None] * colour).sum(1)
    var = (weights * ((colour - mean[:, None, :]) ** 2).mean(2)).sum(1)
    y = mean @ torch.as_tensor(REC709, dtype=mean.dtype, device=mean.device)
    spread = var.sqrt() / torch.clamp(y, min=floor)
    return mean, torch.where((weights > 0).sum(1) >= 2, spread, torch.full_like(spread, float("inf")))


def spatial_support(centres, counts, query, width: int, height: int, sigma: float, alpha: float, stride: int = 2):
    """(Q, 2) spatial support ``W_ik`` of the two clusters of the ``query`` pixels (Q,) (flat indices of a ``width``
    x ``height`` frame) from the per-pixel cluster maps ``centres`` and ``counts`` (H * W, 2) (0 where a pixel has
    no layer). Neighbours j: a lattice of ``stride`` pixels within 2 ``sigma`` (the pixel itself included), weighted
    by a Gaussian of ``sigma`` pixels; ``alpha`` per metre of the gap to a neighbour cluster in front."""
    import torch

    r = max(1, math.ceil(2 * sigma))
    qy, qx = query // width, query % width
    table = torch.cat([centres, counts], 1)  # (H * W, 4): one row gather per neighbour (index_select: faster)
    d_i = centres[query]  # (Q, 2)
    support = torch.zeros_like(d_i)
    offsets = range(-(r // stride) * stride, r + 1, stride)
    for dy in offsets:
        for dx in offsets:
            if dy * dy + dx * dx > r * r:
                continue
            g = math.exp(-(dx * dx + dy * dy) / (2 * sigma * sigma))
            jy, jx = qy + dy, qx + dx
            inside = (jy >= 0) & (jy < height) & (jx >= 0) & (jx < width)
            j = torch.where(inside, jy * width + jx, query)
            t = torch.index_select(table, 0, j)
            d_j, n_j = t[:, :2], t[:, 2:] * inside[:, None]
            gap = torch.clamp(d_i[:, :, None] - d_j[:, None, :], min=0.0)
            support += g * (torch.exp(-alpha * gap) * n_j[:, None, :]).sum(2)
    return support * (counts[query] > 0)


def support_shares(support, gamma: float):
    """(Q, 2) shares ``W^gamma / sum W^gamma`` of the clusters (0 for empty clusters; rows without support: 0)."""
    import torch

    w = support / torch.clamp(support.max(1, keepdim=True).values, min=1e-30)
    w = w ** gamma
    return w / torch.clamp(w.sum(1, keepdim=True), min=1e-30)


def heuristic_blend(depth, valid, colour, penalty, tolerance: float, k: int = 4):
    """PVM-H: (P, 3) ULR blend of the layers within ``tolerance`` x the front-most depth of the pixel's layers."""
    import torch

    front = torch.where(valid, depth, torch.full_like(depth, float("inf"))).min(1, keepdim=True).values
    members = valid & (depth <= front * (1 + tolerance))
    w = ulr_weights(penalty, members, k)
    return (w[..., None] * colour).sum(1)
