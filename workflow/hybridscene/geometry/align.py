"""Similarity alignment of reconstructions (Umeyama) and camera pose errors against a reference.

A :class:`Sim3` maps points of one frame to another: ``x' = s R x + t``. Applied to a camera it moves the
camera centre the same way and rescales the camera frame, so that the aligned camera sees the mapped
points where the original camera saw the original points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.params import param


@dataclass
class EvalSfmParams:
    """Parameters of the ``evaluate_sfm`` stage."""

    extent: float = param(0.0, "scene extent (m) for relative position errors; 0: diagonal of the true centres' box",
                          minimum=0)


@dataclass
class MetricParams:
    """Parameters of the ``metric_cameras`` stage (the scene's ``metres_per_unit`` for photo folders)."""

    metres_per_unit: float = param(1.0, "scale of the SfM frame when no ground-truth alignment is given (real "
                                        "scenes)", exclusive_minimum=0)


@dataclass
class Sim3:
    """``x' = s R x + t``: scale ``s`` (target units per source unit), rotation ``R`` (3, 3), ``t`` (3,)."""

    s: float
    R: np.ndarray
    t: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) source points -> (N, 3) target points."""
        return self.s * np.asarray(points, dtype=np.float64) @ self.R.T + self.t

    def to_dict(self) -> dict:
        """``{"scale", "R", "t"}`` (plain floats and lists): the JSON form (``mvs/transform.json``, the
        ``sim3`` of ``report/sfm.json``); :meth:`from_dict` reads it back."""
        return {"scale": float(self.s), "R": self.R.tolist(), "t": self.t.tolist()}

    @staticmethod
    def from_dict(d: dict, source=None) -> "Sim3":
        """Inverse of :meth:`to_dict`. A missing key, a non-positive scale or non-finite values raise
        :class:`PipelineError` naming ``source`` (the file the dict came from)."""
        try:
            s, R, t = float(d["scale"]), np.asarray(d["R"], float).reshape(3, 3), np.asarray(d["t"], float).reshape(3)
        except (KeyError, TypeError, ValueError) as e:
            raise PipelineError(f"not a similarity transform {{scale, R, t}} ({type(e).__name__}: {e})",
                                source) from None
        if not (s > 0 and np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise PipelineError("transform has a non-positive scale or non-finite values", source)
        return Sim3(s, R, t)

    @staticmethod
    def identity() -> "Sim3":
        return Sim3(1.0, np.eye(3), np.zeros(3))


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity ``(s, R, t)`` with ``dst ≈ s R src + t`` (Umeyama 1991).

    ``src``, ``dst``: (N, 3). ``with_scale=False`` fixes ``s = 1``. Raises ``ValueError`` for N < 3,
    mismatched shapes, non-finite values or degenerate (coincident or collinear) source or target points.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"umeyama: expected two (N, 3) arrays, got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise ValueError(f"umeyama: need at least 3 point pairs, got {len(src)}")
    if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
        raise ValueError("umeyama: non-finite coordinates")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    for name, x in (("source", xs), ("target", xd)):
        sv = np.linalg.svd(x, compute_uv=False)
        if sv[0] <= 1e-12 * max(1.0, np.abs(x).max()) or sv[1] <= 1e-9 * sv[0]:
            raise ValueError(f"umeyama: degenerate {name} points (coincident or collinear)")
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2] = -1.0
    R = u @ np.diag(sign) @ vt
    s = float((d * sign).sum() / (xs ** 2).sum() * len(src)) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    return s, R, t


def align_cameras(estimated: list[Camera], truth: list[Camera], with_scale: bool = True) -> Sim3:
    """Sim3 from the estimated frame to the true frame, fitted to the centres of the views in both (by name).

    Raises ``ValueError`` when fewer than 3 views are shared or their centres are collinear.
    """
    true_by_name = {c.name: c for c in truth}
    common = sorted(c.name for c in estimated if c.name in true_by_name)
    est_by_name = {c.name: c for c in estimated}
    if len(common) < 3:
        raise ValueError(f"align_cameras: need 3 views shared with the truth, got {len(common)}: {common}")
    src = np.stack([est_by_name[n].center for n in common])
    dst = np.stack([true_by_name[n].center for n in common])
    return Sim3(*umeyama(src, dst, with_scale=with_scale))


def transform_cameras(sim: Sim3, cameras: list[Camera]) -> list[Camera]:
    """Cameras in the target frame: ``R' = R Rs^T``, centre ``c' = s Rs c + ts``, ``t' = -R' c'``."""
    out = []
    for c in cameras:
        R = c.R @ sim.R.T
        centre = sim.apply(c.center[None])[0]
        out.append(Camera(c.name, c.width, c.height, c.K, R, -R @ centre))
    return out


def transform_points(sim: Sim3, points: np.ndarray) -> np.ndarray:
    """(N, 3) points in the target frame."""
    return sim.apply(points)


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle of the relative rotation ``Ra Rb^T`` in degrees (from the chord ``|Ra - Rb|_F``, which stays
    accurate for small angles, unlike the arccos of the trace)."""
    chord = np.linalg.norm(np.asarray(Ra) - np.asarray(Rb)) / (2 * np.sqrt(2))
    return float(np.degrees(2 * np.arcsin(np.clip(chord, 0.0, 1.0))))


def _summary(values: list[float]) -> dict:
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max())}


def camera_errors(aligned: list[Camera], truth: list[Camera], extent: float | None = None) -> dict:
    """Pose and focal errors of ``aligned`` cameras (already in the true frame) per shared view.

    ``extent`` (metres) defaults to the diagonal of the bounding box of the true camera centres (of all
    views in ``truth``). Returns ``{"extent", "per_view": {name: {"rotation_deg", "position_m",
    "position_fraction", "focal_rel"}}, "summary": {key: {"mean", "median", "max"}}}``; the focal error
    is ``|f - f_true| / f_true`` with ``f`` the mean of ``fx`` and ``fy``.
    """
    true_by_name = {c.name: c for c in truth}
    common = [c for c in aligned if c.name in true_by_name]
    if not common:
        raise ValueError("camera_errors: no view shared with the truth")
    if extent is None:
        centres = np.stack([c.center for c in truth])
        extent = float(np.linalg.norm(centres.max(0) - centres.min(0)))
    if not extent > 0:
        raise ValueError(f"camera_errors: scene extent must be positive, got {extent}")
    per_view = {}
    for c in sorted(common, key=lambda c: c.name):
        g = true_by_name[c.name]
        pos = float(np.linalg.norm(c.center - g.center))
        f, f_true = 0.5 * (c.K[0, 0] + c.K[1, 1]), 0.5 * (g.K[0, 0] + g.K[1, 1])
        per_view[c.name] = {"rotation_deg": rotation_angle_deg(c.R, g.R), "position_m": pos,
                            "position_fraction": pos / extent, "focal_rel": abs(f - f_true) / f_true}
    keys = ("rotation_deg", "position_m", "position_fraction", "focal_rel")
    summary = {k: _summary([v[k] for v in per_view.values()]) for k in keys}
    return {"extent": extent, "per_view": per_view, "summary": summary}
