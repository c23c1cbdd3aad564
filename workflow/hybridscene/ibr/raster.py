"""Vectorized torch triangle rasterizer (z-buffer, several layers at once) and bilinear lookups in many images.

Runs on the CPU or, with the tensors on a GPU, there: no loops over triangles or pixels. Pixel centres are at
(col + 0.5, row + 0.5) (docs/conventions.md); a pixel is covered by a triangle when its centre is inside it (edges
included). Triangles with a corner at or behind the near plane are dropped (not clipped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Candidate pixels (triangles x pixels of their bounding boxes) tested per chunk: bounds the memory (~40 B each).
_CHUNK = 1 << 22


@dataclass
class Raster:
    """Result of :func:`rasterize` for ``L`` layers of ``H x W`` pixels (torch tensors): ``depth`` (L, H, W) float32
    z (metres, 0 where empty), ``face`` (L, H, W) int64 index into the rasterized triangles (-1 empty), ``bary``
    (L, H, W, 3) float32 perspective-correct barycentric weights of the face's corners."""

    depth: object
    face: object
    bary: object


def rasterize(xy, z, layer, n_layers: int, width: int, height: int, near: float = 1e-3) -> Raster:
    """Z-buffer the triangles with corner pixel coordinates ``xy`` (F, 3, 2) and depths ``z`` (F, 3) (metres along
    the camera axis) into layer ``layer`` (F,) int64 in [0, n_layers) of an image of ``width`` x ``height``."""
    import torch

    dev = xy.device
    n_pix = width * height
    zbuf = torch.full((n_layers * n_pix,), float("inf"), device=dev)
    fbuf = torch.full((n_layers * n_pix,), -1, dtype=torch.int64, device=dev)
    bbuf = torch.zeros((n_layers * n_pix, 3), device=dev)
    if len(xy):
        x, y = xy[..., 0], xy[..., 1]
        x0 = torch.ceil(x.min(1).values - 0.5).clamp(min=0)
        x1 = torch.floor(x.max(1).values - 0.5).clamp(max=width - 1)
        y0 = torch.ceil(y.min(1).values - 0.5).clamp(min=0)
        y1 = torch.floor(y.max(1).values - 0.5).clamp(max=height - 1)
        nx, ny = (x1 - x0 + 1), (y1 - y0 + 1)
        area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
        keep = (nx > 0) & (ny > 0) & (z.min(1).values > near) & (area.abs() > 1e-12)
        keep &= torch.isfinite(xy).all(2).all(1)
        fid = torch.nonzero(keep).squeeze(1)
        cand = torch.zeros_like(fbuf)
        side = torch.maximum(nx[fid], ny[fid]).long()
        # Buckets of bounding-box side 1, 2, 4, ...: each triangle tests side^2 candidate pixels of its bucket.
        bucket = torch.ceil(torch.log2(side.float())).long()
        for b in torch.unique(bucket).tolist():
            m = 1 << b
            sel = fid[bucket == b]
            per = max(1, _CHUNK // (m * m))
            for s in range(0, len(sel), per):
                _raster_chunk(sel[s:s + per], m, xy, z, layer, x0, y0, nx, ny, area, width, n_pix, zbuf, fbuf, bbuf,
                              cand)
    empty = ~torch.isfinite(zbuf)
    zbuf = torch.where(empty, torch.zeros_like(zbuf), zbuf)
    return Raster(zbuf.view(n_layers, height, width), fbuf.view(n_layers, height, width),
                  bbuf.view(n_layers, height, width, 3))


def _raster_chunk(f, m, xy, z, layer, x0, y0, nx, ny, area, width, n_pix, zbuf, fbuf, bbuf, cand):
    import torch

    dev = xy.device
    off = torch.arange(m, device=dev)
    oy, ox = torch.meshgrid(off, off, indexing="ij")
    ox, oy = ox.reshape(1, -1).float(), oy.reshape(1, -1).float()
    px = x0[f, None] + ox
    py = y0[f, None] + oy
    inside = (ox < nx[f, None]) & (oy < ny[f, None])
    cx, cy = px + 0.5, py + 0.5
    X, Y = xy[f, :, 0], xy[f, :, 1]
    a = area[f, None]
    w0 = ((X[:, 1:2] - cx) * (Y[:, 2:3] - cy) - (X[:, 2:3] - cx) * (Y[:, 1:2] - cy)) / a
    w1 = ((X[:, 2:3] - cx) * (Y[:, 0:1] - cy) - (X[:, 0:1] - cx) * (Y[:, 2:3] - cy)) / a
    w2 = 1.0 - w0 - w1
    eps = -1e-6
    inside &= (w0 >= eps) & (w1 >= eps) & (w2 >= eps)
    r, c = torch.nonzero(inside, as_tuple=True)
    if len(r) == 0:
        return
    zf = z[f[r]]
    w = torch.stack([w0[r, c], w1[r, c], w2[r, c]], 1).clamp(min=0)
    inv = (w / zf).sum(1)
    depth = 1.0 / inv
    bary = (w / zf) / inv[:, None]
    key = layer[f[r]] * n_pix + py[r, c].long() * width + px[r, c].long()
    zbuf.scatter_reduce_(0, key, depth, reduce="amin")
    win = torch.nonzero(depth <= zbuf[key]).squeeze(1)
    kw = key[win]
    # One candidate per pixel among equal depths: face and weights are written from the same one.
    cand[kw] = win
    pick = cand[kw]
    fbuf[kw] = f[r[pick]]
    bbuf[kw] = bary[pick]


@dataclass
class ImageStack:
    """Images of several views in one flat (sum H_v W_v, C) float32 tensor: ``offset``, ``width``, ``height`` (V,)
    int64 tensors per view."""

    flat: object
    offset: object
    width: object
    height: object

    @staticmethod
    def of(images: list[np.ndarray], device=None) -> ImageStack:
        """Stack (H_v, W_v, C) float32 arrays (C the same for all)."""
        import torch

        sizes = [im.shape[0] * im.shape[1] for im in images]
        offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]) if images else np.zeros(0)
        flat = (torch.from_numpy(np.concatenate([im.reshape(-1, im.shape[2]) for im in images]).astype(np.float32))
                if images else torch.zeros((0, 3)))
        t = [torch.as_tensor(np.asarray(v, np.int64)) for v in
             (offset, [im.shape[1] for im in images], [im.shape[0] for im in images])]
        return ImageStack(flat.to(device), *(v.to(device) for v in t))

    def bilinear(self, view, x, y):
        """(N, C) bilinear values (border-clamped) of the images of ``view`` (N,) int64 at pixel coordinates ``x``,
        ``y`` (N,) (pixel centres at +0.5)."""
        import torch

        pick = torch.index_select  # faster than advanced indexing on the CPU
        w, h, o = pick(self.width, 0, view), pick(self.height, 0, view), pick(self.offset, 0, view)
        fx, fy = x - 0.5, y - 0.5
        ix, iy = torch.floor(fx), torch.floor(fy)
        ax, ay = (fx - ix)[:, None], (fy - iy)[:, None]
        ix, iy = ix.long(), iy.long()

        def at(cx, cy):
            cx = torch.minimum(torch.clamp(cx, min=0), w - 1)
            cy = torch.minimum(torch.clamp(cy, min=0), h - 1)
            return pick(self.flat, 0, o + cy * w + cx)

        return ((1 - ax) * (1 - ay) * at(ix, iy) + ax * (1 - ay) * at(ix + 1, iy)
                + (1 - ax) * ay * at(ix, iy + 1) + ax * ay * at(ix + 1, iy + 1))
