"""What a simulated capture writes for one view: the photo a camera would take and the ground truth."""

from __future__ import annotations

import numpy as np

from ..core.colour import encode_8bit
from ..core.errors import PipelineError
from ..core.image_io import DEPTH, DIFFUSE, NORMAL, RGB, ROUGHNESS, SPECULAR, write_exr, write_photo


def write_capture(image: str, gt: str, radiance: np.ndarray, exposure_ev: float, white_balance: np.ndarray,
                  valid: np.ndarray, depth: np.ndarray, normal: np.ndarray, maps: dict[str, np.ndarray],
                  extra: dict[str, np.ndarray] | None = None) -> None:
    """Write the 8-bit sRGB photo and the ground-truth EXR of one view.

    radiance (H, W, 3) linear, before exposure / white balance; the photo is
    ``encode_8bit(radiance * 2**exposure_ev * white_balance)``. valid (H, W) bool; depth (H, W) z in metres;
    normal (H, W, 3) world; maps: "diffuse" (H, W, 3), "specular" (H, W, 3), "roughness" (H, W), all
    linear. Invalid pixels are written as 0. ``extra``: more named (H, W) channels.
    """
    write_photo(image, encode_8bit(radiance * (2.0 ** exposure_ev) * np.asarray(white_balance)))
    ch = {n: radiance[..., i] for i, n in enumerate(RGB)}
    ch[DEPTH[0]] = np.where(valid, depth, 0.0)
    ch[DEPTH[1]] = valid.astype(np.float32)
    for i, n in enumerate(NORMAL):
        ch[n] = np.where(valid, normal[..., i], 0.0)
    for key, names in (("diffuse", DIFFUSE), ("specular", SPECULAR), ("roughness", ROUGHNESS)):
        m = maps[key].reshape(valid.shape + (len(names),))
        for i, n in enumerate(names):
            ch[n] = np.where(valid, m[..., i], 0.0)
    ch.update(extra or {})
    write_exr(gt, ch)


def render_seed(seed: int, view_index: int) -> int:
    """Renderer seed of one view, from (seed, view index) only: results do not depend on job order."""
    return int(np.random.SeedSequence([int(seed), int(view_index)]).generate_state(1)[0] & 0x7FFFFFFF)


def sampling_settings(render: dict, spp: int = 0, denoise: str = "auto", default_spp: int = 64
                      ) -> tuple[int, bool, str]:
    """(spp, denoise?, why) from a description's ``render`` section and stage overrides.

    ``spp`` 0 takes ``render.spp`` (else ``default_spp``); ``denoise`` "auto" denoises when ``render.denoise``
    and spp < ``render.denoise_below_spp``, "on" / "off" force it.
    """
    spp = spp or int(render.get("spp", default_spp))
    if spp < 1:
        raise PipelineError(f"spp must be >= 1, got {spp}")
    below = int(render.get("denoise_below_spp", 256))
    if denoise == "auto":
        do = bool(render.get("denoise", True)) and spp < below
        why = (f"auto: render.denoise={render.get('denoise', True)}, spp {spp} "
               f"{'<' if spp < below else '>='} denoise_below_spp {below}")
    elif denoise in ("on", "off"):
        do, why = denoise == "on", f"forced {denoise} by the stage parameters"
    else:
        raise PipelineError(f"denoise must be auto, on or off, got {denoise!r}")
    return spp, do, why
