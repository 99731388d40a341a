"""The geometry checks behind the generators, against independent oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import ROBOT_RADIUS_M
from navgym.planners import DijkstraPlanner
from navgym.scenarios.paths import geodesic_from, line_of_sight, shortest_path_m, world_costmap
from navgym.worlds import World
from navgym.worlds.catalog import make_world


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _walled(*inner: np.ndarray) -> World:
    polys = [_box(-3.2, -3.2, 3.2, -3), _box(-3.2, 3, 3.2, 3.2), _box(-3.2, -3, -3, 3), _box(3, -3, 3.2, 3)]
    return World("t", (*polys, *inner), np.zeros((0, 3)), bounds=(-3.2, -3.2, 3.2, 3.2))


@pytest.mark.parametrize("goal", [(1.5, 1.7), (-2.0, 1.0), (2.0, -2.0), (-1.8, -1.5)])
def test_the_geodesic_field_equals_the_planners_dijkstra_cost(goal: tuple[float, float]) -> None:
    world = make_world("random-3")
    cm = world_costmap(world)
    geo = geodesic_from(cm, (0.0, 0.0))
    r, c = cm.world_to_cell(np.array(goal))
    assert geo[r, c] == pytest.approx(DijkstraPlanner().plan(cm, (0.0, 0.0), goal).cost_m, abs=1e-9)


def test_shortest_path_bends_round_a_wall_and_respects_the_inflation() -> None:
    # a wall across the room from x = -3 to x = 2 at y = 0: from (0, -1) to (0, 1) the path goes round x = 2
    world = _walled(_box(-3.0, -0.05, 2.0, 0.05))
    cm = world_costmap(world)
    length = shortest_path_m(cm, (0.0, -1.0), (0.0, 1.0))
    # any-angle optimum: tangents round the corner (2 + r, 0) at distance ROBOT_RADIUS_M + half-thickness
    corner = 2.0 + ROBOT_RADIUS_M
    lower = 2 * math.hypot(corner, 1.0)
    assert lower - 0.1 <= length <= lower * 1.05
    assert math.hypot(0.0, 2.0) < length  # longer than the straight line
    # the gap between the wall end and the room wall is 1.0 m; narrowed to 0.2 m the robot cannot pass
    closed = _walled(_box(-3.0, -0.05, 2.8, 0.05))
    assert math.isnan(shortest_path_m(world_costmap(closed), (0.0, -1.0), (0.0, 1.0)))
    r, c = cm.world_to_cell(np.array([0.0, 1.0]))
    assert np.isinf(geodesic_from(world_costmap(closed), (0.0, -1.0))[r, c])
    assert np.isfinite(geodesic_from(cm, (0.0, -1.0))[r, c])


def test_line_of_sight_is_an_exact_ray_cast() -> None:
    world = _walled(_box(-0.5, -0.05, 0.5, 0.05))
    assert not line_of_sight(world, (0.0, -1.0), (0.0, 1.0))
    assert line_of_sight(world, (1.0, -1.0), (1.0, 1.0))
    assert line_of_sight(world, (0.6, -1.0), (0.6, 1.0))  # passes 0.1 m beside the wall's end
    assert not line_of_sight(world, (0.45, -1.0), (0.45, 1.0))
