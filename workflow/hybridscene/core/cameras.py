"""Pinhole cameras in the COLMAP/OpenCV convention and their one conversion to Mitsuba.

World-to-camera: ``x_cam = R @ x_world + t``; camera axes x right, y down, z forward; intrinsics
``K = [[fx,0,cx],[0,fy,cy],[0,0,1]]`` in pixels with the centre of the top-left pixel at (0.5, 0.5).
Mitsuba sensors look along +Z with +Y up and +X left, i.e. the OpenCV frame with x and y negated.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import PipelineError
from .files import atomic_path

# The largest image side a camera may have, in pixels (a larger one in cameras.json is taken as corrupt).
MAX_SIDE = 65536

# OpenCV camera axes expressed in Mitsuba camera axes (x and y flipped): x_mi = FLIP @ x_cv.
_FLIP = np.diag([-1.0, -1.0, 1.0])


@dataclass
class Camera:
    """One view. ``K``: (3, 3) pixels; ``R``: (3, 3) world-to-camera rotation; ``t``: (3,) metres."""

    name: str
    width: int
    height: int
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray

    def __post_init__(self):
        self.K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(self.K)) or not np.all(np.isfinite(self.R)) or not np.all(np.isfinite(self.t)):
            raise ValueError(f"camera {self.name}: non-finite K, R or t")

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, (3,) metres."""
        return -self.R.T @ self.t

    @property
    def forward(self) -> np.ndarray:
        """Viewing direction (camera +z) in world coordinates, (3,) unit vector."""
        return self.R[2].copy()

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N, 3) camera-frame points."""
        # einsum, not @: a (N, 3) x (3, 3) product through multithreaded BLAS is ~15x slower here.
        return np.einsum("ij,nj->ni", self.R, np.asarray(points_world, dtype=np.float64)) + self.t

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> ((N, 2) pixel coordinates (x, y), (N,) depth z in metres).

        Points at or behind the camera get pixel coordinates NaN-free but meaningless; check depth > 0.
        """
        cam = self.world_to_camera(points_world)
        z = cam[:, 2]
        safe = np.where(np.abs(z) > 1e-12, z, 1e-12)
        uvw = np.einsum("ij,nj->ni", self.K, cam)
        return uvw[:, :2] / safe[:, None], z

    def unproject(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates (x, y) and (N,) depth z (m, along the camera axis) -> (N, 3) world points.

        The inverse of :meth:`project` for points in front of the camera."""
        pixels = np.asarray(pixels, dtype=np.float64)
        homog = np.concatenate([pixels, np.ones((len(pixels), 1))], axis=1)
        cam = np.einsum("ij,nj->ni", np.linalg.inv(self.K), homog) * np.asarray(depth, dtype=np.float64)[:, None]
        return np.einsum("ji,nj->ni", self.R, cam - self.t)

    def pixel_rays(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates (x, y) -> (N, 3) unit ray directions in world coordinates."""
        pixels = np.asarray(pixels, dtype=np.float64)
        homog = np.concatenate([pixels, np.ones((len(pixels), 1))], axis=1)
        d_cam = np.einsum("ij,nj->ni", np.linalg.inv(self.K), homog)
        d_world = np.einsum("ji,nj->ni", self.R, d_cam)
        return d_world / np.linalg.norm(d_world, axis=1, keepdims=True)

    def scaled(self, downscale: int) -> "Camera":
        """The camera of the image resized by 1/``downscale`` (size rounded; pixel-centre convention kept:
        K rows 0 and 1 scaled by the actual width and height ratios). ``downscale`` 1 returns ``self``."""
        if downscale == 1:
            return self
        w, h = max(1, round(self.width / downscale)), max(1, round(self.height / downscale))
        K = self.K.copy()
        K[0] *= w / self.width
        K[1] *= h / self.height
        return Camera(self.name, w, h, K, self.R, self.t)

    def to_dict(self) -> dict:
        return {"name": self.name, "width": int(self.width), "height": int(self.height),
                "K": self.K.tolist(), "R": self.R.tolist(), "t": self.t.tolist()}

    @staticmethod
    def from_dict(d: dict) -> "Camera":
        """A view of ``cameras.json``; ``ValueError`` for a size that is not a whole number of pixels in
        1..:data:`MAX_SIDE`, or a K, R or t of the wrong shape or not finite."""
        for key in ("width", "height"):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or not 0 < v <= MAX_SIDE:
                raise ValueError(f"camera {d.get('name')}: {key} {v!r} is not a whole number of pixels in "
                                 f"1..{MAX_SIDE}")
        return Camera(str(d["name"]), int(d["width"]), int(d["height"]), d["K"], d["R"], d["t"])


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (R (3, 3), t (3,)) of a camera at ``eye`` looking at ``target``, image-up ~ ``up``.

    Raises ``ValueError`` for non-finite input, ``eye == target``, a zero ``up`` or ``up`` parallel to the
    viewing direction (no image-up direction is defined then)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    if not (np.all(np.isfinite(eye)) and np.all(np.isfinite(target)) and np.all(np.isfinite(up))):
        raise ValueError(f"look_at: non-finite eye {eye}, target {target} or up {up}")
    z = target - eye
    if np.linalg.norm(z) <= 1e-12 * max(1.0, np.abs(eye).max()):
        raise ValueError(f"look_at: eye and target coincide ({eye}), no viewing direction")
    if np.linalg.norm(up) == 0:
        raise ValueError("look_at: up is the zero vector")
    z /= np.linalg.norm(z)
    x = np.cross(z, up / np.linalg.norm(up))  # camera x (right) = forward x up; then y (down) = forward x right
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"look_at: viewing direction {z} parallel to up {up}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def intrinsics_from_fov(width: int, height: int, fov_x_deg: float) -> np.ndarray:
    """(3, 3) K with square pixels and the principal point at the image centre."""
    fx = 0.5 * width / math.tan(math.radians(fov_x_deg) / 2)
    return np.array([[fx, 0, width / 2], [0, fx, height / 2], [0, 0, 1]], dtype=np.float64)


def camera_to_mitsuba(cam: Camera) -> dict:
    """Mitsuba ``perspective`` sensor parameters for ``cam`` (no film / sampler).

    Returns a dict with ``to_world`` ((4, 4) numpy camera-to-world), ``fov`` (degrees, along x),
    ``principal_point_offset_x/y`` (fractions of the film width/height, Mitsuba's sign). Mitsuba cannot represent
    non-square pixels: |fx - fy| above 0.1% raises ``ValueError``.
    """
    fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
    if abs(fx - fy) > 1e-3 * fx or abs(cam.K[0, 1]) > 1e-9:
        raise ValueError(f"camera {cam.name}: Mitsuba needs square pixels and no skew, got K={cam.K.tolist()}")
    to_world = np.eye(4)
    to_world[:3, :3] = cam.R.T @ _FLIP
    to_world[:3, 3] = cam.center
    return {
        "to_world": to_world,
        "fov": math.degrees(2 * math.atan(0.5 * cam.width / fx)),
        # Mitsuba measures the offset of the optical axis from the film centre, with the opposite sign.
        "principal_point_offset_x": -(cx - cam.width / 2) / cam.width,
        "principal_point_offset_y": -(cy - cam.height / 2) / cam.height,
    }


def camera_from_mitsuba(name: str, width: int, height: int, to_world: np.ndarray, fov_x_deg: float,
                        principal_point_offset_x: float = 0.0, principal_point_offset_y: float = 0.0) -> Camera:
    """Inverse of :func:`camera_to_mitsuba`: (4, 4) camera-to-world + fov along x -> :class:`Camera`."""
    to_world = np.asarray(to_world, dtype=np.float64)
    K = intrinsics_from_fov(width, height, fov_x_deg)
    K[0, 2] -= principal_point_offset_x * width
    K[1, 2] -= principal_point_offset_y * height
    R = (to_world[:3, :3] @ _FLIP).T
    # Remove any scale Mitsuba may carry in to_world.
    u, _, vt = np.linalg.svd(R)
    R = u @ vt
    return Camera(name, width, height, K, R, -R @ to_world[:3, 3])


def find_camera(cameras: list[Camera], name: str, where: str | Path) -> tuple[int, Camera]:
    """(index, camera) of view ``name`` in ``cameras`` (as loaded from the cameras.json ``where``)."""
    names = [c.name for c in cameras]
    if name not in names:
        listed = ", ".join(names[:8]) + (f", ... ({len(names)} views)" if len(names) > 8 else "")
        raise PipelineError(f"view {name!r} is not in the cameras file; its views: {listed or 'none'}", where)
    return names.index(name), cameras[names.index(name)]


def load_cameras(path: str | Path) -> list[Camera]:
    """Read ``cameras.json`` ({"views": [...]}, docs/conventions.md) -> cameras sorted by name."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        cams = [Camera.from_dict(v) for v in data["views"]]
    except FileNotFoundError:
        raise PipelineError("file not found", path) from None
    except (KeyError, TypeError, ValueError) as e:
        raise PipelineError(f"not a valid cameras.json ({type(e).__name__}: {e})", path) from None
    return sorted(cams, key=lambda c: c.name)


def save_cameras(path: str | Path, cameras: list[Camera]) -> None:
    """Write ``cameras.json`` with views sorted by name (atomically)."""
    data = {"views": [c.to_dict() for c in sorted(cameras, key=lambda c: c.name)]}
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(data, indent=1))
