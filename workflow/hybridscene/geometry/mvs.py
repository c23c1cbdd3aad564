"""Multi-view stereo on the CPU (or CUDA when torch sees one): view selection, plane-sweep depth, geometric
consistency filtering.

Everything here works in the metric frame of a ``cameras.json`` (metres, docs/conventions.md cameras) on linear
float32 images. The depth estimator is a vectorized torch plane sweep:

* hypotheses: planes sampled uniformly in inverse depth between the view's ``depth_min`` and
  ``depth_max``; the fronto-parallel family, plus optionally four families tilted by ``slant_deg`` (about the
  camera x and y axes), each swept the same way (Gallup et al. 2007);
* matching cost: ``1 - ZNCC`` over a ``window`` x ``window`` box (separable ``avg_pool2d``) on Rec. 709
  luminance, which is invariant to per-view gain and offset (exposure, and nearly to white balance);
* aggregation: mean of the best ``top_k`` of the neighbours' costs per pixel and plane (robust to
  occlusion and to neighbours that do not see the pixel); a running top-k buffer keeps memory independent of
  the number of neighbours;
* winner-take-all per pixel, then a parabola through the costs of the neighbouring planes (sub-plane
  refinement in inverse depth);
* coarse to fine: the sweep over all planes runs at ``1 / (downscale * coarse_factor)`` of the image size;
  its inverse depth is upsampled to ``1 / downscale`` and refined there with ``2 * refine_steps + 1``
  per-pixel hypotheses over +-``refine_range`` coarse plane steps, then a parabola again;
* invalid: cost above ``max_cost``, low relative local contrast (textureless), winner at a bound of the range.

Depth is brought back to the camera size (bilinear inside smooth regions, nearest across depth edges).
Memory per view is about ``num_planes * h * w`` floats for one plane family's cost volume plus
``(top_k + 5) * plane_chunk * h * w`` floats of work buffers (h, w = working size), the images and a few
(h, w, 3) maps, plus per neighbour its luminance and a (3, h * w) warp term; the cost volumes do not grow
with the number of neighbours (a running top-k) and nothing grows with the number of views.

``pycolmap.patch_match_stereo`` (COLMAP's PatchMatch) needs a CUDA build of pycolmap (the PyPI wheels are
CPU-only; :func:`patch_match_available` says whether this one has it) and processes all views of a workspace
in one call, so it does not fit the one-job-per-view stages; with CUDA, :mod:`.colmap_dense` writes the
workspace it expects (``images/``, ``sparse/``, ``stereo/patch-match.cfg``) and the ``.geometric.bin`` maps it
leaves are read by :func:`~.colmap_dense.read_colmap_array`. The pipeline uses the plane sweep here, which
runs everywhere (torch on CUDA when available, else CPU).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import param

log = logging.getLogger(__name__)


def torch_device():
    """``cuda`` when torch sees a GPU, else ``cpu``."""
    import torch

    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def patch_match_available() -> bool:
    """True when pycolmap was built with CUDA (then ``pycolmap.patch_match_stereo`` can run)."""
    try:
        import pycolmap

        return bool(getattr(pycolmap, "has_cuda", False))
    except ImportError:
        return False


# ----------------------------------------------------------------------------------------------- selection

@dataclass
class SelectParams:
    """Parameters of :func:`select_neighbours` (the ``select_views`` stage)."""

    num_neighbours: int = param(8, "source views kept per reference view", minimum=1)
    min_angle_deg: float = param(5.0, "triangulation angles (at shared points) below this are down-weighted")
    max_angle_deg: float = param(40.0, "triangulation angles above this are down-weighted")
    angle_sigma_deg: float = param(5.0, "width of the Gaussian fall-off outside [min_angle_deg, max_angle_deg]")
    max_view_angle_deg: float = param(80.0, "pairs whose viewing directions differ by more are never neighbours")
    depth_percentiles: tuple[float, float] = param((1.0, 99.0), "percentiles of sparse point depths -> depth range")
    depth_margin: float = param(0.25, "range widened to [p_lo / (1 + m), p_hi * (1 + m)]", minimum=0)
    min_points: int = param(20, "fewer visible sparse points: range from all points in front of the camera", minimum=0)


def angle_weight(theta_deg: np.ndarray, lo: float, hi: float, sigma: float) -> np.ndarray:
    """Weight in [0, 1] of triangulation angles (degrees): 1 inside [lo, hi], Gaussian fall-off outside."""
    th = np.asarray(theta_deg, np.float64)
    below = np.exp(-0.5 * ((th - lo) / sigma) ** 2)
    above = np.exp(-0.5 * ((th - hi) / sigma) ** 2)
    return np.where(th < lo, below, np.where(th > hi, above, 1.0))


def visibility(cameras: list[Camera], points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, P) bool: point in front of camera and inside its image; (V, P) float64 depths z (m)."""
    vis = np.zeros((len(cameras), len(points)), bool)
    depth = np.zeros((len(cameras), len(points)))
    for i, c in enumerate(cameras):
        uv, z = c.project(points)
        vis[i] = (z > 1e-6) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] < c.height)
        depth[i] = z
    return vis, depth


def select_neighbours(cameras: list[Camera], points: np.ndarray, p: SelectParams) -> dict:
    """Per view: the best ``p.num_neighbours`` source views and a depth range.

    ``points``: (P, 3) sparse points in the cameras' (metric) frame. Pair score = sum over points visible in
    both views of :func:`angle_weight` (triangulation angle at the point), 0 for pairs whose viewing
    directions differ by more than ``max_view_angle_deg``. Returns ``{view: {"neighbours": [names, best
    first], "scores": [...], "depth_min": m, "depth_max": m, "num_points": visible sparse points}}``.
    """
    if len(cameras) < 2:
        raise PipelineError(f"multi-view stereo needs at least 2 views, got {len(cameras)}")
    points = np.asarray(points, np.float64).reshape(-1, 3)
    vis, depth = visibility(cameras, points)
    centers = np.stack([c.center for c in cameras])
    fwd = np.stack([c.forward for c in cameras])
    # Unit rays from each point to each camera centre, (V, P, 3), only where needed (small V * P).
    rays = centers[:, None, :] - points[None]
    rays /= np.maximum(np.linalg.norm(rays, axis=2, keepdims=True), 1e-12)
    v = len(cameras)
    score = np.zeros((v, v))
    max_cos = math.cos(math.radians(p.max_view_angle_deg))
    for i in range(v):
        for j in range(i + 1, v):
            if fwd[i] @ fwd[j] < max_cos:
                continue
            both = vis[i] & vis[j]
            if not both.any():
                continue
            cosang = np.clip(np.einsum("pk,pk->p", rays[i, both], rays[j, both]), -1.0, 1.0)
            theta = np.degrees(np.arccos(cosang))
            score[i, j] = score[j, i] = angle_weight(theta, p.min_angle_deg, p.max_angle_deg,
                                                     p.angle_sigma_deg).sum()
    out = {}
    lo_pct, hi_pct = p.depth_percentiles
    for i, c in enumerate(cameras):
        order = [j for j in np.argsort(-score[i], kind="stable") if j != i and score[i, j] > 0]
        order = order[: p.num_neighbours]
        z = depth[i, vis[i]]
        if len(z) < p.min_points:
            z = depth[i, depth[i] > 1e-6]
            log.warning("view %s sees %d sparse points (< %d): depth range from all %d points in front",
                        c.name, int(vis[i].sum()), p.min_points, len(z))
        if len(z) == 0:
            raise PipelineError(f"view {c.name}: no sparse point in front of the camera, no depth range")
        zlo, zhi = np.percentile(z, [lo_pct, hi_pct])
        dmin, dmax = zlo / (1.0 + p.depth_margin), zhi * (1.0 + p.depth_margin)
        if not order:
            log.warning("view %s: no neighbour shares sparse points at a usable angle", c.name)
        out[c.name] = {"neighbours": [cameras[j].name for j in order],
                       "scores": [float(score[i, j]) for j in order],
                       "depth_min": float(dmin), "depth_max": float(dmax), "num_points": int(vis[i].sum())}
    return out


# ---------------------------------------------------------------------------------------------- plane sweep

@dataclass
class DepthParams:
    """Parameters of :func:`estimate_depth` (the ``estimate_depth`` stage)."""

    downscale: int = param(2, "the sweep runs at 1/downscale of the image size (1 = full resolution)", minimum=1)
    num_planes: int = param(64, "depth hypotheses per plane family, uniform in inverse depth (coarse sweep)", minimum=2)
    window: int = param(5, "ZNCC window side (pixels at the working resolution, odd; larger fattens depth edges)",
                        minimum=1)
    top_k: int = param(3, "per pixel and plane, the mean of the best top_k neighbour costs is the cost", minimum=1)
    max_neighbours: int = param(8, "at most this many of the selected neighbours are used", minimum=1)
    slant_deg: float = param(0.0, "> 0: also sweep 4 plane families tilted by this angle about camera x and y")
    max_cost: float = param(0.5, "valid only where the aggregated cost 1 - ZNCC is below this")
    min_rel_std: float = param(0.01, "valid only where local std / local mean of the luminance exceeds this")
    plane_chunk: int = param(16, "planes processed together (memory / speed trade-off)", minimum=1)
    coarse_factor: int = param(2, "the full sweep runs at 1/(downscale * coarse_factor); refinement at 1/downscale",
                               minimum=1)
    refine_steps: int = param(4, "refinement: 2 * refine_steps + 1 per-pixel hypotheses (0 = off)", minimum=0)
    refine_range: float = param(1.5, "refinement hypotheses span +-this many coarse plane steps in inverse depth")
    edge_rel_depth: float = param(0.02, "upsampling and normals: neighbours differing by more are a depth edge")
    normal_radius: int = param(2, "normals from depth differences over +-this many working pixels (box-smoothed)",
                               minimum=1)


def _box(x, k: int):
    """Mean over a k x k window (separable, borders averaged over the pixels inside). x: (B, C, H, W)."""
    import torch.nn.functional as F

    r = k // 2
    x = F.avg_pool2d(x, (1, k), stride=1, padding=(0, r), count_include_pad=False)
    return F.avg_pool2d(x, (k, 1), stride=1, padding=(r, 0), count_include_pad=False)


def scaled_camera(cam: Camera, downscale: int) -> Camera:
    """The camera of the image resized by 1/downscale (pixel-centre convention kept: K rows 0, 1 scaled)."""
    if downscale == 1:
        return cam
    w, h = max(1, round(cam.width / downscale)), max(1, round(cam.height / downscale))
    sx, sy = w / cam.width, h / cam.height
    K = cam.K.copy()
    K[0] *= sx
    K[1] *= sy
    return Camera(cam.name, w, h, K, cam.R, cam.t)


def _plane_normals(slant_deg: float) -> np.ndarray:
    """(F, 3) plane normals in the reference camera frame, pointing back at the camera (-z first)."""
    ns = [np.array([0.0, 0.0, -1.0])]
    if slant_deg > 0:
        s, c = math.sin(math.radians(slant_deg)), math.cos(math.radians(slant_deg))
        ns += [np.array([s, 0, -c]), np.array([-s, 0, -c]), np.array([0, s, -c]), np.array([0, -s, -c])]
    return np.stack(ns)


def _backproject(depth: np.ndarray, cam: Camera) -> np.ndarray:
    """(H, W) z (m) -> (H, W, 3) camera-frame points."""
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    pix = np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs, dtype=np.float64)], axis=-1)
    return (pix @ np.linalg.inv(cam.K).T) * depth[..., None]


def normals_from_depth(depth: np.ndarray, valid: np.ndarray, cam: Camera, edge_rel: float = 0.02,
                       radius: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """World-space unit normals (H, W, 3) facing the camera, and their (H, W) validity, from the depth map.

    The back-projected points are averaged over a (2 radius + 1)^2 box (valid pixels only; the depth noise of
    stereo makes single-pixel differences useless), then differenced over +-radius pixels. A normal is valid
    where the pixel and its four +-radius neighbours are valid and their depths differ by at most
    ``edge_rel`` (relative) per pixel of distance (no depth edge in between).
    """
    from scipy.ndimage import uniform_filter

    h, w = depth.shape
    r = max(1, int(radius))
    d = np.where(valid, depth, 0.0).astype(np.float64)
    P = _backproject(d, cam)
    k = 2 * r + 1
    wsum = uniform_filter(valid.astype(np.float64), k, mode="constant")
    Ps = np.stack([uniform_filter(P[..., i], k, mode="constant") for i in range(3)], -1)
    Ps = Ps / np.maximum(wsum, 1e-12)[..., None]
    ok = np.zeros((h, w), bool)
    if h <= 2 * r or w <= 2 * r:
        return np.zeros((h, w, 3), np.float32), ok
    c = (slice(r, h - r), slice(r, w - r))
    xa, xb = (slice(r, h - r), slice(2 * r, None)), (slice(r, h - r), slice(None, w - 2 * r))
    ya, yb = (slice(2 * r, None), slice(r, w - r)), (slice(None, h - 2 * r), slice(r, w - r))
    good = valid[c].copy()
    for sa in (xa, xb, ya, yb):
        good &= valid[sa] & (np.abs(d[sa] - d[c]) <= edge_rel * r * d[c])
    ok[c] = good
    n = np.zeros((h, w, 3))
    n[c] = np.cross(Ps[xa] - Ps[xb], Ps[ya] - Ps[yb])
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok &= norm[..., 0] > 1e-12
    n = np.where(ok[..., None], n / np.maximum(norm, 1e-12), 0.0)
    flip = np.einsum("hwk,hwk->hw", n, P) > 0  # must face the camera: n . (point - centre) < 0
    n[flip] *= -1
    n_world = n @ cam.R  # R^T n
    return np.where(ok[..., None], n_world, 0.0).astype(np.float32), ok


def upsample_depth(depth: np.ndarray, valid: np.ndarray, width: int, height: int,
                   edge_rel: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(h, w) depth at a working resolution -> (height, width): bilinear where the four source pixels are
    valid and within ``edge_rel`` of each other, else the nearest source pixel. Returns (depth, valid,
    (height, width, 2) int nearest source pixel indices (row, col)) for carrying other maps along."""
    h, w = depth.shape
    ys = (np.arange(height) + 0.5) * h / height - 0.5
    xs = (np.arange(width) + 0.5) * w / width - 0.5
    y0 = np.clip(np.floor(ys).astype(int), 0, h - 1)
    x0 = np.clip(np.floor(xs).astype(int), 0, w - 1)
    y1, x1 = np.clip(y0 + 1, 0, h - 1), np.clip(x0 + 1, 0, w - 1)
    fy = np.clip(ys - y0, 0, 1)[:, None]
    fx = np.clip(xs - x0, 0, 1)[None, :]
    d = np.where(valid, depth, 0.0)
    corners = [d[np.ix_(y0, x0)], d[np.ix_(y0, x1)], d[np.ix_(y1, x0)], d[np.ix_(y1, x1)]]
    cv = [valid[np.ix_(y0, x0)], valid[np.ix_(y0, x1)], valid[np.ix_(y1, x0)], valid[np.ix_(y1, x1)]]
    bil = (corners[0] * (1 - fx) * (1 - fy) + corners[1] * fx * (1 - fy) + corners[2] * (1 - fx) * fy
           + corners[3] * fx * fy)
    stack = np.stack(corners)
    all_valid = cv[0] & cv[1] & cv[2] & cv[3]
    smooth = all_valid & (stack.max(0) <= (1 + edge_rel) * stack.min(0))
    yn = np.clip(np.round(ys).astype(int), 0, h - 1)
    xn = np.clip(np.round(xs).astype(int), 0, w - 1)
    near_idx = np.stack(np.meshgrid(yn, xn, indexing="ij"), axis=-1)
    near_d = d[near_idx[..., 0], near_idx[..., 1]]
    near_v = valid[near_idx[..., 0], near_idx[..., 1]]
    out = np.where(smooth, bil, np.where(near_v, near_d, 0.0))
    out_valid = smooth | near_v
    return out.astype(np.float32), out_valid, near_idx


class _Level:
    """Reference and source luminance at one working resolution, with the per-pixel warp terms."""

    def __init__(self, ref_image, ref_cam, src_images, src_cams, downscale: int, window: int, dev):
        import torch

        from ..core.image_io import resize_linear

        def lum_at(img, cam):
            img = np.asarray(img, np.float32)
            lum = img @ np.array([0.2126, 0.7152, 0.0722], np.float32) if img.ndim == 3 else img
            wc = scaled_camera(cam, downscale)
            if downscale != 1:
                lum = resize_linear(lum[..., None], wc.width, wc.height)[..., 0]
            return torch.from_numpy(np.ascontiguousarray(lum)).to(dev), wc

        self.dev, self.kw = dev, window
        self.ref, self.cam = lum_at(ref_image, ref_cam)
        h, w = self.h, self.w = self.ref.shape
        ref4 = self.ref[None, None]
        mu = _box(ref4, window)
        var = (_box(ref4 * ref4, window) - mu * mu).clamp_min(0)
        self.mu_r, self.var_r = mu[0, 0], var[0, 0]
        self.rel_std = (var.sqrt() / mu.abs().clamp_min(1e-6))[0, 0].cpu().numpy()
        ys, xs = torch.meshgrid(torch.arange(h, device=dev, dtype=torch.float64) + 0.5,
                                torch.arange(w, device=dev, dtype=torch.float64) + 0.5, indexing="ij")
        pix = torch.stack([xs.ravel(), ys.ravel(), torch.ones(h * w, device=dev, dtype=torch.float64)])
        self.rays = torch.from_numpy(np.linalg.inv(self.cam.K)).to(dev) @ pix  # (3, N), z = 1
        self.r_c = np.linalg.inv(self.cam.K) @ np.array([w / 2, h / 2, 1.0])
        self.srcs = []
        for img, cam in zip(src_images, src_cams):
            sl, sc = lum_at(img, cam)
            R_rel = sc.R @ ref_cam.R.T
            t_rel = sc.t - R_rel @ ref_cam.t
            Kt = torch.from_numpy(sc.K).to(dev)
            A = (Kt @ torch.from_numpy(R_rel).to(dev) @ self.rays).float()  # (3, N)
            b = (Kt @ torch.from_numpy(t_rel).to(dev)).float()  # (3,)
            self.srcs.append((sl[None, None], A, b, sc.width, sc.height))

    def sweep(self, lam, k_top: int, min_rel_std: float):
        """(nd, N) z depth hypotheses per pixel -> (nd, h, w) aggregated cost (top-k mean of 1 - ZNCC)."""
        import torch
        import torch.nn.functional as F

        nd, h, w, dev = lam.shape[0], self.h, self.w, self.dev
        # Running sorted top-k (smallest first) by insertion: 2k elementwise ops per source, no sort.
        best = [torch.full((nd, h, w), 2.0, device=dev) for _ in range(k_top)]
        buf = torch.empty((nd, 3, h, w), device=dev)
        two = torch.tensor(2.0, device=dev)
        for s_img, A, b, sw, sh in self.srcs:
            P = torch.addcmul(b[None, :, None], lam[:, None, :], A[None])  # (nd, 3, N) homogeneous pixels
            z = P[:, 2]
            front = z > 1e-6
            zs = torch.where(front, z, torch.ones_like(z))
            u, v = P[:, 0] / zs, P[:, 1] / zs
            inside = (front & (u >= 0) & (v >= 0) & (u <= sw) & (v <= sh)).view(nd, h, w)
            grid = torch.stack([u.mul_(2.0 / sw).sub_(1.0), v.mul_(2.0 / sh).sub_(1.0)], dim=-1).view(nd, h, w, 2)
            smp = F.grid_sample(s_img.expand(nd, 1, -1, -1), grid, mode="bilinear",
                                padding_mode="border", align_corners=False)[:, 0]  # (nd, h, w)
            buf[:, 0] = smp
            torch.mul(smp, smp, out=buf[:, 1])
            torch.mul(smp, self.ref, out=buf[:, 2])
            stats = _box(buf, self.kw)
            mu_s = stats[:, 0]
            var_s = stats[:, 1].addcmul_(mu_s, mu_s, value=-1.0).clamp_min_(0)
            cov = stats[:, 2].addcmul_(mu_s, self.mu_r, value=-1.0)
            textured = var_s > (min_rel_std * 0.5) ** 2 * mu_s * mu_s
            cost = (1.0 - cov / torch.sqrt(var_s * self.var_r + 1e-20)).clamp_(0, 2)
            cost = torch.where(inside & textured, cost, two)
            prev = None
            for j in range(k_top):  # insert cost into the sorted list best[0] <= best[1] <= ...
                cj = cost if prev is None else torch.maximum(prev, cost)
                prev = best[j]
                best[j] = torch.minimum(best[j], cj)
        agg = best[0]
        for j in range(1, k_top):
            agg = agg + best[j]
        return agg / k_top


def _parabola(volume):
    """(D, h, w) costs -> (best cost, fractional index (float64), winner strictly inside)."""
    import torch

    nd = volume.shape[0]
    cmin, idx = volume.min(0)
    inner = (idx > 0) & (idx < nd - 1)
    i0 = idx.clamp(1, nd - 2)
    cm = volume.gather(0, (i0 - 1)[None])[0]
    cp = volume.gather(0, (i0 + 1)[None])[0]
    denom = cm - 2 * cmin + cp
    delta = torch.where(inner & (denom > 1e-9), 0.5 * (cm - cp) / denom.clamp_min(1e-9),
                        torch.zeros_like(denom)).clamp(-0.5, 0.5)
    return cmin, idx.double() + delta.double(), inner


def estimate_depth(ref_image: np.ndarray, ref_cam: Camera, src_images: list[np.ndarray],
                   src_cams: list[Camera], depth_min: float, depth_max: float, p: DepthParams) -> dict:
    """Plane-sweep depth of one reference view (module doc).

    The sweep over all planes runs at ``1 / (downscale * coarse_factor)`` of the image size; its depth is
    upsampled to ``1 / downscale`` and refined there with ``2 * refine_steps + 1`` per-pixel hypotheses over
    +-``refine_range`` coarse plane steps (inverse depth), then a parabola.

    ``ref_image``/``src_images``: (H, W, 3) linear RGB (or (H, W) luminance) of the cameras' sizes;
    depth range in metres (z). Returns maps of the reference camera size: ``depth`` (H, W) float32 z in
    metres (0 where invalid), ``valid`` bool, ``normal`` (H, W, 3) world-space unit normals facing the
    camera (0 where unknown), ``cost`` (H, W) best aggregated 1 - ZNCC in [0, 2] (2 where no match), and
    ``stats`` (dict of counts for the log).
    """
    import torch
    import torch.nn.functional as F

    if not (0 < depth_min < depth_max) or not np.isfinite(depth_max):
        raise PipelineError(f"view {ref_cam.name}: bad depth range [{depth_min}, {depth_max}]")
    if not src_cams:
        raise PipelineError(f"view {ref_cam.name}: no source views")
    if p.window % 2 != 1 or p.window < 3:
        raise PipelineError(f"window must be odd and >= 3, got {p.window}")
    for img, cam in zip([ref_image] + list(src_images), [ref_cam] + list(src_cams)):
        if np.asarray(img).shape[:2] != (cam.height, cam.width):
            raise PipelineError(f"view {cam.name}: image is {img.shape[1]}x{img.shape[0]}, camera "
                                f"{cam.width}x{cam.height}")
    dev = torch_device()
    src_cams, src_images = list(src_cams)[: p.max_neighbours], list(src_images)[: p.max_neighbours]
    k_top = max(1, min(p.top_k, len(src_cams)))
    coarse_f = max(1, int(p.coarse_factor))
    fine = _Level(ref_image, ref_cam, src_images, src_cams, p.downscale, p.window, dev)
    coarse = fine if coarse_f == 1 else _Level(ref_image, ref_cam, src_images, src_cams, p.downscale * coarse_f,
                                               p.window, dev)

    # 1. Plane sweep at the coarse level.
    lv = coarse
    h, w = lv.h, lv.w
    inv = torch.linspace(1.0 / depth_min, 1.0 / depth_max, p.num_planes, device=dev, dtype=torch.float64)
    step = float(inv[1] - inv[0]) if p.num_planes > 1 else -(1.0 / depth_min - 1.0 / depth_max)
    best_cost = torch.full((h, w), 2.0, device=dev)
    best_depth = torch.full((h, w), float(depth_max), device=dev, dtype=torch.float64)
    best_inner = torch.zeros((h, w), dtype=torch.bool, device=dev)
    for n_cam in _plane_normals(p.slant_deg):
        n_t = torch.from_numpy(n_cam).to(dev)
        # z depth at pixel p of the plane with normal n through z = d0 on the central ray: d0 (n.r_c) / (n.r_p)
        ratio = float(n_cam @ lv.r_c) / (n_t @ lv.rays)  # (N,)
        volume = torch.empty((p.num_planes, h, w), device=dev)
        for c0 in range(0, p.num_planes, p.plane_chunk):
            lam = (1.0 / inv[c0: c0 + p.plane_chunk])[:, None] * ratio[None]  # (nd, N)
            in_range = ((lam >= depth_min * 0.999) & (lam <= depth_max * 1.001)).view(-1, h, w)
            agg = lv.sweep(lam.float(), k_top, p.min_rel_std)
            volume[c0: c0 + len(lam)] = torch.where(in_range, agg, torch.full_like(agg, 2.0))
        cmin, fidx, inner = _parabola(volume)
        del volume
        depth = (1.0 / (inv[0] + fidx * step)) * ratio.view(h, w)
        better = cmin < best_cost
        best_cost = torch.where(better, cmin, best_cost)
        best_depth = torch.where(better, depth, best_depth)
        best_inner = torch.where(better, inner, best_inner)

    # 2. Upsample (inverse depth, bilinear) to the fine level and refine with per-pixel hypotheses.
    if fine is not coarse:
        def up(x, mode):
            return F.interpolate(x[None, None].double(),
                                 size=(fine.h, fine.w), mode=mode,
                                 **({"align_corners": False} if mode == "bilinear" else {}))[0, 0]
        inv_d = up(1.0 / best_depth, "bilinear")
        best_inner = up(best_inner, "nearest") > 0.5
        best_cost = up(best_cost, "nearest").float()
    else:
        inv_d = 1.0 / best_depth
    h, w = fine.h, fine.w
    r_n = max(0, int(p.refine_steps))
    if r_n > 0:
        spacing = abs(step) * p.refine_range / r_n
        offs = torch.arange(-r_n, r_n + 1, device=dev, dtype=torch.float64) * spacing
        inv_h = (inv_d.view(1, -1) + offs[:, None]).clamp_min(1e-9)  # (2R+1, N)
        vol = torch.cat([fine.sweep((1.0 / inv_h[i: i + p.plane_chunk]).float(), k_top, p.min_rel_std)
                         for i in range(0, len(offs), p.plane_chunk)]).view(len(offs), h, w)
        cmin, fidx, inner = _parabola(vol)
        del vol
        inv_d = (inv_d + (fidx - r_n) * spacing).clamp_min(1e-9)
        best_cost = cmin
        best_inner = best_inner & inner  # no minimum inside the refinement span: unreliable
    best_depth = 1.0 / inv_d

    cost = best_cost.cpu().numpy()
    depth = best_depth.cpu().numpy()
    textured = fine.rel_std > p.min_rel_std
    ok_cost = cost < p.max_cost
    inner = best_inner.cpu().numpy()
    in_range = (depth >= depth_min) & (depth <= depth_max)
    valid = textured & ok_cost & inner & in_range & np.isfinite(depth)
    stats = {"pixels": int(valid.size), "textureless": int((~textured).sum()),
             "high_cost": int((textured & ~ok_cost).sum()),
             "at_bound": int((textured & ok_cost & ~(inner & in_range)).sum()),
             "valid": int(valid.sum()), "working_size": [w, h], "sweep_size": [coarse.w, coarse.h]}
    depth = np.where(valid, depth, 0.0)
    n_w, n_ok = normals_from_depth(depth, valid, fine.cam, p.edge_rel_depth, p.normal_radius)
    full_d, full_v, near = upsample_depth(depth, valid, ref_cam.width, ref_cam.height, p.edge_rel_depth)
    ny, nx = near[..., 0], near[..., 1]
    full_n = np.where((full_v & n_ok[ny, nx])[..., None], n_w[ny, nx], 0.0)
    full_c = np.where(np.isfinite(cost), cost, 2.0)[ny, nx]
    return {"depth": full_d, "valid": full_v, "normal": full_n.astype(np.float32),
            "cost": full_c.astype(np.float32), "stats": stats}


# ------------------------------------------------------------------------------------ geometric filtering

@dataclass
class FilterParams:
    """Parameters of :func:`geometric_consistency` (the ``filter_depth`` stage)."""

    max_rel_depth: float = param(0.01, "|z_back - z| / z below this (forward-backward depth agreement)")
    max_reproj_px: float = param(1.0, "forward-backward reprojection error below this (pixels, reference image)")
    min_consistent: int = param(2, "keep pixels consistent with at least this many neighbours", minimum=0)
    max_neighbours: int = param(8, "at most this many of the selected neighbours are checked", minimum=1)


def geometric_consistency(ref_cam: Camera, ref_depth: np.ndarray, src_cams: list[Camera],
                          src_depths: list[np.ndarray], max_rel_depth: float = 0.01,
                          max_reproj_px: float = 1.0) -> np.ndarray:
    """(H, W) int32: for each reference pixel with depth > 0, the number of source views whose depth map
    agrees with it.

    Per source: the reference pixel's 3D point projects to (u, v) in the source; the source depth at the
    nearest pixel (0 = none) back-projects (u, v) to a 3D point, which projects back into the reference at
    (x', y') with depth z'. Consistent when |(x', y') - (x, y)| < ``max_reproj_px`` and
    |z' - z| / z < ``max_rel_depth``. ``ref_depth``/``src_depths``: z in metres of each camera's size.
    """
    h, w = ref_depth.shape
    ys, xs = np.nonzero(ref_depth > 0)
    count = np.zeros((h, w), np.int32)
    if len(ys) == 0:
        return count
    px = np.stack([xs + 0.5, ys + 0.5], axis=1).astype(np.float64)
    z = ref_depth[ys, xs].astype(np.float64)
    world = ref_cam.unproject(px, z)
    for sc, sd in zip(src_cams, src_depths):
        uv, zs = sc.project(world)
        col, row = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
        inside = (zs > 1e-9) & (col >= 0) & (row >= 0) & (col < sd.shape[1]) & (row < sd.shape[0])
        ds = np.zeros(len(z))
        ds[inside] = sd[row[inside], col[inside]]
        has = inside & (ds > 0)
        uv2, z2 = ref_cam.project(sc.unproject(uv, ds))
        err = np.linalg.norm(uv2 - px, axis=1)
        ok = has & (err < max_reproj_px) & (np.abs(z2 - z) < max_rel_depth * z)
        count[ys[ok], xs[ok]] += 1
    return count


@dataclass
class FusionParams:
    """Parameters of the ``fuse_depth`` stage (``pycolmap.stereo_fusion`` options and workspace set-up)."""

    min_num_pixels: int = param(3, "a fused point needs this many agreeing pixels (over all views)", minimum=1)
    max_reproj_error: float = param(2.0, "pixels: reprojection tolerance when collecting pixels of one point")
    max_depth_error: float = param(0.01, "relative depth tolerance (also for the overlap graph)")
    max_normal_error: float = param(10.0, "degrees between the normals of pixels of one point")
    overlap_samples: int = param(300, "pixels sampled per view to tell fusion which views overlap", minimum=1)
    num_threads: int = param(2, "fusion threads", minimum=1)
    seed: int = param(0, "seed of the overlap sampling")
