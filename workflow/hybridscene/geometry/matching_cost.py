"""Multi-view matching cost of per-pixel depth hypotheses at one working resolution (torch, CPU or CUDA).

Used by the plane sweep (:mod:`.plane_sweep`) and by PatchMatch-style propagation (:mod:`.patch_match`). A
hypothesis *layer* is one z depth per reference pixel; its cost at a pixel is computed over a window in which
every pixel takes its own depth of the same layer, so a layer that is one plane (the sweep) is scored like a
plane, and a layer that is a smooth field of slanted planes (propagation) is scored on that slanted surface.

Per source view the cost is ``1 - ZNCC`` over a ``window`` x ``window`` box (separable ``avg_pool2d``) on
Rec. 709 luminance of the linear images (invariant to per-view gain and offset), plus, when the sources' depth
maps are given, ``geom_weight * min(e, geom_max_px)`` with ``e`` the forward-backward reprojection error
(reference pixels) through the source's depth map (COLMAP's geometric consistency term). The per-pixel cost of a
layer is the mean of the ``top_k`` smallest source costs (robust to occlusion and to sources that do not see the
pixel), kept in a running sorted buffer so memory does not grow with the number of sources.

Everything is in the metric frame of a ``cameras.json`` (metres, docs/conventions.md cameras).
"""

from __future__ import annotations

import numpy as np

from ..core.cameras import Camera
from ..core.colour import luminance
from ..core.pixels import pixel_grid

NO_MATCH = 2.0  # the photometric cost of a pixel with no usable source (1 - ZNCC is in [0, 2])


def box_mean(x, k: int):
    """Mean over a k x k window (separable, borders averaged over the pixels inside). x: (B, C, H, W)."""
    import torch.nn.functional as F

    r = k // 2
    x = F.avg_pool2d(x, (1, k), stride=1, padding=(0, r), count_include_pad=False)
    return F.avg_pool2d(x, (k, 1), stride=1, padding=(r, 0), count_include_pad=False)


def parabola_min(volume):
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


class MatchLevel:
    """Reference and source luminance at one working resolution (``1 / downscale`` of the camera size), the
    per-pixel warp terms, and optionally the sources' depth maps for the geometric term.

    ``ref_image``/``src_images``: (H, W, 3) linear RGB or (H, W) luminance of the cameras' sizes.
    ``src_depths``: None, or per source an (H, W) z map in metres (0 = invalid) of that camera's size.
    Attributes: ``h, w`` working size; ``cam`` the reference camera at that size; ``rays`` (3, h * w) float64
    camera-frame rays with z = 1 (row-major pixels); ``rel_std`` (h, w) numpy local std / mean of the luminance.
    """

    def __init__(self, ref_image, ref_cam: Camera, src_images, src_cams: list[Camera], downscale: int,
                 window: int, dev, src_depths=None):
        import torch

        from ..core.image_io import resize_linear

        def lum_at(img, cam):
            img = np.asarray(img, np.float32)
            lum = luminance(img) if img.ndim == 3 else img
            wc = cam.scaled(downscale)
            if downscale != 1:
                lum = resize_linear(lum[..., None], wc.width, wc.height)[..., 0]
            return torch.from_numpy(np.ascontiguousarray(lum)).to(dev), wc

        self.dev, self.kw = dev, window
        self.ref, self.cam = lum_at(ref_image, ref_cam)
        h, w = self.h, self.w = self.ref.shape
        ref4 = self.ref[None, None]
        mu = box_mean(ref4, window)
        var = (box_mean(ref4 * ref4, window) - mu * mu).clamp_min(0)
        self.mu_r, self.var_r = mu[0, 0], var[0, 0]
        self.rel_std = (var.sqrt() / mu.abs().clamp_min(1e-6))[0, 0].cpu().numpy()
        centres = torch.from_numpy(pixel_grid(w, h).T.copy()).to(dev)  # (2, N) pixel centres (x, y), row-major
        self.pix = centres.float()
        pix = torch.cat([centres, torch.ones((1, h * w), device=dev, dtype=torch.float64)])
        K_inv = np.linalg.inv(self.cam.K)
        self.rays = torch.from_numpy(K_inv).to(dev) @ pix  # (3, N), z = 1
        self.r_c = K_inv @ np.array([w / 2, h / 2, 1.0])
        self.srcs = []
        for i, (img, cam) in enumerate(zip(src_images, src_cams)):
            sl, sc = lum_at(img, cam)
            R_rel = sc.R @ ref_cam.R.T
            t_rel = sc.t - R_rel @ ref_cam.t
            Kt = torch.from_numpy(sc.K).to(dev)
            A = (Kt @ torch.from_numpy(R_rel).to(dev) @ self.rays).float()  # (3, N)
            b = (Kt @ torch.from_numpy(t_rel).to(dev)).float()  # (3,)
            back = None
            if src_depths is not None:
                # source pixel (u, v) at depth d -> reference homogeneous pixel: d * M [u, v, 1] + m
                M = self.cam.K @ R_rel.T @ np.linalg.inv(sc.K)
                m = -self.cam.K @ R_rel.T @ t_rel
                d = np.asarray(src_depths[i], np.float32)
                if downscale != 1:  # nearest: depth must not be blended across edges
                    ys = ((np.arange(sc.height) + 0.5) * d.shape[0] / sc.height).astype(int)
                    xs = ((np.arange(sc.width) + 0.5) * d.shape[1] / sc.width).astype(int)
                    d = d[np.ix_(ys, xs)]
                back = (torch.from_numpy(np.ascontiguousarray(d)).to(dev)[None, None],
                        torch.from_numpy(M).float().to(dev), torch.from_numpy(m).float().to(dev))
            self.srcs.append((sl[None, None], A, b, sc.width, sc.height, back))

    def cost(self, lam, k_top: int, min_rel_std: float, geom_weight: float = 0.0, geom_max_px: float = 3.0):
        """(nd, h * w) z depth hypotheses (metres) -> (nd, h, w) aggregated cost (module doc).

        The geometric term is added only where the level has source depth maps and ``geom_weight > 0``; a
        source whose depth map has no depth at the projected pixel adds ``geom_weight * geom_max_px``."""
        import torch
        import torch.nn.functional as F

        nd, h, w, dev = lam.shape[0], self.h, self.w, self.dev
        # Running sorted top-k (smallest first) by insertion: 2k elementwise ops per source, no sort.
        best = [torch.full((nd, h, w), NO_MATCH, device=dev) for _ in range(k_top)]
        buf = torch.empty((nd, 3, h, w), device=dev)
        no_match = torch.tensor(NO_MATCH, device=dev)
        use_geom = geom_weight > 0
        for s_img, A, b, sw, sh, back in self.srcs:
            u, v, front, grid = self._project(lam, A, b, sw, sh)
            inside = (front & (u >= 0) & (v >= 0) & (u <= sw) & (v <= sh)).view(nd, h, w)
            smp = F.grid_sample(s_img.expand(nd, 1, -1, -1), grid, mode="bilinear",
                                padding_mode="border", align_corners=False)[:, 0]  # (nd, h, w)
            buf[:, 0] = smp
            torch.mul(smp, smp, out=buf[:, 1])
            torch.mul(smp, self.ref, out=buf[:, 2])
            stats = box_mean(buf, self.kw)
            mu_s = stats[:, 0]
            var_s = stats[:, 1].addcmul_(mu_s, mu_s, value=-1.0).clamp_min_(0)
            cov = stats[:, 2].addcmul_(mu_s, self.mu_r, value=-1.0)
            textured = var_s > (min_rel_std * 0.5) ** 2 * mu_s * mu_s
            cost = (1.0 - cov / torch.sqrt(var_s * self.var_r + 1e-20)).clamp_(0, 2)
            cost = torch.where(inside & textured, cost, no_match)
            if use_geom and back is not None:
                cost = cost + geom_weight * self._reprojection_error(back, grid, u, v, nd, geom_max_px)
            prev = None
            for j in range(k_top):  # insert cost into the sorted list best[0] <= best[1] <= ...
                cj = cost if prev is None else torch.maximum(prev, cost)
                prev = best[j]
                best[j] = torch.minimum(best[j], cj)
        agg = best[0]
        for j in range(1, k_top):
            agg = agg + best[j]
        return agg / k_top

    def consistent_sources(self, z, max_px: float):
        """(h, w) int: for the z depth field ``z`` (h, w) (metres), the number of sources whose depth map agrees
        within ``max_px`` reference pixels of forward-backward reprojection error (0 without depth maps)."""
        import torch

        lam = z.reshape(1, -1).float()
        count = torch.zeros((self.h, self.w), dtype=torch.int32, device=self.dev)
        for _, A, b, sw, sh, back in self.srcs:
            if back is None:
                continue
            u, v, _, grid = self._project(lam, A, b, sw, sh)
            err = self._reprojection_error(back, grid, u, v, 1, 2 * max_px)[0]
            count += (err < max_px).int()
        return count

    def _project(self, lam, A, b, sw: int, sh: int):
        """(nd, N) z hypotheses through one source's warp terms -> source pixel coordinates u, v (nd, N), ``front``
        (nd, N) bool (in front of the source) and the (nd, h, w, 2) ``grid_sample`` grid."""
        import torch

        P = torch.addcmul(b[None, :, None], lam[:, None, :], A[None])  # (nd, 3, N) homogeneous pixels
        z = P[:, 2]
        front = z > 1e-6
        zs = torch.where(front, z, torch.ones_like(z))
        u, v = P[:, 0] / zs, P[:, 1] / zs
        grid = torch.stack([u * (2.0 / sw) - 1.0, v * (2.0 / sh) - 1.0], dim=-1).view(lam.shape[0], self.h, self.w, 2)
        return u, v, front, grid

    def _reprojection_error(self, back, grid, u, v, nd: int, max_px: float):
        """(nd, h, w) min(forward-backward reprojection error in reference pixels, max_px) through one source's
        depth map (``back`` = (depth (1, 1, hs, ws), M (3, 3), m (3,)); ``grid``/``u``/``v``: the projections)."""
        import torch
        import torch.nn.functional as F

        depth, M, m = back
        h, w = self.h, self.w
        ds = F.grid_sample(depth.expand(nd, 1, -1, -1), grid, mode="nearest", padding_mode="zeros",
                           align_corners=False)[:, 0].reshape(nd, -1)  # (nd, N)
        q = (ds[:, None] * (M[None] @ torch.stack([u, v, torch.ones_like(u)], 1))) + m[None, :, None]
        qz = q[:, 2]
        ok = (ds > 0) & (qz > 1e-6)
        qz = torch.where(ok, qz, torch.ones_like(qz))
        err = torch.hypot(q[:, 0] / qz - self.pix[0], q[:, 1] / qz - self.pix[1])
        return torch.where(ok, err.clamp_max(max_px), torch.full_like(err, max_px)).view(nd, h, w)
