"""Seeded cluttered rooms: boxes, tables standing on thin legs, and few pillars.

A table is four leg cylinders only: its top is above the LDS-01's scan plane (0.182 m), so the lidar and
the robot (0.19 m tall) meet only the legs. Legs are 2.2-3.0 cm thick: the LDS-01's 1 deg beam spacing
is r * 0.01745 m at range r, wider than a leg beyond about 1.3-1.7 m, so a leg can fall between beams.
"""

from __future__ import annotations

import math

import numpy as np

from navgym.constants import LANDMARK_RADIUS_M, LIDAR_BEAMS
from navgym.worlds.world import FloatArray, World

LEG_RADIUS_RANGE_M = (0.011, 0.015)  # >= 0.011 m keeps a leg's radius > 0 under the "harsh" +-10 mm tolerance
OBJECT_GAP_M = 0.45  # clear gap kept between objects and to the walls: the 0.21 m robot fits with 0.12 m each side
WALL_M = 0.15


def beam_gap_m(range_m: float, beams: int = LIDAR_BEAMS) -> float:
    """Arc between neighbouring beams at ``range_m`` [m] (a thinner object can fall between them)."""
    return range_m * 2.0 * math.pi / beams


def _box(x0: float, y0: float, x1: float, y1: float) -> FloatArray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _gap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    dx = max(0.0, max(a[0], b[0]) - min(a[2], b[2]))
    dy = max(0.0, max(a[1], b[1]) - min(a[3], b[3]))
    return float(np.hypot(dx, dy))


def clutter_room(rng: np.random.Generator, name: str) -> tuple[World, dict[str, np.ndarray]]:
    """A W x H room (W in [6, 9] m, H in [5, 7] m) with 5-9 boxes (0.3-1.0 m sides), 2-4 tables (0.8-1.4 x
    0.6-0.9 m, four legs of radius in LEG_RADIUS_RANGE_M) and 0-2 pillars of the landmark radius, objects
    OBJECT_GAP_M apart. Returns the world and {"legs": (L, 3), "pillars": (P, 3)} of its cylinders."""
    w_m, h_m = float(rng.uniform(6.0, 9.0)), float(rng.uniform(5.0, 7.0))
    hx, hy, t = w_m / 2, h_m / 2, WALL_M
    polys = [
        _box(-hx - t, -hy - t, hx + t, -hy),
        _box(-hx - t, hy, hx + t, hy + t),
        _box(-hx - t, -hy, -hx, hy),
        _box(hx, -hy, hx + t, hy),
    ]
    placed: list[tuple[float, float, float, float]] = []

    def place(sx: float, sy: float) -> tuple[float, float, float, float] | None:
        for _ in range(50):
            x0 = float(rng.uniform(-hx + OBJECT_GAP_M, hx - OBJECT_GAP_M - sx))
            y0 = float(rng.uniform(-hy + OBJECT_GAP_M, hy - OBJECT_GAP_M - sy))
            b = (x0, y0, x0 + sx, y0 + sy)
            if all(_gap(b, o) >= OBJECT_GAP_M for o in placed):
                placed.append(b)
                return b
        return None

    legs: list[tuple[float, float, float]] = []
    for _ in range(int(rng.integers(2, 5))):
        a, b = float(rng.uniform(0.8, 1.4)), float(rng.uniform(0.6, 0.9))
        sx, sy = (a, b) if rng.random() < 0.5 else (b, a)
        box = place(sx, sy)
        if box is None:
            continue
        r = float(rng.uniform(*LEG_RADIUS_RANGE_M))
        inset = 0.03 + r
        for x in (box[0] + inset, box[2] - inset):
            for y in (box[1] + inset, box[3] - inset):
                legs.append((x, y, r))
    for _ in range(int(rng.integers(5, 10))):
        sx, sy = (float(v) for v in rng.uniform(0.3, 1.0, size=2))
        box = place(sx, sy)
        if box is not None:
            polys.append(_box(*box))
    pillars: list[tuple[float, float, float]] = []
    for _ in range(int(rng.integers(0, 3))):
        d = 2 * LANDMARK_RADIUS_M
        box = place(d, d)
        if box is not None:
            pillars.append((box[0] + LANDMARK_RADIUS_M, box[1] + LANDMARK_RADIUS_M, LANDMARK_RADIUS_M))
    cyl = np.array(legs + pillars, dtype=np.float64).reshape(-1, 3)
    world = World(name, tuple(polys), cyl, bounds=(-hx - t, -hy - t, hx + t, hy + t))
    return world, {"legs": np.array(legs).reshape(-1, 3), "pillars": np.array(pillars).reshape(-1, 3)}
