"""PlannerAgent with a map given in advance (the suite's ``map given``): the fusion rule against a table, the
resampling onto the live grid, and on real suite episodes: the first plan already goes around walls the
robot has not seen (no given map: it cuts through them)."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import navgym  # noqa: F401
from navgym.agents import PlannerAgent
from navgym.agents.static_map import StaticMapLayer, fuse_with_given
from navgym.constants import ROBOT_RADIUS_M
from navgym.planners import path_length
from navgym.planners.costmap import CostmapConfig
from navgym.scenarios import Episode, get_scenario
from navgym.slam.grid import OccupancyGrid
from navgym.worlds.given_map import given_map


def test_fusion_takes_the_given_value_where_unobserved_and_the_larger_elsewhere() -> None:
    live = np.array([[-1, -1, -1, 0, 0, 30, 80, 100, -1]])
    given = np.array([[0, 100, -1, 0, 100, 0, 0, 100, 100]])
    #        unknown -> given | observed -> max(live, given)         | unknown -> given
    expect = np.array([[0, 100, -1, 0, 100, 30, 80, 100, 100]])
    assert np.array_equal(fuse_with_given(live, given), expect)
    with pytest.raises(ValueError, match="same shape"):
        fuse_with_given(live, given[:, :3])


def test_the_given_map_is_resampled_onto_the_live_grid_by_cell_centre() -> None:
    rng = np.random.default_rng(0)
    vals = np.where(rng.random((40, 50)) < 0.3, 100, 0)
    given = OccupancyGrid.from_array(vals, 0.05, (-1.0, -0.5))
    live = OccupancyGrid(3.0, 2.5, 0.05, (-1.32, -0.71))  # offset origin, larger than the given map
    on = StaticMapLayer(given).on_grid(live)
    h, w = live.shape
    for r, c in rng.integers(0, [h, w], size=(200, 2)):
        x, y = live.cell_to_world(np.array([r, c]))
        gr, gc = int(np.floor((y + 0.5) / 0.05)), int(np.floor((x + 1.0) / 0.05))
        expect = vals[gr, gc] if 0 <= gr < 40 and 0 <= gc < 50 else -1
        assert on[r, c] == expect, (r, c)


def test_one_costmap_per_live_map_revision() -> None:
    given = OccupancyGrid.from_array(np.zeros((20, 20), dtype=int), 0.05, (0.0, 0.0))
    layer, live, cfg = StaticMapLayer(given), OccupancyGrid(1.0, 1.0, 0.05, (0.0, 0.0)), CostmapConfig()
    a = layer.costmap(live, cfg)
    assert layer.costmap(live, cfg) is a and layer.builds == 1
    live.observed[3, 4], live.log_odds[3, 4] = True, 4.0  # the lidar saw an obstacle on given free space
    b = layer.costmap(live, cfg)
    assert b is not a and layer.builds == 2 and b.obstacle[3, 4] and not a.obstacle[3, 4]


def test_set_given_map_takes_a_grid_or_none() -> None:
    a = PlannerAgent("astar")
    assert a.given_map is None
    with pytest.raises(TypeError, match="OccupancyGrid or None"):
        a.set_given_map(np.zeros((3, 3)))  # type: ignore[arg-type]
    g = OccupancyGrid.from_array(np.zeros((3, 3), dtype=int), 0.05)
    a.set_given_map(g)
    assert a.given_map is g
    a.set_given_map(None)
    assert a.given_map is None


def _first_plan(ep: Episode, given: OccupancyGrid | None) -> tuple[np.ndarray, bool]:
    st = ep.settings
    env = gym.make("EKFNavFast-v0", world=ep.world, max_episode_steps=5, sensing=st.sensing)
    try:
        opts = {"start": tuple(float(v) for v in ep.start), "goal": tuple(float(v) for v in ep.goal[:2])}
        obs, info = env.reset(seed=ep.seed, options=opts)
        agent = PlannerAgent("astar", given_map=given)
        agent.reset(env, obs, info)
        agent.act(obs)  # step one
    finally:
        env.close()
    (plan,) = agent.plans
    assert plan.step == 1 and plan.path is not None
    return plan.path, plan.through_unknown


def _dense(path: np.ndarray, step_m: float = 0.02) -> np.ndarray:
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step_m)))
        pts.append(a[None, :] + np.linspace(0, 1, n + 1)[1:, None] * (b - a)[None, :])
    return np.vstack(pts)


@pytest.mark.parametrize("family", ["office", "unknown"])  # unknown's world is an office floor too
def test_the_first_plan_goes_around_unseen_walls_only_with_the_given_map(family: str) -> None:
    ep = get_scenario(family).episode(get_scenario(family).test_seeds.start)
    with_map, unknown_with = _first_plan(ep, ep.given_map() if family == "office" else given_map(ep.world))
    without, unknown_without = _first_plan(ep, None)
    # with the map: planned on known cells only, and the whole path keeps the robot off every true obstacle
    assert not unknown_with
    assert ep.world.clearance(_dense(with_map)).min() > ROBOT_RADIUS_M
    assert path_length(with_map) >= ep.path_length_m * 0.99  # no shorter than the true shortest path
    # without: the first plan runs through unknown space and through walls the first scan did not see
    assert unknown_without
    assert ep.world.contains(_dense(without)).any()
    assert path_length(without) < ep.path_length_m


def test_the_unknown_family_gives_no_map_and_the_others_do() -> None:
    for name in ("office", "clutter", "tb3", "crowd", "unknown"):
        ep = get_scenario(name).episode(get_scenario(name).test_seeds.start)
        g = ep.given_map()
        if name == "unknown":
            assert g is None
            continue
        assert g is not None
        occ, origin = ep.world.raster(g.resolution_m)
        assert g.origin_xy == origin and np.array_equal(g.to_ros() == 100, occ)


def test_a_given_map_with_no_way_left_is_dropped_and_the_live_map_planned_on() -> None:
    """A given map that walls the goal off (as a drifted estimate makes the fused map do): the first plan
    finds no path on it, drops it and plans on the live map alone; a consistent given map stays."""
    ep = get_scenario("tb3").episode(9001)  # a 5 m random room
    g = ep.given_map()
    assert g is not None
    vals = g.to_ros().copy()
    mid_x = 0.5 * (ep.start[0] + ep.goal[0])
    col = int(np.floor((mid_x - g.origin_xy[0]) / g.resolution_m))
    vals[:, col - 1 : col + 2] = 100  # a wall across the whole room between start and goal
    walled = OccupancyGrid.from_array(vals, g.resolution_m, g.origin_xy)
    st = ep.settings
    env = gym.make("EKFNavFast-v0", world=ep.world, max_episode_steps=5, sensing=st.sensing)
    try:
        opts = {"start": tuple(float(v) for v in ep.start), "goal": tuple(float(v) for v in ep.goal[:2])}
        for grid, dropped in ((walled, True), (g, False)):
            obs, info = env.reset(seed=ep.seed, options=opts)
            agent = PlannerAgent("astar", given_map=grid)
            agent.reset(env, obs, info)
            assert agent.given_map_active
            agent.act(obs)
            (plan,) = agent.plans
            assert plan.path is not None
            assert agent.given_map_active is not dropped and agent.given_map is grid
            assert agent.replan_reasons["given_map_dropped"] == int(dropped)
            agent.reset(env, obs, info)  # a new episode takes the given map again
            assert agent.given_map_active
    finally:
        env.close()
