"""The planner agent's walker tracker: person-sized clusters tracked across scans with a constant-velocity
model, checked on scans ray-cast (World.ray_cast) through a world with a walker at known positions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.agents.walker_tracker import WalkerTracker, clusters
from navgym.constants import LIDAR_MAX_RANGE_M
from navgym.scenarios.crowd import world_at
from navgym.worlds import World
from navgym.worlds.pedestrians import Pedestrian, positions_at

ANGLES = np.deg2rad(np.arange(360.0))


def _world() -> World:
    wall = np.array([[-3.0, 2.0], [3.0, 2.0], [3.0, 2.2], [-3.0, 2.2]])  # a long wall: never a walker
    pillar = np.array([[1.5, -1.0, 0.1]])  # small and static: a candidate that never moves
    return World("w", (wall,), pillar, bounds=(-3.0, -3.0, 3.0, 3.0))


def _scan(world: World) -> np.ndarray:
    """Returns of a lidar at the origin, world frame, beam order."""
    r = world.ray_cast((0.0, 0.0), ANGLES, LIDAR_MAX_RANGE_M)
    ok = np.isfinite(r)
    return np.column_stack([r[ok] * np.cos(ANGLES[ok]), r[ok] * np.sin(ANGLES[ok])])


def test_clusters_keep_person_sized_groups_only() -> None:
    pts = _scan(world_at(_world(), [Pedestrian(np.array([[-1.0, -1.0], [1.0, -1.0]]), 0.5)], 0.0))
    c = clusters(pts, 0.2, 0.8)
    # the walker (its visible arc, centroid a little in front of its centre) and the pillar; not the wall
    assert len(c) == 2
    assert np.hypot(*(c - [-1.0, -1.0]).T).min() < 0.25 and np.hypot(*(c - [1.5, -1.0]).T).min() < 0.1
    ring = np.column_stack([np.cos(ANGLES), np.sin(ANGLES)]) * 0.3  # one cluster across beam 0, too big
    assert len(clusters(ring, 0.2, 0.8)) == 0


def test_a_walker_is_tracked_at_its_speed_and_predicted_ahead() -> None:
    ped = Pedestrian(np.array([[-2.0, -1.0], [2.0, -1.0]]), speed_mps=0.8)  # walks +x at 0.8 m/s, y = -1
    tracker = WalkerTracker(0.2)
    for k in range(8):
        tracker.update(_scan(world_at(_world(), [ped], 0.2 * k)))
    moving = tracker.moving()
    assert len(moving) == 1  # the walker; the pillar is tracked but still, the wall is not a candidate
    t = moving[0]
    assert t.v == pytest.approx([0.8, 0.0], abs=0.08)
    here = positions_at([ped], 0.2 * 7)[0]
    assert math.hypot(*(t.xy - here)) < 0.25
    pred = tracker.predicted(2.0)
    assert pred.shape == (11, 2)
    np.testing.assert_allclose(pred[-1], t.xy + 2.0 * t.v)
    tracker.update(np.zeros((0, 2)))  # not seen: dropped
    assert tracker.moving() == [] and tracker.predicted(2.0).shape == (0, 2)


def test_tracker_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="dt_s"):
        WalkerTracker(0.0)
    with pytest.raises(ValueError, match="alpha"):
        WalkerTracker(0.2, alpha=1.5)


def test_walker_prediction_settings_are_validated() -> None:
    from navgym.agents import PlannerAgentConfig

    assert PlannerAgentConfig().predict_walkers is False  # opt-in: it did not help on the crowd family
    with pytest.raises(ValueError, match="predict_walkers must be a bool"):
        PlannerAgentConfig(predict_walkers="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="predict_horizon_s"):
        PlannerAgentConfig(predict_horizon_s=-1.0)
