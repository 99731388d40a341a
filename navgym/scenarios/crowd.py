"""The crowd family's walkers: seeded pedestrian loops in a world, and the world with them frozen at ``t``.

The motion model itself (:class:`Pedestrian`, :func:`positions_at`, :func:`trajectories`) lives in
:mod:`navgym.worlds.pedestrians`, where both simulators read it (they move the walkers with sim time, the
lidar sees them and a contact is a collision: pass ``options={"pedestrians": ...}`` to a simulated
backend's or NavEnv's reset); it is re-exported here. :func:`world_at` is the static world plus every
pedestrian as a cylinder at time ``t``, for a scorer or a renderer.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from navgym.scenarios.paths import segment_clearance_m
from navgym.worlds.pedestrians import PERSON_RADIUS_M, SPEED_RANGE_MPS, Pedestrian, positions_at, trajectories
from navgym.worlds.world import FloatArray, World

__all__ = [
    "PERSON_RADIUS_M",
    "SPEED_RANGE_MPS",
    "Pedestrian",
    "positions_at",
    "sample_pedestrians",
    "trajectories",
    "world_at",
]


def world_at(world: World, pedestrians: Sequence[Pedestrian], t_s: float) -> World:
    """``world`` with every pedestrian added as a cylinder at its position at ``t_s``."""
    xy = positions_at(pedestrians, t_s)
    r = np.array([p.radius_m for p in pedestrians]).reshape(-1, 1)
    cyl = np.vstack([world.cylinders, np.hstack([xy, r])]) if len(xy) else world.cylinders
    return dataclasses.replace(world, cylinders=cyl)


def sample_pedestrians(
    world: World,
    rng: np.random.Generator,
    n: int,
    keep_clear_xy: Sequence[FloatArray] = (),
    keep_clear_m: float = 1.0,
) -> tuple[Pedestrian, ...]:
    """``n`` pedestrians on loops of 3-5 waypoints whose every leg keeps ``radius + 0.05`` m from the static
    world, speeds uniform in SPEED_RANGE_MPS, random phase; at t = 0 each is at least ``keep_clear_m`` from
    the points ``keep_clear_xy`` (the robot's start). Fewer than ``n`` when the room cannot hold them."""
    xmin, ymin, xmax, ymax = world.bounds
    need = PERSON_RADIUS_M + 0.05
    out: list[Pedestrian] = []
    clear = [np.asarray(c, dtype=np.float64)[:2] for c in keep_clear_xy]
    for _ in range(n):
        for _try in range(30):
            k = int(rng.integers(3, 6))
            wp = np.column_stack([rng.uniform(xmin + need, xmax - need, k), rng.uniform(ymin + need, ymax - need, k)])
            if np.any(world.clearance(wp) < need):
                continue
            legs = zip(wp, np.roll(wp, -1, axis=0), strict=True)
            if any(np.hypot(*(b - a)) < 0.5 or segment_clearance_m(world, a, b) < need for a, b in legs):
                continue
            p = Pedestrian(wp, float(rng.uniform(*SPEED_RANGE_MPS)), PERSON_RADIUS_M, 0.0)
            p = dataclasses.replace(p, phase_m=float(rng.uniform(0.0, p.loop_length_m)))
            at0 = positions_at([p], 0.0)[0]
            if any(np.hypot(*(at0 - c)) < keep_clear_m for c in clear):
                continue
            out.append(p)
            break
    return tuple(out)
