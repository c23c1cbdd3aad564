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
from .scene import denoise, sensor_dict
from .variant import use_mitsuba

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderedRadiance:
    """``radiance`` (H, W, 3) float32 linear RGB, finite and >= 0 after denoising; the settings used."""

    radiance: np.ndarray
    rfilter: str
    render_seconds: float
    denoise_seconds: float


def render_radiance(scene, camera: Camera, spp: int, integrator, seed: int,
                    guides: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None) -> RenderedRadiance:
    """Path-trace ``camera``'s view of the Mitsuba ``scene`` with ``integrator`` at ``spp`` samples and ``seed``.

    ``guides``: None renders with Mitsuba's default gaussian filter and no denoiser; otherwise a function
    returning the denoiser's noise-free (albedo (H, W, 3) in [0, 1], normal (H, W, 3) world) guides, and the
    view is rendered with the ``box`` filter (uncorrelated pixel noise, which OIDN needs) and denoised.
    Non-finite radiance values are set to 0 and counted in the log.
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
        rgb = denoise(rgb, albedo, normal)
        t_denoise = time.perf_counter() - t1
        log.info("denoised (OIDN, albedo + normal guides) in %.2f s", t_denoise)
    return RenderedRadiance(rgb, rfilter, t_render, t_denoise)
