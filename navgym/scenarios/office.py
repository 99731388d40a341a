"""Seeded multi-room office floors: a corridor along x with rooms north and south of it, one door from each
room onto the corridor, some doors between neighbouring rooms, and furniture against the walls.

Every obstacle is a convex box (walls are split at their door gaps), so the floor is a plain
:class:`navgym.worlds.World`. The layout (rooms, doors) is returned beside it for sampling and tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navgym.worlds.world import FloatArray, World

OUTER_WALL_M = 0.15  # outer wall thickness (as the catalog's worlds)
INNER_WALL_M = 0.10  # interior wall thickness
MIN_DOOR_M = 0.6  # the narrowest doorway a floor has (the robot's 0.21 m footprint leaves 0.39 m of play)
MAX_DOOR_M = 1.0
MIN_ROOM_WIDTH_M = 3.0
FURNITURE_DOOR_CLEARANCE_M = 1.0  # no furniture within this distance of a door centre


@dataclass(frozen=True, slots=True)
class Rect:
    """An axis-aligned clear area (x0, y0) - (x1, y1) [m]."""

    x0: float
    y0: float
    x1: float
    y1: float

    def contains(self, xy: FloatArray) -> np.ndarray:
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return (p[:, 0] >= self.x0) & (p[:, 0] <= self.x1) & (p[:, 1] >= self.y0) & (p[:, 1] <= self.y1)

    @property
    def width_m(self) -> float:
        return self.x1 - self.x0

    @property
    def height_m(self) -> float:
        return self.y1 - self.y0


@dataclass(frozen=True, slots=True)
class Door:
    """A gap of ``width_m`` centred on ``(x, y)`` in a wall running along ``axis`` ("x" or "y")."""

    x: float
    y: float
    width_m: float
    axis: str


@dataclass(frozen=True, slots=True)
class OfficeLayout:
    """``rooms[0]`` is the corridor; ``rooms[1:]`` the offices. ``size_m`` is the clear floor (W, H)."""

    rooms: tuple[Rect, ...]
    doors: tuple[Door, ...]
    size_m: tuple[float, float]

    def room_of(self, xy: FloatArray) -> np.ndarray:
        """Index of the room containing each point (N, 2); -1 inside walls and doorways."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(p), -1, dtype=np.int64)
        for i, r in enumerate(self.rooms):
            out[r.contains(p) & (out < 0)] = i
        return out


def _box(x0: float, y0: float, x1: float, y1: float) -> FloatArray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _wall(a0: float, a1: float, at: float, t: float, doors: list[tuple[float, float]], axis: str) -> list[FloatArray]:
    """Boxes of a wall from ``a0`` to ``a1`` along ``axis`` centred on ``at`` across it, ``t`` thick, with
    gaps (centre, width) along it."""
    out, a = [], a0
    for c, w in sorted(doors):
        if c - w / 2 > a:
            out.append((a, c - w / 2))
        a = c + w / 2
    if a1 > a:
        out.append((a, a1))
    if axis == "x":
        return [_box(s, at - t / 2, e, at + t / 2) for s, e in out]
    return [_box(at - t / 2, s, at + t / 2, e) for s, e in out]


def _widths(rng: np.random.Generator, total: float, k: int, minimum: float) -> np.ndarray:
    return minimum + (total - k * minimum) * rng.dirichlet(np.ones(k))


def office_floor(rng: np.random.Generator, name: str) -> tuple[World, OfficeLayout]:
    """One floor from ``rng``: clear size W x H with W in [15, 20] m and H in [10, 13] m, centred on the
    origin; a corridor 1.4-2.0 m wide; 3-5 rooms per side of at least 3 m; doors 0.6-1.0 m (one of them
    exactly 0.6 m); each divider has a door with probability 0.35; 0-2 furniture boxes per room."""
    w_m, h_m = float(rng.uniform(15.0, 20.0)), float(rng.uniform(10.0, 13.0))
    hx, hy, t, wt = w_m / 2, h_m / 2, OUTER_WALL_M, INNER_WALL_M
    polys = [
        _box(-hx - t, -hy - t, hx + t, -hy),
        _box(-hx - t, hy, hx + t, hy + t),
        _box(-hx - t, -hy, -hx, hy),
        _box(hx, -hy, hx + t, hy),
    ]
    cw = float(rng.uniform(1.4, 2.0))
    yc = float(rng.uniform(-hy + 3.5 + cw / 2, hy - 3.5 - cw / 2))
    corridor = Rect(-hx, yc - cw / 2, hx, yc + cw / 2)
    rooms: list[Rect] = [corridor]
    doors: list[Door] = []
    for side in (1, -1):
        wall_y = yc + side * (cw / 2 + wt / 2)
        k = int(rng.integers(3, min(5, int(w_m // MIN_ROOM_WIDTH_M)) + 1))
        edges = -hx + np.concatenate([[0.0], np.cumsum(_widths(rng, w_m, k, MIN_ROOM_WIDTH_M))])
        edges[-1] = hx
        room_y0, room_y1 = (wall_y + wt / 2, hy) if side > 0 else (-hy, wall_y - wt / 2)
        gaps: list[tuple[float, float]] = []
        for i in range(k):
            x0 = edges[i] + (wt / 2 if i > 0 else 0.0)
            x1 = edges[i + 1] - (wt / 2 if i < k - 1 else 0.0)
            rooms.append(Rect(float(x0), float(room_y0), float(x1), float(room_y1)))
            dw = float(rng.uniform(MIN_DOOR_M, MAX_DOOR_M))
            dx = float(rng.uniform(x0 + 0.3 + dw / 2, x1 - 0.3 - dw / 2))
            gaps.append((dx, dw))
            doors.append(Door(dx, float(wall_y), dw, "x"))
        polys += _wall(-hx, hx, wall_y, wt, gaps, "x")
        for i in range(1, k):  # dividers, from the corridor wall to the outer wall
            d_gaps: list[tuple[float, float]] = []
            if rng.random() < 0.35:
                dw = float(rng.uniform(MIN_DOOR_M, MAX_DOOR_M))
                lo, hi = min(room_y0, room_y1), max(room_y0, room_y1)
                dy = float(rng.uniform(lo + 0.5 + dw / 2, hi - 0.5 - dw / 2))
                d_gaps.append((dy, dw))
                doors.append(Door(float(edges[i]), dy, dw, "y"))
            polys += _wall(min(room_y0, room_y1), max(room_y0, room_y1), float(edges[i]), wt, d_gaps, "y")
    # one doorway of every floor is the narrowest allowed: rebuild the walls with that door narrowed
    j = int(rng.integers(len(doors)))
    narrow = doors[j]
    doors[j] = Door(narrow.x, narrow.y, MIN_DOOR_M, narrow.axis)
    polys = _narrow(polys, narrow, MIN_DOOR_M, wt)
    polys += _furniture(rng, rooms[1:], doors)
    layout = OfficeLayout(tuple(rooms), tuple(doors), (w_m, h_m))
    world = World(
        name,
        tuple(polys),
        np.zeros((0, 3)),
        bounds=(-hx - t, -hy - t, hx + t, hy + t),
        default_start=(float(rooms[1].x0 + 1.0), float(rooms[1].y0 + 1.0), 0.0),
    )
    return world, layout


def _narrow(polys: list[FloatArray], door: Door, width_m: float, wt: float) -> list[FloatArray]:
    """Close ``door`` down to ``width_m`` by adding wall pieces on both sides of the new gap."""
    extra = (door.width_m - width_m) / 2
    if extra <= 0:
        return polys
    if door.axis == "x":
        left = _box(door.x - door.width_m / 2, door.y - wt / 2, door.x - width_m / 2, door.y + wt / 2)
        right = _box(door.x + width_m / 2, door.y - wt / 2, door.x + door.width_m / 2, door.y + wt / 2)
    else:
        left = _box(door.x - wt / 2, door.y - door.width_m / 2, door.x + wt / 2, door.y - width_m / 2)
        right = _box(door.x - wt / 2, door.y + width_m / 2, door.x + wt / 2, door.y + door.width_m / 2)
    return [*polys, left, right]


def _furniture(rng: np.random.Generator, rooms: list[Rect], doors: list[Door]) -> list[FloatArray]:
    """0-2 boxes per room (desks 1.2-1.6 x 0.6-0.8 m, cabinets 0.4-0.6 x 0.8-1.2 m) pushed against one of
    the room's walls, at least FURNITURE_DOOR_CLEARANCE_M from every door and 0.6 m from each other."""
    out: list[FloatArray] = []
    centres = np.array([[d.x, d.y] for d in doors])
    for room in rooms:
        placed: list[tuple[float, float, float, float]] = []
        for _ in range(int(rng.integers(0, 3))):
            for _try in range(20):
                if rng.random() < 0.5:
                    a, b = rng.uniform(1.2, 1.6), rng.uniform(0.6, 0.8)
                else:
                    a, b = rng.uniform(0.4, 0.6), rng.uniform(0.8, 1.2)
                wall = int(rng.integers(4))  # 0 south, 1 north, 2 west, 3 east
                if wall < 2:
                    sx, sy = a, b
                    x0 = rng.uniform(room.x0, room.x1 - sx)
                    y0 = room.y0 if wall == 0 else room.y1 - sy
                else:
                    sx, sy = b, a
                    y0 = rng.uniform(room.y0, room.y1 - sy)
                    x0 = room.x0 if wall == 2 else room.x1 - sx
                box = (float(x0), float(y0), float(x0 + sx), float(y0 + sy))
                if box[2] > room.x1 or box[3] > room.y1:
                    continue
                near = np.clip(centres, [box[0], box[1]], [box[2], box[3]])
                if np.any(np.hypot(*(near - centres).T) < FURNITURE_DOOR_CLEARANCE_M):
                    continue
                if any(_gap(box, o) < 0.6 for o in placed):
                    continue
                placed.append(box)
                out.append(_box(*box))
                break
    return out


def _gap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    """Euclidean distance between two axis-aligned boxes (0 when they overlap)."""
    dx = max(0.0, max(a[0], b[0]) - min(a[2], b[2]))
    dy = max(0.0, max(a[1], b[1]) - min(a[3], b[3]))
    return float(np.hypot(dx, dy))
