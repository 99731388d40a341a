"""Pedestrian loops and the pure position function (both simulators move them: tests/sim/test_pedestrians.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.scenarios import Pedestrian, get_scenario, positions_at, world_at
from navgym.scenarios.crowd import SPEED_RANGE_MPS, trajectories


def test_positions_walk_the_loop_at_the_stated_speed() -> None:
    p = Pedestrian(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]), speed_mps=0.5, phase_m=1.0)
    assert p.loop_length_m == pytest.approx(12.0)  # 4 + 3 + 5 back to the first waypoint
    assert np.allclose(positions_at([p], 0.0), [[1.0, 0.0]])
    assert np.allclose(positions_at([p], 4.0), [[3.0, 0.0]])  # 1 m + 0.5 m/s * 4 s
    assert np.allclose(positions_at([p], 8.0), [[4.0, 1.0]])  # round the corner at (4, 0)
    assert np.allclose(positions_at([p], 14.0 + 10.0), positions_at([p], 14.0 + 10.0 + p.period_s))
    back = positions_at([p], (12.0 - 1.0 - 2.5) / 0.5)[0]  # 2.5 m before the first waypoint on the closing leg
    assert np.allclose(back, [2.0, 1.5])
    t = np.linspace(0.0, 60.0, 601)
    step = np.linalg.norm(np.diff(trajectories([p], t)[0], axis=0), axis=1)
    assert np.all(step <= 0.5 * 0.1 + 1e-9) and np.median(step) == pytest.approx(0.05)


def test_bad_pedestrians_are_refused() -> None:
    with pytest.raises(ValueError, match="waypoints"):
        Pedestrian(np.zeros((1, 2)), 1.0)
    with pytest.raises(ValueError, match="differ"):
        Pedestrian(np.array([[0.0, 0.0], [0.0, 0.0]]), 1.0)
    with pytest.raises(ValueError, match="speed_mps"):
        Pedestrian(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.0)
    with pytest.raises(ValueError, match="t_s"):
        positions_at([], math.inf)


def test_crowd_episodes_have_people_sized_walkers_clear_of_the_walls() -> None:
    for ep in get_scenario("crowd").episodes("test", 3):
        peds = ep.extras["pedestrians"]
        assert 4 <= len(peds) <= 8
        assert all(SPEED_RANGE_MPS[0] <= p.speed_mps <= SPEED_RANGE_MPS[1] for p in peds)
        assert all(p.radius_m == 0.25 for p in peds)
        xy = trajectories(peds, np.linspace(0.0, 120.0, 241)).reshape(-1, 2)
        assert ep.world.clearance(xy).min() >= 0.25  # every walker stays clear of the static world
        at0 = positions_at(peds, 0.0)
        assert np.hypot(*(at0 - ep.start[:2]).T).min() >= 1.0
        moved = world_at(ep.world, peds, 3.0)
        assert len(moved.cylinders) == len(ep.world.cylinders) + len(peds)
        assert np.allclose(moved.cylinders[-len(peds) :, :2], positions_at(peds, 3.0))
