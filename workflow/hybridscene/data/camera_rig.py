"""The camera rig of a synthetic scene (toy or Mitsuba XML): view names, the held-out split, true cameras.

The rig is the ``camera_rig`` section of a scene description, parsed into :class:`CameraRig` (defaults and
descriptions in one place; unknown keys are errors naming the key).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera, intrinsics_from_fov, look_at
from ..core.errors import PipelineError
from ..core.params import from_mapping, param


@dataclass(frozen=True)
class CameraRig:
    """The ``camera_rig`` section of a scene description: cameras on an ellipse looking at a target."""

    n_views: int = param(48, "number of views (view_000 ...), 360/n_views degrees apart", minimum=1)
    heldout_every: int = param(8, "every heldout_every-th view (indices k-1, 2k-1, ...) is held out; 0: none",
                               minimum=0)
    width: int = param(640, "image width in pixels", minimum=1)
    height: int = param(480, "image height in pixels", minimum=1)
    fov_x_deg: float = param(70.0, "horizontal field of view in degrees", exclusive_minimum=0, maximum=179)
    target: tuple[float, float, float] = param((0.0, 0.45, 0.0), "point every camera looks at (plus jitter), m")
    radii: tuple[float, float] = param((1.9, 1.5), "ellipse radii along x and z around the target, m")
    height_mid: float = param(1.4, "camera heights: height_mid + height_amp * sin(height_cycles * angle), m")
    height_amp: float = param(0.4, "amplitude of the camera height oscillation, m")
    height_cycles: float = param(2.0, "height oscillations per turn")
    target_jitter: float = param(0.1, "look-at point jittered uniformly by up to this per axis, m (seeded)",
                                 minimum=0)
    start_angle_deg: float = param(0.0, "angle of view_000 on the ellipse, degrees")
    seed: int = param(0, "seed of the look-at jitter")


def camera_rig(description: dict) -> CameraRig:
    """The description's ``camera_rig`` section as a :class:`CameraRig` (the section is required)."""
    rig = description.get("camera_rig")
    if not isinstance(rig, dict):
        raise PipelineError("scene description has no 'camera_rig' section")
    return from_mapping(CameraRig, rig, "camera_rig")


def view_names(description: dict) -> tuple[list[str], list[str]]:
    """(train, held-out) view names ``view_000``...; every ``heldout_every``-th view (indices k-1, 2k-1, ...)
    is held out; ``heldout_every`` 0 holds out none."""
    rig = camera_rig(description)
    n, k = rig.n_views, rig.heldout_every
    names = [f"view_{i:03d}" for i in range(n)]
    held = [nm for i, nm in enumerate(names) if k > 0 and i % k == k - 1]
    return [nm for nm in names if nm not in held], held


def toy_cameras(description: dict) -> list[Camera]:
    """True cameras of all views, sorted by name (docs/conventions.md).

    Camera centres lie on an ellipse (``radii`` [rx, rz] m, around ``target``'s x, z) at heights
    ``height_mid + height_amp * sin(height_cycles * phi)``; each looks at ``target`` plus a seeded jitter
    of up to ``target_jitter`` m, with image-up = world +Y. Consecutive views are 360/n degrees apart.
    """
    rig = camera_rig(description)
    n, w, h = rig.n_views, rig.width, rig.height
    K = intrinsics_from_fov(w, h, rig.fov_x_deg)
    target = np.asarray(rig.target, dtype=np.float64)
    rx, rz = rig.radii
    phase = math.radians(rig.start_angle_deg)
    rng = np.random.default_rng(rig.seed)
    offsets = rng.uniform(-rig.target_jitter, rig.target_jitter, size=(n, 3))
    cams = []
    for i in range(n):
        phi = phase + 2 * math.pi * i / n
        height = rig.height_mid + rig.height_amp * math.sin(rig.height_cycles * phi)
        eye = np.array([target[0] + rx * math.cos(phi), height, target[2] + rz * math.sin(phi)])
        R, t = look_at(eye, target + offsets[i])
        cams.append(Camera(f"view_{i:03d}", w, h, K, R, t))
    return cams
