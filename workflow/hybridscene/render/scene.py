"""Mitsuba scene assembly: a textured triangle mesh with the project's Cook-Torrance BSDF, lights, sensors.

Texture coordinates: meshes (PLY, :class:`~hybridscene.core.mesh_io.Mesh`) store (s, t) with t up (OpenGL);
Mitsuba's ``bitmap`` texture reads row ``v * H`` from the top, i.e. v down. :func:`mesh_to_mitsuba` is the one
place that flips (``v = 1 - t``); :mod:`hybridscene.render.gbuffer` flips back, so every uv the project sees is
(s, t). An atlas texel (row i, column j) has its centre at ``s = (j + 0.5) / W``, ``t = 1 - (i + 0.5) / H``;
:func:`sample_atlas` is the NumPy twin of Mitsuba's bilinear, clamped lookup.

Atlases are dicts ``{"diffuse": (H, W, 3), "specular": (H, W, 3), "roughness": (H, W)}`` of linear float32,
loaded as ``raw`` bitmaps (no sRGB decoding), bilinear, clamped at the border.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.cameras import Camera, camera_to_mitsuba
from ..core.colour import luminance
from ..core.mesh_io import Mesh
from ..core.pixels import bilinear
from .variant import use_mitsuba

ATLAS_KEYS = ("diffuse", "specular", "roughness")


def bitmap_texture(image: np.ndarray) -> dict:
    """(H, W) or (H, W, C) linear float image -> Mitsuba ``bitmap`` texture dict (raw, bilinear, clamp)."""
    mi = use_mitsuba()
    img = np.ascontiguousarray(np.asarray(image, dtype=np.float32))
    if img.ndim == 2:
        img = img[..., None]
    return {"type": "bitmap", "bitmap": mi.Bitmap(img), "raw": True, "filter_type": "bilinear",
            "wrap_mode": "clamp"}


def atlas_bsdf(atlas: dict[str, np.ndarray], a_min: float) -> dict:
    """``cook_torrance`` BSDF dict whose diffuse / specular / roughness are the atlas bitmaps."""
    from .bsdf import PLUGIN_NAME, register_bsdf

    register_bsdf()
    missing = [k for k in ATLAS_KEYS if k not in atlas]
    if missing:
        raise ValueError(f"atlas lacks {missing}")
    return {"type": PLUGIN_NAME, "a_min": float(a_min),
            **{k: bitmap_texture(atlas[k]) for k in ATLAS_KEYS}}


def mesh_to_mitsuba(mesh: Mesh, name: str = "mesh", bsdf: dict | None = None):
    """:class:`Mesh` (vertices (V, 3), faces (F, 3), optional normals and uv (s, t up)) -> ``mi.Mesh``.

    ``bsdf``: a Mitsuba BSDF dict (default: Mitsuba's default diffuse). Vertex normals, when present, become
    the shading normals; uv is stored as Mitsuba's (u, v) = (s, 1 - t).
    """
    mi = use_mitsuba()
    if mesh.faces is None or len(mesh.faces) == 0:
        raise ValueError(f"mesh {name!r} has no faces")
    props = mi.Properties()
    if bsdf is not None:
        props["bsdf"] = mi.load_dict(bsdf)
    has_n, has_uv = mesh.normals is not None, mesh.uv is not None
    m = mi.Mesh(name, len(mesh.vertices), len(mesh.faces), props=props, has_vertex_normals=has_n,
                has_vertex_texcoords=has_uv)
    params = mi.traverse(m)
    # The buffer types differ per variant (e.g. drjit.scalar.ArrayXf in scalar_rgb): use the mesh's own.
    Float, UInt = type(params["vertex_positions"]), type(params["faces"])
    params["vertex_positions"] = Float(np.asarray(mesh.vertices, np.float32).ravel())
    params["faces"] = UInt(np.asarray(mesh.faces, np.uint32).ravel())
    if has_n:
        n = np.asarray(mesh.normals, np.float64)
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        params["vertex_normals"] = Float(n.astype(np.float32).ravel())
    if has_uv:
        uv = np.asarray(mesh.uv, np.float32).copy()
        uv[:, 1] = 1.0 - uv[:, 1]
        params["vertex_texcoords"] = Float(uv.ravel())
    params.update()
    return m


def mesh_scene(mesh: Mesh, name: str = "mesh", uv: bool = False):
    """Loaded Mitsuba scene of ``mesh`` alone (Mitsuba's default diffuse, no emitter, no vertex normals: G-buffer
    normals are face normals), for ray casting: visibility, ground-truth depth, atlas rasterization, uv
    lookups. ``uv``: keep the mesh's texture coordinates (for G-buffer uv). The shape's id is ``name``."""
    mi = use_mitsuba()
    bare = Mesh(mesh.vertices, mesh.faces, uv=mesh.uv if uv else None)
    return mi.load_dict({"type": "scene", name: mesh_to_mitsuba(bare, name)})


def area_light(center, size, radiance) -> dict:
    """Rectangle ``size`` = [sx, sz] m centred at ``center``, horizontal, emitting downwards (-Y) with
    linear RGB ``radiance``; it reflects nothing (black diffuse)."""
    mi = use_mitsuba()
    sx, sz = (float(s) for s in size)
    # Mitsuba's rectangle spans [-1, 1]^2 in z = 0 with normal +z; rotating +90 deg about x maps +z to -y.
    to_world = mi.ScalarTransform4f().translate([float(c) for c in center]).rotate([1, 0, 0], 90) \
        .scale([sx / 2, sz / 2, 1.0])
    return {"type": "rectangle", "to_world": to_world,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}},
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [float(r) for r in radiance]}}}


def point_light(position, intensity) -> dict:
    """Isotropic point light at ``position`` (m) with linear RGB radiant ``intensity`` (per steradian)."""
    return {"type": "point", "position": [float(c) for c in position],
            "intensity": {"type": "rgb", "value": [float(i) for i in intensity]}}


def environment_emitter(image: np.ndarray) -> dict:
    """Mitsuba ``envmap`` of an (H, 2H, 3) linear RGB latitude-longitude radiance image, +Y up (row 0 the
    zenith; the direction of each column: :func:`hybridscene.data.textures.environment_image`)."""
    mi = use_mitsuba()
    img = np.ascontiguousarray(np.asarray(image, dtype=np.float32))
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[1] != 2 * img.shape[0]:
        raise ValueError(f"environment image must be (H, 2H, 3), got {img.shape}")
    return {"type": "envmap", "bitmap": mi.Bitmap(img)}


def scene_dict(mesh: Mesh, atlas: dict[str, np.ndarray], a_min: float, light: dict | None = None,
               ambient=None, integrator: dict | None = None, sensor: dict | None = None,
               lights: list[dict] | None = None, environment: np.ndarray | None = None) -> dict:
    """Mitsuba scene dict: ``mesh`` (key "mesh", cook_torrance with the atlas), the optional area
    ``light`` ({"center", "size", "radiance"}, key "light"), further ``lights`` (keys "light_<i>":
    {"type": "area", "center", "size", "radiance"} or {"type": "point", "position", "intensity"}), an optional
    constant environment ``ambient`` (linear RGB) or ``environment`` image (:func:`environment_emitter`, key
    "environment"), an optional integrator and sensor dict."""
    d = {"type": "scene", "mesh": mesh_to_mitsuba(mesh, "mesh", atlas_bsdf(atlas, a_min))}
    if light is not None:
        d["light"] = area_light(light["center"], light["size"], light["radiance"])
    for i, item in enumerate(lights or []):
        if item["type"] == "area":
            d[f"light_{i}"] = area_light(item["center"], item["size"], item["radiance"])
        elif item["type"] == "point":
            d[f"light_{i}"] = point_light(item["position"], item["intensity"])
        else:
            raise ValueError(f"light {i}: unknown type {item['type']!r} (area, point)")
    if environment is not None and ambient is not None:
        raise ValueError("scene_dict: give an environment image or an ambient radiance, not both")
    if environment is not None:
        d["environment"] = environment_emitter(environment)
    if ambient is not None and np.any(np.asarray(ambient, float) > 0):
        d["ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": [float(a) for a in ambient]}}
    if integrator is not None:
        d["integrator"] = integrator
    if sensor is not None:
        d["sensor"] = sensor
    return d


def sensor_dict(camera: Camera, spp: int, rfilter: str = "box", sampler: str = "independent") -> dict:
    """``perspective`` sensor for ``camera`` with a float32 RGB ``hdrfilm`` (camera.width x camera.height).

    ``rfilter``: reconstruction filter, "box" (one pixel; uncorrelated noise, needed before denoising) or
    "gaussian" (Mitsuba's default, smoother but spreads each sample over neighbouring pixels).
    """
    mi = use_mitsuba()
    p = camera_to_mitsuba(camera)
    return {
        "type": "perspective",
        "to_world": mi.ScalarTransform4f(p["to_world"].tolist()),
        "fov": p["fov"], "fov_axis": "x",
        "principal_point_offset_x": p["principal_point_offset_x"],
        "principal_point_offset_y": p["principal_point_offset_y"],
        "near_clip": 1e-3, "far_clip": 1e4,
        "film": {"type": "hdrfilm", "width": int(camera.width), "height": int(camera.height),
                 "pixel_format": "rgb", "component_format": "float32", "rfilter": {"type": rfilter}},
        "sampler": {"type": sampler, "sample_count": int(spp)},
    }


def sample_atlas(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear, border-clamped lookup of an (H, W) or (H, W, C) texture at (N, 2) uv = (s, t up).

    Returns (N,) or (N, C) float32. Texel centres at ((j + 0.5) / W, 1 - (i + 0.5) / H), as in Mitsuba's
    bilinear bitmap lookup of a mesh built by :func:`mesh_to_mitsuba`.
    """
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    return bilinear(img, uv[:, 0] * w, (1.0 - uv[:, 1]) * h).astype(np.float32)


def mesh_shape_index(scene, name: str = "mesh") -> int:
    """Index in ``scene.shapes()`` of the shape whose id is ``name`` (the material mesh); ValueError if none."""
    ids = [s.id() for s in scene.shapes()]
    if name not in ids:
        raise ValueError(f"scene has no shape {name!r}; shapes: {ids}")
    return ids.index(name)


def auto_max_depth(scene, origins: np.ndarray, atlas: dict[str, np.ndarray], tol: float = 0.05,
                   n_rays: int = 8192, seed: int = 0, mesh_name: str = "mesh") -> tuple[int, str]:
    """Path depth (Mitsuba ``max_depth``) that the scene content needs, and the reason in words.

    ``n_rays`` seeded random directions from the (M, 3) ``origins`` (e.g. all camera centres, so that every
    view of a capture gets the same depth) estimate the visible mean albedo ``rho``
    (Rec. 709 luminance of diffuse + specular at the hit uv) and the fraction of rays that escape. Light
    reaching the camera after k reflections scales like ``rho_eff**(k-1)`` with ``rho_eff = rho * (1 -
    escape)``, so truncating at ``max_depth`` D (D - 1 reflections) loses the fraction ``rho_eff**(D-1)``:
    D = 1 + ceil(log(tol) / log(rho_eff)). One more vertex when there is a mirror-like surface (specular
    luminance > 0.5 and roughness < 0.3), so that reflections show indirectly lit surfaces. Clamped to [3, 16].
    """
    from .gbuffer import cast_rays

    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_rays, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.asarray(origins, np.float64).reshape(-1, 3)
    hits = cast_rays(scene, o[np.arange(n_rays) % len(o)], d)
    mesh_hit = hits["valid"] & (hits["shape"] == mesh_shape_index(scene, mesh_name))
    escape = 1.0 - float(hits["valid"].mean())
    if mesh_hit.any():
        uv = hits["uv"][mesh_hit]
        alb = sample_atlas(atlas["diffuse"], uv) + sample_atlas(atlas["specular"], uv)
        rho = float(np.clip(np.mean(luminance(np.clip(alb, 0, 1))), 1e-3, 0.99))
        spec_l = luminance(sample_atlas(atlas["specular"], uv))
        mirror = bool(np.any((spec_l > 0.5) & (sample_atlas(atlas["roughness"], uv) < 0.3)))
    else:
        rho, mirror = 1e-3, False
    rho_eff = max(rho * (1.0 - escape), 1e-3)
    depth = 1 + int(np.ceil(np.log(tol) / np.log(rho_eff)))
    base = int(np.clip(depth, 3, 16))
    depth = int(np.clip(base + int(mirror), 3, 16))
    why = (f"visible mean albedo {rho:.3f}, {100 * escape:.1f}% of rays escape "
           f"({'closed' if escape < 0.01 else 'open'} scene), effective albedo {rho_eff:.3f}: "
           f"depth {base} loses ~{100 * rho_eff ** (base - 1):.1f}% of the light (tolerance {100 * tol:.0f}%)"
           f"{'; +1 for a mirror-like surface' if mirror else ''}")
    return depth, why


def denoise(color: np.ndarray, albedo: np.ndarray | None = None, normal: np.ndarray | None = None,
            quality: str = "high") -> np.ndarray:
    """OIDN (``pyoidn``, RT filter, HDR, ``quality`` high, balanced or fast) on an (H, W, 3) linear image;
    ``albedo`` in [0, 1] and ``normal`` in [-1, 1] are optional noise-free guides of the same shape. Returns
    float32 (H, W, 3) >= 0. Measured at 320x192 on 2 busy cores: high 0.33 s, balanced 0.15 s, fast 0.09 s."""
    import pyoidn

    c = np.ascontiguousarray(np.maximum(color, 0).astype(np.float32))
    a = None if albedo is None else np.ascontiguousarray(np.clip(albedo, 0, 1).astype(np.float32))
    n = None if normal is None else np.ascontiguousarray(np.clip(normal, -1, 1).astype(np.float32))
    if n is not None and a is None:
        raise ValueError("denoise: OIDN needs an albedo image when a normal image is given")
    out = pyoidn.denoise(c, a, n, hdr=True, clean_aux=a is not None, quality=quality)
    return np.maximum(np.nan_to_num(np.asarray(out, np.float32), nan=0.0, posinf=0.0), 0.0)


def load_scene_file(xml_path: str | Path):
    """Load a Mitsuba XML scene with the project's BSDF registered -> the Mitsuba scene.

    Raises :class:`PipelineError` naming the file when it is missing or Mitsuba cannot parse it.
    """
    from ..core.errors import PipelineError
    from .bsdf import register_bsdf

    if not xml_path or not Path(xml_path).is_file():
        raise PipelineError("Mitsuba scene file not found", xml_path or "<none>")
    mi = use_mitsuba()
    register_bsdf()
    try:
        return mi.load_file(str(xml_path))
    except Exception as e:  # Mitsuba raises RuntimeError with a multi-line parser message
        raise PipelineError(f"Mitsuba cannot load the scene: {str(e).strip().splitlines()[-1]}", xml_path) from None
