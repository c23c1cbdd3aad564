"""Re-rendering of material atlases against the true scene (issue 11, part 4; stage ``evaluate_materials``).

The true mesh with the true atlas and each estimated atlas (same mesh, same uv layout, same atlas size), path
traced by Mitsuba with the project's BSDF (:func:`hybridscene.render.scene.scene_dict`), under the capture's
lighting (the description's lights, sky and ambient: :func:`hybridscene.data.toy_scene.scene_lights`) and under a
modified lighting (:func:`modified_lighting`: those scaled by ``capture_light_scale``, plus a point light at a
fixed place of the mesh's bounding box), at input views and at novel views (:func:`novel_cameras`). Every method
is rendered with the same sample seeds, then denoised by OIDN with its own albedo and normal guides, as the
capture was.

Scores (:func:`image_scores`): the renders are exposed by one factor per lighting (the true renders' median
luminance on the mesh to ``exposure_key``), clipped to [0, 1] and sRGB encoded (what a person sees), then PSNR
(dB, peak 1) and DSSIM ((1 - SSIM) / 2) against the true render over the pixels where the view sees the mesh.
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import dataclass

import numpy as np

from ..core.cameras import Camera
from ..core.colour import linear_to_srgb, luminance
from ..core.mesh_io import Mesh
from .image_metrics import dssim, psnr
from .material_metrics import EvaluateMaterialsParams, evenly_spaced

log = logging.getLogger(__name__)

ENVIRONMENT_WIDTH = 512  # texels of the latitude-longitude sky image, as the dataset's renders
LIGHTINGS = ("capture", "modified")


@dataclass
class Lighting:
    """Emitters of a re-rendering: ``lights`` (:func:`hybridscene.data.toy_scene.scene_lights` dicts),
    ``environment`` (H, 2H, 3) linear sky image or None, ``ambient`` (3,) linear RGB or None."""

    lights: list[dict]
    environment: np.ndarray | None
    ambient: list[float] | None


def capture_lighting(description: dict) -> Lighting:
    """The lighting the scene was captured under, from its description."""
    from ..data.textures import environment_image
    from ..data.toy_scene import scene_lights

    env = description.get("environment")
    return Lighting(scene_lights(description), environment_image(env, ENVIRONMENT_WIDTH) if env else None,
                    description.get("ambient"))


def modified_lighting(capture: Lighting, mesh: Mesh, params: EvaluateMaterialsParams) -> Lighting:
    """The capture's lights, sky and ambient scaled by ``capture_light_scale``, plus a point light of
    ``added_light_intensity`` at the ``added_light`` fractions of the mesh's bounding box."""
    s = float(params.capture_light_scale)
    lights = []
    for light in capture.lights:
        light = dict(light)
        key = "radiance" if light["type"] == "area" else "intensity"
        light[key] = [s * float(v) for v in light[key]]
        lights.append(light)
    lo, hi = mesh.vertices.min(0).astype(np.float64), mesh.vertices.max(0).astype(np.float64)
    position = lo + np.asarray(params.added_light, np.float64) * (hi - lo)
    lights.append({"type": "point", "position": position.tolist(), "intensity": [params.added_light_intensity] * 3})
    return Lighting(lights, None if capture.environment is None else capture.environment * np.float32(s),
                    None if capture.ambient is None else [s * float(a) for a in capture.ambient])


def novel_cameras(description: dict, params: EvaluateMaterialsParams) -> list[Camera]:
    """``novel_views`` cameras named ``novel_NNN``: the capture rig turned by half a view step and raised by
    ``novel_height`` (views between and above the input views), evenly spaced over the turn."""
    from ..data.camera_rig import camera_rig, toy_cameras

    if params.novel_views == 0:
        return []
    rig = camera_rig(description)
    desc = copy.deepcopy(description)
    desc["camera_rig"] = {**description["camera_rig"], "start_angle_deg": rig.start_angle_deg + 180.0 / rig.n_views,
                          "height_mid": rig.height_mid + params.novel_height, "seed": rig.seed + 1}
    cams = evenly_spaced(toy_cameras(desc), params.novel_views)
    return [Camera(f"novel_{i:03d}", c.width, c.height, c.K, c.R, c.t) for i, c in enumerate(cams)]


def render_atlases(mesh: Mesh, atlases: dict[str, dict], cameras: list[Camera], lighting: Lighting, a_min: float,
                   max_depth: int, spp: int, denoise_quality: str, seed: int = 0) -> tuple[dict, list, float]:
    """Path-trace ``mesh`` with each atlas of ``atlases`` ({name: {"diffuse", "specular", "roughness"}}) at
    every camera under ``lighting``: ({name: [(H, W, 3) linear radiance per camera]}, [(H, W) bool pixels that
    see the mesh per camera] (of the first atlas's scene: the geometry is the same; the cameras' sizes may
    differ), seconds). View i has the sample seed ``seed + i`` for every atlas."""
    from ..render.capture import mesh_view_maps, render_radiance
    from ..render.scene import mesh_shape_index, scene_dict
    from ..render.variant import use_mitsuba

    mi = use_mitsuba()
    t0 = time.perf_counter()
    integrator = mi.load_dict({"type": "path", "max_depth": int(max_depth), "rr_depth": int(max_depth)})
    out, masks = {}, []
    for k, (name, atlas) in enumerate(atlases.items()):
        scene = mi.load_dict(scene_dict(mesh, atlas, a_min, lights=lighting.lights, environment=lighting.environment,
                                        ambient=None if lighting.environment is not None else lighting.ambient))
        idx = mesh_shape_index(scene)
        out[name] = []
        for i, cam in enumerate(cameras):
            maps = mesh_view_maps(scene, cam, idx)
            shot = render_radiance(scene, cam, spp, integrator, seed + i,
                                   lambda m=maps: (m.guide_albedo, m.guide_normal), quality=denoise_quality)
            out[name].append(shot.radiance)
            if k == 0:
                masks.append(maps.valid)
    return out, masks, time.perf_counter() - t0


def exposure(true_renders: list[np.ndarray], masks: list[np.ndarray], key: float) -> float:
    """The factor mapping the median luminance of the true renders on their mesh pixels to ``key`` (1 if dark)."""
    lum = np.concatenate([luminance(r[m]) for r, m in zip(true_renders, masks)]) if len(masks) else np.zeros(0)
    med = float(np.median(lum)) if lum.size else 0.0
    return key / med if med > 1e-9 else 1.0


def display(radiance: np.ndarray, gain: float) -> np.ndarray:
    """(H, W, 3) sRGB-encoded [0, 1] image of linear ``radiance`` times ``gain``, clipped."""
    return linear_to_srgb(np.clip(radiance * np.float32(gain), 0, 1)).astype(np.float32)


def image_scores(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray, gain: float) -> dict:
    """{"psnr" (dB), "dssim"} of two linear renders through :func:`display` over ``mask`` (H, W)."""
    a, b = display(estimate, gain), display(truth, gain)
    return {"psnr": psnr(a, b, mask), "dssim": dssim(a, b, mask)}


def rerender_scores(mesh: Mesh, true_atlas: dict, atlases: dict[str, dict], description: dict,
                    input_cameras: list[Camera], a_min: float, max_depth: int, denoise_quality: str,
                    params: EvaluateMaterialsParams) -> tuple[dict, dict]:
    """Re-render the truth and each of ``atlases`` at ``rerender_views`` of ``input_cameras`` and at the
    :func:`novel_cameras` (at most ``rerender_width`` pixels wide), under both lightings. Returns (report
    {lighting: {"exposure", "seconds", "views": {kind: [names]}, "scores": {kind: {method: {"psnr", "dssim"}
    (means over the views)}}, "per_view"}}, previews {lighting: {method: [display images of the first input and
    the first novel view]}})."""
    cams = {k: [c.scaled(-(-c.width // params.rerender_width)) for c in v] for k, v in
            (("input", evenly_spaced(input_cameras, params.rerender_views)),
             ("novel", novel_cameras(description, params)))}
    ordered = cams["input"] + cams["novel"]
    capture = capture_lighting(description)
    lightings = {"capture": capture, "modified": modified_lighting(capture, mesh, params)}
    report, previews = {}, {}
    for lname, lighting in lightings.items():
        renders, masks, seconds = render_atlases(mesh, {"truth": true_atlas, **atlases}, ordered, lighting, a_min,
                                                 max_depth, params.rerender_spp, denoise_quality)
        gain = exposure(renders["truth"], masks, params.exposure_key)
        per_view = {m: {} for m in atlases}
        for m in atlases:
            for i, cam in enumerate(ordered):
                per_view[m][cam.name] = image_scores(renders[m][i], renders["truth"][i], masks[i], gain)
        scores = {}
        for kind, kc in (("input", cams["input"]), ("novel", cams["novel"]), ("all", ordered)):
            if kc:
                scores[kind] = {m: {s: float(np.mean([per_view[m][c.name][s] for c in kc])) for s in ("psnr", "dssim")}
                                for m in atlases}
        report[lname] = {"exposure": gain, "seconds": seconds, "scores": scores, "per_view": per_view,
                         "views": {k: [c.name for c in v] for k, v in cams.items()}}
        shown = [i for i in (0, len(cams["input"])) if i < len(ordered)]
        previews[lname] = {m: [display(renders[m][i], gain) for i in shown] for m in renders}
        log.info("re-rendering under the %s lighting: %d views x %d atlases in %.1f s; PSNR (all views) %s", lname,
                 len(ordered), len(atlases) + 1, seconds,
                 ", ".join(f"{m} {scores['all'][m]['psnr']:.2f} dB" for m in atlases) if ordered else "-")
    return report, previews
