"""Reprojected multi-view statistics of one view: the inputs of the material networks (method Ch. 4.4.1).

For every pixel p of view i that sees the mesh (its G-buffer: world point P, normal n):

1. the other views j that see P: P projects inside view j (``border_px`` from the edge), view j looks at the
   front of the surface (``cos(alpha_j) < -min_cos``), and P passes the depth test against view j's depth
   buffer of the same mesh at each of the 4 pixels of the bilinear footprint (so no colour mixes across a depth
   edge of view j);
2. of those, the ``max_views`` of lowest cost ``cost_j = cos(alpha_j) + d_jp / max_j d_jp``. ``alpha_j`` is the
   angle between the surface normal n (oriented towards view i's camera) and the direction from camera j to P,
   ``(P - C_j) / d_jp``, so a view facing the surface head-on scores -1 and one at grazing angle about 0;
   ``d_jp = |P - C_j|`` and its maximum runs over the views that see P (step 1), so the distance term is in
   (0, 1] and the nearer views are preferred;
3. their colours at the projection of P (bilinear, linear RGB) and the pixel's own colour: per channel the
   minimum, median (of an even count the mean of the two middle values) and maximum.

A pixel no other view sees gets its own colour as min, median and max and a count of 0; a pixel that sees no
surface (background, a hole of the mesh) the same, with ``valid`` 0, depth and normal 0. Black and saturated
values are ordinary observations (no value is a sentinel). The statistics are torch, vectorized over the
pixels, and run unchanged on the CPU and on CUDA (:func:`hybridscene.core.threads.torch_device`); the other
views are a loop. The selection of step 2 partitions a padded (pixels, views) cost table once for each pixel's
k-th smallest cost and keeps the entries at or below it, view by view (:func:`_select`; equal costs at that
place are resolved as a top-k would, :func:`_break_ties`). On the CPU a few kernels go through NumPy, which is
several times faster there (nonzero, gathering rows, the sort of short rows, partition, argpartition:
:mod:`hybridscene.core.torch_ops`); on CUDA they are torch's. :func:`view_statistics` adds the ray casting
(Mitsuba G-buffer of view i, a depth buffer of each other view that may see it) to :func:`reproject_statistics`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.image_io import DepthMap, ViewStatistics
from ..core.mesh_io import Mesh
from ..core.params import param
from ..core.torch_ops import kth_smallest, nonzero, smallest_k, sort_rows, take_rows

log = logging.getLogger(__name__)

MESHES = ("global", "ground_truth")
IMAGE_SOURCES = ("linear", "harmonized")


@dataclass
class StatsParams:
    """Parameters of the ``material_stats`` stage (:func:`view_statistics`)."""

    mesh_source: str = param("global", "surface the pixels see (chosen by the rules): global = the MVS mesh "
                             "(mvs/global_mesh.ply), ground_truth = the true mesh of a synthetic scene "
                             "(capture/gt/mesh.ply)", choices=MESHES)
    image_source: str = param("linear", "colours (chosen by the rule): linear = mvs/images, harmonized = "
                              "harmonize/images", choices=IMAGE_SOURCES)
    max_views: int = param(12, "per pixel, at most this many other views, those of lowest cost", minimum=1)
    min_cos: float = param(0.1, "a view counts where -cos(alpha) exceeds this (alpha: normal vs the view's ray; "
                           "0.1 = up to 84 degrees)", minimum=0.0, maximum=1.0)
    depth_tolerance: float = param(0.01, "depth test: |z - z_view| <= 1.5 (this + tan(alpha) / f) z at each "
                                   "pixel of the bilinear footprint (relative; f: focal length in pixels)",
                                   minimum=0.0)
    border_px: float = param(0.5, "a view counts where the point projects at least this many pixels inside it "
                             "(0.5: the whole bilinear footprint)", minimum=0.5)
    chunk_pixels: int = param(1 << 19, "pixels processed together (memory: about 100 bytes per pixel and other "
                              "view that sees it)", minimum=1)
    max_candidates: int = param(48, "at most this many other views are read per view (their depth and image): "
                                "where more may see it, those most often among the max_views of lowest cost of "
                                "its surface points, occlusion not tested (memory and time bounded whatever the "
                                "number of views)", minimum=1)


@dataclass
class SourceView:
    """Another view: ``camera``, ``depth`` (H, W) float32 z (m) of the same mesh (0 = no surface) and
    ``image`` (H, W, 3) float32 linear RGB, both of the camera's size."""

    camera: Camera
    depth: np.ndarray
    image: np.ndarray


def _check_image(image: np.ndarray, camera: Camera, what: str) -> None:
    if image.shape != (camera.height, camera.width, 3):
        raise ValueError(f"{what} of view {camera.name}: expected ({camera.height}, {camera.width}, 3), "
                         f"got {image.shape}")
    if not np.all(np.isfinite(image)):
        raise ValueError(f"{what} of view {camera.name} contains NaN or Inf")


class _Source:
    """One other view on the device: the (5, 9) matrix that maps a point's features (:func:`_features`) to
    (u, v, z) = K [R | t] P (pixel coordinates times z), n . (P - C) and |P - C|^2; the minimum and maximum depth
    over each 2 x 2 bilinear footprint of its depth buffer, and its image (all flattened)."""

    def __init__(self, torch, src: SourceView, dev):
        cam = src.camera
        depth = np.asarray(src.depth, np.float32)
        if depth.shape != (cam.height, cam.width):
            raise ValueError(f"depth of view {cam.name}: expected ({cam.height}, {cam.width}), got {depth.shape}")
        _check_image(np.asarray(src.image), cam, "image")
        self.name, self.w, self.h, self.f = cam.name, cam.width, cam.height, float(cam.K[0, 0])
        c = cam.center
        B = np.zeros((9, 5))
        B[:4, :3] = (cam.K @ np.hstack([cam.R, cam.t[:, None]])).T
        B[4:7, 3], B[7, 3] = -c, 1.0
        B[:3, 4], B[3, 4], B[8, 4] = -2.0 * c, c @ c, 1.0
        self.B = torch.tensor(B.T, dtype=torch.float32, device=dev)  # (5, 9)
        # Footprint of a point at pixel coordinates (x, y): pixels (x0, y0) .. (x0 + 1, y0 + 1) with
        # x0 = floor(x - 0.5), clamped to the image (the last row and column repeated). Separable: the 2-pixel
        # minimum along x, then along y.
        d = torch.as_tensor(depth, device=dev)
        self.depth_lo, self.depth_hi = (self._footprint(torch, d, op).reshape(-1) for op in (torch.minimum,
                                                                                            torch.maximum))
        self.image = torch.as_tensor(np.asarray(src.image, np.float32), device=dev).reshape(-1, 3)

    @staticmethod
    def _footprint(torch, d, op):
        """``op`` (minimum or maximum) of ``d`` (H, W) over each pixel's 2 x 2 footprint (right and down,
        the last row and column repeated) -> (H, W)."""
        x = torch.empty_like(d)
        op(d[:, :-1], d[:, 1:], out=x[:, :-1])
        x[:, -1] = d[:, -1]
        y = torch.empty_like(d)
        op(x[:-1], x[1:], out=y[:-1])
        y[-1] = x[-1]
        return y

    def observe(self, torch, feats, params: StatsParams):
        """Which of the N points (``feats`` (9, N), :func:`_features`) this view sees -> (indices (V,) into the
        N points, cos(alpha) (V,), distance (V,) m, and where: ``footprint``, what :meth:`colour` needs)."""
        q = self.B @ feats  # (5, N); 6x faster than (N, 9) @ (9, 5) on the CPU (measured)
        u, v, z, s = q[0], q[1], q[2], q[3]
        m = params.border_px  # >= 0.5: the footprint's top-left pixel is inside the image
        mz = z * m
        ok = s < 0  # in place: each test allocates one boolean temporary only
        ok &= z > 1e-6
        ok &= u >= mz
        ok &= v >= mz
        ok &= u <= z * (self.w - m)
        ok &= v <= z * (self.h - m)
        idx = nonzero(ok)
        pick = torch.index_select  # much faster than advanced indexing on the CPU (3-4x, measured)
        u, v, z, s, d2 = pick(q, 1, idx).unbind(dim=0)
        dist = d2.clamp_min_(1e-12).sqrt_()
        cos = s.div_(dist)  # in place from here on: the same rounding as the plain expressions in the comments
        front = nonzero(cos < -params.min_cos)  # compact before the depth test
        idx, cos, dist, u, v, z = (pick(t, 0, front) for t in (idx, cos, dist, u, v, z))
        # The surface may change depth by z tan(alpha) / f over a pixel; the footprint pixels are up to 1.5 px away.
        c = (-cos).clamp_(min=max(params.min_cos, 1e-3), max=1.0)
        # tol = 1.5 * z * (depth_tolerance + sqrt(1 - c * c) / c / f)
        tol = (z * 1.5).mul_((c * c).neg_().add_(1.0).sqrt_().div_(c).div_(self.f).add_(params.depth_tolerance))
        xf, yf = u.div_(z).sub_(0.5), v.div_(z).sub_(0.5)  # u / z - 0.5, v / z - 0.5
        x0, y0 = xf.floor(), yf.floor()
        flat = (y0 * self.w).add_(x0).long().clamp_(0, self.w * self.h - 1)
        lo, hi = pick(self.depth_lo, 0, flat), pick(self.depth_hi, 0, flat)
        keep = lo > 0
        keep &= lo >= z - tol
        keep &= hi <= tol.add_(z)
        keep = nonzero(keep)
        # the footprint (the flat index of its top-left pixel, the weights fx, fy of its right column and bottom
        # row) of the points before the depth test, and which of them the test kept: picked in :meth:`colour`
        # for the selected entries only
        footprint = (keep, flat, xf.sub_(x0), yf.sub_(y0))
        return pick(idx, 0, keep), pick(cos, 0, keep), pick(dist, 0, keep), footprint

    def colour(self, torch, footprint, entries):
        """Bilinear linear RGB (E, 3) of the ``entries`` (E,) (indices into what :meth:`observe` returned) at
        their ``footprint`` (as core.pixels.bilinear: the second column and row are the first at the image
        border)."""
        pick, im = torch.index_select, self.image
        keep, flat, fx, fy = footprint
        at = pick(keep, 0, entries)
        flat, fx, fy = pick(flat, 0, at), pick(fx, 0, at)[:, None], pick(fy, 0, at)[:, None]
        x1 = torch.where(flat % self.w < self.w - 1, 1, 0)
        y1 = torch.where(flat < (self.h - 1) * self.w, self.w, 0)
        gx = 1 - fx
        # ((c00 (1 - fx) + c01 fx) (1 - fy) + (c10 (1 - fx) + c11 fx) fy), in place (the same rounding)
        top = take_rows(im, flat).mul_(gx).add_(take_rows(im, flat + x1).mul_(fx)).mul_(1 - fy)
        flat += y1
        bottom = take_rows(im, flat).mul_(gx).add_(take_rows(im, flat.add_(x1)).mul_(fx)).mul_(fy)
        return top.add_(bottom)


def _features(torch, P, n):
    """(9, N) per point: P (3), 1, n (3), n . P, |P|^2 (what :class:`_Source` maps linearly)."""
    return torch.cat([P, torch.ones_like(P[:, :1]), n, (n * P).sum(dim=1, keepdim=True),
                      (P * P).sum(dim=1, keepdim=True)], dim=1).T.contiguous()


def _select(torch, seen, ranks, costs, n_seen, k: int):
    """Of the entries each view sees (``seen``: per view the pixel indices (V_j,) of :meth:`_Source.observe`,
    ``ranks`` their order (V_j,) among their pixel's entries (0 ..), ``costs`` their cost (V_j,); ``n_seen`` (N,)
    views per pixel), the k of lowest cost per pixel -> per view
    the kept entries (indices (K_j,) into its V_j) and their slot 0..k-1 within the pixel (K_j,).

    A pixel seen by at most k views keeps them all; the others the entries whose cost is at most the pixel's
    k-th smallest (one partition of a padded (N, max views) cost table, not a sort of all entries). Where
    equal costs at that threshold would keep more than k, those pixels take k of them as before: the k smallest
    of a dense (pixels, views) table (:func:`~hybridscene.core.torch_ops.smallest_k`)."""
    pick, dev = torch.index_select, n_seen.device
    n_pix, width = len(n_seen), int(n_seen.max()) if len(n_seen) else 0
    kept = [torch.arange(len(p), device=dev) for p in seen]
    if width > k:
        table = torch.full((n_pix * width,), float("inf"), device=dev)
        for p, r, c in zip(seen, ranks, costs):
            table.index_copy_(0, p * width + r, c)
        threshold = kth_smallest(table.view(n_pix, width), k)  # +inf where fewer than k views
        del table
        kept = [nonzero(c <= pick(threshold, 0, p)) for p, c in zip(seen, costs)]
    for attempt in range(2):
        n_kept = torch.zeros(n_pix, dtype=torch.long, device=dev)
        slots = []
        for p, e in zip(seen, kept):
            q = pick(p, 0, e)
            slots.append(pick(n_kept, 0, q))
            n_kept.index_add_(0, q, torch.ones_like(q))
        over = n_kept > k
        if attempt or not bool(over.any()):
            return kept, slots
        kept = _break_ties(torch, seen, costs, kept, over, k)
    raise AssertionError("unreachable")


def _break_ties(torch, seen, costs, kept, over, k: int):
    """``kept`` with the pixels where ``over`` (N,) (more than k kept, equal costs) reduced to the k entries of
    lowest cost by :func:`~hybridscene.core.torch_ops.smallest_k` of their (pixels, views) cost table."""
    pick, dev = torch.index_select, over.device
    many = nonzero(over)
    n_views = len(seen)
    row = torch.full((len(over),), -1, dtype=torch.long, device=dev)
    row[many] = torch.arange(len(many), device=dev)
    table = torch.full((len(many) * n_views,), float("inf"), device=dev)
    cells = []
    for j, (p, c) in enumerate(zip(seen, costs)):
        r = pick(row, 0, p)
        e = nonzero(r >= 0)
        cells.append((e, pick(r, 0, e) * n_views + j))
        table.index_copy_(0, cells[-1][1], pick(c, 0, e))
    best = smallest_k(table.view(len(many), n_views), k)
    chosen = torch.zeros(len(many) * n_views, dtype=torch.bool, device=dev)
    chosen[(best + n_views * torch.arange(len(many), device=dev)[:, None]).reshape(-1)] = True
    out = []
    for p, e, (e_over, cell) in zip(seen, kept, cells):
        keep = torch.zeros(len(p), dtype=torch.bool, device=dev)
        keep[e] = True
        keep[e_over] = pick(chosen, 0, cell)
        out.append(nonzero(keep))
    return out


def _stats_of(torch, values, n):
    """Per row and channel the min, median (of an even count the mean of the two middle values) and max of the
    first ``n`` (R,) entries (>= 1) of ``values`` (R, S, C) whose other entries are +inf -> three (R, C)."""
    ordered = sort_rows(values)

    def rank(r):
        return ordered.gather(1, r[:, None, None].expand(-1, 1, ordered.shape[2]))[:, 0]

    median = 0.5 * rank((n - 1) // 2) + 0.5 * rank(n // 2)  # halves first: no overflow for huge values
    return ordered[:, 0], median, rank(n - 1)


def reproject_statistics(camera: Camera, image: np.ndarray, position: np.ndarray, normal: np.ndarray,
                         valid: np.ndarray, sources: list[SourceView], params: StatsParams,
                         depth: np.ndarray | None = None, device=None) -> tuple[ViewStatistics, dict]:
    """Statistics of view ``camera`` (module docstring) from its G-buffer and the other views.

    ``image`` (H, W, 3) linear RGB of the view; ``position`` (H, W, 3) world points (m), ``normal`` (H, W, 3)
    world normals (either orientation; oriented here towards the camera), ``valid`` (H, W) bool: the pixel sees
    the surface; ``depth`` (H, W) z (m), computed from ``position`` when None. ``sources``: the other views.
    ``device``: a torch device (default :func:`~hybridscene.core.threads.torch_device`).

    Returns (:class:`ViewStatistics` with all fields, info: ``seconds``, ``pixels`` (valid), ``unseen`` (valid
    pixels no other view sees), ``mean_count``, ``selected`` {source name: pixels it contributed to}).
    Raises ``ValueError`` for shapes that do not match the camera and for NaN or Inf in an image.
    """
    import torch

    from ..core.threads import torch_device

    dev = device if device is not None else torch_device()
    h, w = camera.height, camera.width
    _check_image(np.asarray(image), camera, "image")
    for name, arr in (("position", position), ("normal", normal)):
        if np.shape(arr) != (h, w, 3):
            raise ValueError(f"{name} of view {camera.name}: expected ({h}, {w}, 3), got {np.shape(arr)}")
    valid = np.asarray(valid, bool)
    if valid.shape != (h, w):
        raise ValueError(f"valid of view {camera.name}: expected ({h}, {w}), got {valid.shape}")
    valid = valid & np.all(np.isfinite(position), axis=-1) & np.all(np.isfinite(normal), axis=-1)
    t0 = time.perf_counter()
    srcs = [_Source(torch, s, dev) for s in sources if s.camera.name != camera.name]
    own = torch.as_tensor(np.asarray(image, np.float32), device=dev).reshape(-1, 3)
    idx = torch.as_tensor(np.flatnonzero(valid), device=dev)
    P_all = torch.tensor(np.asarray(position, np.float32).reshape(-1, 3)[valid.ravel()], device=dev)
    n_all = torch.tensor(np.asarray(normal, np.float32).reshape(-1, 3)[valid.ravel()], device=dev)
    n_all = n_all / n_all.norm(dim=1, keepdim=True).clamp_min(1e-12)
    C = torch.tensor(camera.center, dtype=torch.float32, device=dev)
    n_all = torch.where(((C - P_all) * n_all).sum(dim=1, keepdim=True) < 0, -n_all, n_all)  # face the camera

    out = [own.clone() for _ in range(3)]  # min, median, max; the own colour where nothing else is known
    count = torch.zeros(h * w, dtype=torch.int32, device=dev)
    selected = [0] * len(srcs)
    k = min(params.max_views, len(srcs))
    pick = torch.index_select  # much faster than advanced indexing on the CPU (3-4x, measured)
    for a in range(0, len(idx) if k else 0, params.chunk_pixels):
        P, n, pix = P_all[a:a + params.chunk_pixels], n_all[a:a + params.chunk_pixels], idx[a:a + params.chunk_pixels]
        feats = _features(torch, P, n)
        seen = [s.observe(torch, feats, params) for s in srcs]  # per view (pixels, cos, dist, footprint)
        del feats
        # cost_j = cos_j + d_j / max_j d_j, the maximum over the views that see the point
        d_max = torch.zeros(len(P), device=dev)
        n_seen = torch.zeros(len(P), dtype=torch.long, device=dev)  # views that see each pixel (so far)
        ranks = []  # per view the order of its entries among their pixels' entries
        for e in seen:
            d_max.index_copy_(0, e[0], torch.maximum(pick(d_max, 0, e[0]), e[2]))
            ranks.append(pick(n_seen, 0, e[0]))
            n_seen.index_add_(0, e[0], torch.ones_like(e[0]))
        if not int(n_seen.max()):
            continue
        costs = [e[1] + e[2] / pick(d_max, 0, e[0]).clamp_min(1e-12) for e in seen]
        kept, slots = _select(torch, [e[0] for e in seen], ranks, costs, n_seen, k)
        del costs
        n_obs = n_seen.clamp(max=k)
        has = nonzero(n_obs > 0)  # the pixels with other views; the rest keep the own colour
        row = torch.full((len(P),), -1, dtype=torch.long, device=dev)
        row[has] = torch.arange(len(has), device=dev)
        # values (pixels, slot, channel), +inf in the unused slots; the own colour in the last slot
        s_max = int(n_obs.max()) + 1
        values = torch.full((len(has), s_max, 3), float("inf"), device=dev)
        values[:, s_max - 1] = pick(own, 0, pick(pix, 0, has))
        for j, (s, e, keep, slot) in enumerate(zip(srcs, seen, kept, slots)):  # the kept entries' colours
            selected[j] += len(keep)
            if len(keep):
                at = pick(row, 0, pick(e[0], 0, keep)) * s_max + slot
                values.view(-1, 3).index_copy_(0, at, s.colour(torch, e[3], keep))
        del seen, kept, slots
        where = pick(pix, 0, has)
        for o, v in zip(out, _stats_of(torch, values, pick(n_obs, 0, has) + 1)):
            o.index_copy_(0, where, v)
        count.index_copy_(0, pix, n_obs.to(torch.int32))

    cnt = count.cpu().numpy().reshape(h, w)
    pos = np.where(valid[..., None], np.asarray(position, np.float64), 0.0)
    if depth is None:
        depth = camera.world_to_camera(pos.reshape(-1, 3))[:, 2].reshape(h, w)
    nrm = np.zeros(h * w * 3, np.float32).reshape(-1, 3)
    nrm[np.flatnonzero(valid)] = n_all.cpu().numpy()
    stats = ViewStatistics(*(o.cpu().numpy().reshape(h, w, 3) for o in out), nrm.reshape(h, w, 3),
                           np.where(valid, depth, 0.0).astype(np.float32), valid, cnt)
    n_valid = int(valid.sum())
    info = {"seconds": time.perf_counter() - t0, "pixels": n_valid, "unseen": int((valid & (cnt == 0)).sum()),
            "mean_count": float(cnt[valid].mean()) if n_valid else 0.0,
            "selected": {s.name: c for s, c in zip(srcs, selected)}}
    return stats, info


def _sight(camera: Camera, points: np.ndarray, normals: np.ndarray, params: StatsParams
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of the (N, 3) ``points`` with (N, 3) unit ``normals`` (facing the view they come from): (N,) bool in the
    image of ``camera`` and seen from the front (occlusion not tested), (N,) cos(alpha), (N,) distance (m)."""
    xy, z = camera.project(points)
    ray = points - camera.center
    dist = np.maximum(np.linalg.norm(ray, axis=1), 1e-12)
    cos = np.einsum("ij,ij->i", ray, normals) / dist
    m = params.border_px
    ok = ((z > 1e-6) & (xy[:, 0] >= m) & (xy[:, 0] <= camera.width - m) & (xy[:, 1] >= m)
          & (xy[:, 1] <= camera.height - m) & (cos < -params.min_cos))
    return ok, cos, dist


def surface_points(camera: Camera, z: np.ndarray) -> np.ndarray:
    """(H, W, 3) float64 world points at depth ``z`` (H, W) (m, along the camera axis) through the pixel centres
    of ``camera`` (meaningless where z is 0)."""
    from ..core.pixels import pixel_grid

    pts = camera.unproject(pixel_grid(camera.width, camera.height), np.asarray(z, np.float64).ravel())
    return pts.reshape(camera.height, camera.width, 3)


def candidate_views(camera: Camera, surface: DepthMap, cameras: list[Camera], params: StatsParams) -> list[Camera]:
    """The cameras other than ``camera`` that may see the surface of ``surface`` (its depth map with normals facing
    it: some point in their image and seen from the front, :func:`_sight`), tested on up to about 20000 of its
    points; of more than ``max_candidates`` of them, the ``max_candidates`` that are most often among the
    ``max_views`` of lowest cost (module docstring, step 2) of those points, occlusion not tested (ties: the
    cameras' order), in the cameras' order."""
    P = surface_points(camera, surface.z)[surface.valid]
    n = np.asarray(surface.normals, np.float64)[surface.valid]
    probe = slice(None, None, max(1, len(P) // 20000))
    P, n = P[probe], n[probe]
    others = [c for c in cameras if c.name != camera.name]
    if len(P) == 0:
        return []
    ok, cos, dist = (np.stack(a, axis=1) for a in zip(*(_sight(c, P, n, params) for c in others)))  # (N, C)
    seen = ok.any(axis=0)
    if int(seen.sum()) <= params.max_candidates:
        return [c for c, s in zip(others, seen) if s]
    d_max = np.where(ok, dist, 0.0).max(axis=1, keepdims=True)
    cost = np.where(ok, cos + dist / np.maximum(d_max, 1e-12), np.inf)
    k = min(params.max_views, cost.shape[1])
    best = np.argpartition(cost, k - 1, axis=1)[:, :k]
    picked = np.take_along_axis(cost, best, axis=1) < np.inf
    votes = np.where(seen, np.bincount(best[picked], minlength=len(others)), -1)
    keep = np.argsort(-votes, kind="stable")[:params.max_candidates]
    return [others[i] for i in sorted(keep)]


def render_surface(scene, camera: Camera) -> DepthMap:
    """Depth and normals of a mesh in ``camera`` (stage ``render_mesh_depth``), ray cast with Mitsuba: ``scene``
    from :func:`~hybridscene.render.scene.mesh_scene` (no vertex normals: face normals). z (m), valid, world
    normals turned to face the camera (0 where no surface)."""
    from ..render.gbuffer import render_gbuffer

    g = render_gbuffer(scene, camera)
    n = g["normal"].astype(np.float32)
    back = np.einsum("hwc,hwc->hw", camera.center - g["position"].astype(np.float64), n) < 0
    n[back] *= -1
    return DepthMap(g["depth"], g["valid"], np.where(g["valid"][..., None], n, 0.0).astype(np.float32))


def view_statistics(mesh: Mesh, cameras: list[Camera], view: str, load_image: Callable[[str], np.ndarray],
                    params: StatsParams, device=None) -> tuple[ViewStatistics, dict]:
    """The whole computation in one process (the stages split it: ``render_mesh_depth`` renders each view once,
    ``material_stats`` reads them): :func:`render_surface` of ``view`` on ``mesh`` (metres, the frame of
    ``cameras``), the depth buffer of each of its :func:`candidate_views`, :func:`reproject_statistics`.
    ``load_image(name)`` -> (H, W, 3) linear float32 of that camera's size. info adds ``candidates``,
    ``skipped`` (names) and ``render_seconds`` (ray casting) to that of :func:`reproject_statistics`."""
    from ..render.gbuffer import render_depth
    from ..render.scene import mesh_scene

    by_name = {c.name: c for c in cameras}
    if view not in by_name:
        raise PipelineError(f"view {view!r} is not among the {len(cameras)} cameras")
    ref = by_name[view]
    t0 = time.perf_counter()
    scene = mesh_scene(mesh)
    surface = render_surface(scene, ref)
    candidates = candidate_views(ref, surface, cameras, params)
    sources = [SourceView(c, render_depth(scene, c), load_image(c.name)) for c in candidates]
    render_seconds = time.perf_counter() - t0
    stats, info = reproject_statistics(ref, load_image(view), surface_points(ref, surface.z), surface.normals,
                                       surface.valid, sources, params, depth=surface.z, device=device)
    used = {c.name for c in candidates}
    info.update(candidates=sorted(used), skipped=[c.name for c in cameras if c.name not in used | {view}],
                render_seconds=render_seconds)
    return stats, info
