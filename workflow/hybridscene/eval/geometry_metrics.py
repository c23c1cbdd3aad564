"""Geometry accuracy against ground truth: per-view depth maps and the global mesh.

* :func:`depth_accuracy`: relative depth errors of an estimated depth map against a ground-truth one.
* :func:`gt_depth_for_camera`: ground-truth depth for any pinhole camera (e.g. 639x479 undistorted SfM
  cameras aligned to the true frame), by ray casting the GT mesh with :mod:`hybridscene.render.gbuffer`.
* :func:`mesh_fscore`: precision / recall / F-score of an estimated mesh at a distance threshold, from
  seeded, area-weighted surface samples and sample-to-surface distances (scipy ``cKDTree`` nearest samples,
  refined to exact point-to-triangle distances). Recall can be restricted to the GT surface seen by the
  cameras (:func:`visible_from_cameras`): a closed room's GT mesh includes walls and backs that no camera
  sees, which no reconstruction can recover.
* :func:`scene_extent`: the length the thresholds are relative to.
* :func:`class_depth_summaries`, :func:`class_fscores`: the same depth and mesh metrics per material class
  (:mod:`hybridscene.core.material_classes`) when the GT mesh has the face property ``material_class``: a depth
  pixel belongs to the class of the GT triangle it sees, a GT sample to that of its triangle, an estimated
  sample to that of its nearest GT triangle (precision per class).

Units: metres; depth is z along the camera axis (docs/conventions.md).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.material_classes import MATERIAL_CLASSES
from ..core.mesh_geometry import face_areas
from ..core.mesh_io import Mesh
from ..core.params import param

log = logging.getLogger(__name__)


@dataclass
class EvaluateMvsParams:
    """Parameters of the MVS evaluation (config section ``evaluate_mvs``)."""

    # Main F-score threshold as a fraction of the scene extent (GT mesh bounding-box diagonal).
    fscore_threshold_fraction: float = param(0.01, "F-score threshold / extent", exclusive_minimum=0)
    # Further thresholds (fractions of the extent) reported in "mesh.curve".
    extra_threshold_fractions: list[float] = param([0.0025, 0.005, 0.02, 0.05], "extra F-score thresholds / extent")
    # Surface samples drawn on each mesh (area-weighted); distances are refined to exact point-to-triangle ones,
    # so the spacing (toy room, 3e5: ~1.8 cm) need not be far below the threshold (7 cm).
    n_samples: int = param(300_000, "surface samples per mesh", minimum=1)
    # Sample-to-surface distances are searched up to this fraction of the extent (clipped beyond; keeps the
    # search fast for unreconstructed GT surface); must exceed every threshold fraction.
    max_distance_fraction: float = param(0.1, "distance search bound / extent", exclusive_minimum=0)
    # Seed of the surface sampling.
    seed: int = param(0, "sampling seed")
    # A GT sample counts as seen by a camera when its depth is within this relative tolerance of the GT G-buffer.
    visibility_rel_tol: float = param(0.02, "visibility depth tolerance (relative)", minimum=0)
    # Recall over the GT surface seen by at least one camera (True) or over the whole GT mesh (False).
    recall_visible_only: bool = param(True, "recall over camera-visible GT only")


def depth_accuracy(est_depth: np.ndarray, est_valid: np.ndarray, gt_depth: np.ndarray,
                   gt_valid: np.ndarray, thresholds=(0.01, 0.05)) -> dict:
    """Accuracy of an (H, W) estimated depth map (m) against an (H, W) ground truth (m).

    ``est_valid`` / ``gt_valid``: (H, W) bool (or 0/1). Pixels compared: estimated-valid and gt-valid with
    gt depth > 0 and finite estimates. Returns plain floats / ints:

    * ``within_1pct``, ``within_5pct`` (one key per threshold t, named ``within_{100 t:g}pct``): fraction of the
      compared pixels with ``|d - gt| / gt < t`` (0 when nothing is compared);
    * ``completeness``: fraction of gt-valid pixels that have a valid estimate;
    * ``complete_within_1pct`` ...: fraction of gt-valid pixels with a valid estimate within t (accuracy
      and completeness in one number);
    * ``mean_abs_rel``, ``median_abs_rel``: of ``|d - gt| / gt`` over the compared pixels; ``rmse_m``;
    * counts ``n_est_valid``, ``n_gt_valid``, ``n_compared``, ``n_est_valid_without_gt`` (estimates where the
      ground truth has no surface; not in the fractions above).
    """
    est = np.asarray(est_depth, np.float64)
    gt = np.asarray(gt_depth, np.float64)
    if est.shape != gt.shape:
        raise ValueError(f"depth_accuracy: estimated depth {est.shape} and ground truth {gt.shape} differ")
    ev = np.asarray(est_valid).astype(bool) & np.isfinite(est) & (est > 0)
    gv = np.asarray(gt_valid).astype(bool) & np.isfinite(gt) & (gt > 0)
    both = ev & gv
    n_cmp, n_gt = int(both.sum()), int(gv.sum())
    rel = np.abs(est[both] - gt[both]) / gt[both]
    out: dict = {}
    for t in thresholds:
        hits = int(np.count_nonzero(rel < t))
        key = f"{100 * t:g}pct"
        out[f"within_{key}"] = hits / n_cmp if n_cmp else 0.0
        out[f"complete_within_{key}"] = hits / n_gt if n_gt else 0.0
    out["completeness"] = n_cmp / n_gt if n_gt else 0.0
    out["mean_abs_rel"] = float(rel.mean()) if n_cmp else 0.0
    out["median_abs_rel"] = float(np.median(rel)) if n_cmp else 0.0
    out["rmse_m"] = float(np.sqrt(np.mean((est[both] - gt[both]) ** 2))) if n_cmp else 0.0
    out.update(n_est_valid=int(ev.sum()), n_gt_valid=n_gt, n_compared=n_cmp,
               n_est_valid_without_gt=int((ev & ~gv).sum()))
    return out


def gt_depth_for_camera(gt, camera: Camera, with_triangle: bool = False) -> tuple[np.ndarray, ...]:
    """Ground-truth (depth (H, W) float32 z in m, valid (H, W) bool) for ``camera`` (H x W = its size), and
    with ``with_triangle`` the (H, W) int32 index of the GT face each pixel sees (-1: none) as a third item.

    ``gt``: the GT :class:`Mesh` or, to reuse across views, its
    :func:`hybridscene.render.scene.mesh_scene`.
    """
    from ..render.gbuffer import render_gbuffer
    from ..render.scene import mesh_scene

    scene = mesh_scene(gt, "gt") if isinstance(gt, Mesh) else gt
    g = render_gbuffer(scene, camera)
    if with_triangle:
        return g["depth"], g["valid"], np.where(g["valid"], g["triangle"], -1).astype(np.int32)
    return g["depth"], g["valid"]


def scene_extent(reference) -> float:
    """Scene size (m) that thresholds are relative to: the diagonal of the axis-aligned bounding box of the
    GT mesh vertices (a :class:`Mesh`), or, for a list of :class:`Camera` (scenes without GT), of the camera
    centres. Toy room 5 x 2.8 x 4 m: 7.0 m."""
    if isinstance(reference, Mesh):
        pts = np.asarray(reference.vertices, np.float64)
    else:
        pts = np.array([c.center for c in reference], np.float64).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError("scene_extent: no points")
    return float(np.linalg.norm(pts.max(0) - pts.min(0)))


def sample_surface(mesh: Mesh, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniformly distributed over the surface area of ``mesh`` (seeded).

    Returns ((n, 3) float64 points, (n,) int64 face indices); empty arrays when the mesh has no area
    (no faces, only degenerate ones).
    """
    area = face_areas(mesh.vertices, mesh.faces)
    total = float(area.sum()) if len(area) else 0.0
    if n <= 0 or not total > 0:
        return np.zeros((0, 3)), np.zeros(0, np.int64)
    rng = np.random.default_rng(seed)
    face = rng.choice(len(area), size=int(n), p=area / total)
    r1, r2 = rng.random(int(n)), rng.random(int(n))
    s = np.sqrt(r1)
    w0, w1, w2 = 1.0 - s, s * (1.0 - r2), s * r2
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.int64)[face]
    pts = w0[:, None] * v[f[:, 0]] + w1[:, None] * v[f[:, 1]] + w2[:, None] * v[f[:, 2]]
    return pts, face


def visible_from_cameras(points: np.ndarray, cameras: list[Camera], depth_maps: list[np.ndarray],
                         valid_maps: list[np.ndarray], rel_tol: float = 0.02) -> np.ndarray:
    """(N,) bool: which of the (N, 3) surface points are seen by at least one camera.

    A point is seen by a camera when it projects inside its image, in front of it, and its depth z is at most
    ``(1 + rel_tol)`` x the largest valid G-buffer depth among the 2 x 2 pixel centres around its projection
    (the bilinear neighbourhood), i.e. no surface lies in front of it. Taking the largest of the four keeps
    points on surfaces seen at grazing angles and at silhouettes, where the depth varies within a pixel.
    ``depth_maps`` / ``valid_maps``: the (H, W) G-buffer depth (m) and validity of each camera, rendered from
    the same surface (:func:`gt_depth_for_camera`).
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    seen = np.zeros(len(pts), bool)
    for cam, depth, valid in zip(cameras, depth_maps, valid_maps):
        todo = np.flatnonzero(~seen)
        if len(todo) == 0:
            break
        px, z = cam.project(pts[todo])
        h, w = depth.shape
        inside = (z > 0) & (px[:, 0] >= 0) & (px[:, 0] <= w) & (px[:, 1] >= 0) & (px[:, 1] <= h)
        idx, px, z = todo[inside], px[inside], z[inside]
        c0 = np.clip(np.floor(px[:, 0] - 0.5).astype(np.int64), 0, w - 1)
        r0 = np.clip(np.floor(px[:, 1] - 0.5).astype(np.int64), 0, h - 1)
        c1, r1 = np.minimum(c0 + 1, w - 1), np.minimum(r0 + 1, h - 1)
        dmax = np.zeros(len(z))
        for r, c in ((r0, c0), (r0, c1), (r1, c0), (r1, c1)):
            dmax = np.maximum(dmax, np.where(valid[r, c], depth[r, c], 0.0))
        ok = (dmax > 0) & (z <= (1.0 + rel_tol) * dmax)
        seen[idx[ok]] = True
    return seen


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N,) exact Euclidean distance of (N, 3) points ``p`` to the (N, 3)-cornered triangles (a, b, c).

    Closest-point region tests of Ericson, *Real-Time Collision Detection* (2005), sec. 5.1.5, vectorized.
    Triangles must have non-zero area.
    """
    p, a, b, c = (np.asarray(x, np.float64) for x in (p, a, b, c))

    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    def safe(x):
        return np.where(np.abs(x) > 1e-300, x, 1e-300)

    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = safe(va + vb + vc)
    q = a + ab * (vb / denom)[:, None] + ac * (vc / denom)[:, None]  # interior
    # Apply the regions in reverse order of precedence, so the first matching test of Ericson wins.
    e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    q = np.where(e_bc[:, None], b + (c - b) * ((d4 - d3) / safe((d4 - d3) + (d5 - d6)))[:, None], q)
    e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    q = np.where(e_ac[:, None], a + ac * (d2 / safe(d2 - d6))[:, None], q)
    q = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, q)
    e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    q = np.where(e_ab[:, None], a + ab * (d1 / safe(d1 - d3))[:, None], q)
    q = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, q)
    q = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, q)
    return np.linalg.norm(p - q, axis=1)


def _surface_distance(query: np.ndarray, ref_pts: np.ndarray, ref_face: np.ndarray, ref: Mesh, k: int = 4,
                      max_distance: float = np.inf, chunk: int = 200_000, return_face: bool = False):
    """(N,) distance of (N, 3) ``query`` points to the surface of ``ref``, from its samples ``ref_pts`` (with
    their faces ``ref_face``): exact point-to-triangle distance to the faces of the ``k`` nearest samples,
    never more than the distance to the nearest sample. Distances beyond ``max_distance`` are returned as
    ``max_distance`` (the k-d tree search stops there, which keeps far-away queries fast).

    ``return_face``: also return the (N,) face of ``ref`` nearest to each query (the one the distance was
    measured to; for queries with no sample within ``max_distance``, the face of the nearest sample)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(ref_pts)
    v = np.asarray(ref.vertices, np.float64)
    f = np.asarray(ref.faces, np.int64)
    k = int(min(k, len(ref_pts)))
    bound = float(max_distance) if np.isfinite(max_distance) else np.inf
    out = np.empty(len(query))
    faces_out = np.full(len(query), -1, np.int64)
    for s in range(0, len(query), chunk):
        q = query[s:s + chunk]
        d, idx = tree.query(q, k=k, distance_upper_bound=bound)
        d, idx = d.reshape(len(q), k), idx.reshape(len(q), k)
        found = idx < len(ref_pts)  # missing neighbours (beyond the bound) have index len(ref_pts)
        dist = np.full(len(q), bound)
        rows, cols = np.nonzero(found)
        if len(rows):
            tri = f[ref_face[idx[rows, cols]]]
            dt = point_triangle_distance(q[rows], v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]])
            best = np.full((len(q), k), np.inf)
            best[rows, cols] = np.minimum(dt, d[rows, cols])
            dist = np.minimum(dist, best.min(axis=1))
            if return_face:
                hit = np.isfinite(best).any(axis=1)
                col = best.argmin(axis=1)
                faces_out[s:s + chunk][hit] = ref_face[idx[hit, col[hit]]]
        out[s:s + chunk] = dist
    if not return_face:
        return out
    far = np.flatnonzero(faces_out < 0)
    if len(far):
        _, nearest = tree.query(query[far], k=1)
        faces_out[far] = ref_face[np.asarray(nearest).reshape(-1)]
    return out, faces_out


def mesh_distances(est_mesh: Mesh, gt_mesh: Mesh, n_samples: int, seed: int = 0, gt_visible=None,
                   max_distance: float = np.inf, with_faces: bool = False) -> dict:
    """Sample-to-surface distances between the two meshes (see :func:`mesh_fscore` for the sampling).

    Returns ``d_est`` ((n,) m, each estimated sample to the GT surface), ``d_gt`` ((n,) m, each GT sample
    to the estimated surface), both clipped at ``max_distance`` (m; set it above every threshold of
    interest: the search is much faster for far-away points), ``gt_visible`` ((n,) bool), and the areas /
    sample spacing. Empty distance arrays when a mesh has no area. ``with_faces``: also ``gt_face`` ((n,), the
    GT face of each GT sample) and ``est_gt_face`` ((n,), the GT face nearest to each estimated sample).
    """
    est_pts, est_face = sample_surface(est_mesh, n_samples, seed)
    gt_pts, gt_face = sample_surface(gt_mesh, n_samples, seed + 1)
    gt_area = float(face_areas(gt_mesh.vertices, gt_mesh.faces).sum())
    vis = np.ones(len(gt_pts), bool) if gt_visible is None else np.asarray(gt_visible(gt_pts), bool)
    out = {"est_area_m2": float(face_areas(est_mesh.vertices, est_mesh.faces).sum()), "gt_area_m2": gt_area,
           "gt_sample_spacing_m": float(np.sqrt(gt_area / n_samples)) if n_samples > 0 else 0.0,
           "gt_visible": vis, "d_est": np.zeros(0), "d_gt": np.zeros(0)}
    if with_faces:
        out.update(gt_face=gt_face, est_gt_face=np.zeros(0, np.int64))
    if len(est_pts) and len(gt_pts):
        if with_faces:
            out["d_est"], out["est_gt_face"] = _surface_distance(est_pts, gt_pts, gt_face, gt_mesh,
                                                                 max_distance=max_distance, return_face=True)
        else:
            out["d_est"] = _surface_distance(est_pts, gt_pts, gt_face, gt_mesh, max_distance=max_distance)
        out["d_gt"] = _surface_distance(gt_pts, est_pts, est_face, est_mesh, max_distance=max_distance)
    return out


def fscore_from_distances(dist: dict, threshold_m: float) -> dict:
    """Precision / recall / F-score at ``threshold_m`` from :func:`mesh_distances` output (plain floats).

    ``recall`` counts the visible GT samples only; ``recall_all_gt`` all of them."""
    d_est, d_gt, vis = dist["d_est"], dist["d_gt"], dist["gt_visible"]
    p = float(np.mean(d_est < threshold_m)) if len(d_est) else 0.0
    r = float(np.mean(d_gt[vis] < threshold_m)) if len(d_gt) and vis.any() else 0.0
    r_all = float(np.mean(d_gt < threshold_m)) if len(d_gt) else 0.0
    f = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return {"threshold": float(threshold_m), "precision": p, "recall": r, "fscore": float(f), "recall_all_gt": r_all}


def mesh_fscore(est_mesh: Mesh, gt_mesh: Mesh, threshold_m: float, n_samples: int, seed: int = 0,
                gt_visible=None, max_distance: float = np.inf) -> dict:
    """Precision, recall and F-score of ``est_mesh`` against ``gt_mesh`` at ``threshold_m`` (m).

    ``n_samples`` seeded, area-weighted surface samples are drawn on each mesh. Precision: fraction of the
    estimated samples within ``threshold_m`` of the GT surface; recall: fraction of the GT samples within
    ``threshold_m`` of the estimated surface; F = 2PR / (P + R) (0 when both are 0). Sample-to-surface
    distance: nearest samples of the other mesh (``cKDTree``), refined by the exact distance to the
    triangles those samples lie on, so identical meshes give 0; plain sample-to-sample distances would be
    off by about the sample spacing ``sqrt(area / n_samples)`` (reported as ``gt_sample_spacing_m``).

    ``gt_visible``: optional callable ``(N, 3) points -> (N,) bool`` (e.g. :func:`visible_from_cameras`
    with the cameras' G-buffers); when given, ``recall`` counts only the visible GT samples (all GT samples
    still serve as the reference for precision; ``recall_all_gt`` counts all). Degenerate faces and holes
    are fine: zero-area faces are never sampled; a mesh without area gives precision / recall 0.
    ``max_distance``: distances are clipped there (faster; keep it above ``threshold_m``). Returns plain
    floats and counts.
    """
    dist = mesh_distances(est_mesh, gt_mesh, n_samples, seed, gt_visible, max_distance)
    out = fscore_from_distances(dist, threshold_m)
    vis = dist["gt_visible"]
    out.update(n_samples=int(n_samples), est_area_m2=dist["est_area_m2"], gt_area_m2=dist["gt_area_m2"],
               gt_sample_spacing_m=dist["gt_sample_spacing_m"], n_gt_samples_visible=int(vis.sum()),
               gt_visible_fraction=float(vis.mean()) if len(vis) else 0.0,
               est_to_gt_median_m=float(np.median(dist["d_est"])) if len(dist["d_est"]) else 0.0,
               gt_to_est_median_m=float(np.median(dist["d_gt"][vis])) if len(dist["d_gt"]) and vis.any() else 0.0)
    return out


def face_classes(gt: Mesh) -> np.ndarray | None:
    """(F,) int material class of each GT face (index into ``MATERIAL_CLASSES``), or None when the mesh has no
    ``material_class`` face property."""
    data = gt.face_data or {}
    return np.asarray(data["material_class"], np.int64) if "material_class" in data else None


def class_fscores(dist: dict, face_class: np.ndarray, fractions, extent: float, main_fraction: float) -> dict:
    """Per material class {name: {precision, recall, fscore, recall_all_gt at ``main_fraction`` x ``extent``,
    "curve" over ``fractions``, sample counts}} from :func:`mesh_distances` output computed ``with_faces``.

    Recall of class c: the visible GT samples on class-c faces within the threshold of the estimate; precision
    of class c: the estimated samples whose nearest GT face has class c within the threshold of the GT. Only
    classes with GT samples are listed."""
    gt_cls = face_class[dist["gt_face"]] if len(dist["gt_face"]) else np.zeros(0, np.int64)
    est_cls = face_class[dist["est_gt_face"]] if len(dist["est_gt_face"]) else np.zeros(0, np.int64)
    out = {}
    for c in np.unique(gt_cls):
        on_gt, on_est = gt_cls == c, est_cls == c
        sub = {"d_est": dist["d_est"][on_est] if len(dist["d_est"]) else np.zeros(0),
               "d_gt": dist["d_gt"][on_gt] if len(dist["d_gt"]) else np.zeros(0),
               "gt_visible": dist["gt_visible"][on_gt]}
        main = fscore_from_distances(sub, main_fraction * extent)
        out[MATERIAL_CLASSES[int(c)]] = {
            **main, "n_gt_samples": int(on_gt.sum()), "n_gt_samples_visible": int(sub["gt_visible"].sum()),
            "n_est_samples": int(on_est.sum()),
            "curve": [{"fraction": fr, **fscore_from_distances(sub, fr * extent)} for fr in fractions]}
    return out


def class_depth_summaries(per_class_views: dict) -> dict:
    """{class name: :func:`depth_summary`} from {class index: {view: depth_accuracy on that class's pixels}}."""
    return {MATERIAL_CLASSES[int(c)]: depth_summary(views) for c, views in sorted(per_class_views.items())}


# ------------------------------------------------------------------------------------ the MVS evaluation

def depth_summary(per_view: dict) -> dict:
    """Pixel-weighted totals over all views of :func:`depth_accuracy` results ({view: result}) plus the mean
    over views of the main fractions."""
    n_cmp = sum(v["n_compared"] for v in per_view.values())
    n_gt = sum(v["n_gt_valid"] for v in per_view.values())
    out = {"n_views": len(per_view), "n_compared": n_cmp, "n_gt_valid": n_gt,
           "n_est_valid": sum(v["n_est_valid"] for v in per_view.values())}
    for key in ("within_1pct", "within_5pct", "mean_abs_rel"):
        out[key] = sum(v[key] * v["n_compared"] for v in per_view.values()) / n_cmp if n_cmp else 0.0
    for key in ("complete_within_1pct", "complete_within_5pct", "completeness"):
        out[key] = sum(v[key] * v["n_gt_valid"] for v in per_view.values()) / n_gt if n_gt else 0.0
    for key in ("within_1pct", "within_5pct", "completeness", "median_abs_rel"):
        out[f"view_mean_{key}"] = float(np.mean([v[key] for v in per_view.values()])) if per_view else 0.0
    return out


def evaluate_mvs(cameras: list[Camera], load_depth, gt: Mesh, est: Mesh, params: EvaluateMvsParams) -> dict:
    """The MVS report (``report/mvs.json``): depth accuracy of each view's depth map against depth ray-cast
    from ``gt`` with the same camera, and precision / recall / F-score of ``est`` against ``gt`` at
    ``params.fscore_threshold_fraction`` x the scene extent (recall over the GT surface the cameras see when
    ``params.recall_visible_only``), with the curve over the other thresholds.

    When ``gt`` has the face property ``material_class``, "depth.by_class" and "mesh.by_class" give the same
    metrics per material class (:func:`class_depth_summaries`, :func:`class_fscores`); the overall numbers do not
    depend on it.

    ``load_depth(camera)`` -> (z (H, W) m, valid (H, W) bool) of the estimate. Both meshes need faces.
    Raises :class:`PipelineError` when ``max_distance_fraction`` does not exceed every threshold fraction.
    """
    from ..core.errors import PipelineError
    from ..render.scene import mesh_scene

    extent = scene_extent(gt)
    t0 = time.perf_counter()
    scene = mesh_scene(gt, "gt")
    face_class = face_classes(gt)
    per_view, gt_depths, gt_valids, per_class_views = {}, [], [], {}
    for cam in cameras:
        z, valid = load_depth(cam)
        gd, gv, tri = gt_depth_for_camera(scene, cam, with_triangle=True)
        gt_depths.append(gd)
        gt_valids.append(gv)
        per_view[cam.name] = depth_accuracy(z, valid, gd, gv)
        if face_class is not None:
            pix_class = np.where(tri >= 0, face_class[np.maximum(tri, 0)], -1)
            for c in np.unique(pix_class[pix_class >= 0]):
                per_class_views.setdefault(int(c), {})[cam.name] = depth_accuracy(z, valid, gd, gv & (pix_class == c))
        log.info("%s: within 1%% %.3f, 5%% %.3f, completeness %.3f", cam.name, per_view[cam.name]["within_1pct"],
                 per_view[cam.name]["within_5pct"], per_view[cam.name]["completeness"])
    t_depth = time.perf_counter() - t0

    t0 = time.perf_counter()
    visible = None
    if params.recall_visible_only:
        def visible(p):
            return visible_from_cameras(p, cameras, gt_depths, gt_valids, params.visibility_rel_tol)
    fractions = sorted(set(params.extra_threshold_fractions) | {params.fscore_threshold_fraction})
    if params.max_distance_fraction <= fractions[-1]:
        raise PipelineError(f"max_distance_fraction {params.max_distance_fraction} must exceed the largest "
                            f"threshold fraction {fractions[-1]}")
    dist = mesh_distances(est, gt, params.n_samples, params.seed, visible, params.max_distance_fraction * extent,
                          with_faces=face_class is not None)
    thr = params.fscore_threshold_fraction * extent
    main_score = fscore_from_distances(dist, thr)
    curve = [{"fraction": fr, **fscore_from_distances(dist, fr * extent)} for fr in fractions]
    vis = dist["gt_visible"]
    by_class = (class_fscores(dist, face_class, fractions, extent, params.fscore_threshold_fraction)
                if face_class is not None else None)
    t_mesh = time.perf_counter() - t0
    log.info("mesh: precision %.4f recall %.4f F %.4f at %.4f m (1%% of extent %.3f m); %.1f%% of the GT surface "
             "visible", main_score["precision"], main_score["recall"], main_score["fscore"], thr, extent,
             100 * vis.mean() if len(vis) else 0.0)
    report = {
        "scene_extent_m": extent,
        "scene_extent_definition": "diagonal of the axis-aligned bounding box of the GT mesh vertices",
        "depth": {"summary": depth_summary(per_view), "views": per_view,
                  "definition": "within_Xpct: fraction of pixels valid in both maps with |d - gt| / gt < X; "
                                "completeness: fraction of GT-valid pixels with a valid estimate; GT depth "
                                "ray-cast from the GT mesh with the evaluated cameras"},
        "mesh": {**main_score, "threshold_fraction": params.fscore_threshold_fraction, "curve": curve,
                 "recall_over": "GT surface visible from >= 1 camera" if params.recall_visible_only else "all GT",
                 "n_samples": params.n_samples, "seed": params.seed,
                 "n_gt_samples_visible": int(vis.sum()), "gt_visible_fraction": float(vis.mean()) if len(vis) else 0.0,
                 "gt_sample_spacing_m": dist["gt_sample_spacing_m"], "est_area_m2": dist["est_area_m2"],
                 "gt_area_m2": dist["gt_area_m2"],
                 "est_to_gt_median_m": float(np.median(dist["d_est"])) if len(dist["d_est"]) else 0.0,
                 "max_distance_m": params.max_distance_fraction * extent,
                 "est_faces": len(est.faces), "est_vertices": len(est.vertices),
                 "gt_faces": len(gt.faces)},
        "timing_s": {"depth": t_depth, "mesh": t_mesh},
    }
    if face_class is not None:
        for name, c in by_class.items():
            log.info("mesh %-16s precision %.4f recall %.4f F %.4f (%d visible GT samples)", name, c["precision"],
                     c["recall"], c["fscore"], c["n_gt_samples_visible"])
        report["material_classes_definition"] = (
            "class of the GT triangle (hybridscene.core.material_classes): depth pixels by the GT triangle they "
            "see, GT samples by their triangle (recall), estimated samples by their nearest GT triangle (precision)")
        report["depth"]["by_class"] = class_depth_summaries(per_class_views)
        report["mesh"]["by_class"] = by_class
    return report
