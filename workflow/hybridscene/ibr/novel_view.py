"""Novel views by TM, ULR, PVM-H, PVM and the hybrid (method Ch. 3.6-3.7), one process per camera set.

:class:`IbrRenderer` holds what is built once per scene (the global mesh's Mitsuba scene, the input views' global
depth for ULR visibility, the stacked input images, the per-view meshes as one vertex / face array in tile order,
the coarse occupancy of the tiles) and renders frames with :meth:`IbrRenderer.render`. Every renderer shares one
G-buffer of the global mesh per frame (:func:`hybridscene.render.gbuffer.render_gbuffer`). The images and per-view
meshes of only some views can be loaded (:meth:`IbrRenderer.load`), and a frame uses only the views loaded: those
:meth:`IbrRenderer.views_used` names (ULR's candidates and the views of the PVM tiles kept, found without images or
meshes) give the frame of every view; of more than ``max_input_views``, it names that many.

* TM: the texture of the global mesh at the G-buffer uv.
* ULR: each pixel's global-mesh point reprojected into the ``ulr_candidates`` input views chosen for the frame,
  visible where its depth agrees with the input view's global depth, blended by :func:`blend.ulr_weights`.
* PVM: coarse voxels the view sees (in the frustum, not behind the global mesh), their tiles ranked per fine voxel
  by the ULR penalty of the tile's view at the voxel centre, the ``layers`` best rasterized as depth layers
  (layer = rank), colours from each layer's view; clustered depth filtering (:mod:`blend`). PVM-H: the same layers
  blended by :func:`blend.heuristic_blend`.
* Hybrid: per pixel outside the grid (or no global surface) -> ULR; geometrically uncertain (the dominant cluster
  of a PVM depth vote at 1/``mask_downscale`` resolution, rasterized from the tiles' vote level of coarser per-view
  meshes (:mod:`pvm`) where there is one, share >= ``tau_depth``, differs from the global depth by
  more than ``geometry_threshold``) -> PVM; else view-dependent texture > ``tau_var`` -> ULR; else TM. The PVM and
  ULR regions grow by 2 ``sigma_blur`` (so that blurring does not mix TM into them). Photo-consistency test (not in
  the method): a PVM pixel goes to ULR where the global mesh's reprojections agree about as well as the PVM layers
  (:func:`blend.colour_spread` of ULR's views below ``pvm_consistency`` x that of the PVM clusters, at the vote's
  resolution): on the toy scene the method's rule sent a tenth of the frame to PVM, worse there than ULR by 1.7 dB.
  The one-hot selection is blurred (``sigma_blur`` px) into weights and each algorithm runs only where its weight
  is above ``min_weight``.

Pixels no algorithm could colour (no visible input view, no layer) are holes: filled from the nearest coloured
pixel, marked in the ``hole`` map and counted. Images are linear RGB float32 (H, W, 3).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from itertools import pairwise

import numpy as np

from ..core.cameras import Camera
from ..core.mesh_io import Mesh
from ..core.params import param
from ..core.torch_ops import take_rows
from . import blend
from .pvm import TileIndex
from .raster import ImageStack, rasterize

METHODS = ("tm", "ulr", "pvm_h", "pvm", "hybrid")
TIMING_KEYS = ("gbuffer", "voxel_lookup", "tile_sort", "view_layers", "cluster_blend", "spatial_filter",
               "ulr_blend", "texture", "masking", "other")


@dataclass
class IbrParams:
    """Novel-view renderers (config section ``render_novel_view``); the method's values as defaults."""

    cameras: str = param("", "cameras.json of the novel views (metric frame; read by the rules), '{scene}' replaced "
                         "by the scene's name; empty: the synthetic scene's held-out views (capture/gt/cameras.json; "
                         "a photo scene has none and needs this setting)")

    ulr_candidates: int = param(12, "ULR: input views considered per frame (the lowest mean penalty)", minimum=1)
    ulr_blend: int = param(4, "ULR: best views blended per pixel", minimum=1)
    resolution_weight: float = param(0.1, "ULR penalty weight of the resolution term max(1e-4, (d_i - d_n) / d_i)",
                                     minimum=0)
    visibility_tolerance: float = param(0.01, "ULR: a point is visible in an input view when its depth there agrees "
                                              "with the view's global-mesh depth within this fraction", minimum=0)
    layers: int = param(12, "PVM: tiles kept per fine voxel (depth layers)", minimum=1)
    sigma: float = param(3.0, "PVM spatial filter: Gaussian sigma (pixels)", exclusive_minimum=0)
    alpha: float = param(7.0, "PVM spatial filter: support exp(-alpha gap) (per metre) from a neighbour cluster "
                                 "in front of the cluster", minimum=0)
    gamma: float = param(7.0, "PVM spatial filter: exponent of the cluster support W_ik", exclusive_minimum=0)
    filter_stride: int = param(2, "PVM spatial filter: neighbours on a lattice of this many pixels within 2 sigma",
                               minimum=1)
    kmeans_iterations: int = param(8, "PVM: iterations of the per-pixel 2-means on depth", minimum=1)
    merge_distance: float = param(0.01, "PVM: two clusters whose depths are closer than this (metres) are one",
                                  minimum=0)
    heuristic_tolerance: float = param(0.02, "PVM-H: layers within this fraction of the front-most depth blend",
                                       minimum=0)
    tau_depth: float = param(0.83, "hybrid: share of the dominant cluster for a PVM depth vote", minimum=0, maximum=1)
    geometry_threshold: float = param(0.03, "hybrid: |PVM depth - global depth| (metres) above which a pixel is "
                                            "geometrically uncertain (PVM)", minimum=0)
    tau_var: float = param(0.04, "hybrid: view-dependent texture value (the relative spread of the harmonized "
                                  "colours across the views, stage vd_texture) above which a pixel uses ULR (the "
                                  "method's 0.82 is on another texture; measured on the toy's held-out views: "
                                  "0.03-0.08 within 0.1 dB, see README)", minimum=0, maximum=1)
    vd_sigma: float = param(4.0, "hybrid: Gaussian (pixels) over which the view-dependent texture is averaged "
                                 "(over the pixels on the mesh) before the tau_var test: the spread is noisy per texel",
                            minimum=0)
    pvm_consistency: float = param(5.0, "hybrid: a geometrically uncertain pixel keeps PVM unless the global mesh's "
                                        "reprojections are about as photo-consistent: ULR's colour spread below this "
                                        "x PVM's (0: PVM always, the method's rule; PVM's spread, over the layers of "
                                        "one depth cluster, is the lower by construction; measured on the toy's "
                                        "held-out views, see README)", minimum=0)
    consistency_sigma: float = param(2.0, "hybrid: Gaussian (pixels) over which the colour spreads of the "
                                          "photo-consistency test are averaged", minimum=0)
    spread_floor: float = param(0.02, "colour spread: the RMS distance of the blended colours to their mean is "
                                      "divided by max(the mean's luminance, this) (linear)", exclusive_minimum=0)
    sigma_blur: float = param(4.0, "hybrid: Gaussian blur (pixels) of the selection before compositing", minimum=0)
    min_weight: float = param(0.01, "hybrid: an algorithm runs where its blurred weight is above this (below it, "
                              "the others' weights are renormalized)",
                              exclusive_minimum=0, maximum=1)
    mask_downscale: int = param(2, "hybrid: the PVM depth vote of the selection runs at 1/this resolution",
                                minimum=1)
    near: float = param(0.01, "near plane of the layer rasterizer (metres)", exclusive_minimum=0)
    occlusion_block: int = param(16, "voxel lookup: a coarse voxel is visible unless behind the global mesh's "
                                     "farthest depth in blocks of this many pixels (dilated by one block)", minimum=1)
    max_input_views: int = param(64, "a job reads at most this many input views (images, per-view meshes): where "
                                     "its frames would use more, ULR's candidates and the views with the most PVM "
                                     "faces kept, and the frames use only those (memory bounded whatever the number "
                                     "of views; at or below it the frames are those of every view)", minimum=1)


@dataclass
class IbrInputs:
    """What :class:`IbrRenderer` is built from: the input ``cameras`` (metric frame) and their linear ``images``
    (H, W, 3), ``meshes`` {view: per-view mesh}, ``tiles``, ``global_mesh`` (with uv), its linear ``texture``
    (H_t, W_t, 3), view-dependent texture ``vd`` (H_t, W_t) in [0, 1] or None (all diffuse) and ``vote_meshes``
    {view: the coarser per-view mesh of the tiles' vote level} (None: the hybrid's depth vote rasterizes
    ``meshes``)."""

    cameras: list[Camera]
    images: dict[str, np.ndarray]
    meshes: dict[str, Mesh]
    tiles: TileIndex
    global_mesh: Mesh
    texture: np.ndarray
    vd: np.ndarray | None = None
    vote_meshes: dict[str, Mesh] | None = None


class IbrRenderer:
    """Per-scene state of the novel-view renderers (see the module doc)."""

    def __init__(self, inputs: IbrInputs, params: IbrParams, device=None):
        """Per-scene state from ``inputs``; the images and meshes it has (every tiled view, or none: then
        :meth:`load` those of the views to render with, e.g. :meth:`views_used`) are loaded."""
        import torch

        from ..render.gbuffer import render_depth
        from ..render.scene import mesh_scene

        self.p, self.dev = params, device or torch.device("cpu")
        t0 = time.perf_counter()
        self.tiles = inputs.tiles
        by_name = {c.name: c for c in inputs.cameras}
        self.names = list(self.tiles.views)
        missing = [n for n in self.names if n not in by_name]
        if missing:
            raise ValueError(f"IbrRenderer: tiled views without a camera: {missing}")
        self.cams = [by_name[n] for n in self.names]
        self.texture = np.ascontiguousarray(inputs.texture[..., :3], np.float32)
        self.vd = None if inputs.vd is None else np.ascontiguousarray(inputs.vd, np.float32)
        self.scene = mesh_scene(inputs.global_mesh, uv=True)
        self.view_depth = ImageStack.of([render_depth(self.scene, c)[..., None] for c in self.cams], self.dev)
        T = partial(_as_tensor, device=self.dev)
        self.centres = T([c.center for c in self.cams])
        self.proj = T([c.K @ np.hstack([c.R, c.t[:, None]]) for c in self.cams])  # (V, 3, 4): (u z, v z, z)
        g = self.tiles.grid
        self.grid = g
        self.full = _Level(self.tiles, self.dev)
        self.vote = None if self.tiles.vote is None else _Level(self.tiles.vote, self.dev)
        self.coarse_radius = float(0.5 * np.linalg.norm(g.extent / g.coarse))
        self.fine_radius = float(0.5 * np.linalg.norm(g.extent / g.fine))
        self.load(inputs.images, inputs.meshes, inputs.vote_meshes)
        self.setup_seconds = time.perf_counter() - t0

    def load(self, images: dict[str, np.ndarray], meshes: dict[str, Mesh],
             vote_meshes: dict[str, Mesh] | None = None) -> None:
        """Use the linear RGB ``images`` (H, W, 3), per-view ``meshes`` and the vote's coarser ``vote_meshes`` (or
        None: the vote rasterizes ``meshes``; ignored without a vote level in the tiles) of these views (the same
        keys, tiled views; replaces what was loaded). Frames use only the views loaded (``loaded``)."""
        import torch

        names = set(images)
        if names != set(meshes) or not names <= set(self.names) or (vote_meshes is not None
                                                                     and set(vote_meshes) != names):
            raise ValueError(f"IbrRenderer.load: images of {sorted(images)}, meshes of {sorted(meshes)} and vote "
                             f"meshes of {None if vote_meshes is None else sorted(vote_meshes)}: the same tiled "
                             f"views expected (tiled: {self.names})")
        self.loaded = _as_tensor([n in names for n in self.names], torch.bool, device=self.dev)
        # Views not loaded hold a 1 x 1 placeholder image and no faces; a frame never uses them (_Frame.among).
        none = np.zeros((1, 1, 3), np.float32)
        self.images = ImageStack.of([np.asarray(images[n], np.float32) if n in names else none for n in self.names],
                                    self.dev)
        self.full.load(meshes, self.names, self.cams, self.tiles)
        self.vote_level = self.full
        if self.vote is not None and vote_meshes is not None:
            self.vote.load(vote_meshes, self.names, self.cams, self.tiles.vote)
            self.vote_level = self.vote

    def views_used(self, camera: Camera) -> list[str]:
        """The input views a frame of ``camera`` uses with every view available (any method): ULR's candidates and
        the views of the PVM tiles kept in the coarse voxels it sees, from the cameras, the global mesh and the tiles
        alone; of more than ``max_input_views``, the candidates and the views with the most faces in the kept
        tiles."""
        import torch

        from ..render.gbuffer import render_gbuffer

        frame = _Frame(self, camera, render_gbuffer(self.scene, camera),
                       torch.ones(len(self.names), dtype=torch.bool, device=self.dev))
        cand = frame.candidates()
        kept, _ = frame.kept_tiles(None, {}, self.full)
        faces = torch.zeros(len(self.names), dtype=torch.int64, device=self.dev)
        faces.index_add_(0, self.full.view[kept], self.full.count[kept])
        faces[cand] = torch.iinfo(torch.int64).max  # the candidates first
        order = torch.argsort(-faces, stable=True)
        used = order[:min(self.p.max_input_views, int((faces > 0).sum()))]
        return [self.names[i] for i in sorted(used.tolist())]

    # ----------------------------------------------------------------------------------------------------------
    def render(self, camera: Camera, methods=METHODS) -> dict:
        """Render ``camera`` with ``methods`` (subset of :data:`METHODS`). Returns {method: {"image" (H, W, 3),
        "hole" (H, W) bool, "seconds" {step: s}}}, plus for the hybrid "mask" (H, W, 3) selection weights
        (PVM, TM, ULR) and "share" {algorithm: fraction of the frame}, and "gbuffer" (the global mesh's). The
        seconds of a method: its steps (:data:`TIMING_KEYS`; the shared G-buffer counted in each), "total" the wall
        time of the G-buffer and the method, "other" what no step timed."""
        import torch

        from ..render.gbuffer import render_gbuffer

        methods = [m for m in METHODS if m in methods]
        w, h = camera.width, camera.height
        t0 = time.perf_counter()
        g = render_gbuffer(self.scene, camera)
        t_g = time.perf_counter() - t0
        if not bool(self.loaded.any()):
            raise ValueError("IbrRenderer.render: no input view loaded (load those views_used names)")
        frame = _Frame(self, camera, g, self.loaded)
        out = {"gbuffer": g}
        for m in methods:
            sec = {"gbuffer": t_g}
            t_m = time.perf_counter()
            if m == "tm":
                img, ok = frame.tm(torch.nonzero(frame.valid.view(-1)).squeeze(1), sec)
                out[m] = _finish(img, ok, w, h, sec)
            elif m == "ulr":
                img, ok = frame.ulr(torch.nonzero(frame.valid.view(-1)).squeeze(1), sec)
                out[m] = _finish(img, ok, w, h, sec)
            elif m in ("pvm", "pvm_h"):
                layers = frame.layers(1, None, sec)
                img, ok = frame.pvm_colour(layers, heuristic=(m == "pvm_h"), sec=sec)
                out[m] = _finish(img, ok, w, h, sec)
            else:
                out[m] = frame.hybrid(sec)
            total = t_g + time.perf_counter() - t_m
            steps = out[m]["seconds"]
            steps["other"] = max(0.0, total - sum(v for k, v in steps.items() if k != "total"))
            steps["total"] = total
        return out


class _Level:
    """One level of the per-view meshes on the renderer's device: per tile of a :class:`TileIndex` its ``count``,
    ``view``, fine ``voxel``, the voxel's ``centre`` (T, 3) and ``coarse`` voxel, the occupied coarse voxels
    (``coarse_ids``, ``coarse_centre``); after :meth:`load`, the loaded meshes as one vertex array ``verts``
    (N, 3) world, ``vpix`` (N, 2) own-view pixel coordinates, ``vview`` (N,), ``faces`` (F, 3) in tile order and
    each tile's ``start`` in them."""

    def __init__(self, tiles: TileIndex, device):
        import torch

        g = tiles.grid
        self.dev = device
        T = partial(_as_tensor, device=device)
        self.count, self.view = T(tiles.count, torch.int64), T(tiles.view, torch.int64)
        self.voxel = T(tiles.voxel, torch.int64)
        self.centre = T(g.centres(tiles.voxel, g.fine))
        self.coarse = T(g.fine_to_coarse(tiles.voxel), torch.int64)
        occupied = np.unique(g.fine_to_coarse(tiles.voxel))
        self.coarse_ids, self.coarse_centre = T(occupied, torch.int64), T(g.centres(occupied, g.coarse))

    def load(self, meshes: dict[str, Mesh], names: list[str], cams: list[Camera], tiles: TileIndex) -> None:
        """The ``meshes`` of some of the views ``names`` (seen by ``cams``), faces ordered by ``tiles``; the other
        views get none."""
        import torch

        empty = Mesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32))
        verts, pix, vview, faces, face_offset, v_off, f_off = [], [], [], [], [], 0, 0
        for i, (n, c) in enumerate(zip(names, cams)):
            m = meshes.get(n, empty)
            nf = 0 if m.faces is None else len(m.faces)
            verts.append(m.vertices)
            uv = m.uv if m.uv is not None else np.zeros((len(m.vertices), 2), np.float32)
            pix.append(np.stack([uv[:, 0] * c.width, (1 - uv[:, 1]) * c.height], 1))
            vview.append(np.full(len(m.vertices), i, np.int64))
            faces.append(m.faces[tiles.order[n]].astype(np.int64) + v_off if nf else np.zeros((0, 3), np.int64))
            face_offset.append(f_off)
            v_off += len(m.vertices)
            f_off += nf
        T = partial(_as_tensor, device=self.dev)
        self.verts = T(np.concatenate(verts)).view(-1, 3)
        self.vpix = T(np.concatenate(pix)).view(-1, 2)
        self.vview = T(np.concatenate(vview), torch.int64)
        self.faces = T(np.concatenate(faces), torch.int64).view(-1, 3)
        self.start = T(np.asarray(face_offset, np.int64)[tiles.view] + tiles.start, torch.int64)

class _Frame:
    """One frame's shared state: camera tensors, the G-buffer and ``among`` (V,) bool, the input views it may use."""

    def __init__(self, r: IbrRenderer, camera: Camera, g: dict, among):
        import torch

        self.r, self.cam, p, self.among = r, camera, r.p, among
        self.p = p
        self.w, self.h = camera.width, camera.height
        T = partial(_as_tensor, device=r.dev)
        self.valid = torch.as_tensor(g["valid"], device=r.dev)
        self.depth = T(g["depth"])
        self.position = T(g["position"]).view(-1, 3)
        self.uv = g["uv"].reshape(-1, 2)
        self.centre = T(camera.center)
        self.Rn, self.tn, self.Kn = T(camera.R), T(camera.t), T(camera.K)
        self.proj = T(camera.K @ np.hstack([camera.R, camera.t[:, None]]))  # (3, 4): (u z, v z, z)
        self._candidates = None

    # ---- TM and ULR ------------------------------------------------------------------------------------------
    def tm(self, pix, sec):
        import torch

        from ..render.scene import sample_atlas

        t0 = time.perf_counter()
        idx = pix.cpu().numpy()
        img = torch.zeros((len(idx), 3), device=self.r.dev)
        img[:] = torch.as_tensor(sample_atlas(self.r.texture, self.uv[idx]), device=self.r.dev)
        _add(sec, "texture", t0)
        return (pix, img), torch.ones(len(idx), dtype=torch.bool, device=self.r.dev)

    def candidates(self):
        """Indices of the ``ulr_candidates`` input views (of those it may use) of the lowest mean penalty over a
        sample of the frame's surface points (views that do not see a point count pi there)."""
        import torch

        if self._candidates is None:
            allv = torch.nonzero(self.among).squeeze(1)
            pts_idx = torch.nonzero(self.valid.view(-1)).squeeze(1)
            if len(pts_idx) == 0 or len(allv) <= self.p.ulr_candidates:
                self._candidates = allv
            else:
                step = max(1, len(pts_idx) // 2000)
                pts = self.position[pts_idx[::step]]
                vis, _, _ = self._visible(pts, allv)
                pen = blend.ulr_penalty(pts, self.centre, self.r.centres[allv], self.p.resolution_weight)
                pen = torch.where(vis, pen, torch.full_like(pen, math_pi()))
                self._candidates = allv[torch.argsort(pen.mean(0))[:self.p.ulr_candidates]]
        return self._candidates

    def _visible(self, pts, views):
        """(P, K) visibility of ``pts`` (P, 3) in input ``views`` (K,) and their pixel coordinates (P, K) x, y."""
        import torch

        M = self.r.proj[views].reshape(-1, 4)  # (3 K, 4): one matrix product for every view
        uvw = (pts @ M[:, :3].T + M[:, 3]).view(len(pts), len(views), 3)
        z = uvw[..., 2]
        zs = torch.where(z.abs() > 1e-9, z, torch.full_like(z, 1e-9))
        x, y = uvw[..., 0] / zs, uvw[..., 1] / zs
        vd = self.r.view_depth
        wv, hv = vd.width[views], vd.height[views]
        inside = (z > 1e-6) & (x >= 0) & (y >= 0) & (x < wv) & (y < hv)
        # The nearest pixel's global depth (x, y >= 0 inside: truncation is the floor); pixel 0 outside.
        at = torch.where(inside, vd.offset[views] + y.long() * wv + x.long(), 0)
        dz = torch.index_select(vd.flat, 0, at.view(-1)).view(z.shape)
        vis = inside & (dz > 0) & ((z - dz).abs() <= self.p.visibility_tolerance * z)
        return vis, x, y

    def ulr(self, pix, sec, spread=None):
        """ULR colours of the frame pixels ``pix`` (P,): ((pix, (P, 3)), ok (P,): some input view sees the point);
        ``spread`` a dict: its "ulr" entry set to the colours' :func:`blend.colour_spread` (P,)."""
        t0 = time.perf_counter()
        views = self.candidates()
        pts = self.position[pix]
        vis, x, y = self._visible(pts, views)
        pen = blend.ulr_penalty(pts, self.centre, self.r.centres[views], self.p.resolution_weight)
        wgt = blend.ulr_weights(pen, vis, self.p.ulr_blend)
        # The ulr_blend views of each pixel that have a weight (ulr_weights gives no more).
        w, k = wgt.topk(min(self.p.ulr_blend, len(views)), dim=1)
        col = self.r.images.bilinear(views[k].reshape(-1), x.gather(1, k).reshape(-1),
                                     y.gather(1, k).reshape(-1)).view(len(pix), k.shape[1], 3)
        img, s = blend.colour_spread(col, w, self.p.spread_floor)
        if spread is not None:
            spread["ulr"] = s
        _add(sec, "ulr_blend", t0)
        return (pix, img), vis.any(1)

    # ---- PVM -------------------------------------------------------------------------------------------------
    def kept_tiles(self, region_distance, sec, level):
        """The tiles of ``level`` (a :class:`_Level`) in the coarse voxels the frame sees, ``layers`` per fine voxel:
        (tile indices (T,), their rank (T,) = layer); ``region_distance`` (H, W) (:func:`_distance_to`) or None:
        only tiles that may cover that region (every tile of a fine voxel has the voxel's centre, so a voxel keeps
        all or none of them and the ranks do not change)."""
        import torch

        r, p, lv = self.r, self.p, level
        f = float(self.Kn[0, 0])
        t0 = time.perf_counter()
        # Voxel lookup: occupied coarse voxels in the frustum and not behind the global mesh.
        cc = lv.coarse_centre
        cam = cc @ self.Rn.T + self.tn
        z = cam[:, 2]
        zs = torch.clamp(z, min=1e-6)
        x, y = self.Kn[0, 0] * cam[:, 0] / zs + self.Kn[0, 2], self.Kn[1, 1] * cam[:, 1] / zs + self.Kn[1, 2]
        rad = r.coarse_radius
        rpx = f * rad / zs
        inside = (z + rad > p.near) & (x + rpx >= 0) & (y + rpx >= 0) & (x - rpx < self.w) & (y - rpx < self.h)
        far = self._far_blocks()
        b = p.occlusion_block
        bx = torch.clamp((x / b).long(), 0, far.shape[1] - 1)
        by = torch.clamp((y / b).long(), 0, far.shape[0] - 1)
        seen = inside & ((z - rad <= far[by, bx]) | (z - rad <= p.near))
        lut = torch.zeros(r.grid.coarse ** 3, dtype=torch.bool, device=r.dev)
        lut[lv.coarse_ids[seen]] = True
        tiles = torch.nonzero(lut[lv.coarse]).squeeze(1)
        tiles = tiles[self.among[lv.view[tiles]]]
        _add(sec, "voxel_lookup", t0)
        t0 = time.perf_counter()
        if region_distance is not None and len(tiles):
            tc = lv.centre[tiles] @ self.Rn.T + self.tn
            tz = torch.clamp(tc[:, 2], min=1e-6)
            tx = (self.Kn[0, 0] * tc[:, 0] / tz + self.Kn[0, 2]).clamp(0, self.w - 1).long()
            ty = (self.Kn[1, 1] * tc[:, 1] / tz + self.Kn[1, 2]).clamp(0, self.h - 1).long()
            near_region = region_distance[ty, tx] <= f * r.fine_radius / tz + 2.0
            tiles = tiles[near_region | (tc[:, 2] - r.fine_radius <= p.near)]
        # Tile sort: per fine voxel, the `layers` tiles of lowest ULR penalty of their view at the voxel centre.
        pen = blend.ulr_penalty(lv.centre[tiles], self.centre, r.centres[lv.view[tiles]][:, None, :],
                                p.resolution_weight)[:, 0] if len(tiles) else torch.zeros(0, device=r.dev)
        vox = lv.voxel[tiles]
        # One stable sort by (voxel, penalty): float64 keys (penalties closer than ~1e-9 tie: kept in tile order)
        key = vox.double() * (float(pen.max()) + 1.0 if len(pen) else 1.0) + pen.double()
        order = torch.argsort(key, stable=True)
        vs = vox[order]
        first = torch.ones_like(vs, dtype=torch.bool)
        first[1:] = vs[1:] != vs[:-1]
        pos = torch.arange(len(vs), device=r.dev)
        group_start = torch.cummax(torch.where(first, pos, torch.zeros_like(pos)), 0).values
        rank = pos - group_start
        keep = rank < p.layers
        _add(sec, "tile_sort", t0)
        return tiles[order[keep]], rank[keep]

    def layers(self, scale: int, region, sec, level=None):
        """PVM depth layers at 1/``scale`` resolution of the tiles of ``level`` (None: the full-detail meshes)
        :meth:`kept_tiles` keeps for ``region`` (H, W) bool numpy or None (at scale 1; then only the faces that
        may cover it are rasterized). Returns a dict of the covered pixels:
        "pix" (P,) flat indices of the 1/``scale`` frame, "width", "height", "scale", "depth" (P, L) metres,
        "valid" (P, L) and what :meth:`layer_colours` needs."""
        import torch

        r, p = self.r, self.p
        lv = level or r.full
        dist = None if region is None else _distance_to(region, r.dev)
        kept, kept_rank = self.kept_tiles(dist, sec, lv)
        t0 = time.perf_counter()
        cnt = lv.count[kept]
        face_idx = torch.repeat_interleave(lv.start[kept] - torch.cumsum(cnt, 0) + cnt, cnt) + \
            torch.arange(int(cnt.sum()), device=r.dev)
        face_layer = torch.repeat_interleave(kept_rank, cnt)
        tri = take_rows(lv.faces, face_idx)
        corners = take_rows(lv.verts, tri.view(-1))  # (3 F, 3)
        uvw = (corners @ self.proj[:, :3].T + self.proj[:, 3]).view(-1, 3, 3)  # (F, 3 corners, (u z, v z, z))
        zc = uvw[..., 2]
        zsafe = torch.where(zc.abs() > 1e-9, zc, torch.full_like(zc, 1e-9))
        xy = uvw[..., :2] / (zsafe[..., None] * scale)
        ws, hs = -(-self.w // scale), -(-self.h // scale)
        if dist is not None and len(tri):  # only faces with a region pixel within their size of their centre
            centre = xy.mean(1)
            size = (xy - centre[:, None]).norm(dim=2).amax(1)
            cx = centre[:, 0].nan_to_num(0.0).clamp(0, self.w - 1).long()
            cy = centre[:, 1].nan_to_num(0.0).clamp(0, self.h - 1).long()
            near = torch.nonzero(~(dist[cy, cx] > size + 1.5)).squeeze(1)  # NaN sizes kept (dropped by rasterize)
            xy, zc, face_layer, tri = xy[near], zc[near], face_layer[near], tri[near]
        ras = rasterize(xy, zc, face_layer, p.layers, ws, hs, p.near)
        # Covered pixels (any layer): per layer depth and face.
        fl = ras.face.view(ws * hs, p.layers)
        valid = fl >= 0
        pix = torch.nonzero(valid.any(1)).squeeze(1)
        fl, valid = fl[pix], valid[pix]
        depth = ras.depth.view(-1, p.layers)[pix]
        out = {"pix": pix, "width": ws, "height": hs, "scale": scale, "depth": depth, "valid": valid,
               "face": torch.where(valid, fl, torch.zeros_like(fl)), "tri": tri, "raster": ras, "level": lv}
        _add(sec, "view_layers", t0)
        return out

    def layer_colours(self, L, q, sec):
        """Colours (Q, L, 3) linear RGB (0 where a layer is empty) and ULR penalties (Q, L) of the layers ``L``
        (:meth:`layers`) at positions ``q`` (Q,) into ``L["pix"]`` (None: all): each layer's surface point (on the
        novel view's ray through the pixel centre, at the layer's depth) looked up in the layer's input view."""
        import torch

        r, p = self.r, self.p
        t0 = time.perf_counter()
        q = slice(None) if q is None else q
        pix, valid, depth, scale = L["pix"][q], L["valid"][q], L["depth"][q], L["scale"]
        vt = L["tri"][L["face"][q]]  # (Q, L, 3) vertex ids (of face 0 where a layer is empty)
        view = L["level"].vview[vt[..., 0]]
        ray = self._rays(self._block_centres(pix, L["width"], scale))
        cosf = torch.clamp(ray @ self.Rn[2], min=1e-6)
        pts = self.centre + ray[:, None, :] * (depth / cosf[:, None])[..., None]
        pen = blend.ulr_penalty(pts.reshape(-1, 3), self.centre, r.centres[view].reshape(-1, 1, 3),
                                p.resolution_weight).view(depth.shape)
        at = pix[:, None] * p.layers + torch.arange(p.layers, device=r.dev)[None]  # (Q, L) into the (n, L) raster
        bary = L["raster"].bary_at(at.reshape(-1)).view(*at.shape, 3)  # (Q, L, 3)
        vp = (L["level"].vpix[vt] * bary[..., None]).sum(2)  # (Q, L, 2) pixel coordinates in the layer's view
        col = r.images.bilinear(view.reshape(-1), vp[..., 0].reshape(-1), vp[..., 1].reshape(-1))
        _add(sec, "view_layers", t0)
        return col.view(len(pix), p.layers, 3) * valid[..., None], pen

    def _rays(self, pix):
        """(P, 3) float32 unit world rays through the centres of the frame pixels ``pix`` (P,) (flat indices)."""
        i = pix.cpu().numpy()
        xy = np.stack([i % self.w, i // self.w], 1) + 0.5  # as core.pixels.pixel_grid
        return _as_tensor(self.cam.pixel_rays(xy), device=self.r.dev)

    def _block_centres(self, pix, width: int, scale: int):
        """(P,) flat frame pixel indices of the centre pixels of the blocks ``pix`` (P,) (flat indices of a frame
        ``width`` blocks of ``scale`` x ``scale`` pixels wide), clamped to the frame."""
        import torch

        py, px = pix // width, pix % width
        return (torch.clamp(py * scale + scale // 2, max=self.h - 1) * self.w
                + torch.clamp(px * scale + scale // 2, max=self.w - 1))

    def _far_blocks(self):
        """(H / b, W / b) farthest global-mesh depth per block of ``occlusion_block`` pixels, dilated by one block;
        inf where a block has a pixel without surface."""
        import torch

        b = self.p.occlusion_block
        d = torch.where(self.valid, self.depth, torch.full_like(self.depth, float("inf")))
        hp, wp = -(-self.h // b) * b, -(-self.w // b) * b
        d = torch.nn.functional.pad(d[None, None], (0, wp - self.w, 0, hp - self.h), value=float("inf"))
        m = torch.nn.functional.max_pool2d(d, b)
        m = torch.nn.functional.max_pool2d(m, 3, stride=1, padding=1)
        return m[0, 0]

    def cluster(self, L, sec, query=None, colour: bool = True, spread: bool = False):
        """Clustered depth filtering of layers ``L`` (:meth:`layers`) at the ``query`` positions (indices into
        ``L["pix"]``; None: all). Returns (colour (Q, 3) or None, vote depth (Q,) (0: no dominant cluster),
        shares (Q, 2), centres (Q, 2), with ``spread`` the colour spread (Q,) (the clusters'
        :func:`blend.colour_spread` weighted by their shares, over the clusters of two or more layers; inf without
        one), else None). The 2-means of every pixel (the neighbours' support) is kept in ``L``."""
        import torch

        p = self.p
        q = torch.arange(len(L["pix"]), device=self.r.dev) if query is None else query
        t0 = time.perf_counter()
        label, centres, counts = self.clusters(L)
        _add(sec, "cluster_blend", t0)
        col = cluster_spread = None
        if colour or spread:
            layer_col, pen = self.layer_colours(L, query, sec)
            t0 = time.perf_counter()
            col, cluster_spread = blend.cluster_colours(layer_col, pen, label if query is None else label[q],
                                                        p.ulr_blend, p.spread_floor if spread else None)
            _add(sec, "cluster_blend", t0)
        t0 = time.perf_counter()
        n = L["width"] * L["height"]
        cmap = torch.zeros((n, 2), device=self.r.dev)
        nmap = torch.zeros((n, 2), device=self.r.dev)
        cmap[L["pix"]], nmap[L["pix"]] = centres, counts
        scale = L["scale"]
        support = blend.spatial_support(cmap, nmap, L["pix"][q], L["width"], L["height"], p.sigma / scale, p.alpha,
                                        max(1, p.filter_stride // scale))
        share = blend.support_shares(support, p.gamma)
        best = share.argmax(1)
        vote = torch.where(share.max(1).values >= p.tau_depth, centres[q].gather(1, best[:, None])[:, 0],
                           torch.zeros(len(q), device=self.r.dev))
        c = (share[..., None] * col).sum(1) if colour else None
        sp = None
        if spread:  # clusters of fewer than two layers (spread inf) left out; inf if no cluster is left
            known = torch.isfinite(cluster_spread) & (share > 0)
            wk = torch.where(known, share, torch.zeros_like(share))
            sp = torch.where(known, wk * cluster_spread, torch.zeros_like(wk)).sum(1) / \
                torch.clamp(wk.sum(1), min=1e-30)
            sp = torch.where(known.any(1), sp, torch.full_like(sp, float("inf")))
        _add(sec, "spatial_filter", t0)
        return c, vote, share, centres[q], sp

    def clusters(self, L):
        """:func:`blend.two_means` of every pixel of the layers ``L`` (kept in ``L``): (label (P, L), centres (P, 2),
        counts (P, 2))."""
        if "clusters" not in L:
            L["clusters"] = blend.two_means(L["depth"], L["valid"], self.p.kmeans_iterations, self.p.merge_distance)
        return L["clusters"]

    def pvm_colour(self, L, heuristic: bool, sec, region_pix=None):
        """PVM (or PVM-H) colours of the covered pixels of ``L`` at full resolution: ((pixel indices, (P, 3)),
        ok (P,)); ``region_pix``: only those frame pixels."""
        import torch

        q = None
        if region_pix is not None:
            want = torch.zeros(self.w * self.h, dtype=torch.bool, device=self.r.dev)
            want[region_pix] = True
            q = torch.nonzero(want[L["pix"]]).squeeze(1)
        sel = slice(None) if q is None else q
        if heuristic:
            col, pen = self.layer_colours(L, q, sec)
            t0 = time.perf_counter()
            img = blend.heuristic_blend(L["depth"][sel], L["valid"][sel], col, pen, self.p.heuristic_tolerance,
                                        self.p.ulr_blend)
            _add(sec, "cluster_blend", t0)
        else:
            img, _, _, _, _ = self.cluster(L, sec, q)
        pix = L["pix"][sel]
        return (pix, img), torch.ones(len(pix), dtype=torch.bool, device=self.r.dev)

    # ---- Hybrid ----------------------------------------------------------------------------------------------
    def hybrid(self, sec):
        import torch
        from scipy.ndimage import gaussian_filter

        p, r = self.p, self.r
        w, h, s = self.w, self.h, p.mask_downscale
        L = self.layers(s, None, sec, r.vote_level)
        t0 = time.perf_counter()
        valid = self.valid
        # The vote of a block of s x s pixels is compared with the range of the global depth over the block (NaN:
        # no surface in the block). It can only make a pixel uncertain where a cluster is off that range or the
        # block has a pixel without surface: the spatial filter runs there only (the same votes, far fewer pixels).
        lo, hi = _block_range(torch.where(valid, self.depth, torch.full_like(self.depth, float("nan"))), s)
        thr = p.geometry_threshold
        _, centres, counts = self.clusters(L)
        c_lo, c_hi = lo.reshape(-1)[L["pix"], None], hi.reshape(-1)[L["pix"], None]
        hole = _block_any(~valid, s).reshape(-1)[L["pix"]]
        need = ((counts > 0) & ((centres < c_lo - thr) | (centres > c_hi + thr))).any(1) | torch.isnan(c_lo[:, 0])
        q = torch.nonzero(need | hole).squeeze(1)
        _, vote, _, _, _ = self.cluster(L, {}, q, colour=False)
        vmap = torch.zeros(L["width"] * L["height"], device=r.dev)
        vmap[L["pix"][q]] = vote
        vmap, lo, hi = (_upsample(x.view(L["height"], L["width"]), s, h, w) for x in (vmap, lo, hi))
        pos = self.position.view(h, w, 3)
        rel = (pos - torch.as_tensor(r.grid.origin, dtype=torch.float32, device=r.dev)) / \
            torch.as_tensor(r.grid.extent, dtype=torch.float32, device=r.dev)
        in_grid = valid & ((rel >= 0) & (rel <= 1)).all(2)
        voted = vmap > 0
        off = (vmap < lo - thr) | (vmap > hi + thr) | torch.isnan(lo)
        uncertain = voted & (~valid | off)
        # Strips thinner than 3 pixels (a silhouette seen one pixel off by the vote) are not uncertain geometry.
        from scipy.ndimage import binary_opening

        uncertain = torch.as_tensor(binary_opening(uncertain.cpu().numpy(), np.ones((3, 3), bool)), device=r.dev)
        vd = torch.zeros((h, w), device=r.dev)
        if r.vd is not None:
            from ..render.scene import sample_atlas

            idx = torch.nonzero(valid.view(-1)).squeeze(1).cpu().numpy()
            vd.view(-1)[idx] = torch.as_tensor(sample_atlas(r.vd, self.uv[idx]), device=r.dev)
            if p.vd_sigma > 0:  # the spread is noisy per texel: its mean over the surface around each pixel
                vd = torch.as_tensor(_masked_blur(vd.cpu().numpy(), valid.cpu().numpy(), p.vd_sigma), device=r.dev)
        # PVM and ULR regions grow by 2 sigma_blur before the blur, so that they keep their full weight inside.
        use_pvm = _grow(uncertain, 2 * p.sigma_blur)
        _add(sec, "masking", t0)
        # ... unless the global mesh is there the more photo-consistent.
        to_ulr = use_pvm & self._ulr_more_consistent(L, use_pvm, sec)
        t0 = time.perf_counter()
        use_pvm &= ~to_ulr
        use_ulr = (_grow(~uncertain & (~in_grid | (vd > p.tau_var)), 2 * p.sigma_blur) | to_ulr) & ~use_pvm
        use_tm = ~use_pvm & ~use_ulr & valid
        onehot = torch.stack([use_pvm, use_tm, use_ulr], -1).float().cpu().numpy()
        if p.sigma_blur > 0:
            onehot = np.stack([gaussian_filter(onehot[..., c], p.sigma_blur, mode="nearest") for c in range(3)], -1)
        weights = torch.as_tensor(onehot, device=r.dev)
        _add(sec, "masking", t0)
        results = []
        need = weights > p.min_weight
        pvm_pix = torch.nonzero(need[..., 0].reshape(-1)).squeeze(1)
        if len(pvm_pix):
            region = need[..., 0].cpu().numpy()
            Lf = self.layers(1, region, sec)
            results.append((0,) + self.pvm_colour(Lf, False, sec, pvm_pix))
        tm_pix = torch.nonzero((need[..., 1] & valid).reshape(-1)).squeeze(1)
        results.append((1,) + self.tm(tm_pix, sec))
        ulr_pix = torch.nonzero((need[..., 2] & valid).reshape(-1)).squeeze(1)
        if len(ulr_pix):
            results.append((2,) + self.ulr(ulr_pix, sec))
        t0 = time.perf_counter()
        acc = torch.zeros((h * w, 3), device=r.dev)
        wsum = torch.zeros(h * w, device=r.dev)
        wf = weights.view(-1, 3)
        for k, (pix, img), ok in results:  # each result's pixels are distinct: index_add_ adds as += would
            pix, img = pix[ok], img[ok]
            wk = torch.index_select(wf[:, k], 0, pix)
            acc.index_add_(0, pix, wk[:, None] * img)
            wsum.index_add_(0, pix, wk)
        got = wsum > 1e-6
        img = acc / torch.clamp(wsum, min=1e-6)[:, None]
        _add(sec, "masking", t0)
        res = _finish((torch.nonzero(got).squeeze(1), img[got]), torch.ones(int(got.sum()), dtype=torch.bool),
                      w, h, sec)
        res["mask"] = onehot.astype(np.float32)
        hard = np.stack([use_pvm.cpu().numpy(), use_tm.cpu().numpy(), use_ulr.cpu().numpy()], -1)
        res["share"] = {"pvm": float(hard[..., 0].mean()), "tm": float(hard[..., 1].mean()),
                        "ulr": float(hard[..., 2].mean()),
                        "computed_pvm": float(len(pvm_pix)) / (w * h), "computed_ulr": float(len(ulr_pix)) / (w * h)}
        return res


    def _ulr_more_consistent(self, L, region, sec):
        """(H, W) bool: the blocks of ``L`` (the vote's layers, 1/s resolution) with a ``region`` (H, W) pixel
        where the global mesh's reprojections are the more photo-consistent: ULR's colour spread at the block's
        centre pixel below ``pvm_consistency`` x PVM's (:meth:`cluster`), each averaged over ``consistency_sigma`` px
        of the blocks where it is known (two or more colours); where either is unknown, False (the method's rule).
        All False with ``pvm_consistency`` 0."""
        import torch

        p, h, w, s, dev = self.p, self.h, self.w, L["scale"], self.r.dev
        hs, ws = L["height"], L["width"]
        blocks = _block_any(region, s).view(-1)  # (hs * ws,)
        if p.pvm_consistency <= 0 or not bool(blocks.any()):
            return torch.zeros_like(region)
        q = torch.nonzero(blocks[L["pix"]]).squeeze(1)
        _, _, _, _, pvm_spread = self.cluster(L, sec, q, colour=False, spread=True)
        t0 = time.perf_counter()
        centre = self._block_centres(torch.arange(hs * ws, device=dev), ws, s)
        on = blocks & self.valid.view(-1)[centre]
        spread = {}
        self.ulr(centre[on], {}, spread)
        maps = []
        for where, values in ((L["pix"][q], pvm_spread), (torch.nonzero(on).squeeze(1), spread["ulr"])):
            m = torch.zeros(hs * ws, device=dev)
            have = torch.zeros(hs * ws, dtype=torch.bool, device=dev)
            known = torch.isfinite(values)
            m[where[known]], have[where[known]] = values[known], True
            m, have = m.view(hs, ws).cpu().numpy(), have.view(hs, ws).cpu().numpy()
            if p.consistency_sigma > 0:
                m = _masked_blur(m, have, p.consistency_sigma / s)
            maps.append((m, have))
        (ps, p_have), (us, u_have) = maps
        better = torch.as_tensor(p_have & u_have & (us < p.pvm_consistency * ps), device=dev)
        _add(sec, "ulr_blend", t0)
        return _upsample(better, s, h, w)


def _as_tensor(a, dtype=None, *, device):
    """``a`` as a torch tensor on ``device`` (float32 unless ``dtype``)."""
    import torch

    return torch.as_tensor(np.asarray(a), dtype=dtype or torch.float32, device=device)


def _masked_blur(values: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    """(H, W) float32 Gaussian mean (``sigma`` pixels) of ``values`` (H, W) over the pixels where ``mask`` (H, W)
    bool is set, 0 elsewhere."""
    from scipy.ndimage import gaussian_filter

    on = mask.astype(np.float32)
    num = gaussian_filter(values * on, sigma, mode="nearest")
    den = gaussian_filter(on, sigma, mode="nearest")
    return np.where(mask, num / np.maximum(den, 1e-6), 0.0).astype(np.float32)


def _block_range(depth, s: int):
    """(ceil(H / s), ceil(W / s)) min and max of ``depth`` (H, W) (NaN = no surface, ignored; NaN where a block has
    none) over each block of s x s pixels."""
    import torch

    h, w = depth.shape
    hp, wp = -(-h // s) * s, -(-w // s) * s
    d = torch.nn.functional.pad(depth[None, None], (0, wp - w, 0, hp - h), value=float("nan"))
    inf = torch.full_like(d, float("inf"))
    hi = torch.nn.functional.max_pool2d(torch.where(torch.isnan(d), -inf, d), s)[0, 0]
    lo = -torch.nn.functional.max_pool2d(torch.where(torch.isnan(d), -inf, -d), s)[0, 0]
    nan = torch.isinf(hi)
    return torch.where(nan, float("nan"), lo), torch.where(nan, float("nan"), hi)


def _block_any(mask, s: int):
    """(ceil(H / s), ceil(W / s)) bool: a block of s x s pixels of ``mask`` (H, W) bool has a set pixel."""
    import torch

    h, w = mask.shape
    m = torch.nn.functional.pad(mask.float()[None, None], (0, -(-w // s) * s - w, 0, -(-h // s) * s - h))
    return torch.nn.functional.max_pool2d(m, s)[0, 0] > 0


def _upsample(blocks, s: int, h: int, w: int):
    """(H, W) of the per-block values ``blocks`` (ceil(H / s), ceil(W / s)), each repeated over its s x s pixels."""
    return blocks.repeat_interleave(s, 0).repeat_interleave(s, 1)[:h, :w]


def _distance_to(region: np.ndarray, device):
    """(H, W) float32 torch: each pixel's distance (pixels) to the nearest pixel of ``region`` (H, W) bool numpy."""
    import torch
    from scipy.ndimage import distance_transform_edt

    return torch.as_tensor(distance_transform_edt(~region).astype(np.float32), device=device)


def _grow(mask, radius: float):
    """(H, W) bool torch mask grown by ``radius`` pixels (Euclidean)."""
    import torch
    from scipy.ndimage import distance_transform_edt

    m = mask.cpu().numpy()
    if radius <= 0 or not m.any():
        return mask
    return torch.as_tensor(distance_transform_edt(~m) <= radius, device=mask.device)


def math_pi() -> float:
    return float(np.pi)


def _add(sec: dict, key: str, t0: float) -> None:
    sec[key] = sec.get(key, 0.0) + time.perf_counter() - t0


def _finish(result, ok, w: int, h: int, sec: dict) -> dict:
    """Scatter ((pixel indices, (P, 3) colours), ok (P,)) into a frame; fill the holes (pixels without a colour)
    from the nearest coloured pixel. Returns {"image", "hole", "seconds" (``sec``)}."""
    from scipy.ndimage import distance_transform_edt

    t0 = time.perf_counter()
    (pix, img) = result
    pix, img, ok = pix.cpu().numpy(), img.cpu().numpy(), np.asarray(ok.cpu().numpy(), bool)
    out = np.zeros((h * w, 3), np.float32)
    have = np.zeros(h * w, bool)
    out[pix[ok]] = img[ok]
    have[pix[ok]] = True
    out, have = out.reshape(h, w, 3), have.reshape(h, w)
    hole = ~have
    if hole.any() and have.any():
        _, (iy, ix) = distance_transform_edt(hole, return_indices=True)
        out = out[iy, ix]
    out = np.nan_to_num(np.clip(out, 0.0, None), nan=0.0, posinf=0.0)
    _add(sec, "masking", t0)
    return {"image": out.astype(np.float32), "hole": hole, "seconds": sec}


def load_inputs(cameras: str, images: str, meshes: str, tiles: str, textured: str, texture: str,
                vd: str | None = None, views: list[str] | None = None) -> IbrInputs:
    """Read an :class:`IbrInputs`: metric ``cameras``, ``<images>/<view>.exr`` (linear RGB) and ``<meshes>/<view>.ply``
    of the tiled views (``views``: only those, e.g. [] to find :meth:`IbrRenderer.views_used` first), the ``tiles``
    index, the global mesh ``textured`` (PLY with s t) and its ``texture`` (EXR R G B), ``vd`` the view-dependent
    texture (EXR ``vd``, same uv) or None."""
    from ..core.cameras import load_cameras
    from ..core.errors import PipelineError
    from ..core.image_io import read_texture, read_vd
    from ..core.mesh_io import read_ply
    from .pvm import read_tiles

    t = read_tiles(tiles)
    cams = {c.name: c for c in load_cameras(cameras)}
    missing = [v for v in t.views if v not in cams]
    if missing:
        raise PipelineError(f"tiled views without a camera: {missing}", cameras)
    mesh = read_ply(textured)
    if mesh.uv is None or mesh.faces is None or len(mesh.faces) == 0:
        raise PipelineError("the global mesh needs faces and s t texture coordinates", textured)
    unknown = sorted(set(views or ()) - set(t.views))
    if unknown:
        raise PipelineError(f"views not in the tile index: {unknown}", tiles)
    imgs, view_meshes, vote_meshes = load_views(cams, images, meshes, t.views if views is None else views,
                                                vote=t.vote is not None)
    return IbrInputs([cams[v] for v in t.views], imgs, view_meshes, t, mesh, read_texture(texture).channels()[..., :3],
                     None if vd is None else read_vd(vd), vote_meshes)


def load_views(cameras: dict[str, Camera], images: str, meshes: str, views: list[str], vote: bool = True
               ) -> tuple[dict[str, np.ndarray], dict[str, Mesh], dict[str, Mesh] | None]:
    """The linear RGB ``<images>/<view>.exr`` (H, W, 3), the per-view meshes ``<meshes>/<view>.ply`` and, with
    ``vote`` (the tile index has a vote level), the vote's ``<meshes>/vote/<view>.ply`` (else None) of ``views``
    ({name: camera} gives the image sizes), for :meth:`IbrRenderer.load`."""
    from pathlib import Path

    from ..core.image_io import read_rgb
    from ..core.mesh_io import read_ply

    return ({v: read_rgb(Path(images) / f"{v}.exr", cameras[v]) for v in views},
            {v: read_ply(Path(meshes) / f"{v}.ply") for v in views},
            {v: read_ply(Path(meshes) / "vote" / f"{v}.ply") for v in views} if vote else None)


def write_frame(folder: str, method: str, name: str, result: dict) -> None:
    """``<folder>/<method>/<name>.exr`` (linear ``R G B`` and ``hole``: 1 where no algorithm had a colour and the
    nearest coloured pixel's was copied) and ``.png`` (sRGB); the hybrid adds ``<name>_mask.png`` (red PVM, green
    TM, blue ULR: the blurred selection weights)."""
    from pathlib import Path

    from ..core.image_io import write_exr, write_photo, write_preview

    out = Path(folder) / method
    out.mkdir(parents=True, exist_ok=True)
    img = result["image"]
    write_exr(out / f"{name}.exr", {"R": img[..., 0], "G": img[..., 1], "B": img[..., 2],
                                    "hole": result["hole"].astype(np.float32)})
    write_preview(out / f"{name}.png", img)
    if "mask" in result:
        write_photo(out / f"{name}_mask.png", np.clip(np.rint(result["mask"] * 255), 0, 255).astype(np.uint8))


@dataclass
class PathParams:
    """Camera path through the scene (config section ``render_camera_path``)."""

    frames_between: int = param(8, "frames between consecutive held-out views (each held-out view is a key frame)",
                                minimum=0)
    fps: int = param(12, "frames per second of the MP4", minimum=1)


def camera_path(keys: list[Camera], frames_between: int) -> list[Camera]:
    """Cameras through ``keys`` (in order; intrinsics and size of the first): centres linearly interpolated,
    rotations by quaternion slerp, ``frames_between`` in-between frames per pair; named ``frame_NNNN``."""
    from scipy.spatial.transform import Rotation, Slerp

    if not keys:
        return []
    out = []
    k0 = keys[0]
    for a, b in pairwise(keys):
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a.R, b.R])))
        for s in np.arange(frames_between + 1) / (frames_between + 1):
            R = slerp([s]).as_matrix()[0]
            c = (1 - s) * a.center + s * b.center
            out.append(Camera(f"frame_{len(out):04d}", k0.width, k0.height, k0.K, R, -R @ c))
    last = keys[-1]
    out.append(Camera(f"frame_{len(out):04d}", k0.width, k0.height, k0.K, last.R, last.t))
    return out
