"""The scenario suite: five named, versioned families and their fixed seed ranges.

| family | worlds | start -> goal | max steps (5 Hz) | map given |
|---|---|---|---|---|
| ``office`` | seeded floors >= 15 x 10 m, corridor, doors 0.6-1.0 m | room -> another room, path 10-30 m | 2500 | yes |
| ``clutter`` | 6-9 x 5-7 m rooms, boxes, tables on 2.2-3.0 cm legs, 0-2 pillars | path 3-15 m | 1500 | yes |
| ``unknown`` | office floors | room -> another room, path 8-25 m, goal occluded from the start | 3000 | no |
| ``tb3`` | even seeds turtlebot3_world, odd seeds ``random-<seed>`` | inside the arena, >= 1 m apart | 600 | yes |
| ``crowd`` | 8-12 x 6-9 m halls, 4-8 walking pedestrians (the simulators walk them) | path 5-15 m | 1500 | yes |

Held-out (``test``) seeds are [9000, 10000) in every family and training seeds [0, 9000); for ``tb3`` this
keeps ``navgym compare``'s held-out ``random-9000`` on out of training. The path length is the shortest
collision-free length with the robot's 0.105 m inflation (:func:`navgym.scenarios.paths.shortest_path_m`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from navgym.constants import LANDMARK_RADIUS_M
from navgym.planners import Costmap
from navgym.scenarios.base import Episode, EpisodeSettings, Scenario, SeedRange, episode_rng
from navgym.scenarios.clutter import clutter_room
from navgym.scenarios.crowd import sample_pedestrians
from navgym.scenarios.office import OfficeLayout, office_floor
from navgym.scenarios.paths import geodesic_from, world_costmap
from navgym.scenarios.sampling import Sampled, sample_start_goal
from navgym.worlds.catalog import make_world
from navgym.worlds.world import FloatArray, World

TEST_SEEDS = SeedRange(9000, 10000)
TRAIN_SEEDS = SeedRange(0, 9000)
OFFICE_PATH_M = (10.0, 30.0)
UNKNOWN_PATH_M = (8.0, 25.0)
CLUTTER_PATH_M = (3.0, 15.0)
CROWD_PATH_M = (5.0, 15.0)
_ATTEMPTS = 20  # worlds drawn per seed before giving up (each retry is itself seeded)


def _episode(
    family: str, version: int, seed: int, world: World, s: Sampled, settings: EpisodeSettings, **extras: object
) -> Episode:
    world = dataclasses.replace(world, default_start=(float(s.start[0]), float(s.start[1]), float(s.start[2])))
    return Episode(family, version, seed, world, s.start, s.goal, s.path_length_m, settings, dict(extras))


def _other_room(layout: OfficeLayout) -> tuple[Callable[[FloatArray], np.ndarray], Callable[..., np.ndarray]]:
    def start_ok(xy: FloatArray) -> np.ndarray:
        return layout.room_of(xy) >= 1

    def goal_ok(start: FloatArray, xy: FloatArray) -> np.ndarray:
        room = layout.room_of(xy)
        return (room >= 1) & (room != layout.room_of(start[None, :2])[0])

    return start_ok, goal_ok


def _fail(family: str, seed: int) -> RuntimeError:
    return RuntimeError(f"{family}: no episode satisfied the constraints for seed {seed} in {_ATTEMPTS} worlds")


OFFICE_SETTINGS = EpisodeSettings(max_steps=2500)


def office_episode(seed: int) -> Episode:
    for attempt in range(_ATTEMPTS):
        rng = episode_rng("office", seed, attempt)
        world, layout = office_floor(rng, f"office-v1-{seed}")
        start_ok, goal_ok = _other_room(layout)
        s = sample_start_goal(world, rng, OFFICE_PATH_M, start_ok=start_ok, goal_ok=goal_ok)
        if s is not None:
            return _episode("office", 1, seed, world, s, OFFICE_SETTINGS, layout=layout)
    raise _fail("office", seed)


UNKNOWN_SETTINGS = EpisodeSettings(max_steps=3000, map_given=False)


def goal_hidden(world: World, start_xy: FloatArray, goal_xy: FloatArray, radius_m: float) -> bool:
    """True when neither the goal nor any of 8 points ``radius_m`` around it is in line of sight of the start
    (so the first scan sees no part of the goal area)."""
    a = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
    pts = np.vstack([goal_xy[None, :2], goal_xy[None, :2] + radius_m * np.column_stack([np.cos(a), np.sin(a)])])
    d = pts - np.asarray(start_xy, dtype=np.float64)[None, :2]
    dist = np.hypot(d[:, 0], d[:, 1])
    hit = world.ray_cast(
        (float(start_xy[0]), float(start_xy[1])), np.arctan2(d[:, 1], d[:, 0]), float(dist.max()) + 1.0
    )
    return bool(np.all(hit < dist))


def unknown_episode(seed: int) -> Episode:
    for attempt in range(_ATTEMPTS):
        rng = episode_rng("unknown", seed, attempt)
        world, layout = office_floor(rng, f"unknown-v1-{seed}")
        start_ok, in_other_room = _other_room(layout)

        def goal_ok(start: FloatArray, xy: FloatArray, world: World = world, f: Callable = in_other_room) -> np.ndarray:
            ok = f(start, xy)
            d = xy - start[None, :2]
            dist = np.hypot(d[:, 0], d[:, 1])
            hit = world.ray_cast(
                (float(start[0]), float(start[1])), np.arctan2(d[:, 1], d[:, 0]), float(dist.max(initial=0.0)) + 1.0
            )
            return ok & (hit < dist)  # the goal centre is occluded (exact ray cast)

        s = sample_start_goal(world, rng, UNKNOWN_PATH_M, start_ok=start_ok, goal_ok=goal_ok)
        if s is not None and goal_hidden(world, s.start, s.goal, UNKNOWN_SETTINGS.goal_tolerance_m):
            return _episode("unknown", 1, seed, world, s, UNKNOWN_SETTINGS, layout=layout)
    raise _fail("unknown", seed)


CLUTTER_SETTINGS = EpisodeSettings(max_steps=1500)
# v2: the raster marks every cell a thin table leg touches (v1's cell-centre raster missed legs, so a start
# could lie 0.08 m from one and NavEnv refused it, e.g. seed 9004) and start/goal keep the robot's radius of
# exact clearance
CLUTTER_VERSION = 2


def clutter_episode(seed: int) -> Episode:
    for attempt in range(_ATTEMPTS):
        rng = episode_rng("clutter", seed, attempt)
        world, parts = clutter_room(rng, f"clutter-v{CLUTTER_VERSION}-{seed}")

        def goal_ok(start: FloatArray, xy: FloatArray) -> np.ndarray:
            return np.hypot(xy[:, 0] - start[0], xy[:, 1] - start[1]) >= CLUTTER_PATH_M[0]

        s = sample_start_goal(world, rng, CLUTTER_PATH_M, goal_ok=goal_ok)
        if s is not None:
            return _episode("clutter", CLUTTER_VERSION, seed, world, s, CLUTTER_SETTINGS, **parts)
    raise _fail("clutter", seed)


TB3_SETTINGS = EpisodeSettings(max_steps=600)
ARENA_SEARCH_M = 0.5  # how far from the default start the arena's seed cell may lie


def arena_seed_xy(cm: Costmap, xy: Sequence[float] | FloatArray) -> FloatArray:
    """``xy`` when its costmap cell is free, else the centre of the nearest free cell within ``ARENA_SEARCH_M``.

    A catalog room only guarantees its default start the robot's radius of exact clearance (``random-103``:
    0.121 m from an interior wall), which the 5 cm raster's inflation can cover; the geodesic field from a
    blocked cell is empty and every draw of that seed failed. ValueError when no free cell is that near."""
    p = np.asarray(xy, dtype=np.float64)[:2]
    rc = cm.world_to_cell(p)
    if cm.in_bounds(rc) and cm.free[rc[0], rc[1]]:
        return p
    cells = np.argwhere(cm.free)
    if len(cells) == 0:
        raise ValueError("the costmap has no free cell")
    centres = cm.cell_to_world(cells)
    d = np.hypot(centres[:, 0] - p[0], centres[:, 1] - p[1])
    k = int(np.argmin(d))
    if d[k] > ARENA_SEARCH_M:
        raise ValueError(f"no free cell within {ARENA_SEARCH_M} m of {tuple(p)} (nearest {d[k]:.2f} m)")
    return np.asarray(centres[k], dtype=np.float64)


def tb3_episode(seed: int) -> Episode:
    """Even seeds: turtlebot3_world; odd seeds: ``random-<seed>`` (the catalog's 5 m rooms, 8 pillars).

    Start and goal lie in the free-space component of the world's default start, at least 1 m apart: in
    turtlebot3_world the corners of the bounding box outside the hexagonal wall are free space too, and a
    sampler over the whole raster can start the robot there, outside the arena."""
    world = make_world("turtlebot3_world") if seed % 2 == 0 else make_world(f"random-{seed}")
    cm = world_costmap(world)
    arena = np.isfinite(geodesic_from(cm, arena_seed_xy(cm, world.default_start[:2])))

    def start_ok(xy: FloatArray) -> np.ndarray:
        rc = cm.world_to_cell(xy)
        return arena[rc[:, 0], rc[:, 1]]

    def goal_ok(start: FloatArray, xy: FloatArray) -> np.ndarray:
        return np.hypot(xy[:, 0] - start[0], xy[:, 1] - start[1]) >= 1.0

    for attempt in range(_ATTEMPTS):
        s = sample_start_goal(
            world, episode_rng("tb3", seed, attempt), (1.0, 1e3), start_ok=start_ok, goal_ok=goal_ok, costmap=cm
        )
        if s is not None:
            return _episode("tb3", 1, seed, world, s, TB3_SETTINGS)
    raise _fail("tb3", seed)


CROWD_SETTINGS = EpisodeSettings(max_steps=1500)


def hall(rng: np.random.Generator, name: str) -> World:
    """A W x H hall (W in [8, 12] m, H in [6, 9] m) with 2-4 boxes (0.4-1.2 m) and 0-2 pillars."""
    w_m, h_m = float(rng.uniform(8.0, 12.0)), float(rng.uniform(6.0, 9.0))
    hx, hy, t = w_m / 2, h_m / 2, 0.15

    def box(x0: float, y0: float, x1: float, y1: float) -> FloatArray:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)

    polys = [box(-hx - t, -hy - t, hx + t, -hy), box(-hx - t, hy, hx + t, hy + t)]
    polys += [box(-hx - t, -hy, -hx, hy), box(hx, -hy, hx + t, hy)]
    for _ in range(int(rng.integers(2, 5))):
        sx, sy = rng.uniform(0.4, 1.2, size=2)
        x0, y0 = rng.uniform(-hx + 1.0, hx - 1.0 - sx), rng.uniform(-hy + 1.0, hy - 1.0 - sy)
        polys.append(box(float(x0), float(y0), float(x0 + sx), float(y0 + sy)))
    n_p = int(rng.integers(0, 3))
    cyl = np.column_stack(
        [rng.uniform(-hx + 1.0, hx - 1.0, n_p), rng.uniform(-hy + 1.0, hy - 1.0, n_p), np.full(n_p, LANDMARK_RADIUS_M)]
    )
    return World(name, tuple(polys), cyl, bounds=(-hx - t, -hy - t, hx + t, hy + t))


def crowd_episode(seed: int) -> Episode:
    """A hall episode with ``extras["pedestrians"]``: 4-8 :class:`~navgym.scenarios.crowd.Pedestrian` loops,
    none within 1 m of the start at t = 0. The world holds the static obstacles only."""
    for attempt in range(_ATTEMPTS):
        rng = episode_rng("crowd", seed, attempt)
        world = hall(rng, f"crowd-v1-{seed}")
        s = sample_start_goal(world, rng, CROWD_PATH_M)
        if s is None:
            continue
        peds = sample_pedestrians(world, rng, int(rng.integers(4, 9)), keep_clear_xy=[s.start[:2]])
        if len(peds) >= 4:
            return _episode("crowd", 1, seed, world, s, CROWD_SETTINGS, pedestrians=peds)
    raise _fail("crowd", seed)


# interior size W x H [m] of each family's worlds (outer walls excluded), as the generators draw them; the
# tests check every generated world against it
WORLD_SIZE_M: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "office": ((15.0, 20.0), (10.0, 13.0)),
    "clutter": ((6.0, 9.0), (5.0, 7.0)),
    "unknown": ((15.0, 20.0), (10.0, 13.0)),
    "tb3": ((5.0, 7.7), (5.0, 5.5)),  # random-<seed>: 5 x 5 m; turtlebot3_world: its 7.7 x 5.4 m hexagon's box
    "crowd": ((8.0, 12.0), (6.0, 9.0)),
}


def _size_text(name: str) -> str:
    (w0, w1), (h0, h1) = WORLD_SIZE_M[name]
    return f"{w0:g}-{w1:g} x {h0:g}-{h1:g} m"


def _scenario(
    name: str, desc: str, settings: EpisodeSettings, gen: Callable[[int], Episode], version: int = 1
) -> Scenario:
    return Scenario(name, version, desc, settings, TEST_SEEDS, TRAIN_SEEDS, gen)


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        _scenario(
            "office", "multi-room floors >= 15 x 10 m, doors >= 0.6 m, paths 10-30 m", OFFICE_SETTINGS, office_episode
        ),
        _scenario(
            "clutter",
            "rooms of boxes, thin-legged tables, few pillars",
            CLUTTER_SETTINGS,
            clutter_episode,
            CLUTTER_VERSION,
        ),
        _scenario(
            "unknown", "office floors, no map given, goal occluded at the start", UNKNOWN_SETTINGS, unknown_episode
        ),
        _scenario("tb3", "turtlebot3_world and 5 m random rooms (continuity)", TB3_SETTINGS, tb3_episode),
        _scenario("crowd", "halls with walking pedestrians (reset option pedestrians)", CROWD_SETTINGS, crowd_episode),
    )
}


def list_scenarios() -> tuple[str, ...]:
    """The suite's family names, in table order."""
    return tuple(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """A family by name; ValueError naming the known ones otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {list(SCENARIOS)}")
    return SCENARIOS[name]


def describe() -> list[dict[str, object]]:
    """One row per family (for ``navgym scenarios``): name, version, world size, seed ranges, step budget,
    sensing, map, goal tolerance."""
    return [
        {
            "name": s.name,
            "version": s.version,
            "description": s.description,
            "world_size": _size_text(s.name),
            "test_seeds": f"[{s.test_seeds.start}, {s.test_seeds.stop})",
            "train_seeds": f"[{s.train_seeds.start}, {s.train_seeds.stop})",
            "max_steps": s.settings.max_steps,
            "sensing": s.settings.sensing,
            "map_given": s.settings.map_given,
            "goal_tolerance_m": s.settings.goal_tolerance_m,
        }
        for s in SCENARIOS.values()
    ]
