"""Vectorized torch triangle rasterizer (z-buffer, several layers at once) and bilinear lookups in many images.

Runs on the CPU or, with the tensors on a GPU, there: no loops over triangles or pixels. Pixel centres are at
(col + 0.5, row + 0.5) (docs/conventions.md); a pixel is covered by a triangle when its centre is inside it (edges
included). Triangles with a corner at or behind the near plane are dropped (not clipped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.torch_ops import take_rows

# Candidate pixels (triangles x pixels of their bounding boxes) tested per chunk: bounds the memory (~40 B each).
_CHUNK = 1 << 22


@dataclass
class Raster:
    """Result of :func:`rasterize` for ``L`` layers of ``H x W`` pixels (torch tensors, pixel-major: the layers of a
    pixel are contiguous): ``depth`` (H, W, L) float32 z (metres, 0 where empty), ``face`` (H, W, L) int64 index
    into the rasterized triangles (-1 empty); the perspective-correct barycentric weights of the faces' corners
    are computed where asked (:meth:`bary_at`)."""

    depth: object
    face: object
    triangles: _Triangles | None

    def bary_at(self, cells):
        """(N, 3) float32 barycentric weights at the cells ``cells`` (N,) int64, flat indices into (H, W, L)
        (pixel * L + layer); 0 where a cell is empty."""
        import torch

        f = torch.index_select(self.face.view(-1), 0, cells)
        out = torch.zeros((len(cells), 3), device=self.face.device)
        hit = torch.nonzero(f >= 0).squeeze(1)
        if len(hit):
            tri = self.triangles
            t = torch.index_select(tri.local, 0, torch.index_select(f, 0, hit))
            pix = torch.div(torch.index_select(cells, 0, hit), self.face.shape[2], rounding_mode="floor")
            out.index_copy_(0, hit, tri.bary(t, pix, self.face.shape[1]))
        return out

    @property
    def bary(self):
        """(H, W, L, 3) the weights of every cell (:meth:`bary_at`)."""
        import torch

        return self.bary_at(torch.arange(self.face.numel(), device=self.face.device)).view(*self.face.shape, 3)


def rasterize(xy, z, layer, n_layers: int, width: int, height: int, near: float = 1e-3) -> Raster:
    """Z-buffer the triangles with corner pixel coordinates ``xy`` (F, 3, 2) and depths ``z`` (F, 3) (metres along
    the camera axis) into layer ``layer`` (F,) int64 in [0, n_layers) of an image of ``width`` x ``height``.

    One ``scatter_reduce`` (amin) per chunk into an int64 z-buffer that packs each candidate's depth (its float32
    bits, which order as the depths do for positive values) above the triangle's index: the nearest triangle of
    a pixel wins, among equal depths always the same one. The barycentric weights are computed at the end, for
    the winners where asked (:meth:`Raster.bary_at`)."""
    import torch

    dev = xy.device
    n_cells = n_layers * width * height
    best = torch.full((n_cells,), _EMPTY, dtype=torch.int64, device=dev)
    tri = _Triangles(xy, z, layer, n_layers, width, height, near) if len(xy) else None
    if tri is not None:
        for m, start, stop in tri.buckets():
            per = max(1, _CHUNK // (m * m))
            for s in range(start, stop, per):
                _raster_chunk(tri, s, min(s + per, stop), m, width * n_layers, n_layers, best)
    covered = torch.nonzero(best != _EMPTY).squeeze(1)
    won = torch.index_select(best, 0, covered)
    t = won & 0xFFFFFFFF  # the winners' indices into tri
    depth = torch.zeros(n_cells, device=dev).index_copy_(0, covered, (won >> 32).to(torch.int32).view(torch.float32))
    face = torch.full((n_cells,), -1, dtype=torch.int64, device=dev)
    if len(covered):
        face.index_copy_(0, covered, torch.index_select(tri.fid, 0, t))
    return Raster(depth.view(height, width, n_layers), face.view(height, width, n_layers), tri)


# The empty cell of the packed (depth bits << 32 | triangle) z-buffer: above every packed value.
_EMPTY = (1 << 63) - 1


class _Triangles:
    """The triangles to rasterize (a pixel centre in their bounding box, in front of the near plane, finite, not
    degenerate), ordered by bucket (log2 of the bounding box's side, stable), each in the coordinates of its
    bounding box's first pixel (``x0``, ``y0``) so that the edge functions stay accurate in float32 far from the
    image origin. Per triangle (F,): ``fid`` (its index in the input; ``local`` the inverse), ``nx``, ``ny`` (the
    box in pixels), ``base`` (the flat cell of the box's first pixel and the triangle's layer), ``edge`` six (F,):
    the coefficients (a0, b0, c0, a1, b1, c1) of the barycentric weights w_i = a_i + b_i x + c_i y at local pixel
    coordinates (x, y); ``inv_z`` three (F,): the corners' 1 / z."""

    def __init__(self, xy, z, layer, n_layers: int, width: int, height: int, near: float):
        import torch

        x, y = xy[..., 0], xy[..., 1]

        def lo(v):
            return torch.minimum(torch.minimum(v[:, 0], v[:, 1]), v[:, 2])

        def hi(v):
            return torch.maximum(torch.maximum(v[:, 0], v[:, 1]), v[:, 2])

        x0 = torch.ceil(lo(x) - 0.5).clamp(min=0)
        y0 = torch.ceil(lo(y) - 0.5).clamp(min=0)
        nx = torch.floor(hi(x) - 0.5).clamp(max=width - 1) - x0 + 1
        ny = torch.floor(hi(y) - 0.5).clamp(max=height - 1) - y0 + 1
        area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
        keep = (nx > 0) & (ny > 0) & (lo(z) > near) & (area.abs() > 1e-12)
        keep &= torch.isfinite(xy).view(-1, 6).all(1)
        f = torch.nonzero(keep).squeeze(1)
        bucket = torch.ceil(torch.log2(torch.maximum(nx, ny)[f])).long()
        order = torch.argsort(bucket, stable=True)
        self.fid = f = torch.index_select(f, 0, order)
        self.n_input, self._local = len(xy), None
        self.counts = torch.bincount(bucket, minlength=1).tolist()
        pick = torch.index_select
        x0, y0, self.nx, self.ny, a = (pick(v, 0, f) for v in (x0, y0, nx, ny, area))
        X = [pick(x[:, i], 0, f) - x0 for i in range(3)]  # local corner coordinates
        Y = [pick(y[:, i], 0, f) - y0 for i in range(3)]
        # w_i (x, y) = ((X_j - x) (Y_k - y) - (X_k - x) (Y_j - y)) / area, (i, j, k) = (0, 1, 2), (1, 2, 0)
        a = 1.0 / a
        self.edge = [c for j, k in ((1, 2), (2, 0)) for c in
                     ((X[j] * Y[k] - X[k] * Y[j]) * a, (Y[j] - Y[k]) * a, (X[k] - X[j]) * a)]
        self.inv_z = [1.0 / pick(z[:, i], 0, f) for i in range(3)]
        self.x0, self.y0 = x0, y0
        self.base = (y0.long() * width + x0.long()) * n_layers + pick(layer, 0, f)

    @property
    def local(self):
        """(F_input,) int64: each input triangle's index here (-1: not rasterized); built on first use (only the
        barycentric weights need it)."""
        import torch

        if self._local is None:
            dev = self.fid.device
            self._local = torch.full((self.n_input,), -1, dtype=torch.int64, device=dev).index_copy_(
                0, self.fid, torch.arange(len(self.fid), device=dev))
        return self._local

    def buckets(self):
        """(m, start, stop) per non-empty bucket: the triangles start:stop have bounding boxes of side <= m."""
        start = 0
        for b, n in enumerate(self.counts):
            if n:
                yield 1 << b, start, start + n
            start += n

    def weights(self, coeffs, px, py):
        """Barycentric weights w0, w1, w2 from ``coeffs`` (six tensors, :attr:`edge` or a part of it, broadcast
        with ``px``, ``py``) at local pixel-centre coordinates ``px``, ``py``."""
        import torch

        a0, b0, c0, a1, b1, c1 = coeffs
        w0 = torch.addcmul(torch.addcmul(a0, b0, px), c0, py)
        w1 = torch.addcmul(torch.addcmul(a1, b1, px), c1, py)
        return w0, w1, (1.0 - w0).sub_(w1)

    def bary(self, t, pix, width: int):
        """(P, 3) perspective-correct barycentric weights of the triangles ``t`` (P,) at the pixels ``pix`` (P,)
        (flat indices within a layer)."""
        import torch

        pick = torch.index_select
        py = torch.div(pix, width, rounding_mode="floor")
        px = (pix - py * width).float() - pick(self.x0, 0, t) + 0.5
        py = py.float() - pick(self.y0, 0, t) + 0.5
        w = self.weights([pick(c, 0, t) for c in self.edge], px, py)
        w = torch.stack([wi.clamp_(min=0).mul_(pick(iz, 0, t)) for wi, iz in zip(w, self.inv_z)], 1)
        return w / w.sum(1, keepdim=True)


def _raster_chunk(tri: _Triangles, start: int, stop: int, m: int, row: int, n_layers: int, best) -> None:
    """The triangles ``start:stop`` of ``tri`` (bounding boxes of side <= ``m``) into the packed z-buffer ``best``
    ((H, W, L) flat; ``row`` = W L cells per image row): one candidate per triangle and pixel of its m x m box,
    kept where the pixel centre is inside (edges included)."""
    import torch

    dev = best.device
    part = slice(start, stop)
    off = torch.arange(m, device=dev)
    oy, ox = torch.meshgrid(off, off, indexing="ij")
    ox, oy = ox.reshape(1, -1), oy.reshape(1, -1)
    w = tri.weights([c[part, None] for c in tri.edge], ox + 0.5, oy + 0.5)  # (T, m^2) each
    eps = -1e-6
    inside = w[0] >= eps
    inside &= w[1] >= eps
    inside &= w[2] >= eps
    if m > 1:
        inside &= ox < tri.nx[part, None]
        inside &= oy < tri.ny[part, None]
    idx = torch.nonzero(inside.view(-1)).squeeze(1)
    if len(idx) == 0:
        return
    pick = torch.index_select
    shift = 2 * (m.bit_length() - 1)  # m * m = 1 << shift
    r = idx >> shift
    # 1 / z interpolated with the weights clamped to >= 0 (pixel centres on an edge), as in bary()
    inv = sum(pick(wi.view(-1), 0, idx).clamp_(min=0).mul_(pick(iz[part], 0, r)) for wi, iz in zip(w, tri.inv_z))
    packed = ((1.0 / inv).view(torch.int32).to(torch.int64) << 32) | (r + start)
    key = pick(tri.base[part], 0, r)
    if m > 1:
        key += pick((oy * row + ox * n_layers).view(-1), 0, idx & ((1 << shift) - 1))
    best.scatter_reduce_(0, key, packed, reduce="amin")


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
        ``y`` (N,) (pixel centres at +0.5). The texel rows are gathered by ``take_rows`` (NumPy on the CPU: 1.8x
        faster than ``index_select`` for a million rows of 3 from 42 images of 640x480)."""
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
            return take_rows(self.flat, o + cy * w + cx)

        return ((1 - ax) * (1 - ay) * at(ix, iy) + ax * (1 - ay) * at(ix + 1, iy)
                + (1 - ax) * ay * at(ix, iy + 1) + ax * ay * at(ix + 1, iy + 1))
