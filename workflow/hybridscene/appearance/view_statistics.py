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
views are a loop. :func:`view_statistics` adds the ray casting (Mitsuba G-buffer of view i, a depth buffer
of each other view that may see it) to :func:`reproject_statistics`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.image_io import ViewStatistics
from ..core.mesh_io import Mesh
from ..core.params import param

log = logging.getLogger(__name__)

MESHES = ("global", "ground_truth")
IMAGE_SOURCES = ("linear", "harmonized")


@dataclass
class StatsParams:
    """Parameters of the ``material_stats`` stage (:func:`view_statistics`)."""

    mesh: str = param("global", "surface the pixels see (chosen by the rule): global = the MVS mesh "
                      "(mvs/global_mesh.ply), ground_truth = the true mesh of a synthetic scene (capture/gt/mesh.ply)",
                      choices=MESHES)
    images: str = param("linear", "colours (chosen by the rule): linear = mvs/images, harmonized = harmonize/images",
                        choices=IMAGE_SOURCES)
    max_views: int = param(12, "per pixel, at most this many other views, those of lowest cost", minimum=1)
    min_cos: float = param(0.1, "a view counts where -cos(alpha) exceeds this (alpha: normal vs the view's ray; "
                           "0.1 = up to 84 degrees)", minimum=0.0, maximum=1.0)
    depth_tolerance: float = param(0.01, "depth test: |z - z_view| <= 1.5 (this + tan(alpha) / f) z at each "
                                   "pixel of the bilinear footprint (relative; f: focal length in pixels)",
                                   minimum=0.0)
    border_px: float = param(0.5, "a view counts where the point projects at least this many pixels inside it",
                             minimum=0.0)
    chunk_pixels: int = param(1 << 19, "pixels processed together (memory: about 10 bytes x views x chunk)",
                              minimum=1)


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
    """One other view on the device: camera matrices as float32 tensors, flattened depth and image."""

    def __init__(self, torch, src: SourceView, dev):
        cam = src.camera
        depth = np.asarray(src.depth, np.float32)
        if depth.shape != (cam.height, cam.width):
            raise ValueError(f"depth of view {cam.name}: expected ({cam.height}, {cam.width}), got {depth.shape}")
        _check_image(np.asarray(src.image), cam, "image")
        self.name, self.w, self.h, self.f = cam.name, cam.width, cam.height, float(cam.K[0, 0])
        f32 = dict(dtype=torch.float32, device=dev)
        self.R, self.t = torch.tensor(cam.R, **f32), torch.tensor(cam.t, **f32)
        self.K, self.C = torch.tensor(cam.K, **f32), torch.tensor(cam.center, **f32)
        self.depth = torch.as_tensor(depth, device=dev).reshape(-1)
        self.image = torch.as_tensor(np.asarray(src.image, np.float32), device=dev).reshape(-1, 3)

    def pixel(self, P):
        """(N, 3) world points -> pixel coordinates x, y (N,) and camera depth z (N,)."""
        cam = P @ self.R.T + self.t
        z = cam[:, 2]
        uvw = cam @ self.K.T
        zs = z.clamp_min(1e-9)
        return uvw[:, 0] / zs, uvw[:, 1] / zs, z

    def footprint(self, x, y):
        """The 4 flat pixel indices of the bilinear footprint of (x, y) and the weights of pixel (x0+1, y0+1)."""
        xf, yf = x - 0.5, y - 0.5
        x0, y0 = xf.floor(), yf.floor()
        fx, fy = xf - x0, yf - y0
        x0, y0 = x0.long(), y0.long()
        xa, xb = x0.clamp(0, self.w - 1), (x0 + 1).clamp(0, self.w - 1)
        ya, yb = y0.clamp(0, self.h - 1), (y0 + 1).clamp(0, self.h - 1)
        return (ya * self.w + xa, ya * self.w + xb, yb * self.w + xa, yb * self.w + xb), fx, fy

    def observe(self, P, n, params: StatsParams):
        """Which of the (N, 3) points P with unit normals n this view sees -> (visible (N,) bool,
        cos(alpha) (N,), distance d (N,) m)."""
        x, y, z = self.pixel(P)
        ray = P - self.C
        dist = ray.norm(dim=1)
        cos = (ray * n).sum(dim=1) / dist.clamp_min(1e-12)
        m = params.border_px
        ok = (z > 1e-6) & (x >= m) & (x <= self.w - m) & (y >= m) & (y <= self.h - m) & (cos < -params.min_cos)
        # The surface may change depth by z tan(alpha) / f over a pixel; the footprint pixels are up to 1.5 px away.
        c = (-cos).clamp(min=max(params.min_cos, 1e-3), max=1.0)
        tol = 1.5 * z * (params.depth_tolerance + (1.0 - c * c).sqrt() / c / self.f)
        for idx in self.footprint(x, y)[0]:
            d = self.depth[idx]
            ok &= (d > 0) & ((d - z).abs() <= tol)
        return ok, cos, dist

    def colour(self, P):
        """Bilinear linear RGB (N, 3) at the projections of the points P (N, 3)."""
        x, y, _ = self.pixel(P)
        (aa, ab, ba, bb), fx, fy = self.footprint(x, y)
        fx, fy = fx[:, None], fy[:, None]
        im = self.image
        return (im[aa] * (1 - fx) * (1 - fy) + im[ab] * fx * (1 - fy) + im[ba] * (1 - fx) * fy
                + im[bb] * fx * fy)


def _stats_of(torch, values, ok):
    """Per channel min, median, max over the valid entries: ``values`` (S, N, 3), ``ok`` (S, N) bool with at
    least one valid entry per column -> three (N, 3)."""
    inf = torch.tensor(float("inf"), dtype=values.dtype, device=values.device)
    ordered = torch.where(ok[..., None], values, inf).sort(dim=0).values
    n = ok.sum(dim=0)

    def rank(r):
        return ordered.gather(0, r.reshape(1, -1, 1).expand(1, -1, 3))[0]

    median = 0.5 * rank((n - 1) // 2) + 0.5 * rank(n // 2)  # halves first: no overflow for huge values
    return ordered[0], median, rank(n - 1)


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
    from ..core.threads import torch_device

    import torch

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
    selected = torch.zeros(len(srcs), dtype=torch.int64, device=dev)
    k = min(params.max_views, len(srcs))
    for a in range(0, len(idx) if k else 0, params.chunk_pixels):
        P, n, pix = P_all[a:a + params.chunk_pixels], n_all[a:a + params.chunk_pixels], idx[a:a + params.chunk_pixels]
        seen = [s.observe(P, n, params) for s in srcs]
        vis = torch.stack([v for v, _, _ in seen])  # (M, N)
        dist = torch.stack([d for _, _, d in seen])
        cos = torch.stack([c for _, c, _ in seen])
        del seen
        d_max = torch.where(vis, dist, torch.zeros_like(dist)).amax(dim=0).clamp_min(1e-12)
        cost = torch.where(vis, cos + dist / d_max, torch.full_like(dist, float("inf")))
        best, which = torch.topk(cost, k, dim=0, largest=False)  # (k, N), lowest cost first
        chosen = torch.isfinite(best)
        colours = torch.zeros((k, len(P), 3), dtype=torch.float32, device=dev)
        slot, col = torch.nonzero(chosen, as_tuple=True)
        src = which[slot, col]
        order = torch.argsort(src)  # the chosen (slot, pixel) pairs grouped by view
        slot, col = slot[order], col[order]
        per_view = torch.bincount(src, minlength=len(srcs))
        selected += per_view
        start = 0
        for s, c in zip(srcs, per_view.tolist()):
            if c:
                colours[slot[start:start + c], col[start:start + c]] = s.colour(P[col[start:start + c]])
                start += c
        values = torch.cat([own[pix][None], colours])
        ok = torch.cat([torch.ones((1, len(P)), dtype=torch.bool, device=dev), chosen])
        for o, v in zip(out, _stats_of(torch, values, ok)):
            o[pix] = v
        count[pix] = chosen.sum(dim=0).to(torch.int32)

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
            "selected": {s.name: int(c) for s, c in zip(srcs, selected.cpu().tolist())}}
    return stats, info


def may_see(camera: Camera, points: np.ndarray, normals: np.ndarray, params: StatsParams) -> bool:
    """Whether ``camera`` may see any of the (N, 3) ``points`` with (N, 3) unit ``normals`` (facing the view
    they come from): in its image and from the front, occlusion not tested."""
    if len(points) == 0:
        return False
    xy, z = camera.project(points)
    ray = points - camera.center
    cos = np.einsum("ij,ij->i", ray, normals) / np.maximum(np.linalg.norm(ray, axis=1), 1e-12)
    m = params.border_px
    return bool(np.any((z > 1e-6) & (xy[:, 0] >= m) & (xy[:, 0] <= camera.width - m) & (xy[:, 1] >= m)
                       & (xy[:, 1] <= camera.height - m) & (cos < -params.min_cos)))


def view_statistics(mesh: Mesh, cameras: list[Camera], view: str, load_image: Callable[[str], np.ndarray],
                    params: StatsParams, device=None) -> tuple[ViewStatistics, dict]:
    """:func:`reproject_statistics` of ``view`` on ``mesh`` (metres, the frame of ``cameras``): the G-buffer of
    the view (face normals) and the depth buffer of each other camera that :func:`may_see` its surface are ray
    cast with Mitsuba. ``load_image(name)`` -> (H, W, 3) linear float32 of that camera's size.

    info adds to that of :func:`reproject_statistics`: ``candidates`` (other views used), ``skipped`` (other
    views that cannot see the view's surface), ``render_seconds`` (ray casting).
    """
    from ..render.gbuffer import render_depth, render_gbuffer
    from ..render.scene import mesh_scene

    by_name = {c.name: c for c in cameras}
    if view not in by_name:
        raise PipelineError(f"view {view!r} is not among the {len(cameras)} cameras")
    ref = by_name[view]
    t0 = time.perf_counter()
    scene = mesh_scene(mesh)  # no vertex normals: the G-buffer normals are face normals
    g = render_gbuffer(scene, ref)
    valid = g["valid"]
    P, n = g["position"][valid].astype(np.float64), g["normal"][valid].astype(np.float64)
    n = np.where(np.einsum("ij,ij->i", ref.center - P, n)[:, None] < 0, -n, n)
    probe = slice(None, None, max(1, len(P) // 20000))  # enough points to tell whether a view overlaps
    others = [c for c in cameras if c.name != view]
    candidates = [c for c in others if may_see(c, P[probe], n[probe], params)]
    depths = [render_depth(scene, c) for c in candidates]
    render_seconds = time.perf_counter() - t0
    sources = [SourceView(c, d, load_image(c.name)) for c, d in zip(candidates, depths)]
    stats, info = reproject_statistics(ref, load_image(view), g["position"], g["normal"], valid, sources, params,
                                       depth=g["depth"], device=device)
    used = {c.name for c in candidates}
    info.update(candidates=sorted(used), skipped=[c.name for c in others if c.name not in used],
                render_seconds=render_seconds)
    return stats, info
