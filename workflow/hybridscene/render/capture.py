"""Render the radiance of one simulated photograph: path tracing, then OIDN when asked (toy and Mitsuba scenes).

The capture's settings (spp, seeds, exposure) come from the scene description (``hybridscene.data.capture``);
this module only renders, so it takes them as plain values.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.image_io import GroundTruthView
from ..core.pixels import pixel_grid
from .scene import denoise, sensor_dict
from .variant import use_mitsuba, use_vectorized_mitsuba

log = logging.getLogger(__name__)

# 2 x 2 stratified sub-pixel offsets: the denoiser's albedo / normal guides are box-filtered like the image.
def aux_offsets(n: int) -> tuple[tuple[float, float], ...]:
    """The n x n sub-pixel offsets (x, y) in [0, 1)^2 at the centres of an n x n grid, rows of x first."""
    if n < 1:
        raise ValueError(f"aux_offsets: n must be >= 1, got {n}")
    return tuple(((i + 0.5) / n, (j + 0.5) / n) for j in range(n) for i in range(n))


AUX_OFFSETS = aux_offsets(2)  # the denoiser guides' sub-pixel rays of the captures


@dataclass(frozen=True)
class RenderedRadiance:
    """``radiance`` (H, W, 3) float32 linear RGB, finite and >= 0 after denoising; the settings used."""

    radiance: np.ndarray
    rfilter: str
    render_seconds: float
    denoise_seconds: float


def render_radiance(scene, camera: Camera, spp: int, integrator, seed: int,
                    guides: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None,
                    quality: str = "high") -> RenderedRadiance:
    """Path-trace ``camera``'s view of the Mitsuba ``scene`` with ``integrator`` at ``spp`` samples and ``seed``.

    ``guides``: None renders with Mitsuba's default gaussian filter and no denoiser; otherwise a function
    returning the denoiser's noise-free (albedo (H, W, 3) in [0, 1], normal (H, W, 3) world) guides, and the
    view is rendered with the ``box`` filter (uncorrelated pixel noise, which OIDN needs) and denoised
    (OIDN ``quality``: high, balanced or fast). Non-finite radiance values are set to 0 and counted in the log.
    """
    mi = use_mitsuba()
    rfilter = "gaussian" if guides is None else "box"
    t0 = time.perf_counter()
    rgb = np.array(mi.render(scene, sensor=mi.load_dict(sensor_dict(camera, spp, rfilter)), integrator=integrator,
                             seed=seed), dtype=np.float32)[..., :3]
    t_render = time.perf_counter() - t0
    bad = int(np.sum(~np.isfinite(rgb)))
    if bad:
        log.warning("%d non-finite radiance values set to 0", bad)
        rgb = np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0)
    log.info("rendered %s %dx%d at %d spp, %s filter, in %.2f s (%s)", camera.name, camera.width, camera.height,
             spp, rfilter, t_render, mi.variant())
    t_denoise = 0.0
    if guides is not None:
        t1 = time.perf_counter()
        albedo, normal = guides()
        rgb = denoise(rgb, albedo, normal, quality)
        t_denoise = time.perf_counter() - t1
        log.info("denoised (OIDN, albedo + normal guides) in %.2f s", t_denoise)
    return RenderedRadiance(rgb, rfilter, t_render, t_denoise)


@dataclass(frozen=True)
class MeshViewMaps:
    """What one view of a textured-mesh scene sees, from ray casting (no path tracing).

    Through the pixel centres: ``depth`` (H, W) z (m), ``valid`` (H, W) bool (the pixel sees the mesh, not an
    emitter or the environment), ``normals`` (H, W, 3) world shading normals, ``diffuse``, ``specular``
    (H, W, 3) and ``roughness`` (H, W) of the mesh's BSDF textures (linear), ``triangle`` (H, W) int32 (-1
    where not valid); all 0 where not valid. Denoiser guides, box-filtered like the image (mean over the
    sub-pixel rays of :func:`mesh_view_maps`): ``guide_albedo`` (H, W, 3) diffuse + specular clipped to [0, 1],
    1 on other shapes (emitters: OIDN keeps their colour), 0 where nothing is hit; ``guide_normal`` (H, W, 3).
    """

    depth: np.ndarray
    valid: np.ndarray
    normals: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    triangle: np.ndarray
    guide_albedo: np.ndarray
    guide_normal: np.ndarray

    def ground_truth(self, radiance: np.ndarray) -> GroundTruthView:
        """The view's :class:`GroundTruthView` with ``radiance`` (H, W, 3) linear RGB."""
        return GroundTruthView(radiance, self.depth, self.valid, self.normals, self.diffuse, self.specular,
                               self.roughness)


def mesh_view_maps(scene, camera: Camera, mesh_index: int, guide_grid: int = 2) -> MeshViewMaps:
    """:class:`MeshViewMaps` of ``camera`` in the Mitsuba ``scene`` whose shape ``mesh_index`` (in
    ``scene.shapes()``) is the material mesh with the project's ``cook_torrance`` BSDF. One ray cast of the
    pixel centres and the ``guide_grid`` x ``guide_grid`` sub-pixel offsets of the guides (:func:`aux_offsets`;
    2: :data:`AUX_OFFSETS`) together; the material values are the BSDF's own textures evaluated at the hits
    (Mitsuba's bilinear bitmap lookup, the twin of :func:`sample_atlas`)."""
    import drjit as dr

    mi = use_vectorized_mitsuba()
    shape = scene.shapes()[mesh_index]
    bsdf = shape.bsdf()
    if not hasattr(bsdf, "m_diffuse"):
        raise ValueError(f"shape {mesh_index} ({shape.id()}) does not have the project's cook_torrance BSDF")
    w, h = int(camera.width), int(camera.height)
    offsets = ((0.5, 0.5),) + aux_offsets(guide_grid)
    dirs = np.concatenate([camera.pixel_rays(pixel_grid(w, h, off)) for off in offsets]).astype(np.float32)
    n = len(dirs)
    o = [float(c) for c in camera.center]
    ray = mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*np.ascontiguousarray(dirs.T)))
    si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True)
    hit = si.is_valid()
    on_mesh = hit & (si.shape == mi.ShapePtr(shape))
    diffuse = dr.select(on_mesh, bsdf.m_diffuse.eval(si, on_mesh), 0.0)
    specular = dr.select(on_mesh, bsdf.m_specular.eval(si, on_mesh), 0.0)
    rough = bsdf.m_roughness.eval(si, on_mesh)
    roughness = dr.select(on_mesh, (rough[0] + rough[1] + rough[2]) * (1.0 / 3.0), 0.0)
    normal = dr.select(hit, si.sh_frame.n, 0.0)
    t = dr.select(hit, si.t, 0.0)
    prim = dr.select(on_mesh, mi.Int32(si.prim_index), -1)
    dr.eval(hit, on_mesh, diffuse, specular, roughness, normal, t, prim)

    def rgb(x):
        return np.nan_to_num(np.stack([np.asarray(x[i], np.float32).reshape(n) for i in range(3)], 1))

    hit_np, mesh_np = np.asarray(hit, bool).reshape(n), np.asarray(on_mesh, bool).reshape(n)
    d_np, s_np, n_np = rgb(diffuse), rgb(specular), rgb(normal)
    r_np = np.nan_to_num(np.asarray(roughness, np.float32).reshape(n))
    depth = np.where(mesh_np, np.asarray(t, np.float64).reshape(n) * (dirs @ camera.forward), 0.0)
    tri = np.asarray(prim, np.int32).reshape(n)
    k = len(offsets)
    albedo = np.where(mesh_np[:, None], np.clip(d_np + s_np, 0, 1), hit_np[:, None].astype(np.float32))
    centre = slice(0, h * w)

    def img(a):
        return a[centre].reshape((h, w) + a.shape[1:])

    valid = img(mesh_np)
    return MeshViewMaps(depth=np.nan_to_num(img(depth)).astype(np.float32), valid=valid,
                        normals=np.where(valid[..., None], img(n_np), 0.0).astype(np.float32),
                        diffuse=np.clip(img(d_np), 0, 1), specular=np.clip(img(s_np), 0, 1),
                        roughness=np.clip(img(r_np), 0, 1), triangle=np.where(valid, img(tri), -1).astype(np.int32),
                        guide_albedo=albedo[h * w:].reshape(k - 1, h, w, 3).mean(0).astype(np.float32),
                        guide_normal=n_np[h * w:].reshape(k - 1, h, w, 3).mean(0).astype(np.float32))
