"""Texture-space merge of per-view material maps into one material atlas (the method's Ch. 4.4.4).

Per texel of a mesh with texture coordinates, the views that see it (the visibility of texture baking:
:func:`hybridscene.geometry.texturing.gather_samples`, a G-buffer of the same mesh per view, depth and facing
tests, no depth edges) give the bilinear sample of their maps (:class:`hybridscene.core.image_io.MaterialView`:
diffuse, specular, roughness) where all 4 pixels of the footprint are ``valid``; the texel takes the per-channel
median of those samples, every view counting once (the method: "the texel takes the median"). Of more than
``max_samples`` views, those with the largest footprint (``cos / z^2``) are kept. Texels no view saw take the
values of the nearest seen texel (:func:`hybridscene.geometry.texturing.fill_unseen`) and coverage 0.

Atlas convention as in texture baking: texel (row i, column j) of an (H, W) atlas is centred at
``s = (j + 0.5) / W``, ``t = 1 - (i + 0.5) / H``. All maps are linear float32.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.image_io import MaterialAtlas, MaterialView
from ..core.mesh_io import Mesh
from ..core.params import BOUNDS, default_of, param
from .texturing import TextureParams, check_mesh, fill_unseen, gather_samples, rasterize_atlas

log = logging.getLogger(__name__)

GEOMETRIES = ("mvs", "provided")
CHANNELS = 7  # diffuse R G B, specular R G B, roughness (MaterialView.channels)


def _texture_param(name: str):
    """A field of :class:`TextureParams` with the same meaning here: its default, description and bounds."""
    f = {f.name: f for f in dataclasses.fields(TextureParams)}[name]
    return param(default_of(f), f.metadata["help"], **{k: f.metadata[k] for k in BOUNDS if k in f.metadata})


@dataclass
class MergeParams:
    """Parameters of the ``merge_materials`` stage (:func:`merge_material_views`)."""

    geometry: str = param("mvs", "mesh the atlas belongs to (chosen by the rule): mvs = the textured MVS mesh "
                          "(mesh/textured.ply, xatlas uv, the atlas size of mesh/texture.exr), provided = the true "
                          "mesh with uv of a synthetic scene (capture/gt/mesh.ply, the size of capture/gt/atlas.exr)",
                          choices=GEOMETRIES)
    resolution: int = param(1024, "atlas side in texels (square) when no reference atlas gives the size", minimum=16)
    max_samples: int = param(16, "per texel, at most this many views in the median: those of largest footprint "
                             "cos / z^2 (memory N_texels * this * 18 bytes)", minimum=1)
    depth_tolerance: float = _texture_param("depth_tolerance")
    edge_margin_px: int = _texture_param("edge_margin_px")
    min_cos: float = _texture_param("min_cos")
    normal_agreement: float = _texture_param("normal_agreement")
    border_px: float = _texture_param("border_px")
    chunk_texels: int = _texture_param("chunk_texels")

    def texture_params(self) -> TextureParams:
        """The visibility and sampling settings as the :class:`TextureParams` texture baking takes (sample
        weight cos / z^2: its defaults)."""
        shared = {f.name for f in dataclasses.fields(TextureParams)}
        return TextureParams(**{k: v for k, v in dataclasses.asdict(self).items() if k in shared})


@dataclass
class MergeResult:
    """``atlas``: the merged :class:`MaterialAtlas` (filled everywhere; ``coverage`` (H, W) int32 views that
    saw each texel, 0 where filled); ``covered`` (H, W) bool texel inside a chart; ``count`` (H, W) int32
    samples in the median (<= max_samples); ``contributions`` {view: texels it was sampled at}; ``seconds``."""

    atlas: MaterialAtlas
    covered: np.ndarray
    count: np.ndarray
    contributions: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0


def merge_material_views(mesh: Mesh, cameras: list[Camera], load_view: Callable[[str], MaterialView],
                         size: tuple[int, int], params: MergeParams, path=None) -> MergeResult:
    """Merge the material maps of ``cameras`` (``load_view(name)`` -> :class:`MaterialView` of the camera's
    size, linear) into a (height, width) = ``size[::-1]`` atlas of ``mesh`` (metres, uv (s, t) per vertex).

    A mesh without uv, or whose uv layout covers no texel centre, is a :class:`PipelineError` naming ``path``.
    """
    check_mesh(mesh, path)
    if mesh.uv is None:
        raise PipelineError("mesh has no texture coordinates (vertex s, t): the merge needs the mesh with the uv "
                            "layout the atlas belongs to", path)
    t0 = time.perf_counter()
    width, height = (int(v) for v in size)
    texels = rasterize_atlas(mesh, width, height, params.chunk_texels)
    covered = texels.covered
    if not covered.any():
        raise PipelineError(f"no texel centre of the {width}x{height} atlas lies in a triangle of the uv layout",
                            path)

    def load(name: str) -> tuple[np.ndarray, np.ndarray]:
        view = load_view(name)
        return view.channels(), view.valid

    samples = gather_samples(mesh, texels, cameras, load, params.texture_params(), CHANNELS)
    seen = samples.to_atlas(samples.views > 0, False)
    values = fill_unseen(samples.to_atlas(samples.buffer.median(params.chunk_texels)), seen)
    coverage = samples.to_atlas(samples.views, 0)
    atlas = MaterialAtlas(values[..., :3].copy(), values[..., 3:6].copy(), values[..., 6].copy(), coverage)
    seconds = time.perf_counter() - t0
    n_cov = int(covered.sum())
    log.info("merged %d views into a %dx%d atlas in %.1f s: %d texels in charts, %.1f%% of them seen (views per "
             "seen texel: mean %.1f, max %d; median of at most %d), %d texels filled from neighbours", len(cameras),
             width, height, seconds, n_cov, 100.0 * seen.sum() / n_cov,
             float(coverage[seen].mean()) if seen.any() else 0.0, int(coverage.max()), params.max_samples,
             int((~seen).sum()))
    unused = [n for n, c in samples.contributions.items() if c == 0]
    if unused:
        log.info("views that contributed no texel: %s", ", ".join(unused))
    return MergeResult(atlas, covered, samples.to_atlas(samples.buffer.count, 0), samples.contributions, seconds)
