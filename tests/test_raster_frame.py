"""navgym.geometry.RasterFrame: the grids' cell convention (row = y, col = x, row 0 at the bottom), checked on
the planners' Costmap against the occupancy grid it is built from and against hand-computed cells."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.planners import build_costmap
from navgym.slam.grid import OccupancyGrid


def test_costmap_cells_follow_the_grid_convention() -> None:
    g = OccupancyGrid(1.0, 0.5, 0.05, (-0.3, 0.2))  # 10 rows (y) x 20 cols (x)
    cm = build_costmap(g.to_ros(), 0.05, origin_xy=g.origin_xy)
    assert cm.shape == g.shape == (10, 20)
    assert cm.extent_m == g.extent_m == pytest.approx((-0.3, 0.7, 0.2, 0.7))
    xy = np.array([[-0.3, 0.2], [-0.2999, 0.2499], [0.69, 0.69], [0.71, 0.11], [0.01, 0.46]])
    want = np.array([[0, 0], [0, 0], [9, 19], [-2, 20], [5, 6]])  # (row, col) = floor((y, x) - origin) / res
    np.testing.assert_array_equal(cm.world_to_cell(xy), want)
    np.testing.assert_array_equal(cm.world_to_cell(xy), g.world_to_cell(xy))
    np.testing.assert_allclose(cm.cell_to_world(np.array([[0, 0], [9, 19]])), [[-0.275, 0.225], [0.675, 0.675]])
    np.testing.assert_array_equal(cm.in_bounds(want), [True, True, True, False, True])
    rc = np.argwhere(np.ones(cm.shape, dtype=bool))
    np.testing.assert_array_equal(cm.world_to_cell(cm.cell_to_world(rc)), rc)  # cell centres map back
