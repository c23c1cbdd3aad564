"""The procedural base rooms of the training dataset: footprints, ceiling heights, windows and doors.

A base room (:data:`BASE_ROOMS`) is a polygonal footprint (metres, (x, z) with +Y up), a ``main`` rectangle
inside it where the camera path goes, a range of ceiling heights and its openings. :func:`sample_room`
draws one instance: the footprint scaled by up to +-15% per axis, a ceiling height, each opening moved and
resized a little. Its result is the ``room`` section of a scene description
(:func:`hybridscene.data.primitives.footprint_room_charts` builds it).

Openings: ``(wall, kind, centre, width)``; wall k runs from footprint vertex k to k + 1, ``centre`` is a
fraction of its length, ``width`` metres. ``window`` openings get a sill of 0.7-1.0 m and a top 0.25-0.5 m
below the ceiling, ``large_window`` a sill of 0.2-0.4 m, ``door`` runs from the floor to 2.0-2.1 m.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import PipelineError

BASE_ROOMS: dict[str, dict] = {
    "studio": {"footprint": [(0, 0), (5.0, 0), (5.0, 4.0), (0, 4.0)], "main": (0, 0, 5.0, 4.0),
               "height": (2.5, 2.8),
               "openings": [(0, "window", 0.5, 1.4), (1, "window", 0.35, 1.0), (2, "door", 0.8, 0.9)]},
    "living_l": {"footprint": [(0, 0), (6.0, 0), (6.0, 3.0), (3.2, 3.0), (3.2, 5.5), (0, 5.5)],
                 "main": (0, 0, 6.0, 3.0), "height": (2.6, 3.0),
                 "openings": [(0, "window", 0.3, 1.6), (0, "window", 0.75, 1.6), (4, "window", 0.5, 1.2),
                              (1, "door", 0.5, 0.9)]},
    "loft": {"footprint": [(0, 0), (7.5, 0), (7.5, 5.5), (0, 5.5)], "main": (0, 0, 7.5, 5.5),
             "height": (3.2, 3.8),
             "openings": [(0, "large_window", 0.5, 3.5), (3, "window", 0.5, 1.5), (2, "door", 0.3, 1.0)]},
    "corridor": {"footprint": [(0, 0), (8.0, 0), (8.0, 2.4), (0, 2.4)], "main": (0, 0, 8.0, 2.4),
                 "height": (2.3, 2.6),
                 "openings": [(1, "window", 0.5, 1.2), (0, "door", 0.25, 0.9), (2, "door", 0.6, 0.9)]},
    "gallery": {"footprint": [(0, 0), (8.0, 0), (8.0, 3.0), (5.5, 3.0), (5.5, 6.0), (2.5, 6.0), (2.5, 3.0),
                              (0, 3.0)], "main": (0, 0, 8.0, 3.0), "height": (3.0, 3.6),
                "openings": [(0, "window", 0.25, 1.5), (0, "window", 0.75, 1.5), (4, "large_window", 0.5, 1.8),
                             (7, "door", 0.5, 1.0)]},
    "bedroom": {"footprint": [(0, 0), (3.8, 0), (3.8, 3.3), (0, 3.3)], "main": (0, 0, 3.8, 3.3),
                "height": (2.4, 2.6),
                "openings": [(1, "window", 0.5, 1.2), (3, "door", 0.3, 0.9)]},
    # Rooms added on 2026-12-25 (dataset.train_rooms lists which the training configurations use).
    "office": {"footprint": [(0, 0), (4.4, 0), (4.4, 3.1), (0, 3.1)], "main": (0, 0, 4.4, 3.1),
               "height": (2.5, 2.8),
               "openings": [(0, "window", 0.3, 1.2), (0, "window", 0.72, 1.2), (2, "door", 0.85, 0.9)]},
    "bathroom": {"footprint": [(0, 0), (3.2, 0), (3.2, 2.7), (0, 2.7)], "main": (0, 0, 3.2, 2.7),
                 "height": (2.3, 2.5),
                 "openings": [(1, "window", 0.6, 0.7), (2, "door", 0.25, 0.8)]},
    "study_l": {"footprint": [(0, 0), (4.6, 0), (4.6, 2.9), (2.6, 2.9), (2.6, 4.4), (0, 4.4)],
                "main": (0, 0, 4.6, 2.9), "height": (2.4, 2.7),
                "openings": [(1, "window", 0.5, 1.1), (4, "door", 0.5, 0.9), (5, "window", 0.4, 1.0)]},
    "hall": {"footprint": [(0, 0), (6.2, 0), (6.2, 6.0), (0, 6.0)], "main": (0, 0, 6.2, 6.0),
             "height": (3.0, 3.5),
             "openings": [(0, "large_window", 0.5, 2.6), (1, "window", 0.5, 1.4), (2, "door", 0.3, 1.2),
                          (3, "door", 0.7, 0.9)]},
    "kitchen_u": {"footprint": [(0, 0), (5.4, 0), (5.4, 4.2), (3.8, 4.2), (3.8, 2.4), (1.6, 2.4), (1.6, 4.2),
                                (0, 4.2)], "main": (0, 0, 5.4, 2.4), "height": (2.5, 2.8),
                  "openings": [(0, "window", 0.5, 1.8), (2, "window", 0.5, 0.9), (6, "window", 0.5, 0.9),
                               (7, "door", 0.5, 0.9)]},
}

WALL_END_MARGIN_M = 0.15  # openings stay this far from the wall's ends


def sample_room(name: str, rng: np.random.Generator) -> dict:
    """One instance of the base room ``name`` -> ``{"footprint": [[x, z], ...], "height", "openings":
    [{"wall", "kind", "a": [a0, a1], "y": [y0, y1]}], "main": [x0, z0, x1, z1], "base_room": name}``
    (metres; footprint centred on the origin)."""
    if name not in BASE_ROOMS:
        raise PipelineError(f"unknown base room {name!r}; known: {', '.join(BASE_ROOMS)}")
    base = BASE_ROOMS[name]
    scale = rng.uniform(0.85, 1.15, size=2)
    P = np.asarray(base["footprint"], np.float64) * scale
    centre = 0.5 * (P.min(0) + P.max(0))
    P -= centre
    main = (np.asarray(base["main"], np.float64).reshape(2, 2) * scale - centre).ravel()
    height = float(rng.uniform(*base["height"]))
    openings = []
    for wall, kind, at, width in base["openings"]:
        p, q = P[wall], P[(wall + 1) % len(P)]
        length = float(np.linalg.norm(q - p))
        w = min(width * rng.uniform(0.8, 1.2), length - 2 * WALL_END_MARGIN_M)
        c = np.clip(at + rng.uniform(-0.08, 0.08), (WALL_END_MARGIN_M + w / 2) / length,
                    1 - (WALL_END_MARGIN_M + w / 2) / length) * length
        if kind == "door":
            y = (0.0, min(rng.uniform(2.0, 2.1), height - 0.2))
        elif kind == "large_window":
            y = (rng.uniform(0.2, 0.4), height - rng.uniform(0.2, 0.4))
        else:
            y = (rng.uniform(0.7, 1.0), height - rng.uniform(0.25, 0.5))
        openings.append({"wall": int(wall), "kind": kind, "a": [round(c - w / 2, 4), round(c + w / 2, 4)],
                         "y": [round(float(y[0]), 4), round(float(y[1]), 4)]})
    return {"base_room": name, "footprint": np.round(P, 4).tolist(), "height": round(height, 4),
            "openings": openings, "main": np.round(main, 4).tolist()}
