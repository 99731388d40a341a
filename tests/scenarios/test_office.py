"""Office floors: size, doorways measured on the world geometry, goals in other rooms, path lengths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import ROBOT_RADIUS_M
from navgym.scenarios import Episode
from navgym.scenarios.office import MIN_DOOR_M, OfficeLayout
from navgym.scenarios.paths import geodesic_from, shortest_path_m, world_costmap
from navgym.scenarios.suite import OFFICE_PATH_M
from navgym.worlds.catalog import check_reachable


def _gap_m(ep: Episode, x: float, y: float, axis: str) -> float:
    """Clear opening along the wall through (x, y), measured by two exact ray casts from the door centre."""
    angles = np.array([0.0, np.pi]) if axis == "x" else np.array([np.pi / 2, -np.pi / 2])
    return float(ep.world.ray_cast((x, y), angles, 50.0).sum())


def test_floors_are_at_least_15_by_10_m(episodes: dict[str, list[Episode]]) -> None:
    for ep in episodes["office"]:
        xmin, ymin, xmax, ymax = ep.world.bounds
        assert xmax - xmin - 2 * 0.15 >= 15.0 and ymax - ymin - 2 * 0.15 >= 10.0
        assert ep.world.ray_cast((ep.start[0], ep.start[1]), np.array([0.0, np.pi]), 100.0).sum() < xmax - xmin
        assert all(len(p) == 4 for p in ep.world.polygons)  # walls and furniture are boxes (convex)


def test_doorways_are_at_least_0_6_m_and_each_floor_has_one_that_narrow(episodes: dict[str, list[Episode]]) -> None:
    for ep in episodes["office"] + episodes["unknown"]:
        layout: OfficeLayout = ep.extras["layout"]
        gaps = [_gap_m(ep, d.x, d.y, d.axis) for d in layout.doors]
        for d, g in zip(layout.doors, gaps, strict=True):
            assert g == pytest.approx(d.width_m, abs=1e-9)  # the world has the opening the layout says
            assert g >= MIN_DOOR_M - 1e-9
        assert min(gaps) == pytest.approx(0.6, abs=1e-9)
        # a door is an opening through the wall: a ray across it at the centre passes the 0.1 m wall
        for d in layout.doors:
            across = np.array([np.pi / 2, -np.pi / 2]) if d.axis == "x" else np.array([0.0, np.pi])
            assert np.all(ep.world.ray_cast((d.x, d.y), across, 50.0) > 1.0)


def test_goals_are_in_another_room_at_10_to_30_m(episodes: dict[str, list[Episode]]) -> None:
    lo, hi = OFFICE_PATH_M
    assert (lo, hi) == (10.0, 30.0)
    for ep in episodes["office"]:
        layout: OfficeLayout = ep.extras["layout"]
        rs, rg = layout.room_of(np.vstack([ep.start[:2], ep.goal]))
        assert rs >= 1 and rg >= 1 and rs != rg  # rooms[0] is the corridor
        cm = world_costmap(ep.world)  # the robot's inflation, 0.105 m
        assert cm.config.inflation_radius_m == ROBOT_RADIUS_M
        length = shortest_path_m(cm, ep.start, ep.goal)
        assert length == ep.path_length_m and lo <= length <= hi
        # the 8-connected grid length bounds it from above and, divided by 1/cos(22.5 deg), from below
        r, c = cm.world_to_cell(ep.goal)
        geo = geodesic_from(cm, ep.start[:2])[r, c]
        assert geo * math.cos(math.pi / 8) - 1e-9 <= length <= geo + 1e-9
        assert length >= float(np.hypot(*(ep.goal - ep.start[:2])))
        assert ep.world.is_free(ep.start[:2], ROBOT_RADIUS_M) and ep.world.is_free(ep.goal, ROBOT_RADIUS_M)
        check_reachable(ep.world, ep.start, ep.goal, tolerance_m=ep.settings.goal_tolerance_m)  # NavEnv's check
