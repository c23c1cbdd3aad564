"""Texture atlas of a global mesh: UV unwrap (xatlas), texel rasterization, multi-view baking.

Pipeline (all vectorized; the only Python loops run over views and over fixed-size chunks):

1. :func:`unwrap` - xatlas charts and packs the mesh into one atlas of at most ``resolution`` texels per side;
   vertices are split at seams and ``vmapping`` maps each new vertex to its source vertex.
2. :func:`rasterize_atlas` - a flat Mitsuba mesh whose vertices are the texture coordinates ``(s, t, 0)``
   is hit by one orthographic ray per texel centre (:func:`hybridscene.render.gbuffer.cast_rays`): triangle
   id and barycentrics per texel, hence world position (m) and geometric normal per texel.
3. :func:`bake` - each view's G-buffer of the same mesh (:func:`render_gbuffer`) decides visibility (the
   projected texel depth matches the depth of the 4 pixels around its projection within a tolerance relative
   to depth that grows with the surface slope, the hit surface faces the same way, the pixels are away from
   depth edges); the colour is the bilinear sample of the view's linear RGB image, the weight
   ``cos^angle_power / z^distance_power``. The view loop is :func:`gather_samples`, which the texture-space
   merge of material maps (:mod:`hybridscene.geometry.material_merge`) shares.
   Per texel a bounded buffer keeps the ``max_samples`` highest-weight samples seen so far (memory
   ``N_texels * max_samples * 10`` bytes, independent of the number of views); the texel colour is their
   weighted median, per channel.
4. :func:`fill_unseen` - texels that no view saw (inside charts or in the gutter between charts) take the
   colour of the nearest observed texel (Euclidean distance transform) and get ``seen = 0``.

Texel convention (:mod:`hybridscene.render.scene`): texel (row i, column j) of an (H, W) atlas has its centre
at ``s = (j + 0.5) / W``, ``t = 1 - (i + 0.5) / H``; :func:`hybridscene.render.scene.sample_atlas` looks it up.
All colours are linear RGB float32.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.mesh_geometry import face_normals, vertex_normals
from ..core.mesh_io import Mesh
from ..core.pixels import bilinear, pixel_grid
from ..core.params import param

log = logging.getLogger(__name__)


@dataclass
class TextureParams:
    """Parameters of unwrapping and baking (the ``texture`` config section)."""

    resolution: int = param(2048, "largest atlas side in texels; the atlas may come out smaller (or non-square)",
                            minimum=16)
    texels_per_unit: float = param(0.0, "texels per metre; 0 = the largest density that fits ``resolution``", minimum=0)
    padding: int = param(2, "texels of gutter between charts (xatlas pack padding)", minimum=0)
    max_chart_cost: float = param(2.0, "xatlas ChartOptions.max_cost: higher = fewer, more distorted charts")
    depth_tolerance: float = param(0.01, "visibility: |z_texel - z_gbuffer| <= (this + 1.5 tan(angle) / f) * z_texel")
    edge_margin_px: int = param(1, "pixels rejected around depth discontinuities and the mesh silhouette")
    min_cos: float = param(0.1, "samples seen more grazing than this cosine (normal vs. view ray) are dropped")
    normal_agreement: float = param(0.0, "visible only if dot(texel normal, G-buffer normal) > this (thin walls)")
    angle_power: float = param(1.0, "sample weight cos^angle_power / depth^distance_power: the cosine exponent")
    distance_power: float = param(2.0, "sample weight: the depth exponent (cos / z^2 ~ texel footprint in pixels)")
    max_samples: int = param(16, "per texel, the highest-weight samples kept for the weighted median (toy: 3 / 8 / "
                             "16 / 32 samples -> 25.3 / 26.5 / 27.6 / 27.8 dB held-out PSNR after gain; memory "
                             "N_texels * this * 10 bytes)", minimum=1)
    border_px: float = param(1.0, "samples whose projection is within this many pixels of the image border are dropped")
    chunk_texels: int = param(1 << 20, "texels per ray-casting / projection chunk, samples per median chunk (peak "
                              "memory)", minimum=1)


@dataclass
class VdTextureParams(TextureParams):
    """Parameters of the ``vd_texture`` stage: texture baking's visibility and weights, and the floor of the
    relative spread's denominator."""

    luminance_floor: float = param(0.02, "the spread is divided by max(mean luminance, this) (linear): the noise of "
                                         "dark surfaces does not count as view dependence", exclusive_minimum=0)


@dataclass
class TexelMap:
    """Rasterized atlas: per texel of an (H, W) atlas.

    ``triangle`` (H, W) int32 face index (-1 outside charts), ``barycentric`` (H, W, 2) float32 (weights of
    vertices 1 and 2), ``position`` (H, W, 3) float32 world metres, ``normal`` (H, W, 3) float32 unit
    geometric (face) normal, zero outside charts and on degenerate faces.
    """

    triangle: np.ndarray
    barycentric: np.ndarray
    position: np.ndarray
    normal: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """(H, W) bool: texel centre inside a chart triangle with a usable normal."""
        return (self.triangle >= 0) & (np.abs(self.normal).sum(axis=-1) > 0)


@dataclass
class BakeResult:
    """``rgb`` (H, W, 3) linear float32 (filled everywhere), ``seen`` (H, W) bool (observed by >= 1 view),
    ``covered`` (H, W) bool (inside a chart), ``count`` (H, W) int32 samples kept (<= max_samples),
    ``contributions`` {view: number of texels it was sampled at}."""

    rgb: np.ndarray
    seen: np.ndarray
    covered: np.ndarray
    count: np.ndarray
    contributions: dict[str, int] = field(default_factory=dict)


def check_mesh(mesh: Mesh, path=None) -> None:
    """Raise :class:`PipelineError` (naming ``path``) for a mesh that cannot be textured."""
    if mesh.faces is None or len(mesh.faces) == 0:
        raise PipelineError("mesh has no faces", path)
    if not np.all(np.isfinite(mesh.vertices)):
        raise PipelineError("mesh vertices contain NaN or Inf", path)
    if mesh.faces.min() < 0 or mesh.faces.max() >= len(mesh.vertices):
        raise PipelineError("mesh face index out of range", path)


def unwrap(mesh: Mesh, params: TextureParams) -> tuple[Mesh, np.ndarray, tuple[int, int]]:
    """xatlas charts + packing into one atlas.

    Returns (textured mesh: vertices split at seams, faces (F, 3) in the input order, normals (input normals
    or area-weighted ones, carried over by the mapping), uv (V', 2) (s, t) in [0, 1]; ``vmapping`` (V',) int64
    index of each new vertex in ``mesh.vertices``; atlas size (width, height) in texels).
    """
    import xatlas

    check_mesh(mesh)
    verts = np.ascontiguousarray(mesh.vertices, np.float32)
    faces = np.ascontiguousarray(mesh.faces, np.uint32)
    normals = mesh.normals if mesh.normals is not None else vertex_normals(verts, mesh.faces)
    tpu = float(params.texels_per_unit)
    t0 = time.perf_counter()
    for attempt in range(4):
        atlas = xatlas.Atlas()
        atlas.add_mesh(verts, faces)
        co = xatlas.ChartOptions()
        co.max_cost = float(params.max_chart_cost)
        po = xatlas.PackOptions()
        po.padding = int(params.padding)
        po.bilinear = True
        po.texels_per_unit = tpu
        # With texels_per_unit given, resolution 0 packs everything into one atlas of whatever size it needs.
        po.resolution = int(params.resolution) if tpu == 0 else 0
        atlas.generate(chart_options=co, pack_options=po)
        w, h = int(atlas.width), int(atlas.height)
        if atlas.atlas_count == 1 and max(w, h) <= params.resolution:
            break
        # xatlas only approximates the resolution: lower the density in proportion and pack again.
        cur = float(atlas.texels_per_unit)
        tpu = cur * 0.98 * params.resolution / max(w, h, 1)
        log.info("atlas %dx%d (%d pages) exceeds %d texels at %.1f texels/m; repacking at %.1f texels/m",
                 w, h, atlas.atlas_count, params.resolution, cur, tpu)
    else:
        raise PipelineError(f"could not pack the mesh into one {params.resolution}^2 atlas")
    vmap, idx, uv = atlas[0]
    log.info("xatlas: %d charts, atlas %dx%d, %.1f texels/m, utilization %.2f, %d -> %d vertices (%.1f s)",
             atlas.chart_count, w, h, float(atlas.texels_per_unit), float(np.mean(atlas.utilization)),
             len(verts), len(vmap), time.perf_counter() - t0)
    vmap = np.asarray(vmap, np.int64)
    out = Mesh(verts[vmap].copy(), np.asarray(idx, np.int32).reshape(-1, 3),
               np.asarray(normals, np.float32)[vmap].copy(), None,
               np.clip(np.asarray(uv, np.float32).reshape(-1, 2), 0.0, 1.0))
    return out, vmap, (w, h)


def texel_centres(width: int, height: int) -> np.ndarray:
    """(H * W, 2) float64 (s, t) of the texel centres, row-major from the top row."""
    px = pixel_grid(width, height)
    return np.stack([px[:, 0] / width, 1.0 - px[:, 1] / height], axis=1)


def rasterize_atlas(mesh: Mesh, width: int, height: int, chunk: int = 1 << 20) -> TexelMap:
    """Per-texel triangle, barycentrics, world position and face normal of a mesh with uv (s, t).

    Ray casting through a flat Mitsuba mesh with vertices (s, t, 0), orthographic rays along -z at the
    texel centres (:func:`texel_centres`), ``chunk`` rays at a time.
    """
    from ..render.gbuffer import cast_rays
    from ..render.scene import mesh_scene

    if mesh.uv is None:
        raise ValueError("rasterize_atlas needs a mesh with uv")
    flat = np.concatenate([mesh.uv.astype(np.float32), np.zeros((len(mesh.uv), 1), np.float32)], axis=1)
    scene = mesh_scene(Mesh(flat, mesh.faces), "uvmesh")
    st = texel_centres(width, height)
    n = len(st)
    tri = np.full(n, -1, np.int32)
    bary = np.zeros((n, 2), np.float32)
    direction = np.array([[0.0, 0.0, -1.0]])
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        o = np.concatenate([st[a:b], np.ones((b - a, 1))], axis=1)
        hits = cast_rays(scene, o, np.repeat(direction, b - a, axis=0))
        tri[a:b] = hits["triangle"]
        bary[a:b] = hits["barycentric"]
    fn, _ = face_normals(mesh.vertices, mesh.faces)
    hit = tri >= 0
    f = mesh.faces[tri[hit]]
    b1, b2 = bary[hit, 0:1].astype(np.float64), bary[hit, 1:2].astype(np.float64)
    v = mesh.vertices.astype(np.float64)
    pos = np.zeros((n, 3), np.float32)
    nrm = np.zeros((n, 3), np.float32)
    pos[hit] = (1 - b1 - b2) * v[f[:, 0]] + b1 * v[f[:, 1]] + b2 * v[f[:, 2]]
    nrm[hit] = fn[tri[hit]]
    return TexelMap(tri.reshape(height, width), bary.reshape(height, width, 2),
                    pos.reshape(height, width, 3), nrm.reshape(height, width, 3))


def vertex_points(mesh: Mesh) -> TexelMap:
    """The vertices of ``mesh`` as a (1, V) :class:`TexelMap` (position = vertex, normal = the unit vertex
    normal, its own or area-weighted), so :func:`gather_samples` samples the views at the vertices (the
    variance mesh of harmonization). ``triangle`` is 0 and ``barycentric`` 0: only position and normal count."""
    n = mesh.normals if mesh.normals is not None else vertex_normals(mesh.vertices, mesh.faces)
    n = np.asarray(n, np.float64)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    v = len(mesh.vertices)
    return TexelMap(np.zeros((1, v), np.int32), np.zeros((1, v, 2), np.float32),
                    np.asarray(mesh.vertices, np.float32)[None], n.astype(np.float32)[None])


def _slope_tolerance(z: np.ndarray, cos: np.ndarray, focal: float, params: TextureParams) -> np.ndarray:
    """Depth change (m) allowed between a surface point and a pixel up to ~1 pixel away: the relative
    ``depth_tolerance`` plus what a surface at angle acos(cos) to the ray spans over one pixel
    (z * tan / focal)."""
    c = np.clip(np.abs(cos), max(params.min_cos, 1e-3), 1.0)
    return z * (params.depth_tolerance + np.sqrt(1.0 - c * c) / c / focal)


def unreliable_pixels(gbuf: dict, camera: Camera, params: TextureParams) -> np.ndarray:
    """(H, W) bool: no surface, or within ``edge_margin_px`` of a depth discontinuity / the silhouette.

    A discontinuity is a 3x3 depth spread larger than twice the slope tolerance of the centre pixel.
    """
    from scipy import ndimage

    d = gbuf["depth"].astype(np.float64)
    valid = gbuf["valid"]
    ray = gbuf["position"].astype(np.float64) - camera.center
    ray /= np.maximum(np.linalg.norm(ray, axis=-1, keepdims=True), 1e-12)
    cos = np.einsum("hwc,hwc->hw", ray, gbuf["normal"].astype(np.float64))
    big = np.where(valid, d, np.inf)
    small = np.where(valid, d, 0.0)
    spread = ndimage.maximum_filter(small, size=3) - ndimage.minimum_filter(big, size=3)
    bad = ~valid | (spread > 2.0 * _slope_tolerance(d, cos, camera.K[0, 0], params))
    if params.edge_margin_px > 0:
        bad = ndimage.binary_dilation(bad, iterations=int(params.edge_margin_px))
    return bad


def view_samples(texels_pos: np.ndarray, texels_n: np.ndarray, camera: Camera, gbuf: dict, image: np.ndarray,
                 params: TextureParams, bad: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of one view at (N, 3) texel positions with (N, 3) unit normals.

    ``gbuf``: :func:`render_gbuffer` of the mesh for ``camera`` (built without vertex normals, so its
    ``normal`` is the face normal); ``image``: (H, W, 3) linear RGB of the same size. Returns (indices (M,)
    into the N texels that the view sees reliably, colours (M, 3) float32, weights (M,) float32 > 0).
    ``bad``: the view's :func:`unreliable_pixels` when already computed.
    """
    texels_pos = np.asarray(texels_pos, np.float64)
    texels_n = np.asarray(texels_n, np.float64)
    h, w = gbuf["depth"].shape
    if image.shape[:2] != (h, w):
        raise ValueError(f"view {camera.name}: image {image.shape[:2]} != camera {(h, w)}")
    uv, z = camera.project(texels_pos)
    x, y = uv[:, 0], uv[:, 1]
    m = params.border_px
    ok = (z > 1e-6) & (x >= m) & (x <= w - m) & (y >= m) & (y <= h - m)
    to_cam = camera.center[None] - texels_pos
    dist = np.linalg.norm(to_cam, axis=1)
    cos = np.einsum("ij,ij->i", texels_n, to_cam) / np.maximum(dist, 1e-12)
    ok &= cos > params.min_cos
    idx = np.nonzero(ok)[0]
    x, y, z, cos = x[idx], y[idx], z[idx], cos[idx]
    if bad is None:
        bad = unreliable_pixels(gbuf, camera, params)
    depth = gbuf["depth"]
    # All 4 pixels of the bilinear footprint must see this surface point.
    x0 = np.clip(np.floor(x - 0.5).astype(np.int64), 0, w - 1)
    y0 = np.clip(np.floor(y - 0.5).astype(np.int64), 0, h - 1)
    x1, y1 = np.clip(x0 + 1, 0, w - 1), np.clip(y0 + 1, 0, h - 1)
    vis = np.ones(len(idx), bool)
    tol = 1.5 * _slope_tolerance(z, cos, camera.K[0, 0], params)  # neighbours are up to 1.4 px away
    for yy, xx in ((y0, x0), (y0, x1), (y1, x0), (y1, x1)):
        vis &= ~bad[yy, xx] & (np.abs(depth[yy, xx] - z) <= tol)
    xn = np.clip(np.floor(x).astype(np.int64), 0, w - 1)
    yn = np.clip(np.floor(y).astype(np.int64), 0, h - 1)
    vis &= np.einsum("ij,ij->i", gbuf["normal"][yn, xn], texels_n[idx]) > params.normal_agreement
    idx, x, y, z, cos = idx[vis], x[vis], y[vis], z[vis], cos[vis]
    colour = bilinear(image, x, y).astype(np.float32)
    weight = (cos ** params.angle_power / np.maximum(z, 1e-6) ** params.distance_power).astype(np.float32)
    return idx, colour, np.maximum(weight, 1e-30)


class SampleBuffer:
    """Per texel, the ``k`` highest-weight (value, weight) samples seen so far; values have ``channels``
    channels (linear RGB colours: 3; material maps: 7).

    Values are stored as float16 (relative precision 5e-4, ample for linear radiance up to 65504 and for
    albedos), weights as float32: memory N * k * (2 * channels + 4) bytes.
    """

    def __init__(self, n: int, k: int, channels: int = 3):
        if k < 1:
            raise ValueError("max_samples must be >= 1")
        self.colour = np.zeros((n, k, channels), np.float16)
        self.weight = np.zeros((n, k), np.float32)

    def add(self, idx: np.ndarray, colour: np.ndarray, weight: np.ndarray) -> None:
        """Offer one sample per texel ``idx`` (unique indices, as within one view)."""
        slot = np.argmin(self.weight[idx], axis=1)
        better = weight > self.weight[idx, slot]
        i, s = idx[better], slot[better]
        self.colour[i, s] = np.clip(colour[better], -65000.0, 65000.0)
        self.weight[i, s] = weight[better]

    @property
    def seen(self) -> np.ndarray:
        return self.weight.max(axis=1) > 0

    @property
    def count(self) -> np.ndarray:
        """(N,) int32 samples kept per texel."""
        return (self.weight > 0).sum(axis=1).astype(np.int32)

    def weighted_median(self, chunk: int = 1 << 20) -> np.ndarray:
        """(N, C) float32 per-channel weighted median (the lower one); 0 where no sample.

        Works on ``chunk`` samples (texels x k) at a time."""
        n, k_max, channels = self.colour.shape
        chunk = max(1, int(chunk) // k_max)
        out = np.zeros((n, channels), np.float32)
        for a in range(0, n, chunk):
            wts = self.weight[a:a + chunk]
            total = wts.sum(axis=1, keepdims=True)
            for c in range(channels):
                col = self.colour[a:a + chunk, :, c].astype(np.float32)
                order = np.argsort(col, axis=1, kind="stable")
                cw = np.cumsum(np.take_along_axis(wts, order, axis=1), axis=1)
                sel = np.argmax(cw >= 0.5 * total, axis=1)
                out[a:a + chunk, c] = np.take_along_axis(col, np.take_along_axis(order, sel[:, None], 1), 1)[:, 0]
        return out

    def weighted_mean(self) -> np.ndarray:
        """(N, C) float32 weighted mean of the kept samples; 0 where no sample."""
        total = self.weight.sum(axis=1)
        acc = np.einsum("nk,nkc->nc", self.weight, self.colour.astype(np.float32))
        return np.where(total[:, None] > 0, acc / np.maximum(total, 1e-30)[:, None], 0.0).astype(np.float32)

    def median(self, chunk: int = 1 << 20) -> np.ndarray:
        """(N, C) float32 per-channel median of the kept samples, every sample counting once (the weights only
        chose which samples were kept); an even count gives the mean of the two middle values; 0 where no
        sample. Works on ``chunk`` samples (texels x k) at a time."""
        n, k_max, channels = self.colour.shape
        chunk = max(1, int(chunk) // k_max)
        out = np.zeros((n, channels), np.float32)
        for a in range(0, n, chunk):
            kept = self.weight[a:a + chunk] > 0
            count = kept.sum(axis=1)
            # Empty slots sort last (inf); the middle ones of the ``count`` real samples are then at fixed ranks.
            values = np.sort(np.where(kept[..., None], self.colour[a:a + chunk].astype(np.float32), np.inf), axis=1)
            lo = np.maximum(count - 1, 0) // 2
            hi = np.where(count > 0, count // 2, 0)
            low = np.take_along_axis(values, lo[:, None, None], axis=1)[:, 0]
            high = np.take_along_axis(values, hi[:, None, None], axis=1)[:, 0]
            out[a:a + chunk] = np.where(count[:, None] > 0, 0.5 * (low + high), 0.0)
        return out


def fill_unseen(rgb: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(H, W, C) values (colours, material maps) valid where ``seen`` (H, W) bool -> copy with every other
    texel set to the value of the nearest seen texel (Euclidean); all zeros when nothing was seen."""
    from scipy import ndimage

    if not seen.any():
        return np.zeros_like(rgb)
    if seen.all():
        return rgb.copy()
    _, (ii, jj) = ndimage.distance_transform_edt(~seen, return_indices=True)
    return rgb[ii, jj]


@dataclass
class TexelSamples:
    """What the views saw of the covered texels of an atlas (:func:`gather_samples`).

    ``index`` (N,) int64 row-major indices of the covered texels in the (H, W) atlas (``shape``); ``buffer``
    the :class:`SampleBuffer` of their kept samples; ``views`` (N,) int32 number of views that saw each
    texel (not capped by ``max_samples``); ``contributions`` {view: number of texels it was sampled at}."""

    shape: tuple[int, int]
    index: np.ndarray
    buffer: SampleBuffer
    views: np.ndarray
    contributions: dict[str, int]

    def to_atlas(self, values: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """(N, ...) per covered texel -> (H, W, ...) atlas, ``fill`` elsewhere."""
        h, w = self.shape
        out = np.full((h * w,) + values.shape[1:], fill, values.dtype)
        out[self.index] = values
        return out.reshape((h, w) + values.shape[1:])


def gather_samples(mesh: Mesh, texels: TexelMap, cameras: list[Camera],
                   load_view: Callable[[str], tuple[np.ndarray, np.ndarray | None]], params: TextureParams,
                   channels: int = 3) -> TexelSamples:
    """Stream the views of ``cameras`` one at a time and keep, per covered texel of ``texels``, the
    ``params.max_samples`` highest-weight samples (:func:`view_samples`).

    ``load_view(name)`` -> ((H, W, channels) float32 values of the camera's size, e.g. linear RGB, and (H, W)
    bool mask of the pixels whose values are defined, or None for all). A sample needs all 4 pixels of its
    bilinear footprint reliable (:func:`unreliable_pixels`) and defined."""
    from ..render.gbuffer import render_gbuffer
    from ..render.scene import mesh_scene

    h, w = texels.triangle.shape
    cov_idx = np.nonzero(texels.covered.ravel())[0]
    pos = texels.position.reshape(-1, 3)[cov_idx]  # float32; chunks go to float64 in view_samples
    nrm = texels.normal.reshape(-1, 3)[cov_idx]
    chunk = max(int(params.chunk_texels), 1)
    buf = SampleBuffer(len(cov_idx), params.max_samples, channels)
    views = np.zeros(len(cov_idx), np.int32)
    scene = mesh_scene(mesh)  # no vertex normals: the G-buffer normals are face normals
    contributions: dict[str, int] = {}
    t0 = time.perf_counter()
    for k, cam in enumerate(cameras):
        image, defined = load_view(cam.name)
        gbuf = render_gbuffer(scene, cam)
        bad = unreliable_pixels(gbuf, cam, params)
        if defined is not None:
            bad |= ~np.asarray(defined, bool)
        n_view = 0
        for a in range(0, len(pos), chunk):  # bounded temporaries: chunk_texels at a time
            idx, colour, weight = view_samples(pos[a:a + chunk], nrm[a:a + chunk], cam, gbuf, image, params, bad)
            buf.add(idx + a, colour, weight)
            views[idx + a] += 1
            n_view += len(idx)
        contributions[cam.name] = n_view
        log.info("view %s (%d/%d): %d texels sampled (%.1f s)", cam.name, k + 1, len(cameras), n_view,
                 time.perf_counter() - t0)
    return TexelSamples((h, w), cov_idx, buf, views, contributions)


def bake(mesh: Mesh, texels: TexelMap, cameras: list[Camera], load_image: Callable[[str], np.ndarray],
         params: TextureParams) -> BakeResult:
    """Bake the linear RGB images of ``cameras`` into the atlas rasterized as ``texels``.

    ``load_image(name)`` -> (H, W, 3) linear float32 of the camera's size. Views are streamed one at a time.
    """
    samples = gather_samples(mesh, texels, cameras, lambda name: (load_image(name), None), params)
    buf, n_cov = samples.buffer, len(samples.index)
    seen_cov = buf.seen
    seen = samples.to_atlas(seen_cov, False)
    rgb = fill_unseen(samples.to_atlas(buf.weighted_median(params.chunk_texels)), seen)
    log.info("baked %d views: %d texels in charts, %.1f%% of them seen (mean %.1f samples), %d texels filled "
             "from neighbours", len(cameras), n_cov, 100.0 * seen_cov.sum() / max(n_cov, 1),
             float(buf.count[seen_cov].mean()) if seen_cov.any() else 0.0, int((~seen).sum()))
    return BakeResult(np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32), seen, texels.covered,
                      samples.to_atlas(buf.count), samples.contributions)


def bake_texture(mesh: Mesh, cameras: list[Camera], load_image: Callable[[str], np.ndarray],
                 params: TextureParams) -> tuple[Mesh, BakeResult]:
    """Unwrap + rasterize + bake: (textured mesh with uv, :class:`BakeResult`)."""
    textured, _, (w, h) = unwrap(mesh, params)
    t0 = time.perf_counter()
    texels = rasterize_atlas(textured, w, h, params.chunk_texels)
    log.info("rasterized %dx%d atlas: %d texels in charts (%.1f s)", w, h, int(texels.covered.sum()),
             time.perf_counter() - t0)
    return textured, bake(textured, texels, cameras, load_image, params)
