"""The built-in worlds, plus start/goal sampling that guarantees reachability.

By name (:func:`make_world`): ``turtlebot3_world`` (Gazebo's arena, 9 pillars), ``stage`` (the 4.7 m
DQN square with 4 cylinders), ``office`` (a 12 x 8 m floor of six rooms off a corridor, no pillars:
walls, doors and corners for scan matching), seeded ``random`` rooms (``random-<seed>``, and
``random-<seed>-p<k>`` with k pillars, k = 0 allowed), and ``<name>-nopillars`` for turtlebot3_world
and stage with every cylinder removed (the same walls, nothing for a landmark detector)."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from navgym.constants import LANDMARK_RADIUS_M, ROBOT_RADIUS_M
from navgym.worlds.world import FloatArray, World

WORLD_NAMES = ("turtlebot3_world", "stage", "office", "random")
NO_PILLARS_SUFFIX = "-nopillars"


def _hexagon(cx: float, cy: float, circumradius: float) -> FloatArray:
    """Regular hexagon with vertices on +-x (as the Gazebo hexagon.dae)."""
    a = np.deg2rad(np.arange(6) * 60.0)
    return np.stack([cx + circumradius * np.cos(a), cy + circumradius * np.sin(a)], axis=1)


def _box(x0: float, y0: float, x1: float, y1: float) -> FloatArray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _ring(inner: FloatArray, outer: FloatArray) -> list[FloatArray]:
    """A polygonal ring split into one convex trapezoid per edge."""
    n = len(inner)
    return [np.array([inner[i], inner[(i + 1) % n], outer[(i + 1) % n], outer[i]]) for i in range(n)]


def turtlebot3_world() -> World:
    """Gazebo's ``turtlebot3_world``: hexagonal wall (inner circumradius 2.933 m), 9 pillars of radius
    0.15 m at {-1.1, 0, 1.1}^2, head block at (3.5, 0) and four hand/foot blocks at (+-1.8, +-2.7)."""
    polys = _ring(_hexagon(0.0, 0.0, 2.933), _hexagon(0.0, 0.0, 3.300))
    polys.append(_hexagon(3.5, 0.0, 1.173))
    for sx in (1.8, -1.8):
        for sy in (2.7, -2.7):
            polys.append(_hexagon(sx, sy, 0.8066))
    g = (-1.1, 0.0, 1.1)
    cyl = np.array([[x, y, LANDMARK_RADIUS_M] for x in g for y in g])
    return World(
        "turtlebot3_world",
        tuple(polys),
        cyl,
        bounds=(-3.3, -2.8575, 4.673, 2.8575),
        default_start=(-2.0, -0.5, 0.0),
        wall_height_m=1.0,
        cylinder_height_m=0.5,
    )


def stage_world() -> World:
    """The ROS 2 DQN stage 2 square: 4.70 m clear interior, walls 0.15 m thick, 4 cylinders at (+-1, +-1)."""
    h, t = 2.35, 0.15
    polys = [
        _box(-h - t, -h - t, h + t, -h),
        _box(-h - t, h, h + t, h + t),
        _box(-h - t, -h, -h, h),
        _box(h, -h, h + t, h),
    ]
    cyl = np.array([[sx, sy, LANDMARK_RADIUS_M] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)])
    return World("stage", tuple(polys), cyl, bounds=(-h - t, -h - t, h + t, h + t), default_start=(0.0, 0.0, 0.0))


def random_world(seed: int, *, n_cylinders: int = 8, n_walls: int = 3, size_m: float = 5.0) -> World:
    """A square room of side ``size_m`` with ``n_cylinders`` landmark-radius pillars and ``n_walls``
    interior wall segments, placed from ``seed`` so that pillars stay >= 0.7 m apart (a robot fits
    between them) and the free space around the default start stays connected to most of the room."""
    if n_cylinders < 0 or n_walls < 0 or size_m < 2.0:
        raise ValueError(f"need n_cylinders>=0, n_walls>=0, size_m>=2, got {n_cylinders}, {n_walls}, {size_m}")
    rng = np.random.default_rng(seed)
    h, t = size_m / 2.0, 0.15
    polys = [
        _box(-h - t, -h - t, h + t, -h),
        _box(-h - t, h, h + t, h + t),
        _box(-h - t, -h, -h, h),
        _box(h, -h, h + t, h),
    ]
    for _ in range(n_walls):
        length = rng.uniform(0.8, 0.35 * size_m)
        cx, cy = rng.uniform(-h + 0.9, h - 0.9, size=2)
        if rng.random() < 0.5:
            polys.append(_box(cx - length / 2, cy - 0.075, cx + length / 2, cy + 0.075))
        else:
            polys.append(_box(cx - 0.075, cy - length / 2, cx + 0.075, cy + length / 2))
    cyl: list[tuple[float, float, float]] = []
    base = World("tmp", tuple(polys), np.zeros((0, 3)), bounds=(-h - t, -h - t, h + t, h + t))
    tries = 0
    while len(cyl) < n_cylinders and tries < 2000:
        tries += 1
        x, y = rng.uniform(-h + 0.5, h - 0.5, size=2)
        if np.hypot(x, y) < 0.6:  # keep the default start clear
            continue
        if any(np.hypot(x - c[0], y - c[1]) < 0.7 + 2 * LANDMARK_RADIUS_M for c in cyl):
            continue
        if base.clearance(np.array([[x, y]]))[0] < LANDMARK_RADIUS_M + 0.45:
            continue
        cyl.append((float(x), float(y), LANDMARK_RADIUS_M))
    start = (0.0, 0.0, float(rng.uniform(-np.pi, np.pi)))
    world = World(
        f"random-{seed}" if n_cylinders == 8 else f"random-{seed}-p{n_cylinders}",
        tuple(polys),
        np.array(cyl).reshape(-1, 3),
        bounds=(-h - t, -h - t, h + t, h + t),
        default_start=start,
    )
    if not world.is_free(start[:2], ROBOT_RADIUS_M):
        # an interior wall landed on the start: move it by reseeding deterministically
        moved = random_world(seed + 1_000_003, n_cylinders=n_cylinders, n_walls=n_walls, size_m=size_m)
        return dataclasses.replace(moved, name=world.name)  # named as asked for
    return world


def _wall_x(x0: float, x1: float, y: float, t: float, doors: tuple[tuple[float, float], ...] = ()) -> list[FloatArray]:
    """A wall along x from x0 to x1 centred on y, ``t`` thick, with door gaps (centre x, width)."""
    out, a = [], x0
    for c, w in sorted(doors):
        if c - w / 2 > a:
            out.append(_box(a, y - t / 2, c - w / 2, y + t / 2))
        a = c + w / 2
    if x1 > a:
        out.append(_box(a, y - t / 2, x1, y + t / 2))
    return out


def _wall_y(y0: float, y1: float, x: float, t: float, doors: tuple[tuple[float, float], ...] = ()) -> list[FloatArray]:
    """A wall along y from y0 to y1 centred on x, ``t`` thick, with door gaps (centre y, width)."""
    return [b[:, ::-1].copy() for b in _wall_x(y0, y1, x, t, doors)]  # (along, across) -> (x, y)


OFFICE_DOOR_M = 0.9  # door width (a common interior door leaf is 0.8-0.9 m)


def office_world() -> World:
    """A small office floor, 12 x 8 m inside 0.15 m outer walls, no pillars: a 1.6 m corridor along
    y = 0 with three rooms north (dividers at x = -2, 2) and three south (dividers at x = -1, 3, offset
    so that the floor is not symmetric), each entered by a 0.9 m door from the corridor, a second door
    between the two western north rooms (a loop), and three furniture blocks. Interior walls are 0.1 m."""
    hx, hy, t, w, d = 6.0, 4.0, 0.15, 0.1, OFFICE_DOOR_M
    polys = [
        _box(-hx - t, -hy - t, hx + t, -hy),
        _box(-hx - t, hy, hx + t, hy + t),
        _box(-hx - t, -hy, -hx, hy),
        _box(hx, -hy, hx + t, hy),
    ]
    cy = 0.8 + w / 2  # corridor walls at y = +-0.85 (clear corridor |y| < 0.8)
    polys += _wall_x(-hx, hx, cy, w, ((-4.0, d), (0.5, d), (4.5, d)))
    polys += _wall_x(-hx, hx, -cy, w, ((-3.5, d), (1.2, d), (4.8, d)))
    polys += _wall_y(cy, hy, -2.0, w, ((3.0, d),))
    polys += _wall_y(cy, hy, 2.0, w)
    polys += _wall_y(-hy, -cy, -1.0, w)
    polys += _wall_y(-hy, -cy, 3.0, w)
    polys += [
        _box(3.5, 2.6, 4.7, 3.4),  # a desk in the north-east room
        _box(-5.9, -3.9, -5.3, -2.5),  # a cabinet against the west wall, south-west room
        _box(0.0, -3.0, 1.5, -2.2),  # a table in the south-middle room
    ]
    return World(
        "office",
        tuple(polys),
        np.zeros((0, 3)),
        bounds=(-hx - t, -hy - t, hx + t, hy + t),
        default_start=(-5.0, 0.0, 0.0),
    )


def without_pillars(world: World) -> World:
    """``world`` with every cylinder removed, named ``<name>-nopillars``."""
    return World(
        world.name + NO_PILLARS_SUFFIX,
        world.polygons,
        np.zeros((0, 3)),
        bounds=world.bounds,
        default_start=world.default_start,
        wall_height_m=world.wall_height_m,
        cylinder_height_m=world.cylinder_height_m,
    )


def _parse_random(rest: str) -> tuple[int, int | None] | None:
    """'<seed>' or '<seed>-p<k>' -> (seed, k or None); None when it is neither."""
    seed, sep, pillars = rest.partition("-p")
    if not seed.isdigit() or (sep and not pillars.isdigit()):
        return None
    return int(seed), (int(pillars) if sep else None)


def make_world(name: str, seed: int = 0) -> World:
    """A world by name: ``turtlebot3_world``, ``stage``, ``office``, ``random`` (uses ``seed``),
    ``random-<seed>``, ``random-<seed>-p<k>``, or ``turtlebot3_world-nopillars`` / ``stage-nopillars``.

    ``random-<seed>-p<k>`` is ``random-<seed>`` (same walls and start) keeping its first k pillars, for
    k up to the 8 it has (k = 0: none); a larger k places up to k pillars in a room drawn for that count.
    ``map:path/to/map.yaml`` builds a world from a map_server map (:mod:`navgym.worlds.from_map`)."""
    if name.startswith("map:"):
        from navgym.worlds.from_map import world_from_map

        return world_from_map(name)
    if name == "turtlebot3_world":
        return turtlebot3_world()
    if name == "stage":
        return stage_world()
    if name == "office":
        return office_world()
    if name == "random":
        return random_world(seed)
    if name.endswith(NO_PILLARS_SUFFIX) and name[: -len(NO_PILLARS_SUFFIX)] in ("turtlebot3_world", "stage"):
        return without_pillars(make_world(name[: -len(NO_PILLARS_SUFFIX)]))
    if name.startswith("random-") and (parsed := _parse_random(name[7:])) is not None:
        s, k = parsed
        base = random_world(s)
        if k is None:
            return base
        if k <= len(base.cylinders):  # the same room, walls and start as random-<seed>: a paired comparison
            return dataclasses.replace(base, name=f"random-{s}-p{k}", cylinders=base.cylinders[:k].copy())
        return random_world(s, n_cylinders=k)
    raise ValueError(
        f"unknown world {name!r}; choose one of {WORLD_NAMES}, 'random-<seed>', 'random-<seed>-p<pillars>', "
        f"'turtlebot3_world{NO_PILLARS_SUFFIX}', 'stage{NO_PILLARS_SUFFIX}' or 'map:path/to/map.yaml'"
    )


def free_space_mask(
    world: World, resolution_m: float = 0.05, margin_m: float = ROBOT_RADIUS_M
) -> tuple[np.ndarray, tuple[float, float]]:
    """Cells whose centre is at least ``margin_m`` from every obstacle (configuration space).

    Cached on the (immutable) world per (resolution, margin); treat the returned mask as read-only."""
    free, origin, _labels = _free_space(world, resolution_m, margin_m)
    return free, origin


def _free_space(
    world: World, resolution_m: float, margin_m: float
) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
    cache = world.__dict__.setdefault("_free_space_cache", {})
    key = (float(resolution_m), float(margin_m))
    if key not in cache:
        occ, origin = world.raster(resolution_m)
        dist = ndimage.distance_transform_edt(~occ) * resolution_m
        free = dist > margin_m
        labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
        free.setflags(write=False)
        labels.setflags(write=False)
        cache[key] = (free, origin, labels)
    return cache[key]


def sample_start_goal(
    world: World,
    rng: np.random.Generator,
    *,
    min_distance_m: float = 1.0,
    margin_m: float = ROBOT_RADIUS_M + 0.1,
    resolution_m: float = 0.05,
    start: tuple[float, float, float] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """A start pose and a goal (x, y) in the same connected free-space component, at least
    ``min_distance_m`` apart. ``start`` fixes the start; otherwise it is sampled too."""
    free, origin, labels = _free_space(world, resolution_m, margin_m)
    cells = np.argwhere(free)
    if len(cells) == 0:
        raise ValueError(f"world {world.name!r} has no free cell with margin {margin_m} m")
    if start is None:  # sample in the world's arena: the free component of its default start (a bounding box
        # corner outside turtlebot3_world's hexagon is free space too, but no part of the world)
        d = world.default_start
        r, c = int(np.floor((d[1] - origin[1]) / resolution_m)), int(np.floor((d[0] - origin[0]) / resolution_m))
        if 0 <= r < labels.shape[0] and 0 <= c < labels.shape[1] and labels[r, c] != 0:
            cells = np.argwhere(labels == labels[r, c])

    def centre(rc: np.ndarray) -> FloatArray:
        return np.array([origin[0] + (rc[1] + 0.5) * resolution_m, origin[1] + (rc[0] + 0.5) * resolution_m])

    for _ in range(1000):
        if start is None:
            s_rc = cells[rng.integers(len(cells))]
            s_xy = centre(s_rc)
            s = np.array([s_xy[0], s_xy[1], rng.uniform(-np.pi, np.pi)])
        else:
            s = np.asarray(start, dtype=np.float64)
            s_rc = np.floor(np.array([(s[1] - origin[1]), (s[0] - origin[0])]) / resolution_m).astype(np.int64)
            if not (0 <= s_rc[0] < labels.shape[0] and 0 <= s_rc[1] < labels.shape[1]):  # never wrap around
                xmin, ymin, xmax, ymax = world.bounds
                raise ValueError(
                    f"start {tuple(float(v) for v in s)} is outside {world.name!r} "
                    f"(x in [{xmin}, {xmax}], y in [{ymin}, {ymax}])"
                )
        lab = labels[s_rc[0], s_rc[1]]
        if lab == 0:
            if start is not None:
                raise ValueError(f"start {tuple(s)} is not in free space of {world.name!r}")
            continue
        same = np.argwhere(labels == lab)
        g = centre(same[rng.integers(len(same))])
        if np.hypot(*(g - s[:2])) >= min_distance_m:
            return s, g
    raise ValueError(f"could not sample a start/goal pair {min_distance_m} m apart in {world.name!r}")


def check_reachable(
    world: World,
    start: FloatArray,
    goal: FloatArray,
    *,
    tolerance_m: float,
    margin_m: float = ROBOT_RADIUS_M,
    resolution_m: float = 0.05,
) -> None:
    """ValueError unless ``start`` and ``goal`` lie inside the world's bounds, the goal is not inside an
    obstacle, and some cell within ``tolerance_m`` of the goal is in the start's free-space component (the
    robot's centre kept ``margin_m`` from obstacles): what an episode with this start and goal needs."""
    xmin, ymin, xmax, ymax = world.bounds
    for name, p in (("start", start), ("goal", goal)):
        x, y = float(p[0]), float(p[1])
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            raise ValueError(
                f"{name} ({x:.3f}, {y:.3f}) is outside {world.name!r}: x in [{xmin}, {xmax}], y in [{ymin}, {ymax}]"
            )
    if world.contains(np.asarray(goal, dtype=np.float64)[None, :2])[0]:
        raise ValueError(f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is inside an obstacle of {world.name!r}")
    _free, origin, labels = _free_space(world, resolution_m, margin_m)

    def cell(p: FloatArray) -> tuple[int, int]:
        return int(np.floor((p[1] - origin[1]) / resolution_m)), int(np.floor((p[0] - origin[0]) / resolution_m))

    r, c = cell(np.asarray(start, dtype=np.float64))
    lab = labels[r, c] if 0 <= r < labels.shape[0] and 0 <= c < labels.shape[1] else 0
    if lab == 0:
        return  # the start's own clearance is the backend's check (it names the distance); nothing to compare
    gr, gc = cell(np.asarray(goal, dtype=np.float64))
    k = int(np.ceil(tolerance_m / resolution_m))
    r0, r1, c0, c1 = max(gr - k, 0), min(gr + k + 1, labels.shape[0]), max(gc - k, 0), min(gc + k + 1, labels.shape[1])
    rr, cc = np.mgrid[r0:r1, c0:c1]
    near = (np.hypot(rr - gr, cc - gc) * resolution_m <= tolerance_m) & (labels[r0:r1, c0:c1] == lab)
    if not near.any():
        raise ValueError(
            f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is not reachable from start ({start[0]:.3f}, {start[1]:.3f}) "
            f"in {world.name!r}: no free cell within {tolerance_m} m of it connects to the start"
        )
