"""Variable scenes: a scene description with declared variable parameters and a normalized scene vector.

A variable scene is a YAML file (``resources/variable_scenes/*.yaml``)::

    name: cornell
    scene: {room: ..., objects: ..., light: ..., atlas: ...}   # a toy-format description (data.toy_scene)
    # or, instead of ``scene``, a procedural room of the dataset generator (data.dataset.make_configuration):
    # dataset_room: {configuration: train_001, seed: 0, atlas_resolution: 512}
    textures: {parquet: {...}}                # optional: named textures for texture_index choices
    camera: {eye: [x, y, z], target: [x, y, z], fov_x_deg: 60}   # metres, degrees; the frame size is config
    render: {max_depth: 6, a_min: 0.001, texture_seed: 0}
    box: [[x0, y0, z0], [x1, y1, z1]]        # optional: the box positions are normalized to (default: the mesh's)
    parameters:                               # P entries: the scene vector u in [0, 1]^P, in this order
      - {name: box_x, kind: object_position, target: box, min: [-0.6, 0.4, -0.3], max: [0.5, 0.4, -0.3]}

Each parameter's value is ``min + u * (max - min)`` (element-wise; ``min == max`` is a constant parameter,
allowed and logged). Kinds (:data:`KINDS`) and their targets:

* ``object_position`` (3: the object's centre, m; ``target``: an object name of the description);
* ``light_position`` (3: an area light's centre or a point light's position, m; ``target``: light index);
* ``camera_position`` (3: the eye, m; the camera keeps looking at ``camera.target``);
* ``light_intensity`` (1: factor on the light's radiance / intensity; ``target``: light index);
* ``light_colour`` (3: linear RGB factor on the light's radiance; ``target``: light index);
* ``diffuse_multiplier`` (1: factor on a part's diffuse albedo, result clipped to [0, 1]; ``target``: a part:
  an object name or a room surface such as ``wall_left``);
* ``texture_index`` (``choices``: diffuse specs, RGB or ``{texture: name}``; ``u`` picks ``choices[floor(u K)]``);
* ``specular_albedo`` (1 or 3: the part's F0, linear RGB); ``roughness`` (1: the part's roughness).

:class:`VariableScene` is the parsed file (no Mitsuba); :class:`LoadedScene` is its Mitsuba scene, built once
with the project's builder and BSDF, and edited for each scene vector with ``mi.traverse`` + ``params.update()``
(vertex positions of the moved object, emitter radiance / transforms, the material atlases' bitmap data, the
sensors' transforms), so no kernel is recompiled for a new vector.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.cameras import Camera, camera_to_mitsuba, intrinsics_from_fov, look_at
from ..core.errors import PipelineError
from ..core.files import read_yaml

log = logging.getLogger(__name__)

KINDS = ("object_position", "light_position", "camera_position", "light_intensity", "light_colour",
         "diffuse_multiplier", "texture_index", "specular_albedo", "roughness")
SIZES = {"object_position": 3, "light_position": 3, "camera_position": 3, "light_intensity": 1, "light_colour": 3,
         "diffuse_multiplier": 1, "texture_index": 1, "specular_albedo": 3, "roughness": 1}
LIGHT_KINDS = ("light_position", "light_intensity", "light_colour")
MATERIAL_KINDS = ("diffuse_multiplier", "texture_index", "specular_albedo", "roughness")
U_TOLERANCE = 1e-6  # scene vector components within this of [0, 1] are clipped, further out an error
TOP_KEYS = {"name", "scene", "dataset_room", "textures", "camera", "render", "box", "parameters"}


@dataclass(frozen=True)
class VariableParameter:
    """One declared parameter: ``value(u) = min + u * (max - min)`` (arrays of :data:`SIZES` [kind]), or for
    ``texture_index`` the index ``floor(u * len(choices))`` (the last choice at u = 1)."""

    name: str
    kind: str
    target: str | int | None
    min: np.ndarray
    max: np.ndarray
    choices: tuple = ()

    @property
    def constant(self) -> bool:
        """Zero range: the value does not depend on u."""
        if self.kind == "texture_index":
            return len(self.choices) <= 1
        return bool(np.all(self.max == self.min))

    def value(self, u: float):
        if self.kind == "texture_index":
            return int(min(math.floor(u * len(self.choices)), len(self.choices) - 1))
        return self.min + float(u) * (self.max - self.min)


@dataclass
class VariableScene:
    """A parsed variable-scene file. ``description``: the toy-format scene description; ``camera``: {"eye",
    "target", "fov_x_deg", "up"}; ``render``: {"max_depth", "a_min", "texture_seed"}; ``box``: (2, 3) min / max
    corner of the position normalization (None: the base mesh's bounding box); ``parameters``: P entries."""

    name: str
    path: Path | None
    description: dict
    camera: dict
    render: dict
    parameters: list[VariableParameter]
    box: np.ndarray | None = None
    source: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """P, the length of the scene vector."""
        return len(self.parameters)

    def check_vector(self, u) -> np.ndarray:
        """(P,) float64 scene vector, checked: finite, of length P, in [0, 1] (within :data:`U_TOLERANCE`,
        then clipped). Anything else is a :class:`PipelineError` naming the component and the file."""
        arr = np.asarray(u, dtype=np.float64).reshape(-1)
        where = self.path or self.name
        if arr.size != self.dim:
            raise PipelineError(f"scene vector has {arr.size} components, the variable scene declares {self.dim}",
                                where)
        bad = [i for i in range(self.dim) if not (np.isfinite(arr[i]) and -U_TOLERANCE <= arr[i] <= 1 + U_TOLERANCE)]
        if bad:
            i = bad[0]
            raise PipelineError(f"scene vector component {i} ({self.parameters[i].name}) = {float(arr[i])!r} is "
                                f"outside [0, 1] ({len(bad)} component(s) outside)", where)
        return np.clip(arr, 0.0, 1.0)

    def values(self, u) -> dict:
        """{parameter name: value} for the scene vector ``u`` (checked)."""
        arr = self.check_vector(u)
        return {p.name: p.value(x) for p, x in zip(self.parameters, arr)}

    def constant_parameters(self) -> list[str]:
        return [p.name for p in self.parameters if p.constant]


def _vec(value, n: int, where: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 1 and n == 3:
        arr = np.repeat(arr, 3)
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise PipelineError(f"{where} must be {n} finite number(s), got {value!r}")
    return arr


def _dataset_description(spec: dict, where: str) -> dict:
    """The toy-format description of a procedural dataset room (``dataset_room`` section)."""
    from ..core.params import from_mapping
    from ..data.dataset import DatasetParams, make_configuration

    spec = dict(spec)
    configuration = spec.pop("configuration", "train_000")
    try:
        params = from_mapping(DatasetParams, spec, f"{where}: dataset_room")
        return make_configuration(params, str(configuration), "variable_scene")
    except PipelineError as e:
        raise PipelineError(e.problem, where) from None


def parse_variable_scene(data: dict, path: str | Path | None = None) -> VariableScene:
    """A :class:`VariableScene` from the YAML mapping ``data`` (of the file ``path``, named in errors)."""
    where = str(path) if path else "variable scene"
    if not isinstance(data, dict):
        raise PipelineError("a variable scene must be a mapping", path)
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise PipelineError(f"unknown key(s) {unknown}; known: {sorted(TOP_KEYS)}", path)
    if ("scene" in data) == ("dataset_room" in data):
        raise PipelineError("give exactly one of 'scene' (a toy-format description) and 'dataset_room'", path)
    if "scene" in data:
        description = copy.deepcopy(data["scene"])
        if not isinstance(description, dict):
            raise PipelineError("'scene' must be a mapping (a toy-format scene description)", path)
    else:
        description = _dataset_description(data["dataset_room"] or {}, where)
    if data.get("textures"):  # named procedural textures for texture_index choices ({texture: name})
        if not isinstance(data["textures"], dict):
            raise PipelineError("'textures' must map names to texture specs (data.textures)", path)
        description["textures"] = {**description.get("textures", {}), **copy.deepcopy(data["textures"])}
    cam = dict(data.get("camera") or {})
    if not {"eye", "target"} <= set(cam):
        rig = description.get("camera_rig")
        if not rig:
            raise PipelineError("'camera' needs eye [x, y, z] and target [x, y, z] (m)", path)
        # default: the first view of the description's camera rig
        from ..data.camera_rig import toy_cameras

        first = toy_cameras(description)[0]
        cam.setdefault("eye", first.center.tolist())
        cam.setdefault("target", (first.center + first.forward).tolist())
        cam.setdefault("fov_x_deg", rig.get("fov_x_deg", 60.0))
    camera = {"eye": _vec(cam["eye"], 3, f"{where}: camera.eye"), "target": _vec(cam["target"], 3,
              f"{where}: camera.target"), "fov_x_deg": float(cam.get("fov_x_deg", 60.0)),
              "up": _vec(cam.get("up", [0.0, 1.0, 0.0]), 3, f"{where}: camera.up")}
    if not 0 < camera["fov_x_deg"] < 179:
        raise PipelineError(f"camera.fov_x_deg must be in (0, 179), got {camera['fov_x_deg']}", path)
    render = {"max_depth": 6, "a_min": 1e-3, "texture_seed": 0, **(data.get("render") or {})}
    if set(render) - {"max_depth", "a_min", "texture_seed"}:
        raise PipelineError(f"unknown render key(s) {sorted(set(render) - {'max_depth', 'a_min', 'texture_seed'})}",
                            path)
    box = None
    if data.get("box") is not None:
        box = np.asarray(data["box"], dtype=np.float64)
        if box.shape != (2, 3) or not np.all(box[1] > box[0]):
            raise PipelineError(f"box must be [[x0, y0, z0], [x1, y1, z1]] with x1 > x0 etc., got {data['box']}", path)
    params_in = data.get("parameters")
    if not isinstance(params_in, list) or not params_in:
        raise PipelineError("'parameters' must be a non-empty list", path)
    names = [o.get("name") for o in description.get("objects", [])]
    parameters, seen = [], set()
    for i, p in enumerate(params_in):
        w = f"parameters[{i}]"
        if not isinstance(p, dict) or "name" not in p or "kind" not in p:
            raise PipelineError(f"{w} needs a name and a kind, got {p!r}", path)
        name, kind = str(p["name"]), p["kind"]
        if name in seen:
            raise PipelineError(f"{w}: parameter name {name!r} used twice", path)
        seen.add(name)
        if kind not in KINDS:
            raise PipelineError(f"{w} ({name}): unknown kind {kind!r}; known: {', '.join(KINDS)}", path)
        extra = sorted(set(p) - {"name", "kind", "target", "min", "max", "choices"})
        if extra:
            raise PipelineError(f"{w} ({name}): unknown key(s) {extra}", path)
        target = p.get("target")
        if kind == "object_position" and target not in names:
            raise PipelineError(f"{w} ({name}): target {target!r} is not an object of the scene ({names})", path)
        if kind in LIGHT_KINDS and not isinstance(target, int):
            raise PipelineError(f"{w} ({name}): target must be a light index (0, 1, ...), got {target!r}", path)
        if kind in MATERIAL_KINDS and not isinstance(target, str):
            raise PipelineError(f"{w} ({name}): target must name a part (an object or a room surface)", path)
        choices = ()
        if kind == "texture_index":
            choices = tuple(p.get("choices") or ())
            if not choices:
                raise PipelineError(f"{w} ({name}): texture_index needs a non-empty list 'choices'", path)
            lo = hi = np.zeros(1)
        else:
            n = SIZES[kind]
            if "min" not in p or "max" not in p:
                raise PipelineError(f"{w} ({name}): min and max are required", path)
            lo, hi = _vec(p["min"], n, f"{where}: {w}.min"), _vec(p["max"], n, f"{where}: {w}.max")
            if kind in ("roughness", "diffuse_multiplier", "light_intensity", "light_colour", "specular_albedo") \
                    and (lo.min() < 0 or hi.min() < 0):
                raise PipelineError(f"{w} ({name}): {kind} must be >= 0", path)
            if kind in ("roughness", "specular_albedo") and max(lo.max(), hi.max()) > 1:
                raise PipelineError(f"{w} ({name}): {kind} must be in [0, 1]", path)
        parameters.append(VariableParameter(name, kind, target, lo, hi, choices))
    scene = VariableScene(str(data.get("name") or (Path(path).stem if path else "variable")),
                          Path(path) if path else None, description, camera, render, parameters, box, data)
    const = scene.constant_parameters()
    if const:
        log.warning("%s: parameter(s) %s have zero range (constant; their u component changes nothing)",
                    where, ", ".join(const))
    return scene


def load_variable_scene(path: str | Path) -> VariableScene:
    """Read and parse a variable-scene YAML file; errors name the file."""
    if not Path(path).is_file():
        raise PipelineError("variable scene file not found", path)
    return parse_variable_scene(read_yaml(path), path)


def frame_camera(scene: VariableScene, eye, width: int, height: int) -> Camera:
    """The project camera (docs/conventions.md) at ``eye`` looking at the scene's camera target."""
    R, t = look_at(eye, scene.camera["target"], scene.camera["up"])
    return Camera("frame", int(width), int(height), intrinsics_from_fov(width, height, scene.camera["fov_x_deg"]),
                  R, t)


def crop_camera(camera: Camera, x0: int, y0: int, size: int) -> Camera:
    """The ``size`` x ``size`` window of ``camera`` whose top-left pixel is (x0, y0): same pose and focal length,
    principal point shifted. Its pixel (i, j) is pixel (y0 + i, x0 + j) of ``camera``."""
    K = camera.K.copy()
    K[0, 2] -= x0
    K[1, 2] -= y0
    return Camera(f"{camera.name}_crop", int(size), int(size), K, camera.R, camera.t)


def patch_origin(a: float, b: float, width: int, height: int, size: int) -> tuple[int, int]:
    """Top-left pixel (x0, y0) of the patch at normalized position (a, b) in [0, 1]^2."""
    return int(round(float(a) * (width - size))), int(round(float(b) * (height - size)))


class LoadedScene:
    """The Mitsuba scene of a :class:`VariableScene` (built once; :meth:`apply` edits it for a scene vector).

    Two sensors: ``frame`` (``width`` x ``height``) and ``patch`` (``patch`` x ``patch``, re-aimed at a window
    of the frame by :meth:`aim_patch`: a crop camera, so the kernels stay compiled for every window; Mitsuba's
    film ``crop_offset`` recompiles per offset, measured 1.0 s against 0.1 s per 32x32 patch at 16 spp).
    ``box`` (2, 3): the corners positions are normalized to.
    """

    def __init__(self, scene: VariableScene, width: int, height: int, patch: int):
        from ..data.textures import environment_image
        from ..data.toy_scene import build_toy_scene
        from ..render.scene import mesh_shape_index, scene_dict, sensor_dict
        from ..render.variant import use_mitsuba

        if patch > min(width, height):
            raise PipelineError(f"patch size {patch} exceeds the frame {width}x{height}", scene.path)
        self.scene, self.width, self.height, self.patch = scene, int(width), int(height), int(patch)
        desc = scene.description
        try:
            self.built = build_toy_scene(desc, int(scene.render["texture_seed"]))
        except PipelineError as e:
            raise PipelineError(e.problem, scene.path) from None
        built = self.built
        self.mi = mi = use_mitsuba()
        self.a_min = float(scene.render["a_min"])
        env = environment_image(built.environment, 256) if built.environment else None
        cam = frame_camera(scene, scene.camera["eye"], width, height)
        d = scene_dict(built.mesh, built.atlas, self.a_min, lights=built.lights, environment=env,
                       ambient=desc.get("ambient"))
        d["frame"] = sensor_dict(cam, 1)
        d["patch"] = sensor_dict(crop_camera(cam, 0, 0, patch), 1)
        self.mitsuba = mi.load_dict(d)
        self.params = mi.traverse(self.mitsuba)
        self.mesh_index = mesh_shape_index(self.mitsuba)
        self.sensor_index = {s.id(): i for i, s in enumerate(self.mitsuba.sensors())}
        self.base_vertices = np.asarray(built.mesh.vertices, np.float32).copy()
        v = self.base_vertices
        self.box = scene.box if scene.box is not None else np.stack([v.min(0), v.max(0)]).astype(np.float64)
        self.atlas = {k: np.asarray(a, np.float32).copy() for k, a in built.atlas.items()}
        self._check_targets()
        self._part_vertices = {}
        for p in scene.parameters:
            if p.kind == "object_position":
                faces = built.mesh.faces[built.face_part == built.parts.index(p.target)]
                self._part_vertices[p.target] = np.unique(faces.ravel())
        self._regions = {p.target: self._part_region(p.target) for p in scene.parameters if p.kind in MATERIAL_KINDS}
        self._choices = {p.name: self._texture_choices(p) for p in scene.parameters if p.kind == "texture_index"}
        self._centres = {o["name"]: np.asarray(o["center"], np.float64) for o in desc.get("objects", [])}
        self._last: dict = {}
        self.camera = cam
        self.u = None
        self.apply(np.full(scene.dim, 0.5))

    # ---- set-up -------------------------------------------------------------------------------------------
    def _check_targets(self) -> None:
        built, path = self.built, self.scene.path
        for p in self.scene.parameters:
            if p.kind in LIGHT_KINDS and not 0 <= p.target < len(built.lights):
                raise PipelineError(f"parameter {p.name}: light {p.target} does not exist "
                                    f"({len(built.lights)} light(s))", path)
            if p.kind in MATERIAL_KINDS and p.target not in built.parts:
                raise PipelineError(f"parameter {p.name}: part {p.target!r} is not in the scene ({built.parts})", path)

    def _part_region(self, part: str) -> np.ndarray:
        """(H, W) bool mask of the atlas texels of ``part`` (its charts with their padding)."""
        res = self.atlas["diffuse"].shape[0]
        pad = int(self.scene.description.get("atlas", {}).get("padding_px", 8))
        mask = np.zeros((res, res), bool)
        for c in self.built.charts:
            if c["part"] == part:
                x0, y0, w, h = c["rect"]
                mask[max(y0 - pad, 0):y0 + h + pad, max(x0 - pad, 0):x0 + w + pad] = True
        return mask

    def _texture_choices(self, p: VariableParameter) -> list[np.ndarray]:
        """The diffuse texels of ``p.target``'s region for each of ``p.choices`` (the builder's fill_atlas)."""
        from ..data.chart_packing import pack_charts
        from ..data.toy_scene import fill_atlas, scene_charts

        desc = self.scene.description
        atlas_cfg = desc.get("atlas", {})
        res, pad = int(atlas_cfg.get("resolution", 2048)), int(atlas_cfg.get("padding_px", 8))
        charts = scene_charts(desc, float(atlas_cfg.get("object_density", 2.0)))
        pack_charts(charts, res, pad)
        parts = list(dict.fromkeys(c.part for c in charts))
        mask = self._regions[p.target]
        out = []
        for k, choice in enumerate(p.choices):
            mod = copy.deepcopy(desc)
            mod.setdefault("textures", {})
            material = _set_diffuse(mod, p.target, choice)
            if material is None:
                raise PipelineError(f"parameter {p.name}: no material for part {p.target!r}", self.scene.path)
            try:
                atlas, _ = fill_atlas(mod, [c for c in charts if c.part == p.target], parts, res, pad,
                                      int(self.scene.render["texture_seed"]))
            except PipelineError as e:
                raise PipelineError(f"parameter {p.name} choice {k}: {e.problem}", self.scene.path) from None
            out.append(atlas["diffuse"][mask].copy())
        return out

    # ---- edits ----------------------------------------------------------------------------------------------
    def state(self, u) -> dict:
        """The edited quantities for scene vector ``u``: {"vertices" (V, 3), "diffuse", "specular", "roughness"
        (atlases), "light_<i>": {...}, "eye" (3,)}; pure (no Mitsuba)."""
        from ..render.scene import area_light

        values = self.scene.values(u)
        built = self.built
        verts = self.base_vertices
        diffuse, specular, rough = self.atlas["diffuse"], self.atlas["specular"], self.atlas["roughness"]
        lights = [dict(copy.deepcopy(li)) for li in built.lights]
        factor = [np.ones(3) for _ in lights]
        eye = np.asarray(self.scene.camera["eye"], np.float64)
        moved = False
        for p in self.scene.parameters:
            v = values[p.name]
            if p.kind == "object_position":
                if not moved:
                    verts = verts.copy()
                    moved = True
                idx = self._part_vertices[p.target]
                verts[idx] = self.base_vertices[idx] + (v - self._centres[p.target]).astype(np.float32)
            elif p.kind == "camera_position":
                eye = v
            elif p.kind == "light_position":
                key = "center" if lights[p.target]["type"] == "area" else "position"
                lights[p.target][key] = list(v)
            elif p.kind == "light_intensity":
                factor[p.target] = factor[p.target] * float(v[0])
            elif p.kind == "light_colour":
                factor[p.target] = factor[p.target] * v
        mats = [p for p in self.scene.parameters if p.kind in MATERIAL_KINDS]
        if mats:
            diffuse, specular, rough = diffuse.copy(), specular.copy(), rough.copy()
            for p in [q for q in mats if q.kind == "texture_index"]:  # texture first, then the multipliers
                diffuse[self._regions[p.target]] = self._choices[p.name][values[p.name]]
            for p in mats:
                m, v = self._regions[p.target], values[p.name]
                if p.kind == "diffuse_multiplier":
                    diffuse[m] = np.clip(diffuse[m] * float(v[0]), 0.0, 1.0)
                elif p.kind == "specular_albedo":
                    specular[m] = v.astype(np.float32)
                elif p.kind == "roughness":
                    rough[m] = float(v[0])
        out = {"vertices": verts, "diffuse": diffuse, "specular": specular, "roughness": rough, "eye": eye}
        for i, (li, f) in enumerate(zip(lights, factor)):
            if li["type"] == "area":
                out[f"light_{i}"] = {"radiance": np.asarray(li["radiance"], np.float64) * f,
                                     "to_world": area_light(li["center"], li["size"], li["radiance"])["to_world"]}
            else:
                out[f"light_{i}"] = {"intensity": np.asarray(li["intensity"], np.float64) * f,
                                     "position": np.asarray(li["position"], np.float64)}
        return out

    def apply(self, u) -> None:
        """Edit the Mitsuba scene to scene vector ``u`` (checked; see :meth:`state`): only the changed values
        are written, then one ``params.update()``."""
        import drjit as dr

        mi, params = self.mi, self.params
        u = self.scene.check_vector(u)
        st = self.state(u)
        last = self._last

        def put(key, value):  # opaque: a new value is not a literal of the kernel (no recompilation)
            dr.make_opaque(value)
            params[key] = value

        def changed(key, value):
            old = last.get(key)
            if old is not None and np.array_equal(np.asarray(old), np.asarray(value)):
                return False
            last[key] = np.array(value, copy=True)
            return True

        dirty = False
        if changed("vertices", st["vertices"]):
            put("mesh.vertex_positions", type(params["mesh.vertex_positions"])(st["vertices"].ravel()))
            dirty = True
        for key in ("diffuse", "specular", "roughness"):
            if changed(key, st[key]):
                a = st[key] if st[key].ndim == 3 else st[key][..., None]
                put(f"mesh.bsdf.{key}.data", mi.TensorXf(np.ascontiguousarray(a, np.float32)))
                dirty = True
        for i, li in enumerate(self.built.lights):
            s = st[f"light_{i}"]
            if li["type"] == "area":
                if changed(f"light_{i}.radiance", s["radiance"]):
                    put(f"light_{i}.emitter.radiance.value", mi.Color3f(*[float(x) for x in s["radiance"]]))
                    dirty = True
                m = np.array(s["to_world"].matrix, np.float64)
                if changed(f"light_{i}.to_world", m):
                    put(f"light_{i}.to_world", mi.Transform4f(s["to_world"]))
                    dirty = True
            else:
                if changed(f"light_{i}.intensity", s["intensity"]):
                    put(f"light_{i}.intensity.value", mi.Color3f(*[float(x) for x in s["intensity"]]))
                    dirty = True
                if changed(f"light_{i}.position", s["position"]):
                    put(f"light_{i}.position", mi.Point3f(*[float(x) for x in s["position"]]))
                    dirty = True
        if changed("eye", st["eye"]):
            self.camera = frame_camera(self.scene, st["eye"], self.width, self.height)
            put("frame.to_world", mi.Transform4f(camera_to_mitsuba(self.camera)["to_world"].tolist()))
            dirty = True
        if dirty:
            params.update()
        self.u = u

    def aim_patch(self, x0: int, y0: int) -> Camera:
        """Point the ``patch`` sensor at the window of the frame with top-left pixel (x0, y0); returns its camera."""
        if not (0 <= x0 <= self.width - self.patch and 0 <= y0 <= self.height - self.patch):
            raise PipelineError(f"patch ({x0}, {y0}) of size {self.patch} leaves the frame {self.width}x{self.height}",
                                self.scene.path)
        import drjit as dr

        mi, params = self.mi, self.params
        crop = crop_camera(self.camera, x0, y0, self.patch)
        m = camera_to_mitsuba(crop)
        key = ("patch", tuple(np.round(m["to_world"].ravel(), 9)), m["principal_point_offset_x"],
               m["principal_point_offset_y"], m["fov"])
        if self._last.get("patch") != key:
            for k, value in (("to_world", mi.Transform4f(m["to_world"].tolist())), ("x_fov", mi.Float(m["fov"])),
                             ("principal_point_offset_x", mi.Float(m["principal_point_offset_x"])),
                             ("principal_point_offset_y", mi.Float(m["principal_point_offset_y"]))):
                dr.make_opaque(value)
                params[f"patch.{k}"] = value
            params.update()
            self._last["patch"] = key
        return crop


def _set_diffuse(description: dict, part: str, diffuse) -> dict | None:
    """Give ``part`` (an object, or a room surface: its own entry of ``room.materials``) the toy-form material
    ``{"diffuse": diffuse}`` in ``description`` (in place; only its diffuse texels are used). Returns the material,
    or None when the part has no material."""
    mat = {"diffuse": copy.deepcopy(diffuse), "specular": 0.0, "roughness": 1.0}
    for obj in description.get("objects", []):
        if obj.get("name") == part:
            obj["material"] = mat
            return mat
    mats = description.get("room", {}).setdefault("materials", {})
    if part not in mats and not (part.startswith("wall_") and "walls" in mats):
        return None
    mats[part] = mat
    return mat
