"""PlannerAgent: planning on the live map, replanning triggers, exploration through unknown space, recovery,
no ground-truth use; closed loop on a fake env (exact unicycle + analytic lidar) and on EKFNavFast-v0."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from navgym.agents import PlannerAgent, PlannerAgentConfig
from navgym.agents.planner_agent import nearest_free_cell, path_blocked, scan_points
from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    LIDAR_MAX_RANGE_M,
    LIDAR_MIN_RANGE_M,
    ROBOT_RADIUS_M,
    SCAN_OFFSET_X_M,
)
from navgym.planners.costmap import CostmapConfig, build_costmap
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import make_world

DT = 0.2


class NoPeekInfo(dict):
    """An info dict that fails the test if anyone reads ground truth from it."""

    def __getitem__(self, key: str) -> Any:
        if key == "pose_true":
            raise AssertionError("the agent read info['pose_true']")
        return super().__getitem__(key)

    def get(self, key: str, default: Any = None) -> Any:
        if key == "pose_true":
            raise AssertionError("the agent read info['pose_true']")
        return super().get(key, default)


class FakeSLAMEnv:
    """Exact unicycle, analytic LDS-01 scan of a World, and a map that is either the world's true raster
    (``known=True``) or built from the scans by an OccupancyGrid (``known=False``: empty at the start)."""

    def __init__(self, world_name: str = "turtlebot3_world", *, known: bool = True) -> None:
        self.world = make_world(world_name)
        xmin, ymin, xmax, ymax = self.world.bounds
        self.res = 0.05
        if known:
            occ, origin = self.world.raster(self.res)
            self.occupancy_grid = OccupancyGrid.from_array(np.where(occ, 100, 0), self.res, origin)
        else:
            self.occupancy_grid = OccupancyGrid(
                xmax - xmin + 0.4, ymax - ymin + 0.4, self.res, (xmin - 0.2, ymin - 0.2)
            )
        self.known = known
        self.pose = np.zeros(3)
        self.goal_xy = np.zeros(2)
        self.angles = np.deg2rad(np.arange(360.0))

    def get_wrapper_attr(self, name: str) -> Any:
        if name in ("occupancy_grid", "goal_xy"):
            return getattr(self, name)
        raise AttributeError(name)

    def _obs(self) -> dict[str, Any]:
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
        origin = self.pose[:2] + SCAN_OFFSET_X_M * np.array([c, s])
        r = self.world.ray_cast(origin, self.angles + self.pose[2], LIDAR_MAX_RANGE_M)
        valid = np.isfinite(r) & (r >= LIDAR_MIN_RANGE_M)
        scan = np.where(valid, r, 0.0).astype(np.float32)
        if not self.known and hasattr(self.occupancy_grid, "update"):
            self.occupancy_grid.update(self.pose, scan.astype(np.float64), valid)
        return {"pose": self.pose.copy(), "scan": scan, "valid": valid.astype(np.int8), "goal": self.goal_xy.copy()}

    def reset(self, start: Any, goal: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        self.pose = np.asarray(start, dtype=np.float64).copy()
        self.goal_xy = np.asarray(goal, dtype=np.float64).copy()
        return self._obs(), NoPeekInfo(pose_true=self.pose.copy())

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], float]:
        v, w = float(action[0]), float(action[1])
        x, y, th = self.pose
        if abs(w) < 1e-9:
            self.pose = np.array([x + v * DT * math.cos(th), y + v * DT * math.sin(th), th])
        else:
            th2 = th + w * DT
            self.pose = np.array(
                [x + v / w * (math.sin(th2) - math.sin(th)), y - v / w * (math.cos(th2) - math.cos(th)), th2]
            )
        clearance = float(self.world.clearance(self.pose[None, :2])[0])
        return self._obs(), clearance


def drive(agent: PlannerAgent, env: FakeSLAMEnv, start: Any, goal: Any, max_steps: int = 600) -> dict[str, Any]:
    obs, info = env.reset(start, goal)
    agent.reset(env, obs, info)
    min_clear, steps, length = math.inf, 0, 0.0
    for steps in range(1, max_steps + 1):  # noqa: B007
        a = agent.act(obs)
        assert a.shape == (2,) and a.dtype == np.float32
        assert abs(a[0]) <= FIRMWARE_MAX_LINEAR_MPS + 1e-6 and abs(a[1]) <= FIRMWARE_MAX_ANGULAR_RADPS + 1e-6
        before = env.pose[:2].copy()
        obs, clearance = env.step(a)
        length += float(np.hypot(*(env.pose[:2] - before)))
        min_clear = min(min_clear, clearance)
        if np.hypot(*(env.pose[:2] - env.goal_xy)) < 0.2:
            break
    return {
        "reached": bool(np.hypot(*(env.pose[:2] - env.goal_xy)) < 0.2),
        "min_clearance": min_clear,
        "steps": steps,
        "length": length,
    }


# ------------------------------------------------------------------------------------ helpers
def test_scan_points_are_in_the_robot_frame() -> None:
    scan = np.zeros(360, dtype=np.float32)
    valid = np.zeros(360, dtype=bool)
    scan[0], valid[0] = 1.0, True
    scan[90], valid[90] = 2.0, True
    pts = scan_points(scan, valid)
    np.testing.assert_allclose(pts, [[1.0 + SCAN_OFFSET_X_M, 0.0], [SCAN_OFFSET_X_M, 2.0]], atol=1e-12)


def test_nearest_free_cell_and_path_blocked_on_a_small_map() -> None:
    v = np.zeros((40, 40), dtype=np.int16)
    v[:, 20] = 100  # a wall at x in [1.0, 1.05)
    cm = build_costmap(v, 0.05, (0.0, 0.0), CostmapConfig(inflation_radius_m=0.1))
    assert path_blocked(cm, np.array([[0.5, 1.0], [1.5, 1.0]]))
    assert not path_blocked(cm, np.array([[0.2, 0.2], [0.2, 1.8]]))
    assert not path_blocked(cm, np.array([[0.95, 1.0], [0.2, 1.0]]), skip_m=0.2)  # starts inflated, skipped
    p = nearest_free_cell(cm, np.array([0.98, 1.0]), 0.4)
    assert p is not None
    rc = cm.world_to_cell(p)
    assert cm.free[rc[0], rc[1]]
    assert np.hypot(*(p - [0.98, 1.0])) <= 0.2


def _reference_costmap(agent: PlannerAgent, grid: OccupancyGrid, pose: np.ndarray, unknown_ok: bool):
    """The agent's costmap built the direct way: unknown cells in the footprint disc set to free, then inflated."""
    cfg = agent.config
    values = grid.to_ros().astype(np.int16)
    h, w = values.shape
    ys = grid.origin_xy[1] + (np.arange(h) + 0.5) * grid.resolution_m
    xs = grid.origin_xy[0] + (np.arange(w) + 0.5) * grid.resolution_m
    near = (ys[:, None] - pose[1]) ** 2 + (xs[None, :] - pose[0]) ** 2 <= cfg.footprint_clear_radius_m**2
    values[near & (values < 0)] = 0
    cm_cfg = CostmapConfig(
        unknown_traversable=unknown_ok,
        inflation_radius_m=cfg.inflation_radius_m,
        gradient_radius_m=cfg.gradient_radius_m,
        cost_scaling_per_m=cfg.cost_scaling_per_m,
        gradient_weight=cfg.gradient_weight,
    )
    return build_costmap(values, grid.resolution_m, grid.origin_xy, cm_cfg)


def test_costmap_is_built_once_per_map_revision_and_equals_the_direct_build() -> None:
    env = FakeSLAMEnv(known=False)
    obs, info = env.reset((-2.0, -0.5, 0.3), (2.0, 0.5))  # one scan integrated: a partly known map
    agent = PlannerAgent("astar")
    agent.reset(env, obs, info)
    grid = env.occupancy_grid
    for pose in (np.array([-2.0, -0.5, 0.3]), np.array([-1.9, -0.45, 0.0]), np.array([-10.0, 9.0, 0.0])):
        for unknown_ok in (False, True):
            got = agent._costmap(pose, unknown_ok)
            want = _reference_costmap(agent, grid, pose, unknown_ok)
            np.testing.assert_array_equal(got.free, want.free)
            np.testing.assert_array_equal(got.penalty, want.penalty)
            assert got.config == want.config
    assert agent._costmaps.hits == 5  # six requests on one revision: one inflation
    grid.update(np.array([-1.0, 0.0, 1.0]), obs["scan"].astype(np.float64), obs["valid"].astype(bool))
    agent._costmap(np.array([-1.0, 0.0, 1.0]), True)
    assert agent._costmaps.hits == 5  # a new revision is rebuilt
    agent._costmap(np.array([-1.0, 0.0, 1.0]), False)
    assert agent._costmaps.hits == 6


# ------------------------------------------------------------------------------------ closed loop, fake env
@pytest.mark.parametrize(("start", "goal"), [((-2.0, -0.5, 0.0), (2.0, 0.5)), ((0.55, -1.6, 2.0), (-0.55, 1.6))])
def test_reaches_goal_on_known_map_with_clearance(start: tuple[float, ...], goal: tuple[float, float]) -> None:
    agent = PlannerAgent("astar")
    res = drive(agent, FakeSLAMEnv(known=True), start, goal)
    assert res["reached"]
    assert res["min_clearance"] > ROBOT_RADIUS_M  # never touched an obstacle
    assert len(agent.plan_times_s) == len(agent.plans) >= 1
    assert all(t >= 0 for t in agent.plan_times_s)
    straight = math.hypot(goal[0] - start[0], goal[1] - start[1])
    assert res["length"] < 1.5 * straight


def test_first_plan_goes_through_unknown_space() -> None:
    env = FakeSLAMEnv(known=False)
    obs, info = env.reset((-2.0, -0.5, 0.0), (2.0, 0.5))
    grid = env.occupancy_grid
    grid.log_odds[:] = 0.0
    grid.observed[:] = False  # nothing seen yet, not even around the robot
    agent = PlannerAgent("astar")
    agent.reset(env, obs, info)
    a = agent.act(obs)
    assert agent.plans[0].path is not None and agent.plans[0].through_unknown
    assert agent.plans[0].reason == "no_path"
    assert a[0] >= 0 and np.all(np.isfinite(a))


@pytest.mark.parametrize("world", ["turtlebot3_world", "stage"])
def test_explores_an_unknown_map_built_from_scans_to_the_goal(world: str) -> None:
    env = FakeSLAMEnv(world, known=False)
    start, goal = ((-2.0, -0.5, 0.0), (2.2, 0.3)) if world == "turtlebot3_world" else ((-1.8, -1.8, 0.0), (1.8, 1.8))
    agent = PlannerAgent("astar")
    res = drive(agent, env, start, goal)
    assert res["reached"]
    assert res["min_clearance"] > ROBOT_RADIUS_M
    assert agent.plans[0].through_unknown  # the goal was unknown at the start
    assert env.occupancy_grid.observed.mean() > 0.2  # the map was built on the way


def test_replans_when_the_path_gets_blocked_and_avoids_the_new_obstacle() -> None:
    env = FakeSLAMEnv(known=True)
    obs, info = env.reset((-2.0, -0.5, 0.0), (-0.55, -0.5))
    agent = PlannerAgent("astar", PlannerAgentConfig(replan_period_steps=1000))
    agent.reset(env, obs, info)
    agent.act(obs)
    assert agent.path is not None
    # a new obstacle appears on the path in the map (as SLAM would add it)
    g = env.occupancy_grid
    block = g.cell_to_world(np.argwhere(np.ones(g.shape, dtype=bool)))
    near = np.linalg.norm(block - [-1.3, -0.5], axis=1) < 0.15
    rc = np.argwhere(np.ones(g.shape, dtype=bool))[near]
    g.log_odds[rc[:, 0], rc[:, 1]] = 4.0
    g.observed[rc[:, 0], rc[:, 1]] = True
    agent.act(obs)
    assert agent.plans[-1].reason == "blocked"
    new = agent.plans[-1].path
    assert new is not None
    assert np.min(np.linalg.norm(new - [-1.3, -0.5], axis=1)) > 0.15 + ROBOT_RADIUS_M


def test_replans_on_deviation_and_periodically() -> None:
    env = FakeSLAMEnv(known=True)
    obs, info = env.reset((-2.0, -0.5, 0.0), (2.0, 0.5))
    agent = PlannerAgent("astar", PlannerAgentConfig(replan_period_steps=5))
    agent.reset(env, obs, info)
    agent.act(obs)
    obs["pose"] = obs["pose"] + np.array([0.0, -0.5, 0.0])  # the estimate jumps off the path
    agent.act(obs)
    assert agent.plans[-1].reason == "deviation"
    for _ in range(5):
        agent.act(obs)
    assert agent.plans[-1].reason == "period"


def test_recovers_when_stuck() -> None:
    env = FakeSLAMEnv(known=True)
    obs, info = env.reset((-2.0, -0.5, 0.0), (2.0, 0.5))
    cfg = PlannerAgentConfig(stuck_window_steps=10)
    agent = PlannerAgent("astar", cfg)
    agent.reset(env, obs, info)
    actions = [agent.act(obs) for _ in range(12)]  # the pose never changes: no progress
    assert agent.recoveries >= 1
    assert any(a[0] < 0 for a in actions)  # backed off (the rear is clear here)
    assert agent.replan_reasons["recovery_stuck"] >= 1


def test_stops_before_an_obstacle_close_ahead() -> None:
    env = FakeSLAMEnv(known=True)
    obs, info = env.reset((-2.0, -0.5, 0.0), (2.0, -0.5))
    agent = PlannerAgent("astar")
    agent.reset(env, obs, info)
    obs["scan"][:] = 0.0
    obs["valid"][:] = 0
    for i in (-5, 0, 5):  # something 3 cm in front of the robot's disc, not in the map
        obs["scan"][i % 360] = ROBOT_RADIUS_M + 0.03 - SCAN_OFFSET_X_M
        obs["valid"][i % 360] = 1
    a = agent.act(obs)
    assert a[0] <= 0.0
    assert agent.recoveries == 1


def test_act_before_reset_raises() -> None:
    with pytest.raises(RuntimeError):
        PlannerAgent().act({})


@pytest.mark.parametrize(
    "kw",
    [
        {"replan_period_steps": 0},
        {"replan_period_steps": 2.5},  # a step count is a whole number (int(2.5) used to pass as 2)
        {"backoff_steps": -1},
        {"max_cross_track_m": 0.0},
        {"inflation_radius_m": -1.0},
        {"inflation_radius_m": math.nan},
        {"predict_walkers": 1},
    ],
)
def test_config_rejects_bad_values(kw: dict[str, Any]) -> None:
    name, value = next(iter(kw.items()))
    with pytest.raises(ValueError, match=f"{name} must be .*, got {value!r}"):
        PlannerAgentConfig(**kw)


# ------------------------------------------------------------------------------------ the real env
@pytest.mark.parametrize("planner", ["astar", "rrt"])
def test_ekfnav_fast_episodes_succeed_without_collision(planner: str) -> None:
    from navgym.eval.navigation import run_navigation_episodes

    records = run_navigation_episodes(3, env_id="EKFNavFast-v0", planner=planner, seed=100)
    for r in records:
        assert r.success, r
        assert not r.collision, r
        assert 0.0 < r.spl <= 1.0
        # triangle inequality: the driven ground-truth length covers the start-to-end distance
        assert r.path_length_m >= math.dist(r.start_xy, r.goal_xy) - r.final_distance_m - 1e-9
        assert r.final_distance_m <= 0.2  # the env's success radius
        assert r.n_plans == len(r.plan_times_s) >= 1


def test_agent_works_through_gym_make() -> None:
    env = gym.make("EKFNavFast-v0")
    try:
        obs, info = env.reset(seed=3)
        agent = PlannerAgent("dijkstra")
        agent.reset(env, obs, info)
        for _ in range(5):
            obs, _, term, trunc, info = env.step(agent.act(obs))
            if term or trunc:
                break
        assert len(agent.plan_times_s) >= 1
    finally:
        env.close()


# ------------------------------------------------------------------------------------ eval helpers
def test_spl_and_shortest_length_against_geometry() -> None:
    from navgym.eval.navigation import shortest_path_length_m, spl

    world = make_world("turtlebot3_world")
    # open corridor between two pillar rows: the shortest path is the straight segment (8-connected grid:
    # exact along an axis, so equal to the Euclidean length to within a cell)
    l_open = shortest_path_length_m(world, (-1.6, -0.55), (1.6, -0.55))
    assert 3.2 - 1e-9 <= l_open <= 3.2 + 0.05 * 2
    # through a pillar: longer than the straight line, at most the 8-connected detour bound
    l_block = shortest_path_length_m(world, (-1.6, 0.0), (-0.6, 0.0))
    assert 1.0 < l_block < 1.0 * 1.0824 + 0.5
    assert spl(True, 2.0, 4.0) == pytest.approx(0.5)
    assert spl(True, 2.0, 1.9) == pytest.approx(1.0)  # never above 1
    assert spl(False, 2.0, 2.0) == 0.0
    assert spl(True, float("nan"), 2.0) == 0.0


def test_navigation_plot_and_table_are_written(tmp_path: Any) -> None:
    from navgym.eval.navigation import NavEpisodeRecord, NavTrace, navigation_plot, navigation_table

    env = FakeSLAMEnv(known=True)
    agent = PlannerAgent("astar")
    start, goal = (-2.0, -0.5, 0.0), (2.0, 0.5)
    obs, info = env.reset(start, goal)
    agent.reset(env, obs, info)
    xy = [env.pose[:2].copy()]
    for _ in range(30):
        obs, _ = env.step(agent.act(obs))
        xy.append(env.pose[:2].copy())
    tr = NavTrace(np.array(start), np.array(goal), tuple(p.path for p in agent.plans if p.path is not None),
                  np.array(xy), np.array(xy), env.occupancy_grid)  # fmt: skip
    out = navigation_plot(tmp_path / "navigation.png", [tr], world=env.world)
    assert out.exists() and out.stat().st_size > 10_000
    rec = NavEpisodeRecord(
        0, 7, "astar", (0.0, 0.0), (1.0, 1.0), True, False, False, 30, 6.0, 2.5, 2.4, 0.96, 0.1, 0.02, 3, 0, (0.001,)
    )
    table = navigation_table([rec])
    assert table.count("\n") == 2 and "| 0 | 7 | yes | no | 2.50 | 2.40 | 0.960 |" in table
