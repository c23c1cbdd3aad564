"""Configurations of the synthetic training dataset: procedural rooms with objects, materials and lights.

A configuration is a scene description (the toy scene's format, built by
:func:`hybridscene.data.toy_scene.build_toy_scene`) plus a ``dataset`` section naming it. It is drawn by
:func:`make_configuration` from (the dataset's :class:`DatasetParams`, the configuration's name) only:

* names: ``train_000``, ... (``count`` of them) and ``eval_000``, ... (``eval_count``); their seeds come from
  ``SeedSequence([seed, split, index])`` (split 0 train, 1 eval), so raising ``count`` adds configurations and
  leaves the others as they were;
* the base room (:mod:`hybridscene.data.rooms`): training configurations cycle through ``train_rooms``,
  evaluation configurations through ``eval_rooms``; the two may not share a room, so no evaluation room is ever
  trained on;
* objects (boxes, cylinders, spheres, some stacked on boxes) placed clear of the walls, of each other, of the
  doors and of the camera path; library materials (:mod:`hybridscene.data.material_library`) on every surface;
  0-2 area lights under the ceiling, 0-2 point lights and an outdoor environment with or without a sun;
* the camera path: ``views`` cameras on an ellipse in the room's main rectangle at 1.2-1.8 m, looking at a
  point near its centre (a person walking round the room), as the toy capture's camera rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import PipelineError
from ..core.params import from_mapping, param
from .material_library import sample_material
from .primitives import point_in_polygon
from .rooms import BASE_ROOMS, sample_room

SPLITS = ("train", "eval")
CAMERA_CLEARANCE_M = 0.45  # objects stay this far (plus their radius) from the camera path
WALL_MARGIN_M = 0.7  # the camera ellipse stays this far inside the main rectangle

FLOOR_KINDS = {"wood": 0.35, "ceramic": 0.2, "marble": 0.15, "fabric": 0.15, "plastic": 0.1, "rubber": 0.05}
WALL_KINDS = {"painted_wall": 0.55, "ceramic": 0.15, "wood": 0.15, "fabric": 0.1, "marble": 0.05}
OBJECT_KINDS = {"wood": 0.14, "plastic": 0.14, "metal": 0.14, "ceramic": 0.12, "leather": 0.1, "fabric": 0.1,
                "marble": 0.1, "rubber": 0.1, "painted_wall": 0.06}
LIGHT_TINTS = ((1.0, 0.82, 0.62), (1.0, 0.92, 0.82), (1.0, 1.0, 1.0), (0.88, 0.94, 1.05))


@dataclass
class DatasetParams:
    """Parameters of the dataset stages (config sections ``dataset`` and ``dataset_tiny``)."""

    count: int = param(48, "training configurations (train_000 ...)", minimum=0)
    eval_count: int = param(8, "evaluation configurations (eval_000 ...), from the eval_rooms only", minimum=0)
    eval_rooms: list[str] = param(["bedroom"], "base rooms kept for evaluation, never used for training")
    train_rooms: list[str] = param(["studio", "living_l", "loft", "corridor", "gallery"],
                                   "base rooms the training configurations cycle through, in this order (none "
                                   "of eval_rooms)")
    views: int = param(40, "views per configuration, on one camera path", minimum=2)
    width: int = param(320, "image width, pixels", minimum=8)
    height: int = param(192, "image height, pixels", minimum=8)
    spp: int = param(4, "samples per pixel (then OIDN, box filter)", minimum=1)
    max_depth: int = param(5, "path depth of the path tracer", minimum=2)
    denoise_quality: str = param("balanced", "OIDN quality", choices=("high", "balanced", "fast"))
    atlas_resolution: int = param(1024, "material atlas texels per side (room texel density follows)", minimum=64)
    objects: tuple[int, int] = param((4, 10), "number of objects, [min, max] (uniform)", items={"minimum": 0})
    exposure_key: float = param(0.18, "base exposure of a configuration: its views' median luminance maps to "
                                      "this; 0: off (exposure 0 EV)", minimum=0)
    exposure_ev: float = param(0.5, "plus a seeded uniform offset in [-exposure_ev, exposure_ev] EV per view",
                               minimum=0)
    white_balance: float = param(0.04, "per-view channel gains 1 + uniform(-white_balance, white_balance)",
                                 minimum=0, exclusive_maximum=1)
    a_min: float = param(1e-3, "minimum Beckmann a of the BRDF (docs/conventions.md)", exclusive_minimum=0)
    seed: int = param(0, "seed of every configuration (with its split and index)", minimum=0)
    contact_sheet: int = param(6, "report: configurations shown in the contact sheet (one view each)", minimum=1)


def check_params(params: DatasetParams) -> None:
    """Clear errors for degenerate dataset settings (unknown rooms, train and eval rooms shared or missing, bad
    object range)."""
    for key in ("eval_rooms", "train_rooms"):
        unknown = sorted(set(getattr(params, key)) - set(BASE_ROOMS))
        if unknown:
            raise PipelineError(f"dataset.{key}: unknown base room(s) {unknown}; known: {', '.join(BASE_ROOMS)}")
    both = sorted(set(params.train_rooms) & set(params.eval_rooms))
    if both:
        raise PipelineError(f"dataset.train_rooms and dataset.eval_rooms share {both}: an evaluation room is "
                            "never trained on")
    if params.count > 0 and not params.train_rooms:
        raise PipelineError("dataset.count > 0 needs at least one room in dataset.train_rooms")
    if params.eval_count > 0 and not params.eval_rooms:
        raise PipelineError("dataset.eval_count > 0 needs at least one room in dataset.eval_rooms")
    lo, hi = params.objects
    if lo > hi:
        raise PipelineError(f"dataset.objects must be [min, max] with min <= max, got {list(params.objects)}")
    if params.count + params.eval_count == 0:
        raise PipelineError("dataset.count and dataset.eval_count are both 0: no configuration to make")


# Keys of a dataset section that do not change any configuration (raising the counts adds configurations).
NOT_PER_CONFIGURATION = ("count", "eval_count", "contact_sheet")


def section_params(values: dict, section: str) -> DatasetParams:
    """The config section ``section`` (``dataset``, ``dataset_tiny``) as checked :class:`DatasetParams`."""
    params = from_mapping(DatasetParams, values, section)
    check_params(params)
    return params


def all_configurations(params: DatasetParams) -> list[str]:
    """Every configuration name, training ones first."""
    names = configuration_names(params)
    return names["train"] + names["eval"]


def view_names(params: DatasetParams) -> list[str]:
    """The views of every configuration: ``view_000`` ... (the camera rig's names)."""
    return [f"view_{i:03d}" for i in range(params.views)]


def configuration_names(params: DatasetParams) -> dict[str, list[str]]:
    """{"train": ["train_000", ...], "eval": ["eval_000", ...]}."""
    check_params(params)
    width = max(3, len(str(max(params.count, params.eval_count) - 1)))
    return {"train": [f"train_{i:0{width}d}" for i in range(params.count)],
            "eval": [f"eval_{i:0{width}d}" for i in range(params.eval_count)]}


def contact_configurations(names: list[str], n: int) -> list[str]:
    """The ``n`` configurations of ``names`` the report's contact sheet shows: evenly spaced, first and last
    included (so both splits appear when the list holds train then eval names)."""
    if not names:
        return []
    idx = np.unique(np.round(np.linspace(0, len(names) - 1, min(n, len(names)))).astype(int))
    return [names[i] for i in idx]


def parse_name(name: str) -> tuple[str, int]:
    """``train_007`` -> ("train", 7); a clear error for other names."""
    split, _, index = name.partition("_")
    if split not in SPLITS or not index.isdigit():
        raise PipelineError(f"dataset configuration name {name!r} must be train_<n> or eval_<n>")
    return split, int(index)


def _choice(rng: np.random.Generator, weights: dict[str, float]) -> str:
    names = sorted(weights)
    p = np.array([weights[n] for n in names])
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def _segment_distance(x: float, z: float, P: np.ndarray) -> float:
    """Distance (m) from (x, z) to the nearest edge of the polygon (P, 2)."""
    a, b = P, np.roll(P, -1, axis=0)
    ab = b - a
    t = np.clip(((np.array([x, z]) - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - np.array([x, z]), axis=1)))


def _camera_rig(room: dict, main, params: DatasetParams, rng: np.random.Generator) -> dict:
    """An ellipse of ``params.views`` cameras in the main rectangle, looking at a point near its middle."""
    x0, z0, x1, z1 = main
    half = np.array([(x1 - x0) / 2 - WALL_MARGIN_M, (z1 - z0) / 2 - WALL_MARGIN_M])
    if np.any(half < 0.3):
        raise PipelineError(f"room {room['base_room']}: main rectangle {main} too small for a camera path "
                            f"({WALL_MARGIN_M} m from the walls and a radius of >= 0.3 m)")
    radii = half * rng.uniform(0.6, 0.95, size=2)
    centre = np.array([(x0 + x1) / 2, (z0 + z1) / 2]) + rng.uniform(-1, 1, size=2) * (half - radii)
    top = room["height"] - 0.4
    height_mid = float(min(rng.uniform(1.35, 1.65), top - 0.2))
    return {"n_views": params.views, "heldout_every": 0, "width": params.width, "height": params.height,
            "fov_x_deg": round(float(rng.uniform(60, 75)), 2),
            "target": [round(float(centre[0]), 4), round(float(rng.uniform(0.7, 1.1)), 4), round(float(centre[1]), 4)],
            "radii": [round(float(r), 4) for r in radii], "height_mid": round(height_mid, 4),
            "height_amp": round(float(rng.uniform(0.05, 0.2)), 4), "height_cycles": float(rng.integers(1, 4)),
            "target_jitter": 0.15, "start_angle_deg": round(float(rng.uniform(0, 360)), 2),
            "seed": int(rng.integers(0, 2**31 - 1))}


def _ellipse_distance(x: float, z: float, rig: dict) -> float:
    """Distance (m) in the floor plane from (x, z) to the camera ellipse of ``rig`` (sampled at 256 points)."""
    phi = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    cx, cz = rig["target"][0], rig["target"][2]
    px, pz = cx + rig["radii"][0] * np.cos(phi), cz + rig["radii"][1] * np.sin(phi)
    return float(np.min(np.hypot(px - x, pz - z)))


def _object_shape(kind: str, rng: np.random.Generator, ceiling: float, small: bool = False) -> dict:
    """Random size of a box, cylinder or sphere -> {"type", size fields, "_r" (footprint radius), "_h" (height)}
    (sizes rounded to 0.1 mm as written)."""
    k = 0.5 if small else 1.0
    if kind == "box":
        size = [round(float(v), 4) for v in (rng.uniform(0.25, 1.4) * k, rng.uniform(0.3, min(1.8, ceiling - 0.6)) * k,
                                              rng.uniform(0.25, 0.8) * k)]
        return {"type": "box", "size": size, "_r": 0.5 * math.hypot(size[0], size[2]), "_h": size[1]}
    radius = round(float(rng.uniform(0.08, 0.35) * k), 4)
    if kind == "cylinder":
        height = round(float(rng.uniform(0.2, min(1.2, ceiling - 0.6)) * k), 4)
        return {"type": "cylinder", "radius": radius, "height": height, "_r": radius, "_h": height}
    return {"type": "sphere", "radius": radius, "_r": radius, "_h": 2 * radius}


def _place_objects(room: dict, rig: dict, rng: np.random.Generator, count: int) -> list[dict]:
    """``count`` objects (fewer when no space is left after 500 tries): furniture boxes along the walls,
    objects inside the camera ellipse (where every view looks), small objects stacked on boxes. All stay
    clear of the walls, of each other, of the doors and of the camera path (``CAMERA_CLEARANCE_M``)."""
    P = np.asarray(room["footprint"], np.float64)
    doors = []
    for op in room["openings"]:
        if op["kind"] == "door":
            p, q = P[op["wall"]], P[(op["wall"] + 1) % len(P)]
            doors.append(p + (q - p) / np.linalg.norm(q - p) * 0.5 * (op["a"][0] + op["a"][1]))
    ceiling = room["height"]
    cx, cz = rig["target"][0], rig["target"][2]
    placed: list[dict] = []  # with "_r" (footprint radius), "_top" (height of the top), "_stacked"
    for _ in range(500):
        if len(placed) >= count:
            break
        where = ("wall", "centre", "centre", "stack")[int(rng.integers(4))]
        boxes = [o for o in placed if o["type"] == "box" and not o["_stacked"]]
        if where == "stack" and not boxes:
            where = "centre"
        kind = "box" if where == "wall" else ("box", "cylinder", "sphere")[int(rng.integers(3))]
        obj = _object_shape(kind, rng, ceiling, small=where == "stack")
        r, yaw = obj["_r"], float(rng.uniform(0, 180))
        if where == "stack":
            base = boxes[int(rng.integers(len(boxes)))]
            if r > 0.5 * min(base["size"][0], base["size"][2]) or base["_top"] + obj["_h"] > ceiling - 0.3:
                continue
            x, z, y0 = base["center"][0], base["center"][2], base["_top"]
        else:
            y0 = 0.0
            if where == "wall":  # against wall k, facing into the room
                k = int(rng.integers(len(P)))
                p, q = P[k], P[(k + 1) % len(P)]
                length = float(np.linalg.norm(q - p))
                u = (q - p) / length
                sx, sz = obj["size"][0], obj["size"][2]
                if sx > length - 0.2:
                    continue
                inward = np.array([-u[1], u[0]])
                mid = 0.5 * (p + q)
                if not point_in_polygon(*(mid + 1e-3 * inward), P):
                    inward = -inward
                at = p + u * rng.uniform(0.1 + sx / 2, length - 0.1 - sx / 2) + inward * (sz / 2 + 0.02)
                x, z = float(at[0]), float(at[1])
                yaw = math.degrees(math.atan2(-u[1], u[0]))  # box x along the wall (primitives.yaw_matrix)
                wall_gap = 0.0
            else:  # inside the camera ellipse, shrunk by the object's clearance
                shrink = 1.0 - (r + CAMERA_CLEARANCE_M) / np.array(rig["radii"])
                if np.any(shrink <= 0):
                    continue
                ang, rad = rng.uniform(0, 2 * np.pi), math.sqrt(rng.uniform())
                x = cx + rig["radii"][0] * shrink[0] * rad * math.cos(ang)
                z = cz + rig["radii"][1] * shrink[1] * rad * math.sin(ang)
                wall_gap = r + 0.05
            if not point_in_polygon(x, z, P) or _segment_distance(x, z, P) < wall_gap:
                continue
            if kind == "box":  # every corner of its footprint inside the room
                c, sn = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
                hx, hz = obj["size"][0] / 2, obj["size"][2] / 2
                if not all(point_in_polygon(x + c * lx + sn * lz, z - sn * lx + c * lz, P)
                           for lx in (-hx, hx) for lz in (-hz, hz)):
                    continue
            if _ellipse_distance(x, z, rig) < r + CAMERA_CLEARANCE_M:
                continue
            if any(math.hypot(x - d[0], z - d[1]) < r + 0.9 for d in doors):
                continue
            if any(math.hypot(x - o["center"][0], z - o["center"][2]) < r + o["_r"] + 0.05 for o in placed):
                continue
        # 0.5 mm above what it stands on (the written centre is rounded to 0.1 mm): no coplanar faces.
        y = round(y0 + obj["_h"] / 2 + 5e-4, 4)
        obj.update(name=f"object_{len(placed)}", center=[round(float(x), 4), y, round(float(z), 4)],
                   material=sample_material(_choice(rng, OBJECT_KINDS), rng), _top=y + obj["_h"] / 2,
                   _stacked=where == "stack")
        if kind == "box":
            obj["yaw_deg"] = round(yaw, 2)
        placed.append(obj)
    keys = ("name", "type", "center", "size", "radius", "height", "yaw_deg", "material")
    return [{k: o[k] for k in keys if k in o} for o in placed]


def _tint(rng: np.random.Generator) -> np.ndarray:
    a, b = (np.array(LIGHT_TINTS[int(i)]) for i in rng.integers(len(LIGHT_TINTS), size=2))
    t = rng.uniform()
    return a * (1 - t) + b * t


def _lights(room: dict, objects: list[dict], rng: np.random.Generator) -> list[dict]:
    """0-2 area lights under the ceiling and 0-2 point lights (at least one light of either kind)."""
    P = np.asarray(room["footprint"], np.float64)
    (bx0, bz0), (bx1, bz1) = P.min(0), P.max(0)
    n_area, n_point = int(rng.choice(3, p=[0.2, 0.5, 0.3])), int(rng.choice(3, p=[0.4, 0.4, 0.2]))
    if n_area + n_point == 0:
        n_area = 1
    lights = []
    for _ in range(200):
        if len(lights) >= n_area:
            break
        sx, sz = rng.uniform(0.3, 1.2, size=2)
        x, z = rng.uniform(bx0, bx1), rng.uniform(bz0, bz1)
        corners = [(x + dx * sx / 2, z + dz * sz / 2) for dx in (-1, 1) for dz in (-1, 1)]
        if not all(point_in_polygon(cx, cz, P) for cx, cz in corners) or _segment_distance(x, z, P) < 0.2:
            continue
        power = rng.uniform(20, 60)  # radiant flux of a Lambertian emitter: pi * radiance * area
        centre = [round(float(x), 4), round(room["height"] - 0.005, 4), round(float(z), 4)]
        lights.append({"type": "area", "center": centre,
                       "size": [round(float(sx), 4), round(float(sz), 4)],
                       "radiance": np.round(_tint(rng) * power / (math.pi * sx * sz), 4).tolist()})
    for _ in range(200):
        if len(lights) >= n_area + n_point:
            break
        x, z = rng.uniform(bx0, bx1), rng.uniform(bz0, bz1)
        y = rng.uniform(1.5, room["height"] - 0.3)
        if not point_in_polygon(x, z, P) or _segment_distance(x, z, P) < 0.3:
            continue
        if any(math.hypot(x - o["center"][0], z - o["center"][2]) < 0.6 and y < o["center"][1] + 1.0
               for o in objects):
            continue
        power = rng.uniform(20, 60)
        lights.append({"type": "point", "position": [round(float(v), 4) for v in (x, y, z)],
                       "intensity": np.round(_tint(rng) * power / (4 * math.pi), 4).tolist()})
    return lights


def _environment(rng: np.random.Generator) -> dict:
    """Sky, ground, clouds, a skyline and (60% of the time) a sun, at a random brightness."""
    sky = rng.uniform(0.5, 2.5)
    env = {"zenith": np.round(np.array([0.25, 0.45, 0.9]) * sky * rng.uniform(0.8, 1.2, 3), 4).tolist(),
           "horizon": np.round(np.array([0.8, 0.85, 0.9]) * sky * rng.uniform(0.9, 1.1, 3), 4).tolist(),
           "ground": np.round(np.array([0.2, 0.18, 0.12]) * sky * rng.uniform(0.5, 1.5, 3), 4).tolist(),
           "clouds": round(float(rng.uniform(0, 0.7)), 3), "skyline": round(float(rng.uniform(0, 12)), 2),
           "seed": int(rng.integers(0, 2**31 - 1))}
    if rng.uniform() < 0.6:
        elev, az = math.radians(rng.uniform(10, 60)), rng.uniform(0, 2 * math.pi)
        radius = 2.5
        irradiance = rng.uniform(3, 12) * sky
        env.update(sun_direction=[round(math.cos(elev) * math.sin(az), 4), round(math.sin(elev), 4),
                                  round(-math.cos(elev) * math.cos(az), 4)], sun_radius_deg=radius,
                   sun_radiance=np.round(np.array([1.0, 0.95, 0.85]) * irradiance
                                         / (math.pi * math.radians(radius) ** 2), 2).tolist())
    return env


def _plain(value):
    """``value`` with numpy scalars and arrays turned into Python numbers and lists (YAML-ready)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def make_configuration(params: DatasetParams, name: str, dataset: str = "dataset") -> dict:
    """The scene description of configuration ``name`` of ``dataset`` (see the module docstring): the toy
    description's sections (room, objects, lights, environment, atlas, camera_rig, capture, render) and
    ``dataset`` {"name", "configuration", "split", "base_room", "seed", "main", "exposure_key"}."""
    check_params(params)
    split, index = parse_name(name)
    rooms = list(params.train_rooms if split == "train" else params.eval_rooms)
    if not rooms:
        raise PipelineError(f"configuration {name}: no base room for the {split} split (dataset.{split}_rooms)")
    seq = np.random.SeedSequence([params.seed, SPLITS.index(split), index])
    rng = np.random.default_rng(seq)
    base = rooms[index % len(rooms)]
    room = sample_room(base, rng)
    main = room.pop("main")
    room.pop("base_room")
    room["materials"] = {"floor": sample_material(_choice(rng, FLOOR_KINDS), rng),
                         "ceiling": sample_material("painted_wall", rng),
                         "walls": sample_material("painted_wall", rng)}
    for k in range(len(room["footprint"])):
        if rng.uniform() < 0.25:
            room["materials"][f"wall_{k}"] = sample_material(_choice(rng, WALL_KINDS), rng)
    rig = _camera_rig({**room, "base_room": base}, main, params, rng)
    lo, hi = params.objects
    objects = _place_objects(room, rig, rng, int(rng.integers(lo, hi + 1)))
    lights = _lights(room, objects, rng)
    config_seed = int(seq.generate_state(1)[0] & 0x7FFFFFFF)
    return _plain({
        "dataset": {"name": dataset, "configuration": name, "split": split, "base_room": base, "seed": config_seed,
                    "main": main, "exposure_key": params.exposure_key},
        "room": room,
        "objects": objects,
        "lights": lights,
        "environment": _environment(rng),
        "atlas": {"resolution": params.atlas_resolution, "padding_px": 4, "object_density": 2.0},
        "camera_rig": rig,
        "capture": {"base_exposure_ev": 0.0, "exposure_ev": params.exposure_ev,
                    "white_balance": params.white_balance, "seed": config_seed},
        "render": {"spp": params.spp, "denoise": True, "denoise_below_spp": params.spp + 1,
                   "max_depth": params.max_depth, "a_min": params.a_min, "denoise_quality": params.denoise_quality},
    })


def configuration_info(description: dict, where: str = "configuration") -> dict:
    """The ``dataset`` section of a configuration, checked: {"name", "configuration", "split", "base_room",
    "seed", "main", "exposure_key"}."""
    info = description.get("dataset")
    need = {"name", "configuration", "split", "base_room", "seed", "exposure_key"}
    if not isinstance(info, dict) or not need <= set(info):
        raise PipelineError(f"{where}: the 'dataset' section needs {sorted(need)}, got {info!r}")
    if info["split"] not in SPLITS or info["base_room"] not in BASE_ROOMS:
        raise PipelineError(f"{where}: dataset.split must be train or eval and base_room one of "
                            f"{', '.join(BASE_ROOMS)}, got {info['split']!r} / {info['base_room']!r}")
    return info
