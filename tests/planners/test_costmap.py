"""Costmap: threshold, unknown handling, inflation and cost gradient against brute-force geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.planners import AStarPlanner, CostmapCache, CostmapConfig, build_costmap, costmap_from_grid
from navgym.slam.grid import OccupancyGrid


def brute_force_clearance(obstacle: np.ndarray, res: float) -> np.ndarray:
    """Distance from every cell centre to the nearest obstacle cell centre, by exhaustive search."""
    occ = np.argwhere(obstacle)
    rc = np.indices(obstacle.shape).reshape(2, -1).T
    if len(occ) == 0:
        return np.full(obstacle.shape, np.inf)
    d = np.sqrt(((rc[:, None, :] - occ[None, :, :]) ** 2).sum(-1)).min(axis=1)
    return d.reshape(obstacle.shape) * res


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    radius=st.sampled_from([0.0, 0.05, 0.105, 0.2, 0.31]),
    band=st.sampled_from([0.0, 0.1, 0.3]),
    unknown_ok=st.booleans(),
)
def test_inflation_and_gradient_match_brute_force(seed: int, radius: float, band: float, unknown_ok: bool) -> None:
    rng = np.random.default_rng(seed)
    res = 0.05
    v = rng.choice([-1, 0, 10, 49, 50, 80, 100], size=(14, 17), p=[0.1, 0.5, 0.1, 0.1, 0.05, 0.05, 0.1])
    cfg = CostmapConfig(inflation_radius_m=radius, unknown_traversable=unknown_ok, gradient_radius_m=band)
    cm = build_costmap(v, res, config=cfg)
    obstacle = v >= 50  # section 5.1
    np.testing.assert_array_equal(cm.obstacle, obstacle)
    np.testing.assert_array_equal(cm.unknown, v == -1)
    d = brute_force_clearance(obstacle, res)
    expect_free = ~obstacle & (unknown_ok | (v != -1))
    if radius > 0:
        expect_free &= d > radius
    np.testing.assert_array_equal(cm.free, expect_free)
    if band > 0:
        excess = d - radius
        p = np.where((excess > 0) & (excess <= band), np.exp(-cfg.cost_scaling_per_m * excess), 0.0)
        np.testing.assert_allclose(cm.penalty, p, rtol=1e-12, atol=1e-15)
    else:
        assert cm.penalty is None


def test_threshold_and_inflation_zero_disables() -> None:
    v = np.array([[0, 49, 50, -1, 100]])
    cm = build_costmap(v, 0.05, config=CostmapConfig(inflation_radius_m=0.0))
    np.testing.assert_array_equal(cm.free, [[True, True, False, False, False]])
    cm = build_costmap(v, 0.05, config=CostmapConfig(inflation_radius_m=0.0, unknown_traversable=True))
    np.testing.assert_array_equal(cm.free, [[True, True, False, True, False]])
    assert cm.dist_m is None


def test_inflate_unknown_option() -> None:
    v = np.zeros((1, 9), dtype=int)
    v[0, 0] = -1
    on = build_costmap(v, 0.05, config=CostmapConfig(unknown_traversable=True, inflate_unknown=True))
    off = build_costmap(v, 0.05, config=CostmapConfig(unknown_traversable=True))
    assert not on.free[0, :3].any() and on.free[0, 3:].all()
    assert off.free.all()


def test_robot_radius_default_blocks_two_cells_at_5cm() -> None:
    v = np.zeros((1, 11), dtype=int)
    v[0, 5] = 100
    cm = build_costmap(v, 0.05)  # 0.105 m = 2.1 cells: cells 3..7 blocked
    np.testing.assert_array_equal(np.flatnonzero(~cm.free[0]), [3, 4, 5, 6, 7])


def test_cache_reuses_and_invalidates() -> None:
    v = np.zeros((20, 20), dtype=int)
    grid = OccupancyGrid.from_array(v, 0.05)
    cache = CostmapCache()
    cfg = CostmapConfig()
    a = cache.get(grid, cfg)
    assert cache.get(grid, cfg) is a and cache.hits == 1
    grid.log_odds[5, 5] = 4.0  # the grid changed in place: rebuild
    b = cache.get(grid, cfg)
    assert b is not a and not b.free[5, 5]
    c = cache.get(grid.copy(), cfg)  # a different object: rebuild
    assert c is not b
    np.testing.assert_array_equal(c.free, costmap_from_grid(grid).free)
    planner = AStarPlanner()
    assert planner.costmap(grid) is planner.costmap(grid)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"occupied_threshold": 0}, "occupied_threshold"),
        ({"inflation_radius_m": -0.1}, "inflation_radius_m"),
        ({"gradient_radius_m": float("nan")}, "gradient_radius_m"),
        ({"cost_scaling_per_m": -1.0}, "cost_scaling_per_m"),
    ],
)
def test_config_validation(kw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CostmapConfig(**kw)


def test_build_costmap_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="2D"):
        build_costmap(np.zeros(3), 0.05)
    with pytest.raises(ValueError, match="resolution_m"):
        build_costmap(np.zeros((3, 3)), 0.0)
    with pytest.raises(TypeError, match="OccupancyGrid"):
        CostmapCache().get(np.zeros((3, 3)), CostmapConfig())  # type: ignore[arg-type]


def test_nan_values_are_unknown_never_free() -> None:
    v = np.array([[0.0, np.nan, 100.0, -1.0, 20.0]])
    for unknown_ok in (False, True):
        cm = build_costmap(v, 0.05, config=CostmapConfig(inflation_radius_m=0.0, unknown_traversable=unknown_ok))
        np.testing.assert_array_equal(cm.unknown, [[False, True, False, True, False]])
        np.testing.assert_array_equal(cm.obstacle, [[False, False, True, False, False]])
        np.testing.assert_array_equal(cm.free, [[True, unknown_ok, False, unknown_ok, True]])
    with pytest.raises(ValueError, match="dtype bool"):
        build_costmap(np.zeros((3, 3), dtype=bool), 0.05)  # a mask is not occupancy: True would read as 1 %


def test_as_costmap_rule_and_cache_per_revision() -> None:
    from navgym.planners import as_costmap

    grid = OccupancyGrid.from_array(np.zeros((20, 20), dtype=int), 0.05)
    grid.log_odds[10, 10], grid.observed[10, 10] = 4.0, True
    cm = build_costmap(grid.to_ros(), 0.05, config=CostmapConfig(inflation_radius_m=0.0))
    assert as_costmap(cm) is cm  # a costmap is searched as it is
    default = as_costmap(grid)  # a grid means its default costmap
    assert default.config == CostmapConfig()
    np.testing.assert_array_equal(default.free, costmap_from_grid(grid, CostmapConfig()).free)
    assert not default.free[10, 12] and cm.free[10, 12]  # the default inflates by the robot radius
    cache = CostmapCache()
    first = as_costmap(grid, cache)
    assert as_costmap(grid, cache) is first and cache.hits == 1  # same revision: no rebuild
    grid.log_odds[3, 3] = 4.0
    assert as_costmap(grid, cache) is not first  # new revision: rebuilt
    with pytest.raises(TypeError, match="Costmap"):
        as_costmap(np.zeros((3, 3)))  # type: ignore[arg-type]
