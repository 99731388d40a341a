"""The shared episode runner and scorer: every number of a record against a hand-computed trajectory, and
the same record whichever command (navigate, compare) runs the episode."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from navgym.constants import FIRMWARE_MAX_LINEAR_MPS, ROBOT_RADIUS_M
from navgym.eval.episode import EpisodeRecord, run_episode, sct, shortest_path_length_m, spl
from navgym.worlds import make_world

DT_S = 0.2
START = np.array([-2.0, -0.55, 0.0])  # the open lane between the pillar rows of turtlebot3_world
GOAL = np.array([-1.0, -0.55])
EST_OFFSET_M = 0.1  # the fake "SLAM estimate" is the truth shifted by this in y after every step
RESET_EST_OFFSET_M = 0.3  # ... and by this at the reset (not part of the RMSE)


class LaneEnv(gym.Env[dict[str, Any], np.ndarray]):
    """A unicycle on a straight lane: x advances by v * dt per step; the goal is reached within 0.2 m.
    ``collide_at``: step at which ``info["collision"]`` is raised once without ending the episode."""

    observation_space = gym.spaces.Dict({"x": gym.spaces.Box(-10, 10, shape=(1,))})
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,))

    def __init__(self, *, collide_at: int | None = None, ground_truth: bool = True) -> None:
        self.world = make_world("turtlebot3_world")
        self.goal = GOAL.copy()
        self.collide_at = collide_at
        self.ground_truth = ground_truth
        self.pose = START.copy()
        self.t = 0.0
        self.k = 0

    def _info(self, est_offset: float) -> dict[str, Any]:
        info: dict[str, Any] = {"stamp_s": self.t, "pose_est": self.pose + np.array([0.0, est_offset, 0.0])}
        if self.ground_truth:
            info["pose_true"] = self.pose.copy()
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.pose, self.t, self.k = START.copy(), 0.0, 0
        return {"x": self.pose[:1]}, self._info(RESET_EST_OFFSET_M)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        self.pose = self.pose + np.array([float(action[0]) * DT_S, 0.0, 0.0])
        self.t += DT_S
        self.k += 1
        info = self._info(EST_OFFSET_M)
        reached = float(np.hypot(*(self.pose[:2] - self.goal))) <= 0.2 + 1e-9  # robust to the float sums
        info["collision"] = self.k == self.collide_at
        info["is_success"] = reached and not info["collision"]
        return {"x": self.pose[:1]}, 0.0, reached, False, info


class BackThenForward:
    """Reverses for 10 steps at 0.1 m/s, then drives forward at 0.1 m/s (does not plan)."""

    name = "back-forward"

    def reset(self, env: Any, obs: Any, info: Any) -> None:
        self.k = 0

    def act(self, obs: Any) -> np.ndarray:
        self.k += 1
        return np.array([-0.1 if self.k <= 10 else 0.1, 0.0], dtype=np.float32)


class _Plan:
    def __init__(self, path: np.ndarray | None) -> None:
        self.path = path


class PlanningBackThenForward(BackThenForward):
    """The same, reporting two planning calls (one failed) and one recovery as a PlanningAgent does."""

    name = "planning"

    def reset(self, env: Any, obs: Any, info: Any) -> None:
        super().reset(env, obs, info)
        self.plans = [_Plan(np.array([[-2.0, -0.55], [-1.0, -0.55]])), _Plan(None)]
        self.plan_times_s = [0.004, 0.002]
        self.recoveries = 1


def test_record_matches_the_hand_computed_episode() -> None:
    rec = run_episode(LaneEnv(), BackThenForward(), seed=3, episode=7, keep_trace=True)
    # 10 steps back (0.2 m), then forward from 1.2 m away until within 0.2 m: 50 steps (1.0 m)
    assert rec.steps == 60 and rec.time_s == pytest.approx(60 * DT_S)
    assert rec.path_length_m == pytest.approx(1.2)
    assert rec.success and not rec.collision and not rec.timeout
    assert (rec.episode, rec.seed, rec.agent, rec.world) == (7, 3, "back-forward", "turtlebot3_world")
    assert rec.start_xy == pytest.approx(START[:2]) and rec.goal_xy == pytest.approx(GOAL)
    assert rec.final_distance_m == pytest.approx(0.2, abs=1e-6)  # float32 actions
    # straight open lane: the shortest length is the segment, to within a 0.05 m cell
    assert 1.0 - 1e-9 <= rec.shortest_m <= 1.0 + 0.1
    assert rec.shortest_m == pytest.approx(shortest_path_length_m(make_world("turtlebot3_world"), START[:2], GOAL))
    assert rec.spl == pytest.approx(rec.shortest_m / 1.2)  # S * l / max(p, l), p = 1.2 > l
    t_opt = rec.shortest_m / FIRMWARE_MAX_LINEAR_MPS
    assert rec.sct == pytest.approx(t_opt / (60 * DT_S))  # S * t / max(T, t), T = 12 s > t
    assert rec.pose_rmse_m == pytest.approx(EST_OFFSET_M)  # after every step; the reset's 0.3 m left out
    # the robot's disc against the world's obstacles along the analytic path (closest: the west wall at x = -2.2)
    xs = np.r_[START[0] - 0.02 * np.arange(11), START[0] - 0.2 + 0.02 * np.arange(1, 51)]
    gaps = make_world("turtlebot3_world").clearance(np.c_[xs, np.full_like(xs, START[1])]) - ROBOT_RADIUS_M
    assert rec.min_clearance_m == pytest.approx(gaps.min()) and 0 < rec.min_clearance_m < 0.4
    assert (rec.n_plans, rec.n_recoveries, rec.plan_times_s) == (0, 0, ())  # not a planning agent
    tr = rec.trace
    assert tr is not None and tr.true_xy.shape == (61, 2) and tr.est_xy.shape == (61, 2)
    assert tr.est_xy[0] == pytest.approx(START[:2] + np.array([0.0, RESET_EST_OFFSET_M]))
    assert tr.planned_paths == () and tr.grid is None


def test_planning_agent_calls_are_recorded() -> None:
    rec = run_episode(LaneEnv(), PlanningBackThenForward())
    assert rec.n_plans == 2 and rec.n_recoveries == 1 and rec.plan_times_s == (0.004, 0.002)
    rec = run_episode(LaneEnv(), PlanningBackThenForward(), keep_trace=True)
    assert rec.trace is not None and len(rec.trace.planned_paths) == 1  # the failed call has no path


def test_a_collision_on_any_step_fails_the_episode() -> None:
    rec = run_episode(LaneEnv(collide_at=20), BackThenForward())
    assert rec.collision and not rec.success and rec.spl == 0.0 and rec.sct == 0.0
    assert rec.steps == 60  # the fake goes on after the contact; the env reported is_success at the end


def test_step_budget_is_a_timeout() -> None:
    rec = run_episode(LaneEnv(), BackThenForward(), max_steps=5)
    assert rec.steps == 5 and rec.timeout and not rec.success
    assert rec.time_s == pytest.approx(5 * DT_S) and rec.path_length_m == pytest.approx(0.1)
    with pytest.raises(ValueError, match="max_steps must be >= 1"):
        run_episode(LaneEnv(), BackThenForward(), max_steps=0)


def test_no_ground_truth_is_refused() -> None:
    with pytest.raises(ValueError, match="ground truth"):
        run_episode(LaneEnv(ground_truth=False), BackThenForward())


def test_success_weighted_scores() -> None:
    assert spl(True, 2.0, 4.0) == pytest.approx(0.5) and spl(True, 2.0, 1.0) == 1.0
    assert sct(True, 2.2, 20.0) == pytest.approx(2.2 / FIRMWARE_MAX_LINEAR_MPS / 20.0)
    assert sct(True, 2.2, 1.0) == 1.0  # never above 1
    assert sct(False, 2.2, 20.0) == 0.0 and sct(True, math.nan, 20.0) == 0.0


def test_navigate_and_compare_score_an_episode_identically(monkeypatch: pytest.MonkeyPatch) -> None:
    """``navgym navigate`` and ``navgym compare`` run the same episode through the same runner."""
    from navgym.eval import warmup
    from navgym.eval.compare import EpisodeSpec, run_spec
    from navgym.eval.navigation import run_navigation_episodes

    warmed: list[list[str]] = []
    real = warmup.warm_up_kernels
    monkeypatch.setattr(warmup, "warm_up_kernels", lambda planners=(): warmed.append(list(planners)) or real(planners))
    (nav,) = run_navigation_episodes(1, env_id="EKFNavFast-v0", planner="astar", seed=5, max_steps=600)
    assert warmed == [["astar"]]  # the kernels are compiled before the first timed plan
    cmp = run_spec(EpisodeSpec(0, "turtlebot3_world", 5), "astar", backend="kinematic", max_steps=600)
    assert isinstance(nav, EpisodeRecord) and nav == cmp
    assert nav.success and nav.n_plans >= 1 and nav.time_s == pytest.approx(nav.steps * DT_S)
