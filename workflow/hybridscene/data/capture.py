"""What a simulated capture writes for one view: the photo a camera would take and the ground truth."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..core.colour import encode_8bit
from ..core.errors import PipelineError
from ..core.files import write_json
from ..core.image_io import GroundTruthView, write_ground_truth, write_photo
from ..core.params import from_mapping, param

# Stream tag of the exposure / white-balance draws: SeedSequence([seed, view, EXPOSURE_STREAM]) is independent
# of the renderer's SeedSequence([seed, view]) (render_seed), both from the same capture.seed.
EXPOSURE_STREAM = 7

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CaptureSettings:
    """The ``capture`` section of a scene description: what the simulated camera does to each rendered view.

    ``seed`` is the one seed of the capture's randomness: the per-view exposure and white balance
    (:func:`capture_variation`) and the renderer's sample seed (:func:`render_seed`), each from
    (seed, view index) only. Change it in the description or with a scene's config overrides
    (``overrides: {capture: {seed: 1}}``).
    """

    base_exposure_ev: float = param(0.0, "exposure every view gets, EV")
    exposure_ev: float = param(0.5, "plus a seeded uniform offset in [-exposure_ev, exposure_ev] EV per view",
                               minimum=0)
    white_balance: float = param(0.04, "per-channel gain 1 + uniform(-white_balance, white_balance), per view",
                                 minimum=0, exclusive_maximum=1)
    seed: int = param(0, "seed of the per-view exposure, white balance and render samples (with the view index)",
                      minimum=0)


@dataclass(frozen=True)
class RenderSettings:
    """The ``render`` section of a scene description: how views are rendered (Mitsuba path tracer)."""

    spp: int = param(16, "samples per pixel", minimum=1)
    denoise: bool = param(True, "denoise (OIDN, albedo + normal guided) when spp < denoise_below_spp")
    denoise_below_spp: int = param(64, "denoise only below this many samples per pixel", minimum=1)
    max_depth: int | str = param("auto", "path depth: an integer, or auto (toy: from albedo and light; "
                                         "Mitsuba XML: the scene file's integrator)")
    a_min: float = param(1e-3, "minimum Beckmann a (a = max(roughness^2, a_min)) of the project's BRDF",
                         exclusive_minimum=0)
    denoise_quality: str = param("high", "OIDN quality (high, balanced, fast)", choices=("high", "balanced", "fast"))
    views_per_job: int = param(8, "toy scenes: views one render job renders (one scene load and kernel compile)",
                               minimum=1)


def capture_settings(description: dict) -> CaptureSettings:
    """The description's ``capture`` section (optional) as :class:`CaptureSettings`."""
    return from_mapping(CaptureSettings, description.get("capture"), "capture")


def render_settings(description: dict) -> RenderSettings:
    """The description's ``render`` section (optional) as :class:`RenderSettings`."""
    r = from_mapping(RenderSettings, description.get("render"), "render")
    if isinstance(r.max_depth, str) and r.max_depth != "auto" or isinstance(r.max_depth, int) and r.max_depth < 1:
        raise PipelineError(f"render.max_depth must be 'auto' or an integer >= 1, got {r.max_depth!r}")
    return r


@dataclass
class ToyRenderParams:
    """Parameters of the ``render_toy_view`` stage (render_view.py); 0 / "auto" take the description's values.
    The seeds come from the description's ``capture.seed``."""

    spp: int = param(0, "samples per pixel; 0 = render.spp of the description", minimum=0)
    denoise: str = param("auto", "auto: when render.denoise and spp < render.denoise_below_spp; on; off",
                         choices=("auto", "on", "off"))
    max_depth: int = param(0, "Mitsuba max_depth; 0 = render.max_depth of the description (auto: from the content)",
                           minimum=0)
    depth_tolerance: float = param(0.05, "auto max_depth: largest fraction of light that truncation may lose",
                                   exclusive_minimum=0)
    rr_depth: int = param(0, "Russian roulette from this depth; 0 = never (rr_depth = max_depth: fixed cost, "
                             "less noise)", minimum=0)


def write_view(image: str, gt: str, meta: str, truth: GroundTruthView, capture: CaptureSettings, view: str,
               view_index: int, info: dict) -> None:
    """Write one simulated capture: the 8-bit sRGB photo, the ground truth and the metadata of ``view``.

    ``truth.radiance`` is linear, before exposure and white balance; the photo is
    ``encode_8bit(radiance * 2**ev * wb)`` with (ev, wb) = :func:`capture_variation` (``capture``, ``view_index``).
    ``meta`` (JSON) gets the view, its index, ev, wb, the capture seed, the image size and ``info`` (the render
    settings actually used).
    """
    ev, wb = capture_variation(capture, view_index)
    log.info("capture of %s: exposure %+.3f EV, white balance %s", view, ev, np.round(wb, 4).tolist())
    write_photo(image, encode_8bit(truth.radiance * (2.0 ** ev) * wb))
    write_ground_truth(gt, truth)
    height, width = truth.valid.shape
    write_json(meta, {"view": view, "view_index": view_index, "exposure_ev": ev, "white_balance": wb,
                      "capture_seed": capture.seed, "width": width, "height": height, **info})


def render_seed(seed: int, view_index: int) -> int:
    """Renderer seed of one view, from (seed, view index) only: results do not depend on job order."""
    return int(np.random.SeedSequence([int(seed), int(view_index)]).generate_state(1)[0] & 0x7FFFFFFF)


def capture_variation(capture: CaptureSettings, view_index: int) -> tuple[float, np.ndarray]:
    """(exposure in EV, (3,) white-balance gains) of one simulated capture, seeded by (``capture.seed``, view
    index) only, so it does not depend on job order: ``base_exposure_ev + U(-exposure_ev, exposure_ev)`` and
    per channel ``1 + U(-white_balance, white_balance)``. The photo is ``encode_8bit(radiance * 2**ev * wb)``."""
    rng = np.random.default_rng([int(capture.seed), int(view_index), EXPOSURE_STREAM])
    spread = capture.exposure_ev
    ev = capture.base_exposure_ev + float(rng.uniform(-spread, spread))
    wb_spread = capture.white_balance
    return ev, 1.0 + rng.uniform(-wb_spread, wb_spread, size=3)


def sampling_settings(render: RenderSettings, spp: int = 0, denoise: str = "auto") -> tuple[int, bool, str]:
    """(spp, denoise?, why) from a description's render settings and stage overrides.

    ``spp`` 0 takes ``render.spp``; ``denoise`` "auto" denoises when ``render.denoise`` and
    spp < ``render.denoise_below_spp``, "on" / "off" force it.
    """
    spp = spp or render.spp
    if spp < 1:
        raise PipelineError(f"spp must be >= 1, got {spp}")
    below = render.denoise_below_spp
    if denoise == "auto":
        do = render.denoise and spp < below
        why = (f"auto: render.denoise={render.denoise}, spp {spp} "
               f"{'<' if spp < below else '>='} denoise_below_spp {below}")
    elif denoise in ("on", "off"):
        do, why = denoise == "on", f"forced {denoise} by the stage parameters"
    else:
        raise PipelineError(f"denoise must be auto, on or off, got {denoise!r}")
    return spp, do, why
