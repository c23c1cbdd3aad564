"""Per-view meshes (PVM) from filtered depth maps and their tiling by a two-level voxel grid (method Ch. 3.5).

A per-view mesh has one vertex per valid pixel centre of its depth map (every ``stride``-th row and column),
unprojected into the metric world frame (metres), and two triangles per 2x2 block of those pixels whose corners are
valid and whose edges do not cross a depth discontinuity (edges are cut, not bridged); connected pieces with few
triangles are dropped. Its ``s t`` are the pixel centres in the view's own image (texel convention of
docs/conventions.md), so a vertex's colour is the view's full-resolution image at ``(s, t)``.

Tiles: a coarse grid (``coarse_resolution`` voxels per axis over the bounds of all per-view meshes) finds the
voxels a novel view sees; a fine grid (``fine_factor`` x finer per axis) slices every per-view mesh into tiles,
one per (view, fine voxel) that holds at least one triangle centroid. :class:`TileIndex` is stored as one NPZ
(no pickles): the grid, per tile its view, fine voxel and range in the view's tile-ordered faces, and each
view's face order. Each view also has a coarser mesh (``vote_stride``), for the hybrid's depth vote at reduced
resolution, tiled on the same grid (the index's ``vote`` level).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core.cameras import Camera
from ..core.errors import PipelineError
from ..core.files import atomic_path
from ..core.mesh_io import Mesh
from ..core.params import param
from ..core.pixels import pixel_grid


@dataclass
class PvmMeshParams:
    """Per-view meshes from depth maps (config section ``pvm_mesh``)."""

    depth_jump: float = param(0.03, "cut an edge between neighbouring pixels whose depths differ by more than this "
                                    "fraction of the nearer depth (a depth discontinuity)", exclusive_minimum=0)
    min_island_faces: int = param(100, "drop connected pieces of the mesh with fewer triangles than this", minimum=0)
    stride: int = param(2, "pixel step of the mesh's vertices (1: every pixel; 2: every other row and column, 4x "
                           "fewer triangles to rasterize per layer; the colours stay the view's full-resolution "
                           "image, looked up at the interpolated pixel position)", minimum=1)
    vote_stride: int = param(4, "pixel step of the coarser copy of each per-view mesh that the hybrid's depth vote "
                                "rasterizes (at 1/render_novel_view.mask_downscale resolution: stride x "
                                "mask_downscale keeps a triangle per vote pixel; its islands are dropped at the "
                                "same area, min_island_faces x (stride / vote_stride)^2 triangles)", minimum=1)

    def vote(self) -> PvmMeshParams:
        """The parameters of the vote's coarser mesh."""
        islands = max(1, round(self.min_island_faces * (self.stride / self.vote_stride) ** 2))
        return replace(self, stride=self.vote_stride, min_island_faces=islands)


@dataclass
class TileParams:
    """Two-level voxel grid of the per-view meshes (config section ``pvm_tiles``)."""

    coarse_resolution: int = param(32, "coarse grid voxels per axis (finds the voxels a novel view sees)", minimum=1)
    fine_factor: int = param(4, "fine voxels per coarse voxel and axis (the fine grid slices the meshes into tiles)",
                             minimum=1)
    padding: float = param(0.01, "grid bounds: the meshes' bounding box grown by this fraction of its diagonal",
                           minimum=0)


def depth_mesh(z: np.ndarray, valid: np.ndarray, camera: Camera, params: PvmMeshParams) -> Mesh:
    """Per-view mesh of an (H, W) depth map ``z`` (metres along the camera axis) with (H, W) bool ``valid``, seen by
    ``camera`` (of the map's size). Returns a :class:`Mesh` with float32 vertices (world, metres), int32 faces
    wound counter-clockwise as seen from the camera, ``uv`` the vertices' pixel centres (s, t up) in the view's
    image. A map without a valid 2x2 block gives a mesh with no vertices and no faces."""
    z = np.asarray(z, np.float64)
    valid = np.asarray(valid, bool) & np.isfinite(z) & (z > 0)
    if (camera.width, camera.height) != (z.shape[1], z.shape[0]):
        raise ValueError(f"depth_mesh: depth map of shape {z.shape} for a {camera.width}x{camera.height} camera")
    step = params.stride
    z, valid = z[::step, ::step], valid[::step, ::step]
    h, w = z.shape
    idx = np.full((h, w), -1, np.int64)
    idx[valid] = np.arange(int(valid.sum()))

    def edge(za, zb, va, vb):
        return va & vb & (np.abs(za - zb) <= params.depth_jump * np.minimum(za, zb))

    a, b, c, d = (z[:-1, :-1], valid[:-1, :-1]), (z[:-1, 1:], valid[:-1, 1:]), (z[1:, :-1], valid[1:, :-1]), \
        (z[1:, 1:], valid[1:, 1:])
    ab, ac, bc = edge(a[0], b[0], a[1], b[1]), edge(a[0], c[0], a[1], c[1]), edge(b[0], c[0], b[1], c[1])
    bd, cd = edge(b[0], d[0], b[1], d[1]), edge(c[0], d[0], c[1], d[1])
    ia, ib, ic, id_ = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    t1, t2 = ab & ac & bc, bc & bd & cd
    # Image y points down: (a, c, b) is counter-clockwise on screen as the camera sees it.
    faces = np.concatenate([np.stack([ia[t1], ic[t1], ib[t1]], 1), np.stack([ib[t2], ic[t2], id_[t2]], 1)])
    faces = _drop_islands(faces, int(valid.sum()), params.min_island_faces)
    used = np.zeros(int(valid.sum()), bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    ys, xs = np.nonzero(valid)
    px = pixel_grid(camera.width, camera.height).reshape(camera.height, camera.width, 2)[ys[used] * step,
                                                                                          xs[used] * step]
    verts = camera.unproject(px, z[ys[used], xs[used]])
    uv = np.stack([px[:, 0] / camera.width, 1.0 - px[:, 1] / camera.height], 1)
    return Mesh(verts.astype(np.float32), remap[faces].astype(np.int32).reshape(-1, 3), uv=uv.astype(np.float32))


def _drop_islands(faces: np.ndarray, n_vertices: int, min_faces: int) -> np.ndarray:
    """(F, 3) faces without the connected pieces (sharing vertices) of fewer than ``min_faces`` faces."""
    if len(faces) == 0 or min_faces <= 1:
        return faces.reshape(-1, 3)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n_vertices, n_vertices))
    _, label = connected_components(graph, directed=False)
    per_piece = np.bincount(label[faces[:, 0]], minlength=label.max() + 1)
    return faces[per_piece[label[faces[:, 0]]] >= min_faces]


@dataclass
class Grid:
    """Axis-aligned two-level voxel grid: ``origin`` (3,) and ``extent`` (3,) metres, ``coarse`` voxels per axis,
    ``factor`` fine voxels per coarse voxel and axis. Flat ids are ``(i * n + j) * n + k`` over (x, y, z)."""

    origin: np.ndarray
    extent: np.ndarray
    coarse: int
    factor: int

    @property
    def fine(self) -> int:
        return self.coarse * self.factor

    def voxel(self, points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) points -> ((N,) int64 flat voxel id of an n^3 grid, clamped to it; (N,) bool inside the bounds)."""
        rel = (np.asarray(points, np.float64) - self.origin) / self.extent
        inside = np.all((rel >= 0) & (rel <= 1), axis=1)
        ijk = np.clip((rel * n).astype(np.int64), 0, n - 1)
        return (ijk[:, 0] * n + ijk[:, 1]) * n + ijk[:, 2], inside

    def centres(self, ids: np.ndarray, n: int) -> np.ndarray:
        """(N,) flat ids of an n^3 grid -> (N, 3) voxel centres (metres)."""
        ids = np.asarray(ids, np.int64)
        ijk = np.stack([ids // (n * n), (ids // n) % n, ids % n], 1)
        return self.origin + (ijk + 0.5) / n * self.extent

    def fine_to_coarse(self, fine_ids: np.ndarray) -> np.ndarray:
        f, n = self.factor, self.fine
        ids = np.asarray(fine_ids, np.int64)
        i, j, k = ids // (n * n) // f, (ids // n) % n // f, ids % n // f
        return (i * self.coarse + j) * self.coarse + k


def grid_bounds(meshes: list[Mesh], params: TileParams) -> Grid:
    """The grid over the bounding box of the vertices of ``meshes``, padded (a degenerate axis gets 1 cm)."""
    pts = [m.vertices for m in meshes if len(m.vertices)]
    if not pts:
        raise PipelineError("pvm_tiles: every per-view mesh is empty")
    lo = np.min([p.min(0) for p in pts], 0).astype(np.float64)
    hi = np.max([p.max(0) for p in pts], 0).astype(np.float64)
    pad = params.padding * float(np.linalg.norm(hi - lo)) + 1e-3
    lo, hi = lo - pad, hi + pad
    return Grid(lo, np.maximum(hi - lo, 0.01), params.coarse_resolution, params.fine_factor)


@dataclass
class TileIndex:
    """Tiles of the per-view meshes ``views`` (names). Per tile t: ``view[t]`` (index into ``views``), ``voxel[t]``
    (fine flat id), faces ``order[view][start[t]:start[t] + count[t]]`` of that view's mesh. ``order``: per view,
    its face indices sorted by fine voxel."""

    grid: Grid
    views: list[str]
    view: np.ndarray
    voxel: np.ndarray
    start: np.ndarray
    count: np.ndarray
    order: dict[str, np.ndarray]
    vote: TileIndex | None = None


def build_tiles(meshes: dict[str, Mesh], params: TileParams, vote_meshes: dict[str, Mesh] | None = None,
                grid: Grid | None = None) -> TileIndex:
    """Slice each per-view mesh of ``meshes`` ({view: Mesh}) into tiles by the fine voxel of its triangle
    centroids (centroids on a voxel boundary go to one voxel; triangles are not clipped), on ``grid`` (None: over
    the meshes' bounds). ``vote_meshes`` (the same views' coarser meshes): sliced on the same grid as ``vote``."""
    names = sorted(meshes)
    if vote_meshes is not None and sorted(vote_meshes) != names:
        raise ValueError(f"build_tiles: vote meshes of {sorted(vote_meshes)} for the meshes of {names}")
    grid = grid or grid_bounds([meshes[n] for n in names], params)
    view, voxel, start, count, order = [], [], [], [], {}
    for i, name in enumerate(names):
        m = meshes[name]
        if m.faces is None or len(m.faces) == 0:
            order[name] = np.zeros(0, np.int32)
            continue
        centroid = m.vertices[m.faces].astype(np.float64).mean(1)
        ids, _ = grid.voxel(centroid, grid.fine)
        o = np.argsort(ids, kind="stable")
        uniq, first, cnt = np.unique(ids[o], return_index=True, return_counts=True)
        order[name] = o.astype(np.int32)
        view.append(np.full(len(uniq), i, np.int32))
        voxel.append(uniq)
        start.append(first)
        count.append(cnt)

    def cat(parts, dtype):
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

    vote = None if vote_meshes is None else build_tiles(vote_meshes, params, grid=grid)
    return TileIndex(grid, names, cat(view, np.int32), cat(voxel, np.int64), cat(start, np.int64),
                     cat(count, np.int64), order, vote)


def write_tiles(path: str | Path, tiles: TileIndex) -> None:
    """Write a :class:`TileIndex` as an uncompressed NPZ (arrays only: ``allow_pickle`` is not needed to read it);
    its vote level's arrays under ``vote/``."""
    g = tiles.grid
    arrays = {"origin": g.origin, "extent": g.extent, "coarse": np.int64(g.coarse), "factor": np.int64(g.factor),
              "views": np.array(tiles.views, dtype="U")}
    for prefix, level in (("", tiles), ("vote/", tiles.vote)):
        if level is not None:
            arrays.update({f"{prefix}{k}": getattr(level, k) for k in ("view", "voxel", "start", "count")})
            arrays.update({f"{prefix}order/{n}": o for n, o in level.order.items()})
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def read_tiles(path: str | Path) -> TileIndex:
    """Read a :func:`write_tiles` file."""
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise PipelineError(f"cannot read the tile index: {e}", path) from e
    with z:
        views = [str(v) for v in z["views"]]
        grid = Grid(z["origin"], z["extent"], int(z["coarse"]), int(z["factor"]))

        def level(prefix):
            return TileIndex(grid, views, z[f"{prefix}view"], z[f"{prefix}voxel"], z[f"{prefix}start"],
                             z[f"{prefix}count"], {n: z[f"{prefix}order/{n}"] for n in views})

        out = level("")
        out.vote = level("vote/") if "vote/view" in z.files else None
        return out
