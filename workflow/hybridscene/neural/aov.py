"""G-buffers from a Python AOV integrator and path-traced targets of a :class:`~.variable_scene.LoadedScene`.

The AOV integrator (a ``mi.SamplingIntegrator`` written in Python) intersects each camera ray once and returns
the channels of :data:`CHANNELS` by name, box-filtered over the pixel's samples like the path tracer's image:

* ``emission`` (3): radiance emitted towards the camera by the first surface (area lights) or by the
  environment where the ray escapes, linear RGB;
* ``emitter`` (1): the fraction of the pixel's samples whose first hit is an emitter or the environment;
* ``normal`` (3): world shading normal of the first hit (0 on a miss);
* ``position`` (3): world position normalized to the scene box, ``(p - box_min) / (box_max - box_min)``;
* ``view`` (3): world unit direction from the hit towards the camera (``-ray.d``);
* ``diffuse`` (3), ``specular`` (3), ``roughness`` (1): the project BSDF's textures at the hit (linear RGB,
  F0, roughness in [0, 1]); 0 on other shapes (emitters) and misses;
* ``valid`` (1): the fraction of samples that hit the material mesh.

Images are (H, W, C) float32 per channel; :func:`stack_channels` stacks a selection by name into (C, H, W).
Path-traced targets use Mitsuba's ``path`` integrator (``max_depth`` of the variable scene) with the box filter.
"""

from __future__ import annotations

import importlib

import numpy as np

from ..core.errors import PipelineError

CHANNELS = {"emission": 3, "emitter": 1, "normal": 3, "position": 3, "view": 3, "diffuse": 3, "specular": 3,
            "roughness": 1, "valid": 1}
_classes: dict[str, type] = {}


def _aov_class(variant: str):
    """The ``mi.SamplingIntegrator`` subclass of the AOV integrator for ``variant`` (built once)."""
    if variant in _classes:
        return _classes[variant]
    import drjit as dr
    import mitsuba as mi

    v = importlib.import_module(f"mitsuba.{variant}")

    class AovIntegrator(v.SamplingIntegrator):
        """G-buffer channels ``names`` (keys of :data:`CHANNELS`) of the first hit; the mesh ``shape`` carries the
        project's cook_torrance BSDF; ``box`` (2, 3) normalizes positions."""

        def __init__(self, shape, box, names):
            v.SamplingIntegrator.__init__(self, mi.Properties())
            self.shape, self.bsdf = shape, shape.bsdf()
            self.names = list(names)
            self.lo = v.ScalarPoint3f(*[float(x) for x in box[0]])
            self.scale = v.ScalarVector3f(*[1.0 / float(b - a) for a, b in zip(box[0], box[1])])

        def sample(self, scene, sampler, ray, medium=None, active=True):
            si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True, active=active)
            hit = si.is_valid()
            on = hit & (si.shape == mi.ShapePtr(self.shape))
            emitter = si.emitter(scene, active)
            is_em = active & (emitter != None) & ~on  # noqa: E711  (a Dr.Jit pointer array against null)
            e = dr.select(is_em, emitter.eval(si, is_em), 0.0)
            out = []
            for name in self.names:
                if name == "emission":
                    out += [e[0], e[1], e[2]]
                elif name == "emitter":
                    out.append(dr.select(is_em, 1.0, 0.0))
                elif name == "normal":
                    n = dr.select(hit, si.sh_frame.n, 0.0)
                    out += [n.x, n.y, n.z]
                elif name == "position":
                    p = dr.select(hit, (si.p - self.lo) * self.scale, 0.0)
                    out += [p.x, p.y, p.z]
                elif name == "view":
                    out += [-ray.d.x, -ray.d.y, -ray.d.z]
                elif name in ("diffuse", "specular"):
                    tex = self.bsdf.m_diffuse if name == "diffuse" else self.bsdf.m_specular
                    c = dr.select(on, tex.eval(si, on), 0.0)
                    out += [c[0], c[1], c[2]]
                elif name == "roughness":
                    r = self.bsdf.m_roughness.eval(si, on)
                    out.append(dr.select(on, (r[0] + r[1] + r[2]) * (1.0 / 3.0), 0.0))
                elif name == "valid":
                    out.append(dr.select(on, 1.0, 0.0))
            return v.Spectrum(0.0), active, out

        def aov_names(self):
            names = []
            for name in self.names:
                k = CHANNELS[name]
                names += [name] if k == 1 else [f"{name}.{c}" for c in "XYZ"[:k]]
            return names

        def to_string(self):
            return f"AovIntegrator[{', '.join(self.names)}]"

    _classes[variant] = AovIntegrator
    return AovIntegrator


def check_channels(names) -> list[str]:
    """The channel names, checked against :data:`CHANNELS` (a clear error naming the unknown ones)."""
    names = list(names)
    unknown = [n for n in names if n not in CHANNELS]
    if unknown:
        raise PipelineError(f"unknown G-buffer channel(s) {unknown}; known: {', '.join(CHANNELS)}")
    if len(set(names)) != len(names):
        raise PipelineError(f"G-buffer channels listed twice: {names}")
    return names


def stack_channels(gbuffer: dict, names) -> np.ndarray:
    """(C, H, W) float32 of the named channels of a G-buffer dict (each (H, W, k))."""
    missing = [n for n in names if n not in gbuffer]
    if missing:
        raise PipelineError(f"G-buffer lacks channel(s) {missing}; it has {sorted(gbuffer)}")
    return np.concatenate([np.moveaxis(gbuffer[n], -1, 0) for n in names], axis=0).astype(np.float32)


class Renderer:
    """G-buffers and path-traced images of a loaded variable scene, at the frame or at a patch window.

    ``channels``: the G-buffer channels rendered (always with ``emission`` and ``emitter`` for the pass-through);
    ``gbuffer_spp``: samples per pixel of the AOV pass; ``max_depth``: of the path tracer.
    """

    def __init__(self, loaded, channels, gbuffer_spp: int, max_depth: int | None = None):
        mi = loaded.mi
        names = check_channels(channels)
        for extra in ("emission", "emitter"):
            if extra not in names:
                names.append(extra)
        self.loaded, self.names, self.gbuffer_spp = loaded, names, int(gbuffer_spp)
        shape = loaded.mitsuba.shapes()[loaded.mesh_index]
        self.aov = _aov_class(mi.variant())(shape, loaded.box, names)
        depth = int(max_depth or loaded.scene.render["max_depth"])
        self.path = mi.load_dict({"type": "path", "max_depth": depth, "rr_depth": depth})

    def _sensor(self, patch):
        ls = self.loaded
        if patch is None:
            return ls.sensor_index["frame"]
        ls.aim_patch(*patch)
        return ls.sensor_index["patch"]

    def gbuffer(self, u, patch: tuple[int, int] | None = None, seed: int = 0) -> dict:
        """{channel: (H, W, k) float32} at scene vector ``u`` (frame, or the patch window with top-left
        ``patch`` = (x0, y0))."""
        mi = self.loaded.mi
        self.loaded.apply(u)
        sensor = self._sensor(patch)
        img = np.array(mi.render(self.loaded.mitsuba, sensor=sensor, integrator=self.aov, spp=self.gbuffer_spp,
                                 seed=int(seed)), dtype=np.float32)[..., 3:]
        out, k = {}, 0
        for name in self.names:
            c = CHANNELS[name]
            out[name] = img[..., k:k + c]
            k += c
        return out

    def path_traced(self, u, spp: int, seed: int = 0, patch: tuple[int, int] | None = None) -> np.ndarray:
        """(H, W, 3) float32 linear RGB radiance path-traced at ``spp`` (non-finite values kept: the caller
        decides; :func:`hybridscene.neural.training` drops such patches and counts them)."""
        mi = self.loaded.mi
        self.loaded.apply(u)
        sensor = self._sensor(patch)
        return np.array(mi.render(self.loaded.mitsuba, sensor=sensor, integrator=self.path, spp=int(spp),
                                  seed=int(seed)), dtype=np.float32)[..., :3]
