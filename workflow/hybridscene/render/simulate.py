"""Simulate only what the edit calls for (issue 12, part 2): inspect an edited scene, then choose the integrator,
the path depth and the samples, with the reasons; render with them, and with the full setting for comparison.

The design card (:func:`choose_settings`), from the facts of :func:`inspect_scene`:

* Emitters: an emitter whose rays nearly all hit back faces (inside a closed object) or with zero radiance lights
  nothing and is dropped; an environment that no ray from the cameras reaches (a closed room) is dropped. No
  emitter left: a black image, nothing is simulated.
* Path depth: the depth the diffuse interreflection needs to lose at most ``depth_tolerance`` of the light
  (:func:`hybridscene.render.scene.auto_max_depth`: visible albedo, escaping rays; one more vertex for a
  mirror-like atlas region); +1 for glossy or metal objects, +``dielectric_depth`` for a dielectric (a ray
  through a glass crosses its interfaces, with internal reflections, before it reaches what is behind). Depth
  <= 2 and no specular object: Mitsuba's ``direct`` integrator (one bounce). Russian roulette only past the
  atlas depth (rr_depth = the atlas depth; none without specular objects): the depth is already what the
  content needs, and the extra vertices serve the specular paths whose throughput the roulette keeps.
* Samples: two pilot renders of ``pilot_spp`` with the chosen integrator give the per-pixel noise variance
  (display space); the spp that brings the noise to ``noise_psnr_db`` before denoising (variance falls as
  1/spp), times ``caustic_spp_factor`` where a dielectric or metal object can focus light on diffuse receivers
  (the path tracer finds those paths only through BSDF sampling), then clamped to [``min_spp``, ``max_spp``]
  (``max_spp`` = the measured threshold below which OIDN helps: ``render.denoise_below_spp`` of the toy scene,
  64). The pilots sample independently (they measure the per-sample variance); the render itself uses
  ``sampler`` (default ``multijitter``: stratified per pixel, which lowers the noise below the 1/spp of
  independent samples), its spp rounded to a square for the stratified samplers. Box filter and OIDN, with albedo
  and normal guides averaged over ``guide_grid`` x ``guide_grid`` sub-pixel rays (anti-aliased edges: where
  the guides are coarser than the image, OIDN smears the silhouettes and the holes of an open mesh).

The full setting: ``full_max_depth`` with Russian roulette from ``full_rr_depth``, ``full_spp`` samples of
``full_sampler`` (default Mitsuba's ``independent``), no denoiser (above the threshold OIDN costs accuracy); the
reference is the same at ``reference_spp`` with another seed.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.cameras import Camera
from ..core.colour import linear_to_srgb, luminance
from ..core.params import param
from .edits import DIELECTRICS

log = logging.getLogger(__name__)

GLOSSY_BSDFS = ("roughconductor", "plastic", "roughplastic", "principled", "blendbsdf", "measured", "hair")
MIRROR_BSDFS = ("conductor",)
SQUARE_SPP_SAMPLERS = ("stratified", "multijitter")  # Mitsuba samplers that take a square sample count
SAMPLERS = ("independent",) + SQUARE_SPP_SAMPLERS


@dataclass
class RerenderParams:
    """Re-rendering of the recovered asset with edits (config section ``rerender``)."""

    asset: str = param("estimated", "which asset to render: estimated (the scene's mesh.ply + atlas.exr of "
                                    "merge_materials, metric cameras) or truth (a synthetic scene's "
                                    "capture/gt/mesh.ply + atlas.exr, true cameras)",
                       choices=("truth", "estimated"))
    edits: list[str] = param(["relight", "insert_objects", "camera_path"],
                             "edits (config/edits/<name>.yaml) that the rerender_all target renders")
    a_min: float = param(0.001, "minimum Beckmann a of the project BSDF (docs/conventions.md)", exclusive_minimum=0)
    depth_tolerance: float = param(0.05, "fraction of the interreflected light the chosen path depth may lose",
                                   exclusive_minimum=0, maximum=0.5)
    dielectric_depth: int = param(
        12, "path vertices added for a dielectric object: a ray through a goblet's bowl and stem crosses many "
        "interfaces, with internal reflections (measured on the toy's insert_objects edit against the reference: "
        "+4 lost 3.3 dB, +8 0.8 dB, +12 0.4 dB, +16 the same, at 7 s per frame each)", minimum=0)
    pilot_spp: int = param(2, "samples per pixel of each of the two pilot renders that measure the noise",
                           minimum=1)
    noise_psnr_db: float = param(40.0, "noise target before denoising (PSNR of the display image against its "
                                       "expectation, dB) that sets the spp (measured on the toy's camera_path edit: "
                                       "true asset, 33 dB gave 32 spp and 1.35 dB below the reference after OIDN, "
                                       "64 spp 0.6 dB; estimated asset, 36 dB gave 22 spp and 3.94 dB below the full "
                                       "setting, 40 dB 56 spp and 2.54 dB; all with independent samples and 2 x 2 "
                                       "guide rays; with multijitter and 4 x 4, 40 dB: 64 spp, 0.53 dB)",
                                 exclusive_minimum=0)
    min_spp: int = param(4, "fewest samples per pixel of the chosen setting", minimum=1)
    max_spp: int = param(64, "most samples per pixel of the chosen setting: the measured threshold below which "
                             "OIDN helps (render.denoise_below_spp)", minimum=1)
    caustic_spp_factor: float = param(2.0, "spp factor where a dielectric or metal object can cast caustics on "
                                           "diffuse surfaces", minimum=1)
    enclosed_fraction: float = param(0.75, "an emitter whose rays hit back faces at least this often is inside "
                                           "geometry and dropped (an object resting on the floor: its bottom is "
                                           "coplanar with the floor, ~1/6 of the rays hit the floor)",
                                     exclusive_minimum=0, maximum=1)
    denoise_quality: str = param("high", "OIDN quality", choices=("high", "balanced", "fast"))
    sampler: str = param(
        "multijitter", "Mitsuba sampler of the chosen setting's render (the pilots sample independently); "
        "stratified and multijitter round the spp up to a square (measured on the toy's three edits, both assets, "
        "at the chosen spp + OIDN against the 1024-spp reference: multijitter with 4 x 4 guide rays +0.65 to +1.6 "
        "dB over independent with 2 x 2)", choices=SAMPLERS)
    guide_grid: int = param(4, "the denoiser's albedo and normal guides average this many sub-pixel rays per "
                               "side (measured on camera_path of the estimated asset at 56 spp: 2 -> 41.99 dB, "
                               "4 -> 42.56 dB, 8 -> 42.70 dB; at 160x120, 4 costs 0.2 CPU s)", minimum=1)
    full_max_depth: int = param(64, "path depth of the full setting", minimum=2)
    full_rr_depth: int = param(8, "Russian roulette from this depth in the full setting", minimum=1)
    full_spp: int = param(256, "samples per pixel of the full setting (no denoiser)", minimum=1)
    full_sampler: str = param("independent", "Mitsuba sampler of the full setting and the reference (Mitsuba's "
                                             "default: independent)", choices=SAMPLERS)
    reference_spp: int = param(1024, "samples per pixel of the reference (full depth, another seed)", minimum=1)
    compare_scale: float = param(0.5, "resolution factor of the comparison renders relative to the edit's first "
                                      "view (0.5: 160x120 of 320x240)",
                                 exclusive_minimum=0, maximum=1)
    seed: int = param(0, "sample seed of the first view; view i gets seed + i", minimum=0)


@dataclass
class Settings:
    """What to simulate: ``integrator`` (Mitsuba dict), ``spp``, ``denoise``, ``black`` (nothing to simulate),
    ``reasons`` (the decision in words), ``dropped`` (keys of emitters left out), ``pilot_seconds`` (wall) and
    ``pilot_cpu_seconds`` (process CPU, all threads) of the pilot renders, ``sampler`` (Mitsuba's, of the render)
    and ``guide_grid`` (sub-pixel rays per side of the denoiser's guides)."""

    integrator: dict
    spp: int
    denoise: bool
    black: bool = False
    reasons: list[str] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)
    pilot_seconds: float = 0.0
    pilot_cpu_seconds: float = 0.0
    sampler: str = "independent"
    guide_grid: int = 2

    def summary(self) -> dict:
        return {"integrator": dict(self.integrator), "spp": self.spp, "sampler": self.sampler,
                "denoise": self.denoise, "guide_grid": self.guide_grid, "black": self.black,
                "reasons": list(self.reasons), "dropped_emitters": list(self.dropped),
                "pilot_seconds": self.pilot_seconds, "pilot_cpu_seconds": self.pilot_cpu_seconds}


def display(radiance: np.ndarray, exposure_ev: float = 0.0) -> np.ndarray:
    """(H, W, 3) sRGB [0, 1] of linear ``radiance`` times 2**exposure_ev, clipped (what a person sees)."""
    return linear_to_srgb(np.clip(np.nan_to_num(radiance) * np.float32(2.0 ** exposure_ev), 0, 1)).astype(np.float32)


def _positive(v) -> bool:
    return bool(np.any(np.asarray(v, float) > 0))


def _random_dirs(n: int, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def emitter_origins(light: dict) -> np.ndarray:
    """Where an emitter's light starts: (1, 3) a point or spot light's position, an area light's centre 1 mm
    below its rectangle (it faces down)."""
    if light["type"] == "area":
        return np.asarray(light["center"], float)[None] - np.array([[0.0, 1e-3, 0.0]])
    return np.asarray(light["position"], float)[None]


def inspect_scene(scene, lights: list[dict], has_environment: bool, cameras: list[Camera], atlas: dict,
                  objects: list[dict], params: RerenderParams, n_rays: int = 4096) -> dict:
    """Facts the design card needs: per light its radiance and the fraction of its rays that hit back faces
    (``enclosed``), the fraction of camera rays escaping to the environment, the path depth of the atlas
    (:func:`auto_max_depth`), the inserted objects' BSDF classes."""
    from .gbuffer import cast_rays
    from .scene import auto_max_depth

    facts = {"lights": [], "objects": {}}
    for i, light in enumerate(lights):
        key = "radiance" if light["type"] == "area" else "intensity"
        d = _random_dirs(n_rays, params.seed + i)
        if light["type"] == "area":
            d[:, 1] = -np.abs(d[:, 1])
        hits = cast_rays(scene, emitter_origins(light), d)
        back = hits["valid"] & (np.sum(hits["geo_normal"] * d, 1) > 0)
        facts["lights"].append({"key": f"light_{i}", "type": light["type"], "positive": _positive(light[key]),
                                "enclosed": float(back.mean())})
    centres = np.array([c.center for c in cameras]) if cameras else np.zeros((1, 3))
    hits = cast_rays(scene, centres[np.arange(n_rays) % len(centres)], _random_dirs(n_rays, params.seed + 99))
    facts["escape"] = float(1.0 - hits["valid"].mean())
    facts["environment"] = has_environment
    depth, why = auto_max_depth(scene, centres, atlas, tol=params.depth_tolerance, seed=params.seed)
    facts["atlas_depth"], facts["atlas_depth_reason"] = depth, why
    facts["atlas_mirror"] = "mirror-like" in why  # auto_max_depth's +1 for a mirror-like atlas region
    for obj in objects:
        t = obj["bsdf"].get("type")
        inner = obj["bsdf"].get("bsdf", {}).get("type") if t == "twosided" else t
        alpha = float(obj["bsdf"].get("alpha", 0.1)) if isinstance(obj["bsdf"].get("alpha", 0.1), (int, float)) else 0.1
        if inner in DIELECTRICS:
            cls = "dielectric"
        elif inner in MIRROR_BSDFS or (inner == "roughconductor" and alpha < 0.05):
            cls = "mirror"
        elif inner in GLOSSY_BSDFS:
            cls = "glossy"
        elif inner == "diffuse":
            cls = "diffuse"
        else:
            cls = "glossy"  # an unknown class is treated as glossy (one more vertex), to be safe
        facts["objects"][obj["name"]] = cls
    return facts


def choose_settings(facts: dict, params: RerenderParams) -> Settings:
    """The design card (module docstring) without the spp: integrator, depth, which emitters to drop, reasons."""
    reasons, dropped = [], []
    live = 0
    for light in facts["lights"]:
        if not light["positive"]:
            dropped.append(light["key"])
            reasons.append(f"{light['key']} ({light['type']}) has zero radiance: dropped")
        elif light["enclosed"] >= params.enclosed_fraction:
            dropped.append(light["key"])
            reasons.append(f"{light['key']} ({light['type']}) is inside geometry ({100 * light['enclosed']:.0f}% of "
                           "its rays hit back faces): it lights nothing visible, dropped")
        else:
            live += 1
    if facts["environment"]:
        if facts.get("environment_positive", True) and facts["escape"] > 0.001:
            live += 1
            reasons.append(f"environment kept: {100 * facts['escape']:.1f}% of the camera rays escape")
        else:
            dropped.append("environment")
            why = ("zero radiance" if not facts.get("environment_positive", True)
                   else f"{100 * facts['escape']:.2f}% of the camera rays escape (closed scene)")
            reasons.append(f"environment dropped: {why}")
    if live == 0:
        reasons.append("no emitter lights the scene: a black image, nothing simulated")
        return Settings({"type": "direct"}, 0, False, True, reasons, dropped)
    depth = facts["atlas_depth"]
    reasons.append(f"atlas: depth {depth} ({facts['atlas_depth_reason']})")
    classes = set(facts["objects"].values())
    extra = 0
    if classes & {"glossy", "mirror"}:
        extra = max(extra, 1 + int("mirror" in classes))
        names = ", ".join(n for n, c in facts["objects"].items() if c in ("glossy", "mirror"))
        reasons.append(f"glossy/metal objects ({names}): "
                       f"+{1 + int('mirror' in classes)}")
    if "dielectric" in classes:
        extra = max(extra, params.dielectric_depth)
        names = ", ".join(n for n, c in facts["objects"].items() if c == "dielectric")
        reasons.append(f"dielectric objects ({names}): "
                       f"+{params.dielectric_depth} (the interfaces and internal reflections of a glass)")
    diffuse_depth = int(min(depth, params.full_max_depth))
    depth = int(min(depth + extra, params.full_max_depth))
    specular_objects = bool(classes - {"diffuse"})
    if depth <= 2 and not specular_objects:
        integ = {"type": "direct"}
        reasons.append("depth <= 2 and no specular object: direct illumination only (integrator direct)")
    elif depth > diffuse_depth:
        # The extra vertices are for paths through and off specular objects, whose throughput Russian roulette
        # keeps; diffuse paths past the atlas depth are the ones it ends (measured on insert_objects' goblet at
        # 64 spp: 15.5 CPU s at 36.20 dB without it, 5.8 s at 35.97 dB with it from the atlas depth).
        integ = {"type": "path", "max_depth": depth, "rr_depth": diffuse_depth}
        reasons.append(f"integrator path, max_depth {depth}, Russian roulette from the atlas depth {diffuse_depth}")
    else:
        integ = {"type": "path", "max_depth": depth, "rr_depth": depth}
        reasons.append(f"integrator path, max_depth {depth}, no Russian roulette")
    return Settings(integ, 0, True, False, reasons, dropped, sampler=params.sampler, guide_grid=params.guide_grid)


def noise_spp(var_pilot: float, pilot_spp: int, target_db: float, lo: int, hi: int) -> tuple[int, float]:
    """(spp, predicted noise PSNR dB): the spp at which the per-pixel variance ``var_pilot`` measured at
    ``pilot_spp`` (variance ~ 1/spp) reaches ``target_db``, clamped to [lo, hi]."""
    need = var_pilot * pilot_spp * 10.0 ** (target_db / 10.0)
    spp = int(np.clip(math.ceil(max(need, 1.0)), lo, hi))
    pred = 100.0 if var_pilot <= 0 else -10.0 * math.log10(var_pilot * pilot_spp / spp)
    return spp, pred


def square_spp(spp: int, hi: int) -> int:
    """``spp`` rounded up to a square (what the stratified samplers take), at most the largest square <= ``hi``
    (and at least 1)."""
    root = math.isqrt(max(spp, 1) - 1) + 1
    return max(1, min(root, math.isqrt(max(hi, 1))) ** 2)


def render_raw(scene, camera: Camera, integrator: dict, spp: int, seed: int,
               sampler: str = "independent") -> np.ndarray:
    """(H, W, 3) float32 linear radiance (box filter, ``sampler``, not denoised), non-finite values set to 0."""
    from .scene import sensor_dict
    from .variant import use_mitsuba

    mi = use_mitsuba()
    img = np.array(mi.render(scene, sensor=mi.load_dict(sensor_dict(camera, spp, "box", sampler)),
                             integrator=mi.load_dict(integrator), seed=seed), np.float32)[..., :3]
    return np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0)


def pilot_settings(scene, camera: Camera, settings: Settings, params: RerenderParams, facts: dict,
                   exposure_ev: float = 0.0) -> Settings:
    """Set ``settings.spp`` from two pilot renders (module docstring); appends the reason."""
    if settings.black:
        return settings
    t0, c0 = time.perf_counter(), time.process_time()
    a = display(render_raw(scene, camera, settings.integrator, params.pilot_spp, params.seed + 10_007), exposure_ev)
    b = display(render_raw(scene, camera, settings.integrator, params.pilot_spp, params.seed + 20_011), exposure_ev)
    var = float(np.mean((a - b) ** 2) / 2.0)
    focusing = sorted(set(facts["objects"].values()) & {"dielectric", "mirror"})
    if facts.get("atlas_mirror"):
        focusing.append("mirror-like atlas region")
    # Caustics on diffuse receivers are found by BSDF sampling only: heavy-tailed noise that OIDN removes (with
    # their energy) at low spp. The factor scales the noise target's spp; max_spp bounds the result all the same.
    factor = params.caustic_spp_factor if focusing else 1.0
    spp, pred = noise_spp(var * factor, params.pilot_spp, params.noise_psnr_db, params.min_spp, params.max_spp)
    settings.reasons.append(f"pilot noise variance {var:.2e} at {params.pilot_spp} spp: {spp} spp for a noise PSNR "
                            f"{pred + 10.0 * math.log10(factor):.1f} dB (target {params.noise_psnr_db:.1f} dB, spp in "
                            f"[{params.min_spp}, {params.max_spp}]), box filter + OIDN")
    if focusing:
        settings.reasons.append(f"caustics from {', '.join(focusing)} on diffuse receivers: the target's spp "
                                f"x{params.caustic_spp_factor:g}, within max_spp")
    if settings.sampler in SQUARE_SPP_SAMPLERS:
        square = square_spp(spp, params.max_spp)
        settings.reasons.append(f"{settings.sampler} sampler: {square} spp (a square; {spp} asked)")
        spp = square
    settings.spp = spp
    settings.pilot_seconds = time.perf_counter() - t0
    settings.pilot_cpu_seconds = time.process_time() - c0
    return settings


def full_integrator(params: RerenderParams) -> dict:
    return {"type": "path", "max_depth": params.full_max_depth, "rr_depth": params.full_rr_depth}


def render_view(scene, camera: Camera, settings: Settings, seed: int, quality: str = "high",
                mesh_name: str = "mesh") -> tuple[np.ndarray, dict]:
    """Render ``camera`` with ``settings``: ((H, W, 3) float32 linear radiance, finite, >= 0; timings {"render",
    "denoise", "pilot", "total"} wall s and "cpu" (process CPU s of all threads, pilots included: comparable on
    a shared machine)). Black settings give zeros without simulating."""
    from .capture import mesh_view_maps
    from .scene import denoise, mesh_shape_index

    h, w = camera.height, camera.width
    if settings.black:
        return np.zeros((h, w, 3), np.float32), {"render": 0.0, "denoise": 0.0, "pilot": 0.0, "total": 0.0,
                                                 "cpu": 0.0}
    t0, c0 = time.perf_counter(), time.process_time()
    img = render_raw(scene, camera, settings.integrator, settings.spp, seed, settings.sampler)
    t1 = time.perf_counter()
    if settings.denoise:
        maps = mesh_view_maps(scene, camera, mesh_shape_index(scene, mesh_name), settings.guide_grid)
        img = denoise(img, maps.guide_albedo, maps.guide_normal, quality)
    t2 = time.perf_counter()
    img = np.maximum(np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0), 0.0).astype(np.float32)
    return img, {"render": t1 - t0, "denoise": t2 - t1, "pilot": settings.pilot_seconds,
                 "total": t2 - t0 + settings.pilot_seconds,
                 "cpu": time.process_time() - c0 + settings.pilot_cpu_seconds}


def mean_luminance(img: np.ndarray) -> float:
    return float(np.mean(luminance(img))) if img.size else 0.0


@dataclass
class PreparedEdit:
    """An edited scene ready to render: the loaded Mitsuba ``scene`` (dropped emitters removed), its ``scene_dict``,
    the edited ``atlas``, ``lights`` / ``environment`` / ``constant`` (after dropping), the ``facts`` and the
    ``settings`` without spp (:func:`pilot_settings` sets it per view), ``notes`` (region edits)."""

    scene: object
    scene_dict: dict
    atlas: dict
    lights: list
    environment: np.ndarray | None
    constant: list | None
    facts: dict
    settings: Settings
    notes: list


def prepare_edit(mesh, atlas: dict, edit, capture_lights: list[dict] | None, cameras: list[Camera],
                 params: RerenderParams) -> PreparedEdit:
    """Apply ``edit`` (:class:`hybridscene.render.edits.Edit`) to the asset, inspect the scene, choose the settings
    (:func:`choose_settings`) and drop the emitters that light nothing."""
    from .edits import apply_material_edits, edited_scene_dict, light_dicts
    from .variant import use_mitsuba

    mi = use_mitsuba()
    atl, notes = apply_material_edits(mesh, atlas, edit.materials)
    lights, env, constant = light_dicts(edit, capture_lights)
    d = edited_scene_dict(mesh, atl, params.a_min, edit, lights, env, constant)
    scene = mi.load_dict(d)
    facts = inspect_scene(scene, lights, env is not None or constant is not None, cameras, atl, edit.objects, params)
    facts["environment_positive"] = bool((env is not None and _positive(env)) or
                                         (constant is not None and _positive(constant)))
    settings = choose_settings(facts, params)
    if settings.dropped:
        keep = [light for i, light in enumerate(lights) if f"light_{i}" not in settings.dropped]
        if "environment" in settings.dropped:
            env, constant = None, None
        lights = keep
        d = edited_scene_dict(mesh, atl, params.a_min, edit, lights, env, constant)
        scene = mi.load_dict(d)
    for r in notes + settings.reasons:
        log.info("decision: %s", r)
    return PreparedEdit(scene, d, atl, lights, env, constant, facts, settings, notes)
