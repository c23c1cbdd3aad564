"""The toy scene: a closed, textured room with a few objects, generated in NumPy from a YAML description.

:func:`build_toy_scene` returns ONE triangle mesh of every surface (room + objects) with per-vertex
normals and UVs, and the true material atlas (docs/conventions.md, "Materials"):

* ``diffuse`` (H, W, 3) and ``specular`` (H, W, 3) linear RGB in [0, 1], ``roughness`` (H, W), float32.

Units and frames: metres, right-handed, +Y up; the room spans x in [-X/2, X/2], y in [0, Y],
z in [-Z/2, Z/2] (``room.size`` = [X, Y, Z]). All normals face the air (into the room, out of objects),
and the triangle winding agrees with them (face normal = cross(v1 - v0, v2 - v0)).

Atlas layout: every planar face, sphere or cylinder side/cap is its own chart, a rectangle of texels in the
atlas with ``atlas.padding_px`` texels of edge-replicated border, so bilinear lookups (and a few mip levels)
never mix two charts (charts: :mod:`hybridscene.data.primitives`, packing: :mod:`hybridscene.data.chart_packing`).
Charts get texels in proportion to their metric size (texel density ``s`` px/m,
times ``atlas.object_density`` for objects); ``s`` is the largest that lets a shelf packer fit everything.
A chart-local coordinate (a, b) in [0, 1]^2 (a along atlas columns, b along atlas rows, top to bottom)
maps to atlas pixel coordinates ``x = x0 + a * w``, ``y = y0 + b * h`` (pixel centres at +0.5) and to
texture coordinates ``s = x / W``, ``t = 1 - y / H`` (t up, as in PLY; :mod:`hybridscene.render.scene` is the
one place that flips t for Mitsuba).

Textures are procedural and seeded (:mod:`hybridscene.data.textures`); a part's material is either the toy
form (``diffuse``: RGB or ``{texture: name}``, uniform ``specular`` and ``roughness``) or a library material
(``library: <kind>``, :mod:`hybridscene.data.material_library`: spatially varying diffuse, specular and
roughness). The camera rig is :mod:`hybridscene.data.camera_rig`.

The same builder makes the toy scene and the procedural rooms of the training dataset
(:mod:`hybridscene.data.dataset`), in three steps: geometry (:func:`scene_charts`: the room, from ``room.size``
or from a polygonal ``room.footprint`` with ``room.height`` and window / door ``room.openings``, and the
objects), materials (:func:`fill_atlas`) and lights (:func:`scene_lights`: ``light``, a list ``lights`` of
area and point lights, an ``environment`` seen through the openings).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import PipelineError
from ..core.material_classes import GroundTruthParams, class_index, classify_material, texture_contrast
from ..core.mesh_io import Mesh
from ..core.params import param
from .chart_packing import pack_charts
from .material_library import material_maps
from .primitives import Chart, box_charts, cylinder_charts, footprint_room_charts, room_charts, sphere_chart
from .textures import rgb_value, texture_image

ROOM_SURFACES = ("floor", "ceiling", "wall_back", "wall_front", "wall_left", "wall_right")


@dataclass
class ToyBuildParams(GroundTruthParams):
    """Parameters of the ``build_toy_scene`` stage: the config section ``ground_truth`` (material classes of
    the mesh's faces; its tessellation key does not apply to the toy scene) plus the fields below (defaults)."""

    seed: int = param(0, "seeds every texture of the scene")
    n_views: int = param(0, "number of views; 0 = camera_rig.n_views of the description", minimum=0)
    atlas_resolution: int = param(0, "atlas texels per side; 0 = atlas.resolution of the description", minimum=0)


def part_material(description: dict, part: str) -> dict:
    """The material spec of the part ``part`` of the described room (an object's ``material``, else
    ``room.materials`` by the part's name, ``walls`` for every ``wall_<i>``); a PipelineError when none."""
    for obj in description.get("objects", []):
        if obj.get("name") == part:
            return obj.get("material", {})
    room = description.get("room", {})
    mats = room.get("materials", {})
    if part in mats:
        return mats[part]
    key = "walls" if part.startswith("wall_") else part
    if key in mats:
        return mats[key]
    raise PipelineError(f"scene description: no material for surface {part!r} (room.materials.{key})")


def _resolve_texture(description: dict, value) -> dict:
    """``{"texture": name, ...}`` -> the named texture spec from ``textures`` merged with extra keys."""
    spec = dict(value)
    name = spec.pop("texture")
    textures = description.get("textures", {})
    if name not in textures:
        raise PipelineError(f"scene description: unknown texture {name!r}; known: {sorted(textures)}")
    return {**textures[name], **spec}


@dataclass
class ToyScene:
    """Output of :func:`build_toy_scene`.

    ``mesh``: all surfaces, vertices (V, 3) float32 m, faces (F, 3) int32, normals (V, 3), uv (V, 2) (s, t up);
    ``atlas``: {"diffuse": (H, W, 3), "specular": (H, W, 3), "roughness": (H, W)} float32 linear;
    ``face_part`` (F,) int32 index into ``parts`` (surface / object name of each face);
    ``charts``: per chart {"name", "part", "rect": [x0, y0, w, h] (interior, atlas pixels)};
    ``light``: the description's ``light`` {"center", "size", "radiance"} or None; ``texel_density``: px/m of
    room charts; ``materials``: per part {"specular" (3,), "roughness", "diffuse" (3,) or None when textured}
    (means over the part's texels for library materials, which also have "library": kind); ``lights``: every
    light (:func:`scene_lights`); ``environment``: the description's ``environment`` spec or None.
    """

    mesh: Mesh
    atlas: dict[str, np.ndarray]
    face_part: np.ndarray
    parts: list[str]
    charts: list[dict]
    light: dict | None
    texel_density: float
    materials: dict = field(default_factory=dict)
    lights: list[dict] = field(default_factory=list)
    environment: dict | None = None


def scene_charts(description: dict, obj_density: float) -> list[Chart]:
    """Geometry: the charts of the room (``room.size``, or ``room.footprint`` + ``room.height`` +
    ``room.openings``: :func:`hybridscene.data.primitives.footprint_room_charts`) and of the objects."""
    room = description.get("room")
    if isinstance(room, dict) and "footprint" in room:
        try:
            charts = footprint_room_charts(room["footprint"], float(room.get("height", 0)), room.get("openings", []))
        except (ValueError, TypeError, KeyError) as e:
            raise PipelineError(f"scene description: room: {e}") from None
    elif isinstance(room, dict) and "size" in room:
        charts = room_charts(room["size"])
    else:
        raise PipelineError("scene description: 'room.size' [X, Y, Z] (m) or 'room.footprint' [[x, z], ...] "
                            "with 'room.height' (m) is required")
    for obj in description.get("objects", []):
        kind, name = obj.get("type"), obj.get("name")
        if not name:
            raise PipelineError(f"scene description: object without a name: {obj}")
        try:
            if kind == "box":
                charts += box_charts(name, obj["center"], obj["size"], float(obj.get("yaw_deg", 0.0)), obj_density)
            elif kind == "sphere":
                charts.append(sphere_chart(name, obj["center"], obj["radius"], int(obj.get("n_lon", 64)),
                                           int(obj.get("n_lat", 32)), obj_density))
            elif kind == "cylinder":
                charts += cylinder_charts(name, obj["center"], obj["radius"], obj["height"],
                                          int(obj.get("n_seg", 48)), obj_density)
            else:
                raise PipelineError(f"scene description: object {name!r} has unknown type {kind!r} "
                                    "(box, sphere, cylinder)")
        except KeyError as e:
            raise PipelineError(f"scene description: object {name!r} lacks {e}") from None
    return charts


def fill_atlas(description: dict, charts: list[Chart], parts: list[str], res: int, pad: int,
               seed: int) -> tuple[dict[str, np.ndarray], dict]:
    """Materials: the (res, res) atlas of packed ``charts`` (``diffuse``, ``specular`` (H, W, 3), ``roughness``
    (H, W), float32 linear, each chart with ``pad`` texels of edge-replicated border) and the per-part material
    summary of :class:`ToyScene`. Deterministic in (``description``, ``seed``)."""
    diffuse = np.zeros((res, res, 3), np.float32)
    specular = np.zeros((res, res, 3), np.float32)
    roughness = np.zeros((res, res), np.float32)
    materials, sums = {}, {}
    for ci, chart in enumerate(charts):
        mat = part_material(description, chart.part)
        pi = parts.index(chart.part)
        x0, y0, w, h = chart.rect
        chart_seed = seed * 1009 + 31 * pi + ci
        if "library" in mat:
            img, spec, rough = material_maps(mat, chart, chart_seed)
            acc = sums.setdefault(chart.part, [np.zeros(3), 0.0, 0])
            acc[0] += spec.reshape(-1, 3).sum(0)
            acc[1] += float(rough.sum())
            acc[2] += rough.size
            materials[chart.part] = {"library": mat["library"], "specular": (acc[0] / acc[2]).tolist(),
                                     "roughness": acc[1] / acc[2], "diffuse": None}
        else:
            d = mat.get("diffuse", 0.5)
            if isinstance(d, dict):
                img = texture_image(_resolve_texture(description, d), chart, chart_seed)
            else:
                img = np.broadcast_to(rgb_value(d, f"{chart.part} diffuse"), (h, w, 3))
            spec = rgb_value(mat.get("specular", 0.0), f"{chart.part} specular")
            rough = float(mat.get("roughness", 1.0))
            if not 0 <= rough <= 1:
                raise PipelineError(f"scene description: {chart.part} roughness must be in [0, 1], got {rough}")
            materials[chart.part] = {"specular": spec.tolist(), "roughness": rough,
                                     "diffuse": None if isinstance(d, dict) else rgb_value(d, "").tolist()}
        # Interior plus edge-replicated padding.
        ys, xs = slice(y0 - pad, y0 + h + pad), slice(x0 - pad, x0 + w + pad)
        diffuse[ys, xs] = np.pad(np.asarray(img, np.float32), ((pad, pad), (pad, pad), (0, 0)), mode="edge")
        if np.ndim(spec) == 3:
            specular[ys, xs] = np.pad(np.asarray(spec, np.float32), ((pad, pad), (pad, pad), (0, 0)), mode="edge")
            roughness[ys, xs] = np.pad(np.asarray(rough, np.float32), pad, mode="edge")
        else:
            specular[ys, xs] = spec
            roughness[ys, xs] = rough
    return {"diffuse": diffuse, "specular": specular, "roughness": roughness}, materials


def _vector(value, n: int, what: str) -> list[float]:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.size != n or not np.all(np.isfinite(v)):
        raise PipelineError(f"scene description: {what} must be {n} numbers, got {value}")
    return v.tolist()


def scene_lights(description: dict) -> list[dict]:
    """Lights: the toy form ``light`` {"center", "size" [sx, sz], "radiance"} (a horizontal rectangle facing
    down) and the list ``lights`` of {"type": "area", "center", "size", "radiance"} and {"type": "point",
    "position", "intensity" (RGB, W/sr-like)} -> one list of such dicts with their "type". A description needs
    at least one light, or an ``environment`` or ``ambient`` radiance."""
    out = []
    light = description.get("light")
    if light is not None:
        if not isinstance(light, dict) or not {"center", "size", "radiance"} <= set(light):
            raise PipelineError("scene description: 'light' needs center [x, y, z], size [sx, sz] and "
                                "radiance [r, g, b]")
        out.append({"type": "area", **{k: light[k] for k in ("center", "size", "radiance")}})
    for i, item in enumerate(description.get("lights", []) or []):
        kind = item.get("type") if isinstance(item, dict) else None
        if kind == "area":
            out.append({"type": "area", "center": _vector(item.get("center"), 3, f"lights[{i}].center"),
                        "size": _vector(item.get("size"), 2, f"lights[{i}].size"),
                        "radiance": _vector(item.get("radiance"), 3, f"lights[{i}].radiance")})
        elif kind == "point":
            out.append({"type": "point", "position": _vector(item.get("position"), 3, f"lights[{i}].position"),
                        "intensity": _vector(item.get("intensity"), 3, f"lights[{i}].intensity")})
        else:
            raise PipelineError(f"scene description: lights[{i}] must have type area or point, got {item!r}")
    if not out and not description.get("environment") and not np.any(np.asarray(description.get("ambient", 0)) > 0):
        raise PipelineError("scene description: no light ('light', 'lights', 'environment' or 'ambient')")
    return out


def _described_charts(description: dict) -> list[Chart]:
    """The charts of the described room at its ``atlas.object_density``."""
    return scene_charts(description, float(description.get("atlas", {}).get("object_density", 2.0)))


def _chart_parts(charts: list[Chart]) -> list[str]:
    return list(dict.fromkeys(c.part for c in charts))


def scene_parts(description: dict) -> list[str]:
    """The part names of the described room (room surfaces, then objects) in the order of
    :attr:`ToyScene.parts`: the ``bsdf_id`` face property indexes them."""
    return _chart_parts(_described_charts(description))


def build_toy_scene(description: dict, seed: int) -> ToyScene:
    """Mesh + true material atlas of the described room (see the module docstring). Deterministic in
    (``description``, ``seed``); the seed drives all texture randomness."""
    atlas_cfg = description.get("atlas", {})
    res = int(atlas_cfg.get("resolution", 2048))
    pad = int(atlas_cfg.get("padding_px", 8))
    charts = _described_charts(description)
    lights = scene_lights(description)
    density = pack_charts(charts, res, pad)
    parts = _chart_parts(charts)
    atlas, materials = fill_atlas(description, charts, parts, res, pad, seed)

    verts, norms, uvs, faces, fpart = [], [], [], [], []
    offset = 0
    for chart in charts:
        x0, y0, w, h = chart.rect
        s = (x0 + chart.ab[:, 0] * w) / res
        t = 1.0 - (y0 + chart.ab[:, 1] * h) / res
        verts.append(chart.vertices)
        norms.append(chart.normals)
        uvs.append(np.stack([s, t], 1))
        faces.append(chart.faces + offset)
        fpart.append(np.full(len(chart.faces), parts.index(chart.part)))
        offset += len(chart.vertices)
    faces_all = np.concatenate(faces)
    # Drop vertices no triangle uses (e.g. sphere pole copies whose triangles were degenerate).
    used = np.zeros(offset, bool)
    used[faces_all.ravel()] = True
    remap = np.cumsum(used) - 1
    mesh = Mesh(np.concatenate(verts)[used].astype(np.float32), remap[faces_all].astype(np.int32),
                np.concatenate(norms)[used].astype(np.float32), None, np.concatenate(uvs)[used].astype(np.float32))
    light = description.get("light")
    return ToyScene(mesh=mesh, atlas=atlas, face_part=np.concatenate(fpart).astype(np.int32), parts=parts,
                    charts=[{"name": c.name, "part": c.part, "rect": list(c.rect)} for c in charts],
                    light=None if light is None else {k: light[k] for k in ("center", "size", "radiance")},
                    texel_density=density, materials=materials, lights=lights,
                    environment=description.get("environment"))


def part_material_classes(scene: ToyScene, params: GroundTruthParams) -> dict[str, dict]:
    """{part: {"material_class", "texture_contrast"}} of every part of ``scene``
    (:mod:`hybridscene.core.material_classes`): the contrast is that of the atlas's diffuse texels inside the
    part's charts; specular and roughness come from the part's material."""
    out = {}
    for part in scene.parts:
        texels = [scene.atlas["diffuse"][y0:y0 + h, x0:x0 + w].reshape(-1, 3)
                  for c in scene.charts if c["part"] == part for x0, y0, w, h in [c["rect"]]]
        contrast = texture_contrast(np.concatenate(texels)) if texels else 0.0
        mat = scene.materials[part]
        out[part] = {"material_class": classify_material(mat["specular"], mat["roughness"], contrast, params),
                     "texture_contrast": round(contrast, 6)}
    return out


def face_material_data(scene: ToyScene, params: GroundTruthParams) -> dict[str, np.ndarray]:
    """Face properties of the toy mesh: ``bsdf_id`` (the face's part index in ``scene.parts``) and
    ``material_class`` (index into ``MATERIAL_CLASSES``), both (F,) int32."""
    classes = part_material_classes(scene, params)
    lut = np.array([class_index(classes[p]["material_class"]) for p in scene.parts], np.int32)
    return {"bsdf_id": scene.face_part.astype(np.int32), "material_class": lut[scene.face_part]}


def description_lights(path: str | None) -> list[dict]:
    """The lights (:func:`scene_lights`) of the scene description file ``path``; [] when ``path`` is empty
    (a scene without a description: photos). Errors name the file."""
    from .scenes import resolve_description

    if not path:
        return []
    try:
        return scene_lights(resolve_description(path, None))
    except PipelineError as e:
        raise PipelineError(e.problem, path) from None
