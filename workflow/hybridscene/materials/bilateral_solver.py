"""The fast bilateral solver (Barron and Poole 2016, "The Fast Bilateral Solver", ECCV) in torch, with analytic
gradients, as Li et al. 2020 ("Inverse Rendering for Complex Indoor Scenes") use it to refine predicted
material maps (roughness, specular) guided by the predicted diffuse albedo.

:func:`bilateral_solve` returns the pixels ``x`` that minimise, for each channel,

    lam / 2 * sum_ij W_ij (x_i - x_j)^2 + sum_i c_i (x_i - t_i)^2

with ``t`` the target, ``c`` the confidence and ``W`` the bistochastized bilateral affinity of the guide. The
problem is solved in bilateral space (``x = S^T y``):

* **grid** (:class:`BilateralGrid`): each pixel's 5-d coordinate ``(x / sigma_spatial, y / sigma_spatial,
  Y / sigma_luma, Cb / sigma_chroma, Cr / sigma_chroma)``, floored to integers, is hashed (mixed radix over
  the coordinate ranges) to one vertex per occupied cell. Splat ``S`` (pixels -> vertices) is a sum
  (``index_add``), slice ``S^T`` a gather, blur ``B`` the sum over the 5 dimensions of the ``[1, 2, 1]``
  filter between occupied neighbouring vertices (centre weight ``2 * 5``, neighbours 1; missing neighbours
  count 0). So the sigmas are bin widths of the grid (as in the papers' code), not standard deviations.
  Two guide colours more than one bin apart in luma or chroma give disconnected vertices: no smoothing
  across them (the edge-preserving property).
* **bistochastization** (:func:`bistochastize`, the paper's Sinkhorn-like iteration, 10 steps):
  ``m = S 1``, ``n <- sqrt(n * m / (B n))``, then ``m = n * (B n)`` so that ``Dm - Dn B Dn`` has the
  constant vector in its null space exactly (a constant target stays constant).
* **solve**: ``A y = b`` with ``A = lam (Dm - Dn B Dn) + diag(S c)``, ``b = S (c t)``, by conjugate gradients
  with the Jacobi preconditioner (diagonal clamped at :data:`A_DIAG_MIN`), started from ``S (c t) / S c``
  (the solution without smoothness), for ``cg_iterations`` iterations or until each channel's residual is
  below ``cg_tolerance * |b|``; all channels share ``A`` and are solved together. Output ``S^T y``. The
  smoothness term is evaluated as the graph Laplacian ``n_i sum_j n_j (y_i - y_j)`` it equals (exact for
  constants in float32, see :class:`_System`).
* **gradients** (the paper's section 4): a ``torch.autograd.Function`` whose backward solves the same system
  for the incoming gradient ``g``: ``A z = S g`` (same CG), then ``dL/dt = c * S^T z`` and
  ``dL/dc = sum over channels of t * S^T z - S^T (z * y)``. These are the gradients of the exact solution
  of the linear system, not of the truncated CG iterations (they agree when CG has converged); no gradient
  flows to the guide (Li et al. detach it too) and there is no double backward.

Units and colour space of the guide (a choice, documented here): the guide is linear RGB (3, H, W),
nominally in [0, 1] (the predicted diffuse albedo), used as given. It is converted to YCbCr with the Rec. 709
weights of the project (docs/conventions.md, "Colour"; ``Y = 0.2126 R + 0.7152 G + 0.0722 B``,
``Cb = (B - Y) / 1.8556``, ``Cr = (R - Y) / 1.5748``), then scaled by :data:`GUIDE_SCALE` = 255 with 128
added to the chroma: **sigma_luma and sigma_chroma are in 8-bit-like units of that scaled YCbCr** (a luma
bin of 8 spans 8 / 255 = 0.031 of linear luma), **sigma_spatial in pixels** of the image. This follows Li et
al.'s code (``BilateralLayer.py`` / ``BilateralGrid.py`` of lzqsd/InverseRenderingOfIndoorScene), which
multiplies its [0, 1] linear albedo prediction by 255 before the YUV conversion, so their settings
(:func:`li2020_params`) carry over unchanged; two differences: they use the BT.601 (JPEG) weights, and they
first divide the guide by its maximum over the batch (a caller that wants that divides before calling).

Confidence: ``c >= 0`` (nominally [0, 1]); :data:`CONFIDENCE_FLOOR` is added to it everywhere, so that
the system is positive definite even where the confidence is 0 over a whole disconnected part of the grid
(or everywhere). Documented fallback: where the confidence is 0, the output there is (up to the CG
iterations) the target's own bilateral average, i.e. the result for uniform confidence; never NaN.
The floor changes results elsewhere by a relative ~1e-4 and does not change the gradients' formulas.

Inputs: torch tensors (NumPy arrays are converted), all on the target's device. Computation and output are
float32, or float64 when the target is float64 (for gradient checks). NaN or Inf in any input, negative
confidence, or mismatched shapes: ``ValueError`` with the shapes received. torch is imported inside the
functions (package layering). Batches: call once per image (each image has its own grid).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from ..core.colour import REC709_WEIGHTS
from ..core.params import param

GUIDE_SCALE = 255.0  # guide YCbCr is multiplied by this: sigma_luma / sigma_chroma are in these units
CHROMA_OFFSET = 128.0  # added to the scaled Cb, Cr (JPEG convention, as Li et al.); only moves bin boundaries
DIMS = 5  # x, y, Y, Cb, Cr
BLUR_CENTRE = 2.0 * DIMS  # centre weight of the sum of the 5 [1, 2, 1] filters
BISTOCHASTIZE_ITERATIONS = 10  # as Barron and Poole's and Li et al.'s code
A_DIAG_MIN = 1e-5  # Jacobi preconditioner: diagonal of A clamped at this (Li et al.'s A_diag_min)
CONFIDENCE_FLOOR = 1e-4  # added to the confidence: positive definite A, finite output for zero confidence
_MAX_KEY = 2 ** 62  # the mixed-radix hash of the grid coordinates must stay below this (int64)


@dataclass
class BilateralParams:
    """Parameters of :func:`bilateral_solve` (defaults: Li et al. 2020's roughness setting)."""

    sigma_luma: float = param(8.0, "bilateral grid bin width in luma, in units of the guide's YCbCr x 255",
                              exclusive_minimum=0)
    sigma_chroma: float = param(2.0, "bilateral grid bin width in chroma (Cb, Cr), in units of YCbCr x 255",
                                exclusive_minimum=0)
    sigma_spatial: float = param(8.0, "bilateral grid bin width in image x and y, in pixels", exclusive_minimum=0)
    lam: float = param(300.0, "weight of the smoothness term against the confidence-weighted data term",
                       minimum=0)
    cg_iterations: int = param(10, "at most this many preconditioned conjugate-gradient iterations (forward and "
                               "backward each)", minimum=1)
    cg_tolerance: float = param(1e-5, "CG stops early once every channel's residual is below this times |b| "
                                "(0: always run cg_iterations)", minimum=0)


def li2020_params(kind: str) -> BilateralParams:
    """Li et al. 2020's settings (their code's ``BilateralLayer`` modes): ``"roughness"``: sigma
    luma/chroma/spatial 8/2/8, lambda 300, 10 CG iterations; ``"albedo"``: 8/2/7, lambda 200, 12 iterations.
    Both with their CG tolerance 1e-5. A fresh instance per call."""
    settings = {"roughness": (8.0, 2.0, 8.0, 300.0, 10), "albedo": (8.0, 2.0, 7.0, 200.0, 12)}
    if kind not in settings:
        raise ValueError(f"li2020_params: kind must be one of {sorted(settings)}, got {kind!r}")
    luma, chroma, spatial, lam, iterations = settings[kind]
    return BilateralParams(sigma_luma=luma, sigma_chroma=chroma, sigma_spatial=spatial, lam=lam,
                           cg_iterations=iterations)


def guide_ycbcr(guide):
    """(3, H, W) linear RGB -> (3, H, W) Y, Cb, Cr (Rec. 709 weights) scaled by :data:`GUIDE_SCALE`, chroma
    offset by :data:`CHROMA_OFFSET` (so [0, 1] RGB gives Y in [0, 255], Cb and Cr in [0.5, 255.5])."""
    wr, wg, wb = (float(w) for w in REC709_WEIGHTS)
    r, g, b = guide[0], guide[1], guide[2]
    y = wr * r + wg * g + wb * b
    cb = (b - y) / (2 * (1 - wb))
    cr = (r - y) / (2 * (1 - wr))
    import torch

    return torch.stack([y * GUIDE_SCALE, cb * GUIDE_SCALE + CHROMA_OFFSET, cr * GUIDE_SCALE + CHROMA_OFFSET])


class BilateralGrid:
    """The bilateral grid of a guide image: splat, blur, slice (see the module docstring).

    ``guide``: (3, H, W) linear RGB tensor; sigmas as in :class:`BilateralParams`; ``dtype``: the dtype of
    the vectors it filters. Attributes: ``vertex`` (H * W,) int64, the vertex of each pixel (row-major);
    ``n_vertices``; ``pairs`` (2, E) int64, ordered pairs of neighbouring vertices (symmetric)."""

    def __init__(self, guide, sigma_luma: float, sigma_chroma: float, sigma_spatial: float, dtype=None):
        import torch

        _, h, w = guide.shape
        device = guide.device
        ycc = guide_ycbcr(guide.detach().to(torch.float64))
        rows = torch.arange(h, device=device, dtype=torch.float64)[:, None].expand(h, w)
        cols = torch.arange(w, device=device, dtype=torch.float64)[None, :].expand(h, w)
        coords = torch.stack([cols / sigma_spatial, rows / sigma_spatial, ycc[0] / sigma_luma,
                              ycc[1] / sigma_chroma, ycc[2] / sigma_chroma]).reshape(DIMS, -1)
        coords = torch.floor(coords)
        lo, hi = coords.min(dim=1).values, coords.max(dim=1).values
        extent = hi - lo + 3  # one free cell each side: the +-1 neighbour of a cell never aliases another
        if float(torch.prod(extent)) >= _MAX_KEY:
            raise ValueError(f"bilateral grid of {extent.tolist()} cells is too large to hash (guide values "
                             f"range over {ycc.amin(dim=(1, 2)).tolist()}..{ycc.amax(dim=(1, 2)).tolist()} in "
                             f"YCbCr x {GUIDE_SCALE}); expected a guide in about [0, 1]")
        extent = extent.to(torch.int64)
        stride = torch.ones(DIMS, dtype=torch.int64, device=device)
        stride[1:] = torch.cumprod(extent[:-1], dim=0)
        keys = ((coords - lo[:, None] + 1).to(torch.int64) * stride[:, None]).sum(0)
        unique, self.vertex = torch.unique(keys, sorted=True, return_inverse=True)
        self.n_vertices = int(unique.numel())
        index = torch.arange(self.n_vertices, device=device)
        pairs = []
        for d in range(DIMS):
            for offset in (-1, 1):
                neighbour = unique + offset * stride[d]
                at = torch.searchsorted(unique, neighbour).clamp(max=self.n_vertices - 1)
                found = unique[at] == neighbour
                pairs.append(torch.stack([index[found], at[found]]))
        self.pairs = torch.cat(pairs, dim=1)
        self.dtype = dtype if dtype is not None else torch.float32

    def splat(self, x):
        """(H * W, ...) pixel values -> (V, ...) sums per vertex."""
        import torch

        out = torch.zeros((self.n_vertices,) + tuple(x.shape[1:]), dtype=x.dtype, device=x.device)
        return out.index_add_(0, self.vertex, x)

    def slice(self, y):
        """(V, ...) vertex values -> (H * W, ...) the value of each pixel's vertex (the transpose of splat)."""
        return y[self.vertex]

    def neighbour_sum(self, y):
        """(V, ...) -> (V, ...): the sum over each vertex's occupied +-1 neighbours in the 5 dimensions."""
        return y.new_zeros(y.shape).index_add_(0, self.pairs[0], y[self.pairs[1]])

    def blur(self, y):
        """(V, ...) -> (V, ...): ``B y``, the sum of the 5 ``[1, 2, 1]`` filters: ``2 * 5 * y`` plus the
        neighbour sum."""
        return BLUR_CENTRE * y + self.neighbour_sum(y)


def bistochastize(grid: BilateralGrid, iterations: int = BISTOCHASTIZE_ITERATIONS):
    """Barron and Poole's normalisation: ((V,) m, (V,) n) with ``n * (B n) = m``, ``m`` close to ``S 1``.

    ``n`` is iterated as ``n <- sqrt(n * m / (B n))`` from ones with ``m = S 1``; ``m`` is then set to
    ``n * (B n)`` so that ``Dm - Dn B Dn`` annihilates constants exactly, whatever the iteration count."""
    import torch

    m = grid.splat(torch.ones(grid.vertex.shape[0], dtype=grid.dtype, device=grid.vertex.device))
    n = torch.ones_like(m)
    for _ in range(iterations):
        n = torch.sqrt(n * m / grid.blur(n))
    return n * grid.blur(n), n


def _pcg(apply_a, b, x0, inv_diag, iterations: int, tolerance: float):
    """Jacobi-preconditioned conjugate gradients on (V, C) right-hand sides sharing the matrix ``apply_a``;
    each channel stops once its residual norm is at most ``tolerance * |b|`` (0-safe divisions)."""
    import torch

    tiny = torch.finfo(b.dtype).tiny
    x = x0.clone()
    r = b - apply_a(x)
    z = inv_diag[:, None] * r
    p = z.clone()
    rz = (r * z).sum(0)
    threshold = tolerance * torch.linalg.vector_norm(b, dim=0)
    for _ in range(iterations):
        active = torch.linalg.vector_norm(r, dim=0) > threshold
        if not bool(active.any()):
            break
        ap = apply_a(p)
        pap = (p * ap).sum(0)
        alpha = torch.where(active & (pap > 0), rz / pap.clamp(min=tiny), torch.zeros_like(rz))
        x = x + alpha * p
        r = r - alpha * ap
        z = inv_diag[:, None] * r
        rz_new = (r * z).sum(0)
        beta = torch.where(rz > 0, rz_new / rz.clamp(min=tiny), torch.zeros_like(rz))
        p = z + beta * p
        rz = rz_new
    return x


class _System:
    """``A = lam (Dm - Dn B Dn) + diag(S c)`` of one guide and confidence, with its Jacobi preconditioner.

    With ``m = n * (B n)`` the smoothness term is the graph Laplacian ``(Dm - Dn B Dn) y)_i =
    n_i sum_j n_j (y_i - y_j)`` over the neighbours ``j`` of ``i`` (the centre weight cancels), which is how
    it is evaluated: in float32, ``m y - n B (n y)`` loses ~1e-7 of ``lam * m`` (counts of pixels per vertex
    times lambda) to cancellation, enough to move a constant target by 1e-3 where the confidence is 0."""

    def __init__(self, grid: BilateralGrid, confidence, params: BilateralParams):
        self.grid, self.params = grid, params
        self.n = bistochastize(grid)[1]
        self.sc = grid.splat(confidence)
        diag = params.lam * self.n * grid.neighbour_sum(self.n) + self.sc  # m - 2 * 5 * n^2 = n * neighbours
        self.inv_diag = 1.0 / diag.clamp(min=A_DIAG_MIN)

    def apply(self, y):
        """(V, C) -> (V, C) ``A y``."""
        i, j = self.grid.pairs
        n = self.n[:, None]
        smooth = n * y.new_zeros(y.shape).index_add_(0, i, n[j] * (y[i] - y[j]))
        return self.params.lam * smooth + self.sc[:, None] * y

    def solve(self, b):
        """(V, C) -> (V, C) ``A^-1 b`` by PCG, started from ``b / S c`` (the solution for lam = 0)."""
        return _pcg(self.apply, b, b / self.sc[:, None], self.inv_diag, self.params.cg_iterations,
                    self.params.cg_tolerance)


@functools.cache
def _solve_function():
    """The ``torch.autograd.Function`` (built on first use: torch is not imported at module level)."""
    import torch

    class BilateralSolve(torch.autograd.Function):
        @staticmethod
        def forward(ctx, target, confidence, grid, params):
            """``target`` (N, C), ``confidence`` (N,) floored -> (N, C) output."""
            system = _System(grid, confidence, params)
            y = system.solve(grid.splat(confidence[:, None] * target))
            ctx.system, ctx.y = system, y
            ctx.save_for_backward(target, confidence)
            return grid.slice(y)

        @staticmethod
        @torch.autograd.function.once_differentiable
        def backward(ctx, grad_output):
            target, confidence = ctx.saved_tensors
            system, grid = ctx.system, ctx.system.grid
            z = system.solve(grid.splat(grad_output.to(target.dtype)))
            sz = grid.slice(z)
            grad_target = confidence[:, None] * sz if ctx.needs_input_grad[0] else None
            grad_confidence = (target * sz - grid.slice(z * ctx.y)).sum(1) if ctx.needs_input_grad[1] else None
            return grad_target, grad_confidence, None, None

    return BilateralSolve


def _check_finite(name: str, x) -> None:
    import torch

    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"bilateral_solve: {name} (shape {tuple(x.shape)}) contains NaN or Inf")


def bilateral_solve(target, confidence, guide, params: BilateralParams | None = None):
    """Edge-aware smoothing of ``target`` guided by ``guide`` (Barron and Poole 2016; module docstring).

    ``target``: (C, H, W), any values (e.g. roughness or specular albedo in [0, 1]); ``confidence``:
    (1, H, W), >= 0, nominally in [0, 1] (0: no trust, the output there follows its bilateral neighbours);
    ``guide``: (3, H, W) linear RGB, nominally in [0, 1] (no gradient flows to it); ``params``: default
    Li et al.'s roughness setting. Returns (C, H, W) on the target's device, float32 (float64 for a float64
    target), differentiable with respect to ``target`` and ``confidence`` (analytic backward)."""
    import torch

    params = params if params is not None else BilateralParams()
    target = torch.as_tensor(target)
    dtype = torch.float64 if target.dtype == torch.float64 else torch.float32
    device = target.device
    target = target.to(dtype)
    confidence = torch.as_tensor(confidence).to(device=device, dtype=dtype)
    guide = torch.as_tensor(guide).to(device=device, dtype=dtype)
    if target.ndim != 3 or min(target.shape) < 1:
        raise ValueError(f"bilateral_solve: target must have shape (C, H, W) with C, H, W >= 1, "
                         f"got {tuple(target.shape)}")
    c, h, w = target.shape
    if tuple(confidence.shape) != (1, h, w) or tuple(guide.shape) != (3, h, w):
        raise ValueError(f"bilateral_solve: confidence must be (1, {h}, {w}) and guide (3, {h}, {w}) for a "
                         f"target {tuple(target.shape)}, got {tuple(confidence.shape)} and {tuple(guide.shape)}")
    for name, x in (("target", target), ("confidence", confidence), ("guide", guide)):
        _check_finite(name, x)
    if bool((confidence < 0).any()):
        raise ValueError(f"bilateral_solve: confidence (shape {tuple(confidence.shape)}) must be >= 0, "
                         f"min {float(confidence.min())}")
    grid = BilateralGrid(guide, params.sigma_luma, params.sigma_chroma, params.sigma_spatial, dtype=dtype)
    flat_target = target.reshape(c, h * w).t()
    flat_confidence = confidence.reshape(h * w) + CONFIDENCE_FLOOR
    out = _solve_function().apply(flat_target, flat_confidence, grid, params)
    return out.t().reshape(c, h, w)
