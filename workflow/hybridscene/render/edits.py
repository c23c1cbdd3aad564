"""Edits of a recovered asset (issue 12): lights, inserted objects, material regions, cameras; the edited scene.

An edit is a YAML file (``config/edits/<edit>.yaml``, validated against ``config/edits/schema.yaml``); file
paths in it are relative to the YAML file. Sections (all optional except ``cameras``):

* ``lights``: ``capture`` (bool, default true: keep the lights the scene was captured under, which the stage
  passes in), ``scale`` (factor on those), ``add``: a list of ``{type: area, center, size [sx, sz], radiance}``
  (horizontal rectangle emitting downwards), ``{type: point, position, intensity}``, ``{type: spot, position,
  target, intensity, cutoff_deg, beam_deg}``, ``{type: environment, file: <lat-long EXR, R G B>, scale}``,
  ``{type: constant, radiance}``. Radiance and intensity are linear RGB.
* ``objects``: ``{name, file: <PLY or OBJ> | shape: sphere | cube | cylinder | disk | rectangle, translate,
  scale (number or [x, y, z]), rotate_y_deg, bsdf: <any Mitsuba BSDF dict>}``.
* ``materials``: region edits of the atlas: ``{box_min, box_max}`` (world box, m: the texels of the faces whose
  centroid is inside) with ``diffuse_tint`` (RGB factor), ``diffuse``, ``specular`` (RGB) and/or ``roughness``.
* ``cameras``: ``width``, ``height``, ``fov_x_deg``, ``views``: ``{name, from_view: <name in cameras.json>}``
  or ``{name, position, target}``; ``path``: ``{keys: [{position, target}], frames_between, fps}`` (frames
  named ``frame_NNNN``: key positions and targets interpolated linearly).
* ``exposure_ev``: exposure of the PNG previews (the EXR stays linear radiance).

Units: metres, the scene's world frame (+Y up for the synthetic scenes). :func:`load_edit` returns an
:class:`Edit`; :func:`edited_scene_dict` builds the Mitsuba scene dict, :func:`write_scene_xml` writes it as a
Mitsuba XML file with its meshes and textures.
"""

from __future__ import annotations

import copy
import logging
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.cameras import Camera, intrinsics_from_fov, look_at
from ..core.errors import PipelineError
from ..core.files import read_yaml
from ..core.mesh_io import Mesh

log = logging.getLogger(__name__)

SCHEMA = Path(__file__).resolve().parents[3] / "config" / "edits" / "schema.yaml"
DIELECTRICS = ("dielectric", "thindielectric", "roughdielectric")
BUILTIN_SHAPES = ("sphere", "cube", "cylinder", "disk", "rectangle")


@dataclass
class Edit:
    """A parsed edit: the YAML's sections (paths resolved to absolute), its file and its cameras."""

    path: Path
    lights: dict
    objects: list[dict]
    materials: list[dict]
    cameras: dict
    exposure_ev: float = 0.0
    files: list[Path] = field(default_factory=list)


def _resolve(base: Path, value: str, where: str, edit_path: Path) -> Path:
    p = Path(value)
    p = p if p.is_absolute() else (base / p)
    if not p.is_file():
        raise PipelineError(f"{where}: file not found: {p}", edit_path)
    return p.resolve()


def load_edit(path: str | Path, schema: str | Path = SCHEMA) -> Edit:
    """Read and validate the edit YAML ``path`` -> :class:`Edit`. A schema violation, a missing file or a
    camera path with fewer than two keys is a :class:`PipelineError` naming the edit file and the key."""
    import jsonschema

    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise PipelineError("an edit must be a mapping", path)
    try:
        jsonschema.validate(data, read_yaml(schema))
    except jsonschema.ValidationError as e:
        where = ".".join(str(p) for p in e.absolute_path) or "(top)"
        raise PipelineError(f"{where}: {e.message}", path) from None
    base = path.parent
    lights = copy.deepcopy(data.get("lights", {}))
    files = []
    for i, light in enumerate(lights.get("add", [])):
        if light["type"] == "environment":
            light["file"] = str(_resolve(base, light["file"], f"lights.add[{i}]", path))
            files.append(Path(light["file"]))
    objects = copy.deepcopy(data.get("objects", []))
    for i, obj in enumerate(objects):
        if "file" in obj:
            obj["file"] = str(_resolve(base, obj["file"], f"objects[{i}] ({obj['name']})", path))
            if Path(obj["file"]).suffix.lower() not in (".ply", ".obj"):
                raise PipelineError(f"objects[{i}] ({obj['name']}): {obj['file']} is not a .ply or .obj file", path)
            files.append(Path(obj["file"]))
        elif "shape" not in obj:
            raise PipelineError(f"objects[{i}] ({obj['name']}): give a file or a shape", path)
    cams = data["cameras"]
    if "path" in cams and len(cams["path"]["keys"]) < 2:
        raise PipelineError("cameras.path.keys: a camera path needs at least two keys", path)
    return Edit(path, lights, objects, copy.deepcopy(data.get("materials", [])), copy.deepcopy(cams),
                float(data.get("exposure_ev", 0.0)), files)


def view_names(edit: Edit) -> list[str]:
    """Names of the edit's views, then its path frames (``frame_NNNN``), in order."""
    return [c.name for c in edit_cameras(edit, None)]


def path_frames(edit: Edit) -> list[str]:
    return [c.name for c in edit_cameras(edit, None) if c.name.startswith("frame_")]


def edit_cameras(edit: Edit, cameras: list[Camera] | None) -> list[Camera]:
    """The cameras of ``edit``: its ``views`` (``from_view`` looked up in ``cameras``, resized to the edit's
    width x height; None: placeholders for the names only) then its ``path`` frames."""
    c = edit.cameras
    w, h, fov = int(c.get("width", 320)), int(c.get("height", 240)), float(c.get("fov_x_deg", 70.0))
    K = intrinsics_from_fov(w, h, fov)
    out = []

    def placed(name, position, target):
        try:
            R, t = look_at(position, target)
        except ValueError as e:
            raise PipelineError(f"cameras: {name}: {e}", edit.path) from None
        return Camera(name, w, h, K, R, t)

    for v in c.get("views", []):
        if "from_view" in v:
            if cameras is None:
                out.append(Camera(v["name"], w, h, K, np.eye(3), np.zeros(3)))
                continue
            found = [cam for cam in cameras if cam.name == v["from_view"]]
            if not found:
                raise PipelineError(f"cameras.views: {v['name']}: no view {v['from_view']!r} in the cameras file",
                                    edit.path)
            src = found[0]
            # One scale for both axes (Mitsuba's pixels are square): the view's field of view along x, its
            # principal point's offset from the image centre scaled alike; an aspect ratio other than the
            # source's (the toy's undistorted 638x478 views at 320x240) crops or extends along y.
            scale = w / src.width
            Kv = src.K.copy()
            Kv[:2, :2] *= scale
            Kv[0, 2] = w / 2 + (src.K[0, 2] - src.width / 2) * scale
            Kv[1, 2] = h / 2 + (src.K[1, 2] - src.height / 2) * scale
            out.append(Camera(v["name"], w, h, Kv, src.R, src.t))
        else:
            out.append(placed(v["name"], v["position"], v["target"]))
    if "path" in c:
        keys = c["path"]["keys"]
        n_between = int(c["path"].get("frames_between", 8))
        k = 0
        for a, b in zip(keys[:-1], keys[1:]):
            for j in range(n_between + 1):
                s = j / (n_between + 1)
                p = (1 - s) * np.asarray(a["position"], float) + s * np.asarray(b["position"], float)
                t = (1 - s) * np.asarray(a["target"], float) + s * np.asarray(b["target"], float)
                out.append(placed(f"frame_{k:04d}", p, t))
                k += 1
        out.append(placed(f"frame_{k:04d}", keys[-1]["position"], keys[-1]["target"]))
    names = [o.name for o in out]
    if len(set(names)) != len(names):
        raise PipelineError(f"cameras: view names repeat: {names}", edit.path)
    return out


def face_region(mesh: Mesh, box_min, box_max) -> np.ndarray:
    """(F,) bool: faces of ``mesh`` whose centroid lies in the world box [box_min, box_max] (m)."""
    c = np.asarray(mesh.vertices, np.float64)[np.asarray(mesh.faces)].mean(1)
    return np.all((c >= np.asarray(box_min, float)) & (c <= np.asarray(box_max, float)), axis=1)


def texel_faces(mesh: Mesh, height: int, width: int) -> np.ndarray:
    """(H, W) int32: the face of ``mesh`` whose uv triangle covers each atlas texel centre (-1: none), by one
    orthographic ray cast of the mesh laid out flat in texture space (s, t up; texel convention of
    :func:`hybridscene.render.scene.sample_atlas`)."""
    from .gbuffer import cast_rays
    from .scene import mesh_scene

    if mesh.uv is None:
        raise ValueError("texel_faces: the mesh has no uv")
    flat = Mesh(np.concatenate([np.asarray(mesh.uv, np.float32), np.zeros((len(mesh.uv), 1), np.float32)], 1),
                mesh.faces)
    scene = mesh_scene(flat, "flat")
    jj, ii = np.meshgrid(np.arange(width), np.arange(height))
    s, t = (jj.ravel() + 0.5) / width, 1.0 - (ii.ravel() + 0.5) / height
    o = np.stack([s, t, np.ones_like(s)], 1)
    d = np.broadcast_to(np.array([0.0, 0.0, -1.0]), o.shape)
    hits = cast_rays(scene, o, d)
    return np.where(hits["valid"], hits["triangle"], -1).reshape(height, width).astype(np.int32)


def apply_material_edits(mesh: Mesh, atlas: dict[str, np.ndarray], edits: list[dict]) -> tuple[dict, list[str]]:
    """A copy of ``atlas`` with the region edits applied (module docstring) and one log line per edit."""
    if not edits:
        return atlas, []
    out = {k: np.array(v, np.float32, copy=True) for k, v in atlas.items()}
    h, w = out["roughness"].shape
    tf = texel_faces(mesh, h, w)
    notes = []
    for i, e in enumerate(edits):
        faces = face_region(mesh, e["box_min"], e["box_max"])
        sel = (tf >= 0) & faces[np.maximum(tf, 0)]
        if "diffuse_tint" in e:
            out["diffuse"][sel] = np.clip(out["diffuse"][sel] * np.asarray(e["diffuse_tint"], np.float32), 0, 1)
        if "diffuse" in e:
            out["diffuse"][sel] = np.asarray(e["diffuse"], np.float32)
        if "specular" in e:
            out["specular"][sel] = np.asarray(e["specular"], np.float32)
        if "roughness" in e:
            out["roughness"][sel] = float(e["roughness"])
        notes.append(f"materials[{i}]: {int(faces.sum())} faces, {int(sel.sum())} texels edited "
                     f"({', '.join(k for k in ('diffuse_tint', 'diffuse', 'specular', 'roughness') if k in e)})")
    return out, notes


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def light_dicts(edit: Edit, capture_lights: list[dict] | None) -> tuple[list[dict], np.ndarray | None, list | None]:
    """(lights for :func:`emitter_dict`, environment image (H, 2H, 3) or None, constant radiance or None)."""
    from ..core.image_io import read_rgb

    cfg = edit.lights
    scale = float(cfg.get("scale", 1.0))
    lights = []
    if cfg.get("capture", True):
        for light in capture_lights or []:
            light = dict(light)
            key = "radiance" if light["type"] == "area" else "intensity"
            light[key] = [scale * float(x) for x in light[key]]
            lights.append(light)
    env, constant = None, None
    for light in cfg.get("add", []):
        if light["type"] == "environment":
            env = read_rgb(light["file"]) * np.float32(light.get("scale", 1.0))
            if env.shape[1] != 2 * env.shape[0]:
                raise PipelineError(f"environment map must be (H, 2H), got {env.shape[:2]}", light["file"])
        elif light["type"] == "constant":
            constant = _vec(light["radiance"])
        else:
            lights.append(dict(light))
    return lights, env, constant


def emitter_dict(light: dict) -> dict:
    """Mitsuba dict of one light of :func:`light_dicts` (area, point or spot)."""
    from .scene import area_light, point_light
    from .variant import use_mitsuba

    if light["type"] == "area":
        return area_light(light["center"], light["size"], light["radiance"])
    if light["type"] == "point":
        return point_light(light["position"], light["intensity"])
    if light["type"] == "spot":
        mi = use_mitsuba()
        return {"type": "spot", "to_world": mi.ScalarTransform4f().look_at(origin=_vec(light["position"]),
                                                                          target=_vec(light["target"]), up=[0, 1, 0]),
                "intensity": {"type": "rgb", "value": _vec(light["intensity"])},
                "cutoff_angle": float(light.get("cutoff_deg", 30.0)), "beam_width": float(light.get("beam_deg", 20.0))}
    raise ValueError(f"unknown light type {light['type']!r}")


def object_transform(obj: dict):
    """The object's ``to_world``: scale, then rotate about +Y, then translate."""
    from .variant import use_mitsuba

    mi = use_mitsuba()
    s = obj.get("scale", 1.0)
    s = [float(s)] * 3 if np.ndim(s) == 0 else _vec(s)
    return mi.ScalarTransform4f().translate(_vec(obj.get("translate", [0, 0, 0]))) \
        .rotate([0, 1, 0], float(obj.get("rotate_y_deg", 0.0))).scale(s)


def object_dict(obj: dict, edit_path: Path) -> dict:
    """Mitsuba shape dict of an inserted object; its BSDF is loaded once to check it (an unknown plugin or a bad
    parameter is a :class:`PipelineError` naming the object, the BSDF type and the edit file)."""
    from .bsdf import register_bsdf
    from .variant import use_mitsuba

    mi = use_mitsuba()
    register_bsdf()
    bsdf = copy.deepcopy(obj["bsdf"])
    try:
        mi.load_dict(bsdf)
    except Exception as e:  # Mitsuba raises RuntimeError / TypeError with its own message
        msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        raise PipelineError(f"objects: {obj['name']}: BSDF {bsdf.get('type')!r} cannot be loaded: {msg}",
                            edit_path) from None
    if "file" in obj:
        d = {"type": Path(obj["file"]).suffix.lower()[1:], "filename": obj["file"], "face_normals": False}
    else:
        d = {"type": obj["shape"]}
    return {**d, "to_world": object_transform(obj), "bsdf": bsdf}


def edited_scene_dict(mesh: Mesh, atlas: dict[str, np.ndarray], a_min: float, edit: Edit, lights: list[dict],
                      environment: np.ndarray | None, constant: list | None) -> dict:
    """Mitsuba scene dict: the asset (key ``mesh``, project BSDF with ``atlas``, region edits applied by the
    caller), the ``lights`` (keys ``light_<i>``), the environment (``environment``) or constant (``ambient``)
    and the inserted objects (keys ``object_<name>``)."""
    from .scene import environment_emitter, scene_dict

    d = scene_dict(mesh, atlas, a_min)
    for i, light in enumerate(lights):
        d[f"light_{i}"] = emitter_dict(light)
    if environment is not None:
        d["environment"] = environment_emitter(environment)
    if constant is not None:
        d["ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": _vec(constant)}}
    for obj in edit.objects:
        d[f"object_{obj['name']}"] = object_dict(obj, edit.path)
    return d


def lathe_mesh(profile: np.ndarray, n_seg: int = 64) -> Mesh:
    """Closed surface of revolution about +Y of the (P, 2) polyline ``profile`` of (radius, height) points (m),
    listed so that the outside is on the right when walking it (outer wall upwards, inner wall downwards);
    end points on the axis (radius 0) close it. Triangles wind outwards (for dielectrics)."""
    prof = np.asarray(profile, np.float64)
    ang = 2 * np.pi * np.arange(n_seg) / n_seg
    v = np.stack([prof[:, None, 0] * np.cos(ang)[None], np.repeat(prof[:, None, 1], n_seg, 1),
                  prof[:, None, 0] * np.sin(ang)[None]], -1).reshape(-1, 3)
    faces = []
    for p in range(len(prof) - 1):
        for k in range(n_seg):
            a, b = p * n_seg + k, p * n_seg + (k + 1) % n_seg
            c, d = a + n_seg, b + n_seg
            faces += [[a, c, b], [b, c, d]]
    f = np.array(faces, np.int64)
    # One vertex per pole (profile points on the axis), then drop the faces that became degenerate.
    on_axis = np.repeat(prof[:, 0] == 0, n_seg)
    first = np.repeat(np.arange(len(prof)) * n_seg, n_seg)
    remap = np.where(on_axis, first, np.arange(len(v)))
    f = remap[f]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    used = np.unique(f)
    index = np.full(len(v), -1, np.int64)
    index[used] = np.arange(len(used))
    v, f = v[used], index[f]
    # Outward winding: the face normal points away from the axis (radially) on the walls.
    return Mesh(v.astype(np.float32), f.astype(np.int32))


def write_scene_xml(folder: str | Path, mesh: Mesh, atlas: dict[str, np.ndarray], a_min: float, edit: Edit,
                    lights: list[dict], environment: np.ndarray | None, constant: list | None,
                    camera: Camera, integrator: dict, spp: int, sampler: str = "independent") -> Path:
    """Write ``<folder>/scene.xml`` (Mitsuba 3, version 3.0.0) with ``mesh.obj`` (+ ``mesh.mtl``, whose map_Kd
    is ``diffuse.png``: Blender opens it), the atlas as ``diffuse.exr``, ``specular.exr``, ``roughness.exr``
    (linear; Blender: Non-Color for specular and roughness) and sRGB ``diffuse.png``, copies of the objects'
    files, ``environment.exr``. The asset's BSDF is the project's ``cook_torrance`` plugin: load the file with
    :func:`hybridscene.render.scene.load_scene_file`, which registers it. The sensor has ``spp`` samples of Mitsuba's
    ``sampler``. Returns the XML path."""
    from ..core.cameras import camera_to_mitsuba
    from ..core.image_io import write_exr, write_preview, write_rgb
    from ..core.mesh_io import write_obj

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    write_obj(out / "mesh.obj", mesh, "diffuse.png")
    write_preview(out / "diffuse.png", atlas["diffuse"])
    for k in ("diffuse", "specular"):
        write_rgb(out / f"{k}.exr", atlas[k])
    write_exr(out / "roughness.exr", {"Y": atlas["roughness"]})

    def rgb(v):
        return ", ".join(f"{float(x):.9g}" for x in v)

    def tex(name, file):
        return (f'        <texture type="bitmap" name="{name}"><string name="filename" value="{file}"/>'
                f'<boolean name="raw" value="true"/><string name="wrap_mode" value="clamp"/></texture>')

    lines = ['<?xml version="1.0"?>', f"<!-- hybridscene edit {edit.path.name}: load with "
             "hybridscene.render.scene.load_scene_file (registers the cook_torrance BSDF) -->",
             '<scene version="3.0.0">']
    lines += [f'    <integrator type="{integrator["type"]}">']
    lines += [f'        <integer name="{k}" value="{int(v)}"/>' for k, v in integrator.items() if k != "type"]
    lines += ["    </integrator>"]
    p = camera_to_mitsuba(camera)
    m = " ".join(f"{x:.9g}" for x in np.asarray(p["to_world"]).ravel())
    lines += ['    <sensor type="perspective">', f'        <float name="fov" value="{p["fov"]:.9g}"/>',
              '        <string name="fov_axis" value="x"/>',
              f'        <float name="principal_point_offset_x" value="{p["principal_point_offset_x"]:.9g}"/>',
              f'        <float name="principal_point_offset_y" value="{p["principal_point_offset_y"]:.9g}"/>',
              f'        <transform name="to_world"><matrix value="{m}"/></transform>',
              f'        <sampler type="{sampler}"><integer name="sample_count" value="{int(spp)}"/></sampler>',
              f'        <film type="hdrfilm"><integer name="width" value="{camera.width}"/>'
              f'<integer name="height" value="{camera.height}"/><rfilter type="box"/></film>', "    </sensor>"]
    lines += ['    <shape type="obj" id="mesh"><string name="filename" value="mesh.obj"/>',
              '        <boolean name="face_normals" value="false"/>',
              f'        <bsdf type="cook_torrance"><float name="a_min" value="{a_min:.9g}"/>',
              tex("diffuse", "diffuse.exr"), tex("specular", "specular.exr"), tex("roughness", "roughness.exr"),
              "        </bsdf>", "    </shape>"]
    for light in lights:
        if light["type"] == "area":
            cx, cy, cz = light["center"]
            sx, sz = light["size"]
            lines += ['    <shape type="rectangle"><transform name="to_world">'
                      f'<scale x="{sx / 2:.9g}" y="{sz / 2:.9g}"/><rotate x="1" angle="90"/>'
                      f'<translate x="{cx:.9g}" y="{cy:.9g}" z="{cz:.9g}"/></transform>',
                      '        <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>',
                      f'        <emitter type="area"><rgb name="radiance" value="{rgb(light["radiance"])}"/></emitter>',
                      "    </shape>"]
        elif light["type"] == "point":
            lines += [f'    <emitter type="point"><point name="position" x="{light["position"][0]:.9g}" '
                      f'y="{light["position"][1]:.9g}" z="{light["position"][2]:.9g}"/>'
                      f'<rgb name="intensity" value="{rgb(light["intensity"])}"/></emitter>']
        elif light["type"] == "spot":
            o, t = light["position"], light["target"]
            lines += [f'    <emitter type="spot"><transform name="to_world"><lookat origin="{rgb(o)}" '
                      f'target="{rgb(t)}" up="0, 1, 0"/></transform>'
                      f'<rgb name="intensity" value="{rgb(light["intensity"])}"/>'
                      f'<float name="cutoff_angle" value="{float(light.get("cutoff_deg", 30.0)):.9g}"/>'
                      f'<float name="beam_width" value="{float(light.get("beam_deg", 20.0)):.9g}"/></emitter>']
    if environment is not None:
        write_rgb(out / "environment.exr", environment)
        lines += ['    <emitter type="envmap"><string name="filename" value="environment.exr"/></emitter>']
    if constant is not None:
        lines += [f'    <emitter type="constant"><rgb name="radiance" value="{rgb(constant)}"/></emitter>']
    for obj in edit.objects:
        if "file" in obj:
            name = f"object_{obj['name']}{Path(obj['file']).suffix.lower()}"
            shutil.copyfile(obj["file"], out / name)
            lines += [f'    <shape type="{Path(name).suffix[1:]}" id="object_{obj["name"]}">'
                      f'<string name="filename" value="{name}"/><boolean name="face_normals" value="false"/>']
        else:
            lines += [f'    <shape type="{obj["shape"]}" id="object_{obj["name"]}">']
        s = obj.get("scale", 1.0)
        s = [float(s)] * 3 if np.ndim(s) == 0 else _vec(s)
        tr = _vec(obj.get("translate", [0, 0, 0]))
        lines += [f'        <transform name="to_world"><scale x="{s[0]:.9g}" y="{s[1]:.9g}" z="{s[2]:.9g}"/>'
                  f'<rotate y="1" angle="{float(obj.get("rotate_y_deg", 0.0)):.9g}"/>'
                  f'<translate x="{tr[0]:.9g}" y="{tr[1]:.9g}" z="{tr[2]:.9g}"/></transform>']
        lines += ["        " + _bsdf_xml(obj["bsdf"]), "    </shape>"]
    lines += ["</scene>", ""]
    xml = out / "scene.xml"
    xml.write_text("\n".join(lines))
    return xml


def _bsdf_xml(bsdf: dict) -> str:
    """One-line XML of a Mitsuba BSDF dict: numbers -> float, strings -> string, bools, 3-lists -> rgb, nested
    dicts with a ``type`` -> nested plugins (e.g. ``twosided``), {"type": "rgb", "value"} -> rgb."""
    inner = []
    for k, v in bsdf.items():
        if k == "type":
            continue
        if isinstance(v, bool):
            inner.append(f'<boolean name="{k}" value="{str(v).lower()}"/>')
        elif isinstance(v, (int, float)):
            inner.append(f'<float name="{k}" value="{float(v):.9g}"/>')
        elif isinstance(v, str):
            inner.append(f'<string name="{k}" value="{v}"/>')
        elif isinstance(v, (list, tuple)):
            inner.append(f'<rgb name="{k}" value="{", ".join(str(float(x)) for x in v)}"/>')
        elif isinstance(v, dict) and v.get("type") == "rgb":
            val = v["value"]
            val = ", ".join(str(float(x)) for x in (val if isinstance(val, (list, tuple)) else [val]))
            inner.append(f'<rgb name="{k}" value="{val}"/>')
        elif isinstance(v, dict):
            inner.append(_bsdf_xml(v).replace("<bsdf ", f'<bsdf id="{k}" ', 1) if k.startswith("bsdf")
                         else _bsdf_xml(v))
    return f'<bsdf type="{bsdf["type"]}">{"".join(inner)}</bsdf>'




# Profiles (radius, height) of the example objects (unit height; resources/objects/, example_objects()).
GOBLET_PROFILE = ((0, 0), (0.35, 0), (0.35, 0.03), (0.07, 0.07), (0.05, 0.45), (0.1, 0.5), (0.3, 0.62),
                  (0.38, 0.8), (0.4, 1.0), (0.37, 1.0), (0.35, 0.8), (0.27, 0.66), (0.08, 0.56), (0, 0.55))
STATUETTE_PROFILE = ((0, 0), (0.3, 0), (0.3, 0.08), (0.2, 0.12), (0.12, 0.4), (0.2, 0.48), (0.1, 0.52),
                     (0.16, 0.62), (0.18, 0.7), (0.15, 0.8), (0.08, 0.86), (0, 0.88))


def example_objects() -> dict[str, Mesh]:
    """The shipped example objects (``resources/objects/<name>.ply``): a goblet (a glass with a wall of 2-3 cm
    per unit height) and a pawn-like statuette, closed lathe meshes of unit height standing on y = 0."""
    return {"goblet": lathe_mesh(np.array(GOBLET_PROFILE), 64),
            "statuette": lathe_mesh(np.array(STATUETTE_PROFILE), 48)}
