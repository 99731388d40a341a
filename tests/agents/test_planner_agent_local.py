"""PlannerAgent's local obstacle layer: scan returns marked into the planning costmap, the path ahead
checked against them; closed loop on the kinematic backend with a map that lacks an obstacle."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from navgym.agents import PlannerAgent, PlannerAgentConfig
from navgym.agents.local_obstacles import local_points, mark_points, path_ahead, path_gap_m
from navgym.constants import ROBOT_RADIUS_M
from navgym.envs.nav_env import NavConfig, NavEnv
from navgym.planners.costmap import CostmapConfig, build_costmap
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import World

RES = 0.05


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _room(*inner: np.ndarray) -> World:
    """A 7 x 3 m room (walls outside x in [-3.5, 3.5], y in [-1.5, 1.5]) with ``inner`` obstacles."""
    walls = (
        _box(-3.7, -1.7, 3.7, -1.5),
        _box(-3.7, 1.5, 3.7, 1.7),
        _box(-3.7, -1.5, -3.5, 1.5),
        _box(3.5, -1.5, 3.7, 1.5),
    )
    return World("room", (*walls, *inner), np.zeros((0, 3)), bounds=(-3.7, -1.7, 3.7, 1.7), default_start=(-2.5, 0, 0))


class GivenMap(gym.Wrapper):
    """A map given in advance (the raster of ``map_world``, which may lack obstacles of the simulated world)
    and the true pose as the agent's pose: the setting of a map-given scenario with perfect localisation."""

    def __init__(self, env: NavEnv, map_world: World) -> None:
        super().__init__(env)
        occ, origin = map_world.raster(RES)
        self.occupancy_grid = OccupancyGrid.from_array(np.where(occ, 100, 0), RES, origin)
        self.goal_xy = np.zeros(2)

    def _obs(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
        return {**obs, "pose": np.asarray(info["pose_true"], dtype=np.float64)}

    def reset(self, **kw: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(**kw)
        self.goal_xy = np.asarray(self.env.get_wrapper_attr("goal"), dtype=np.float64)
        return self._obs(obs, info), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.env.step(action)
        return self._obs(obs, info), r, term, trunc, info


def _run(world: World, map_world: World, local_check: bool, max_steps: int = 400) -> dict[str, Any]:
    env = GivenMap(NavEnv("kinematic", world, config=NavConfig(sensing="ideal")), map_world)
    agent = PlannerAgent("astar", PlannerAgentConfig(local_check=local_check))
    try:
        obs, info = env.reset(seed=0, options={"start": (-2.5, 0.0, 0.0), "goal": (2.5, 0.0)})
        agent.reset(env, obs, info)
        xy = [np.asarray(info["pose_true"])[:2]]
        term = collision = success = False
        for _ in range(max_steps):
            obs, _r, term, _trunc, info = env.step(agent.act(obs))
            xy.append(np.asarray(info["pose_true"])[:2])
            collision |= bool(info["collision"])
            success = bool(info["is_success"])
            if term:
                break
        return {"success": success, "collision": collision, "xy": np.array(xy), "agent": agent}
    finally:
        env.close()


OBSTACLE = _box(-0.3, -0.5, 0.3, 0.5)  # 1 m wide, across the straight line start -> goal


def test_an_obstacle_only_the_scan_shows_is_avoided_by_replanning() -> None:
    world, map_world = _room(OBSTACLE), _room()
    out = _run(world, map_world, local_check=True)
    assert out["success"] and not out["collision"]
    agent = out["agent"]
    assert agent.replan_reasons["scan_blocked"] >= 1  # the scan, not the map, made it replan
    # it went round the box: its disc never touched it, and it passed beside it (|y| > half width + radius)
    xy = out["xy"]
    inner = World("box", (OBSTACLE,), np.zeros((0, 3)), bounds=(-1, -1, 1, 1))
    assert inner.clearance(xy).min() >= ROBOT_RADIUS_M
    beside = xy[np.abs(xy[:, 0]) < 0.3]
    assert len(beside) and np.all(np.abs(beside[:, 1]) > 0.5 + ROBOT_RADIUS_M)


def test_without_the_local_check_the_same_obstacle_defeats_the_agent() -> None:
    out = _run(_room(OBSTACLE), _room(), local_check=False)
    assert not out["success"]  # drives its map's straight path into the box: collision or no way past


def test_an_unmapped_gap_too_narrow_for_the_margin_stops_the_agent_without_contact() -> None:
    # a wall the map lacks, with a 0.26 m gap: wide enough for the robot's disc (so NavEnv accepts the goal),
    # too narrow for the agent's inflation; the scan layer must keep it from driving its map's straight path
    # (it fails closed: stops, turns, replans, never drives the blocked path)
    wall = (_box(-0.1, -1.5, 0.1, -0.13), _box(-0.1, 0.13, 0.1, 1.5))
    out = _run(_room(*wall), _room(), local_check=True, max_steps=250)
    assert not out["collision"] and not out["success"]
    # held back by the scan with at least the contact margin (without the layer only the too-close recovery
    # stops it, 5 cm from the wall: measured -0.157 m for its centre)
    margin = PlannerAgentConfig().local_contact_margin_m
    assert out["xy"][:, 0].max() < -0.1 - ROBOT_RADIUS_M - margin


# ------------------------------------------------------------------------------------ the layer's pieces
def test_mark_points_blocks_exactly_the_cells_within_the_radius() -> None:
    cm = build_costmap(np.zeros((40, 60), dtype=np.int16), RES, (-1.0, -1.0), CostmapConfig(inflation_radius_m=0.0))
    pts = np.array([[0.02, 0.03], [0.9, 0.4], [5.0, 5.0], [1.98, 0.0]])  # one off the map, one on its edge
    out = mark_points(cm, pts, 0.16)
    centres = cm.cell_to_world(np.stack(np.mgrid[0:40, 0:60], axis=-1))
    on = pts[:, None, None, :]
    d = np.hypot(centres[None, ..., 0] - on[..., 0], centres[None, ..., 1] - on[..., 1]).min(axis=0)
    np.testing.assert_array_equal(out.free, d > 0.16)  # oracle: every cell centre against every point
    assert cm.free.all()  # the input costmap is untouched
    rc = cm.world_to_cell(pts[:2])
    assert out.obstacle[rc[:, 0], rc[:, 1]].all() and out.obstacle.sum() == 3
    assert mark_points(cm, np.zeros((0, 2)), 0.16) is cm


def test_local_points_path_ahead_and_gap() -> None:
    pose = np.array([1.0, 2.0, math.pi / 2])
    pts = np.array([[1.0, 0.0], [0.0, 1.2], [3.0, 0.0]])  # robot frame; the last beyond a 1.5 m horizon
    np.testing.assert_allclose(local_points(pose, pts, 1.5), [[1.0, 3.0], [-0.2, 2.0]], atol=1e-12)
    path = np.array([[1.0, 3.0], [3.0, 3.0]])
    ahead = path_ahead(pose[:2], path, 2.0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ahead, axis=0).T))])
    assert s[-1] == pytest.approx(2.0) and np.all(np.diff(s) <= 0.05 + 1e-12)
    np.testing.assert_allclose(ahead[-1], [2.0, 3.0])
    assert path_gap_m(ahead, np.array([[1.5, 3.2]])) == pytest.approx(0.2)
    assert path_gap_m(ahead, np.zeros((0, 2))) == math.inf


def test_local_check_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="local_check must be a bool"):
        PlannerAgentConfig(local_check=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="local_horizon_m"):
        PlannerAgentConfig(local_horizon_m=0.0)
    with pytest.raises(ValueError, match="local_contact_margin_m"):
        PlannerAgentConfig(local_contact_margin_m=-0.1)
