"""Meshed primitives of the synthetic scenes, each surface an atlas chart: the room, boxes, spheres, cylinders.

Every planar face, sphere or cylinder side/cap is its own :class:`Chart`: its part of the mesh (vertices,
normals facing the air, faces wound to agree with them) and a parameter rectangle (a, b) in [0, 1]^2 of known
metric size, which :mod:`hybridscene.data.chart_packing` places in the atlas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

@dataclass
class Chart:
    """One atlas chart and its part of the mesh.

    ``size_m``: metric (width, height) of the parameter rectangle; ``position(a, b)``: (N,) chart coords in
    [0, 1] -> (N, 3) world points (used to evaluate solid textures at texel centres). Mesh part:
    ``vertices``/``normals`` (V, 3), ``ab`` (V, 2) chart coords, ``faces`` (F, 3) local indices.
    """

    name: str
    part: str
    size_m: tuple[float, float]
    position: Callable[[np.ndarray, np.ndarray], np.ndarray]
    vertices: np.ndarray
    normals: np.ndarray
    ab: np.ndarray
    faces: np.ndarray
    density: float = 1.0
    rect: tuple[int, int, int, int] = (0, 0, 0, 0)  # interior (x0, y0, w, h) in atlas pixels, after packing


def grid_faces(na: int, nb: int) -> np.ndarray:
    """Two triangles per cell of an (nb + 1) x (na + 1) vertex grid (row-major, a fastest)."""
    j, i = np.meshgrid(np.arange(nb), np.arange(na), indexing="ij")
    v00 = (j * (na + 1) + i).ravel()
    v10, v01, v11 = v00 + 1, v00 + na + 1, v00 + na + 2
    return np.concatenate([np.stack([v00, v10, v11], 1), np.stack([v00, v11, v01], 1)]).astype(np.int64)


def orient_and_clean(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Drop degenerate triangles and flip those whose winding disagrees with the vertex normals."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    fn = np.cross(b - a, c - a)
    area2 = np.linalg.norm(fn, axis=1)
    keep = area2 > 1e-12 * max(1.0, float(np.max(area2, initial=0.0)))
    faces, fn = faces[keep], fn[keep]
    nsum = normals[faces].sum(axis=1)
    flip = np.einsum("ij,ij->i", fn, nsum) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces


def quad_chart(name, part, origin, u_vec, v_vec, normal, density=1.0) -> Chart:
    """Planar rectangle ``origin + a * u_vec + b * v_vec``; ``normal`` is the side facing the air."""
    o, U, V, n = (np.asarray(x, dtype=np.float64) for x in (origin, u_vec, v_vec, normal))
    n = n / np.linalg.norm(n)
    ab = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=np.float64)
    verts = o + ab[:, :1] * U + ab[:, 1:] * V
    normals = np.repeat(n[None], 4, axis=0)
    faces = orient_and_clean(verts, normals, grid_faces(1, 1))
    return Chart(name, part, (float(np.linalg.norm(U)), float(np.linalg.norm(V))),
                 lambda a, b: o + a[:, None] * U + b[:, None] * V, verts, normals, ab, faces, density)


def room_charts(size) -> list[Chart]:
    """Floor, ceiling and four walls of the room [-X/2, X/2] x [0, Y] x [-Z/2, Z/2], normals inwards."""
    X, Y, Z = (float(s) for s in size)
    x0, x1, z0, z1 = -X / 2, X / 2, -Z / 2, Z / 2
    return [
        quad_chart("floor", "floor", (x0, 0, z0), (X, 0, 0), (0, 0, Z), (0, 1, 0)),
        quad_chart("ceiling", "ceiling", (x0, Y, z0), (X, 0, 0), (0, 0, Z), (0, -1, 0)),
        quad_chart("wall_back", "wall_back", (x0, Y, z0), (X, 0, 0), (0, -Y, 0), (0, 0, 1)),
        quad_chart("wall_front", "wall_front", (x1, Y, z1), (-X, 0, 0), (0, -Y, 0), (0, 0, -1)),
        quad_chart("wall_left", "wall_left", (x0, Y, z1), (0, 0, -Z), (0, -Y, 0), (1, 0, 0)),
        quad_chart("wall_right", "wall_right", (x1, Y, z0), (0, 0, Z), (0, -Y, 0), (-1, 0, 0)),
    ]


def yaw_matrix(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def box_charts(part, center, size, yaw_deg=0.0, density=1.0) -> list[Chart]:
    """Six outward-facing faces of a box (``size`` (sx, sy, sz) m) rotated by ``yaw_deg`` about +Y."""
    c, half, Rm = np.asarray(center, float), np.asarray(size, float) / 2, yaw_matrix(yaw_deg)
    charts = []
    for k, axis in enumerate("xyz"):
        for sign in (1, -1):
            u_ax, v_ax = [(1, 2), (0, 2), (0, 1)][k]
            n_local = np.zeros(3)
            n_local[k] = sign
            corner = -half.copy()
            corner[k] = sign * half[k]
            U, V = np.zeros(3), np.zeros(3)
            U[u_ax], V[v_ax] = 2 * half[u_ax], 2 * half[v_ax]
            charts.append(quad_chart(f"{part}_{'+' if sign > 0 else '-'}{axis}", part, c + Rm @ corner,
                                      Rm @ U, Rm @ V, Rm @ n_local, density))
    return charts


def sphere_chart(part, center, radius, n_lon=64, n_lat=32, density=1.0) -> Chart:
    """Latitude-longitude sphere: a = longitude / 2 pi, b = polar angle / pi (north pole at b = 0).

    A seam column of duplicated vertices at a = 1; pole triangles that collapse are dropped.
    Faces: 2 * n_lon * (n_lat - 1). Smooth (radial) vertex normals.
    """
    c, r = np.asarray(center, float), float(radius)

    def pos(a, b):
        phi, theta = 2 * np.pi * a, np.pi * np.clip(b, 0, 1)
        return c + r * np.stack([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)], 1)

    b, a = np.meshgrid(np.linspace(0, 1, n_lat + 1), np.linspace(0, 1, n_lon + 1), indexing="ij")
    ab = np.stack([a.ravel(), b.ravel()], 1)
    verts = pos(ab[:, 0], ab[:, 1])
    normals = (verts - c) / r
    faces = orient_and_clean(verts, normals, grid_faces(n_lon, n_lat))
    return Chart(part, part, (2 * np.pi * r, np.pi * r), pos, verts, normals, ab, faces, density)


def cylinder_charts(part, center, radius, height, n_seg=48, density=1.0) -> list[Chart]:
    """Upright cylinder (axis +Y through ``center``, the middle of the axis): side chart (smooth radial
    normals, a = angle / 2 pi, b from top to bottom) and two flat disc caps on square planar charts."""
    c, r, hh = np.asarray(center, float), float(radius), float(height) / 2

    def side(a, b):
        phi = 2 * np.pi * a
        return c + np.stack([r * np.cos(phi), hh - 2 * hh * np.clip(b, 0, 1), r * np.sin(phi)], 1)

    b, a = np.meshgrid([0.0, 1.0], np.linspace(0, 1, n_seg + 1), indexing="ij")
    ab = np.stack([a.ravel(), b.ravel()], 1)
    verts = side(ab[:, 0], ab[:, 1])
    normals = verts - c
    normals[:, 1] = 0
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    charts = [Chart(f"{part}_side", part, (2 * np.pi * r, 2 * hh), side, verts, normals, ab,
                    orient_and_clean(verts, normals, grid_faces(n_seg, 1)), density)]
    for name, y, ny in ((f"{part}_top", hh, 1.0), (f"{part}_bottom", -hh, -1.0)):
        def cap(a, b, y=y):
            return c + np.stack([-r + 2 * r * a, np.full(len(a), y), -r + 2 * r * b], 1)

        phi = 2 * np.pi * np.arange(n_seg) / n_seg
        ring_ab = np.stack([0.5 + 0.5 * np.cos(phi), 0.5 + 0.5 * np.sin(phi)], 1)
        cab = np.concatenate([[[0.5, 0.5]], ring_ab])
        cverts = cap(cab[:, 0], cab[:, 1])
        cnorm = np.repeat([[0.0, ny, 0.0]], len(cab), axis=0)
        fan = np.stack([np.zeros(n_seg, int), 1 + np.arange(n_seg), 1 + (np.arange(n_seg) + 1) % n_seg], 1)
        charts.append(Chart(name, part, (2 * r, 2 * r), cap, cverts, cnorm, cab,
                            orient_and_clean(cverts, cnorm, fan), density))
    return charts


def masked_quad_chart(name, part, origin, u_vec, v_vec, normal, a_breaks, b_breaks, keep, density=1.0) -> Chart:
    """Planar rectangle ``origin + a * u_vec + b * v_vec`` meshed as a grid whose cells are split at the chart
    coordinates ``a_breaks`` / ``b_breaks`` (values in [0, 1]; 0 and 1 are added), keeping the cells whose
    centre (a, b) passes ``keep(a, b) -> bool``: a wall with openings, a floor of a non-rectangular footprint.
    The chart (and so its texels) spans the whole rectangle; ``normal`` is the side facing the air."""
    o, U, V, n = (np.asarray(x, dtype=np.float64) for x in (origin, u_vec, v_vec, normal))
    n = n / np.linalg.norm(n)
    av = np.unique(np.clip(np.concatenate([[0.0, 1.0], np.asarray(a_breaks, float)]), 0, 1))
    bv = np.unique(np.clip(np.concatenate([[0.0, 1.0], np.asarray(b_breaks, float)]), 0, 1))
    b, a = np.meshgrid(bv, av, indexing="ij")
    ab = np.stack([a.ravel(), b.ravel()], 1)
    verts = o + ab[:, :1] * U + ab[:, 1:] * V
    normals = np.repeat(n[None], len(verts), axis=0)
    faces = grid_faces(len(av) - 1, len(bv) - 1)
    na = len(av) - 1
    cell = np.concatenate([np.arange(na * (len(bv) - 1))] * 2)  # grid_faces: all first triangles, then seconds
    ca, cb = cell % na, cell // na
    mid_a, mid_b = 0.5 * (av[ca] + av[ca + 1]), 0.5 * (bv[cb] + bv[cb + 1])
    kept = np.array([bool(keep(x, y)) for x, y in zip(mid_a, mid_b)], bool)
    if not kept.any():
        raise ValueError(f"chart {name!r}: no cell is kept (openings cover the whole surface?)")
    faces = orient_and_clean(verts, normals, faces[kept])
    return Chart(name, part, (float(np.linalg.norm(U)), float(np.linalg.norm(V))),
                 lambda a, b: o + a[:, None] * U + b[:, None] * V, verts, normals, ab, faces, density)


def point_in_polygon(x: float, z: float, polygon: np.ndarray) -> bool:
    """Whether (x, z) lies inside the simple polygon (P, 2) [(x, z), ...] (even-odd rule)."""
    inside = False
    for (x0, z0), (x1, z1) in zip(polygon, np.roll(polygon, -1, axis=0)):
        if (z0 > z) != (z1 > z) and x < x0 + (z - z0) * (x1 - x0) / (z1 - z0):
            inside = not inside
    return inside


def footprint_room_charts(footprint, height: float, openings=()) -> list[Chart]:
    """Floor, ceiling and walls of a room with a rectilinear or any simple polygonal ``footprint`` (P, 2)
    [(x, z), ...] m (either winding) from y = 0 to ``height``, normals inwards. Wall k (part ``wall_k``) runs
    from vertex k to vertex k + 1; ``openings`` [{"wall": k, "a": [a0, a1], "y": [y0, y1]}, ...] cut
    rectangular holes into walls (``a``: metres along the wall from vertex k, ``y``: heights, m), through
    which the environment is seen. Chart b runs from the ceiling down on walls, as in :func:`room_charts`."""
    P = np.asarray(footprint, dtype=np.float64).reshape(-1, 2)
    Y = float(height)
    if len(P) < 3 or Y <= 0:
        raise ValueError(f"room footprint needs >= 3 vertices and a height > 0, got {len(P)} and {height}")
    (x0, z0), (x1, z1) = P.min(0), P.max(0)
    X, Z = x1 - x0, z1 - z0

    def floor_keep(a, b):
        return point_in_polygon(x0 + a * X, z0 + b * Z, P)

    a_br, b_br = (P[:, 0] - x0) / X, (P[:, 1] - z0) / Z
    charts = [masked_quad_chart("floor", "floor", (x0, 0, z0), (X, 0, 0), (0, 0, Z), (0, 1, 0), a_br, b_br,
                                floor_keep),
              masked_quad_chart("ceiling", "ceiling", (x0, Y, z0), (X, 0, 0), (0, 0, Z), (0, -1, 0), a_br, b_br,
                                floor_keep)]
    by_wall: dict[int, list] = {}
    for op in openings:
        by_wall.setdefault(int(op["wall"]), []).append(op)
    unknown = sorted(set(by_wall) - set(range(len(P))))
    if unknown:
        raise ValueError(f"openings name wall(s) {unknown}; the footprint has walls 0..{len(P) - 1}")
    for k, (p, q) in enumerate(zip(P, np.roll(P, -1, axis=0))):
        edge = q - p
        length = float(np.linalg.norm(edge))
        if length <= 0:
            raise ValueError(f"room footprint: wall {k} has zero length")
        normal = np.array([-edge[1], 0.0, edge[0]]) / length  # one of the two horizontal perpendiculars
        mid = 0.5 * (p + q) + 1e-3 * normal[[0, 2]]
        if not point_in_polygon(mid[0], mid[1], P):
            normal = -normal
        holes = []
        for op in by_wall.get(k, []):
            (a0, a1), (y0, y1) = op["a"], op["y"]
            if not (0 <= a0 < a1 <= length and 0 <= y0 < y1 <= Y):
                raise ValueError(f"opening {op} does not fit wall {k} ({length:.2f} m long, {Y:.2f} m high)")
            holes.append((a0 / length, a1 / length, (Y - y1) / Y, (Y - y0) / Y))

        def keep(a, b, holes=holes):
            return not any(ha0 < a < ha1 and hb0 < b < hb1 for ha0, ha1, hb0, hb1 in holes)

        charts.append(masked_quad_chart(f"wall_{k}", f"wall_{k}", (p[0], Y, p[1]), (edge[0], 0, edge[1]),
                                        (0, -Y, 0), normal, [h[i] for h in holes for i in (0, 1)],
                                        [h[i] for h in holes for i in (2, 3)], keep))
    return charts
