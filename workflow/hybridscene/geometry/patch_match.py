"""PatchMatch-style propagation of per-pixel slanted planes (torch, CPU or CUDA), after Bleyer et al. 2011 and
COLMAP's PatchMatch stereo (Schönberger et al. 2016), vectorized as whole hypothesis layers.

State at the working resolution: a z depth per pixel; the pixel's plane is the tangent plane of that depth field
(normals from the back-projected points, differenced over +-``normal_radius`` pixels). Each iteration scores,
for every pixel at once (:class:`.matching_cost.MatchLevel`):

* the current field (its cost changes as its neighbours change);
* propagation: the field shifted by ``d`` pixels in each of the 4 directions, for each propagation distance
  ``d``, each pixel's depth taken from the *plane* of the pixel ``d`` away (not its depth: a slanted floor
  propagates along its slope). A shifted field is coherent, so it is scored on its own slanted surface;
* refinement: the current field scaled in inverse depth by ``1 +- delta`` (coherent perturbations), ``delta``
  halving every iteration;

and keeps per pixel the hypothesis of least cost (Jacobi over all pixels rather than red/black sweeps: the
multi-distance shifts carry good hypotheses ``d`` pixels per iteration in every direction). Hypotheses outside
the depth range or behind a grazing plane cost :data:`NO_MATCH`.
"""

from __future__ import annotations

from .matching_cost import NO_MATCH, MatchLevel, parabola_min


def tangent_normals(z, rays, radius: int):
    """Camera-frame unit normals (3, h, w) facing the camera of the depth field ``z`` (h, w) (metres) with
    ``rays`` (3, h, w) (z = 1): cross product of the point differences over +-``radius`` pixels (replicated at
    the border). Where that is degenerate: fronto-parallel (0, 0, -1)."""
    import torch
    import torch.nn.functional as F

    r = max(1, int(radius))
    X = F.pad((rays * z[None])[None], (r, r, r, r), mode="replicate")[0]  # (3, h + 2r, w + 2r)
    h, w = z.shape
    dx = X[:, r:r + h, 2 * r:] - X[:, r:r + h, :w]
    dy = X[:, 2 * r:, r:r + w] - X[:, :h, r:r + w]
    n = torch.linalg.cross(dx, dy, dim=0)
    norm = n.norm(dim=0, keepdim=True)
    fronto = torch.zeros_like(n)
    fronto[2] = -1.0
    n = torch.where(norm > 1e-12, n / norm.clamp_min(1e-12), fronto)
    facing = (n * rays).sum(0, keepdim=True)
    n = torch.where(facing > 0, -n, n)  # n . ray < 0: towards the camera
    grazing = (n * rays).sum(0, keepdim=True).abs() < 0.05 * rays.norm(dim=0, keepdim=True)
    return torch.where(grazing, fronto, n)


def _shift(x, dy: int, dx: int):
    """x (C, h, w) -> y with y[:, i, j] = x[:, i + dy, j + dx], replicated beyond the border."""
    import torch.nn.functional as F

    c, h, w = x.shape
    p = max(abs(dy), abs(dx))
    xp = F.pad(x[None], (p, p, p, p), mode="replicate")[0]
    return xp[:, p + dy:p + dy + h, p + dx:p + dx + w]


def propagate(level: MatchLevel, z, depth_min: float, depth_max: float, *, iterations: int,
              distances: tuple[int, ...], delta: float, normal_radius: int, k_top: int, min_rel_std: float,
              margin: float = 0.0, geom_weight: float = 0.0, geom_max_px: float = 3.0, chunk: int = 16):
    """PatchMatch iterations (module doc) on ``level`` from the (h, w) float64 z depth field ``z`` (metres;
    every pixel needs a hypothesis, e.g. the plane sweep's winner). Returns (z (h, w) float64, cost (h, w)
    float32 aggregated cost of the returned field, ``moved`` (h, w) bool: the pixel changed hypothesis at least
    once)."""
    import torch

    h, w = level.h, level.w
    rays = level.rays.view(3, h, w)
    z = z.clone()
    moved = torch.zeros((h, w), dtype=torch.bool, device=z.device)

    def score(layers):
        lam = torch.stack(layers).view(len(layers), -1)
        in_range = (lam >= depth_min) & (lam <= depth_max)
        out = [level.cost(lam[i:i + chunk].float(), k_top, min_rel_std, geom_weight, geom_max_px)
               for i in range(0, len(lam), chunk)]
        c = torch.cat(out)
        return torch.where(in_range.view(-1, h, w), c, torch.full_like(c, NO_MATCH))

    cost = score([z])[0]
    for it in range(int(iterations)):
        n = tangent_normals(z, rays, normal_radius)
        offset = (n * rays).sum(0) * z  # plane n . X = offset through the pixel's point (n . ray < 0)
        layers = []
        for d in distances:
            for dy, dx in ((0, d), (0, -d), (d, 0), (-d, 0)):
                n_s, off_s = _shift(n, dy, dx), _shift(offset[None], dy, dx)[0]
                denom = (n_s * rays).sum(0)
                ok = denom < -1e-3
                layers.append(torch.where(ok, off_s / torch.where(ok, denom, -torch.ones_like(denom)),
                                          torch.zeros_like(z)))
        step = delta * 0.5 ** it
        layers += [z / (1 + step), z / (1 - step)]  # inverse depth * (1 +- step)
        costs = score(layers)
        best, idx = costs.min(0)
        better = best < cost - margin
        z = torch.where(better, torch.stack(layers).gather(0, idx[None])[0], z)
        moved |= better
        cost = score([z])[0]  # the kept field's own cost (neighbours changed too)
    if iterations > 0 and bool(moved.any()):  # sub-step where moved: parabola at inverse depth * (1 -+ step)
        step = delta * 0.5 ** iterations
        vol = torch.cat([score([z / (1 - step)]), cost[None], score([z / (1 + step)])])
        cmin, fidx, inner = parabola_min(vol)
        z = torch.where(inner & moved, z / (1 + (fidx - 1) * step), z)
        cost = torch.where(inner & moved, cmin, cost)
    return z, cost, moved
