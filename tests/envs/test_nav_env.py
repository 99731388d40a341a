"""NavEnv: the Gymnasium contract, determinism, pickling, vectorisation, action handling, rewards and
episode ends (mostly on the fast kinematic backend; the env-level checks also on PyBullet)."""

from __future__ import annotations

import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import navgym  # noqa: F401  (registers the ids)
from navgym.constants import ROBOT_RADIUS_M, SCAN_OFFSET_X_M
from navgym.envs.nav_env import NavConfig, NavEnv
from navgym.envs.render import GOAL_RGB, ROBOT_RGB
from navgym.envs.reward import RewardWeights
from navgym.robot.sensor_models import OdometryNoiseConfig
from navgym.sim.kinematic import KinematicBackend
from navgym.worlds import stage_world
from tests.envs.helpers import BACKENDS, NOT_NORMALISED, NoWorldBackend, requires_pybullet


def _rollout(env: gym.Env, seed: int, n: int) -> list[tuple[Any, ...]]:
    obs, info = env.reset(seed=seed)
    out: list[tuple[Any, ...]] = [(obs, info.get("pose_true"))]
    rng = np.random.default_rng(123)
    for _ in range(n):
        obs, r, term, trunc, info = env.step(
            env.action_space.low + rng.random(2) * (env.action_space.high - env.action_space.low)
        )
        out.append((obs, info.get("pose_true"), r, term, trunc))
        if term or trunc:
            break
    return out


def _assert_same(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> None:
    assert len(a) == len(b)
    for ta, tb in zip(a, b, strict=True):
        for ka in ta[0]:
            np.testing.assert_array_equal(ta[0][ka], tb[0][ka])
        np.testing.assert_array_equal(ta[1], tb[1])
        assert ta[2:] == tb[2:]


# ------------------------------------------------------------------------------ gymnasium contract
@pytest.mark.filterwarnings(NOT_NORMALISED)
def test_gymnasium_check_env_kinematic() -> None:
    env = gym.make("TurtleBot3Nav-v0", backend="kinematic", render_mode="rgb_array")
    try:
        assert env.unwrapped.metadata["render_modes"] == ["rgb_array"]  # "human" is PyBullet's GUI
        check_env(env.unwrapped)
    finally:
        env.close()


@pytest.mark.filterwarnings(NOT_NORMALISED)
# Built without gym.make so check_env does not open the "human" GUI window (no display in CI); it warns so.
@pytest.mark.filterwarnings("ignore:.*Not able to test alternative render modes.*:UserWarning")
@requires_pybullet
def test_gymnasium_check_env_pybullet() -> None:
    env = NavEnv(backend="pybullet", render_mode="rgb_array")
    try:
        check_env(env)
    finally:
        env.close()


@pytest.mark.filterwarnings(NOT_NORMALISED)
@pytest.mark.parametrize("backend", BACKENDS)
def test_sb3_check_env(backend: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = NavEnv(backend=backend)
    try:
        sb3_checker.check_env(env, warn=True)
    finally:
        env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_rollout(backend: str) -> None:
    e1, e2 = NavEnv(backend=backend), NavEnv(backend=backend)
    try:
        a = _rollout(e1, seed=5, n=15)
        _assert_same(a, _rollout(e2, seed=5, n=15))
        _assert_same(a, _rollout(e1, seed=5, n=15))  # and again on the same instance
        other = _rollout(e1, seed=6, n=15)
        assert not np.array_equal(other[0][0]["goal"], a[0][0]["goal"])
    finally:
        e1.close()
        e2.close()


def test_observations_stay_in_the_space_and_info_has_the_keys() -> None:
    env = NavEnv(backend="kinematic")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert {"start_pose", "pose_true", "is_success", "judge", "stamp_s", "collision"} <= set(info)
    assert info["judge"] == "ground_truth" and info["is_success"] is False
    np.testing.assert_array_equal(info["start_pose"], env.start_pose)
    np.testing.assert_allclose(obs["goal"], env.goal.astype(np.float32))
    for _ in range(20):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert {
            "pose_true",
            "start_pose",
            "reward_terms",
            "is_success",
            "collision",
            "action_clipped",
            "stamp_s",
        } <= set(info)
        assert np.all(obs["scan"][obs["valid"] == 0] == 0.0)
        assert trunc is False
        if term:
            break


def test_pickle_round_trip_replays() -> None:
    env = NavEnv(backend="kinematic", world="stage")
    ref = _rollout(env, seed=3, n=10)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.world.name == "stage" and clone.config == env.config
    _assert_same(ref, _rollout(clone, seed=3, n=10))
    with pytest.raises(RuntimeError):  # an unpickled env needs a reset, as a fresh one does
        pickle.loads(pickle.dumps(env)).step(np.zeros(2))


def test_make_vec_async_two_envs() -> None:
    envs = gym.make_vec("TurtleBot3Nav-v0", num_envs=2, vectorization_mode="async", backend="kinematic")
    try:
        obs, _ = envs.reset(seed=0)
        assert obs["scan"].shape == (2, 360) and obs["wheel_ticks"].shape == (2, 2)
        assert not np.array_equal(obs["goal"][0], obs["goal"][1])  # seeds 0 and 1
        for _ in range(5):
            obs, rew, _, _, _ = envs.step(np.tile([0.1, 0.2], (2, 1)).astype(np.float32))
        assert rew.shape == (2,) and np.all(np.isfinite(rew))
        assert np.all(obs["wheel_ticks"] > 0)
    finally:
        envs.close()


def test_time_limit_truncates_only_through_the_wrapper() -> None:
    env = gym.make("TurtleBot3Nav-v0", backend="kinematic", max_episode_steps=4)
    env.reset(seed=0)
    outs = [env.step(np.zeros(2, dtype=np.float32)) for _ in range(4)]
    assert [o[3] for o in outs] == [False, False, False, True] and not any(o[2] for o in outs)
    env.close()


# ------------------------------------------------------------------------------ actions
def test_out_of_bound_actions_are_clipped_and_reported() -> None:
    e1, e2 = NavEnv(backend="kinematic"), NavEnv(backend="kinematic")
    e1.reset(seed=2)
    e2.reset(seed=2)
    o1, _, _, _, i1 = e1.step(np.array([1.0, -9.0]))
    o2, _, _, _, i2 = e2.step(np.array([0.22, -2.84], dtype=np.float32))
    assert i1["action_clipped"] is True and i2["action_clipped"] is False
    np.testing.assert_array_equal(i1["pose_true"], i2["pose_true"])  # the clipped action was applied
    np.testing.assert_array_equal(o1["wheel_ticks"], o2["wheel_ticks"])


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [0.1, 0.2, 0.3], [[0.1, 0.2]], 0.1])
def test_invalid_actions_raise(bad: Any) -> None:
    env = NavEnv(backend="kinematic")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad))


# ------------------------------------------------------------------------------ rewards and episode ends
def test_reward_is_the_sum_of_its_terms_and_progress_is_distance_gain() -> None:
    w = RewardWeights(progress_weight_per_m=3.0, time_penalty_per_step=0.05)
    env = NavEnv(backend="kinematic", reward=w)
    _, info = env.reset(seed=4)
    d_prev = info["goal_distance_m"]
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, r, term, _, info = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        terms = info["reward_terms"]
        assert set(terms) == {"progress", "success", "collision", "time"}
        assert r == pytest.approx(sum(terms.values()), abs=1e-12)
        d = math.hypot(*(env.goal - info["pose_true"][:2]))
        assert terms["progress"] == pytest.approx(3.0 * (d_prev - d), abs=1e-12)
        assert terms["time"] == -0.05
        d_prev = d
        if term:
            break


def test_collision_terminates() -> None:
    env = NavEnv(backend="kinematic", world="stage", start=(1.9, 0.0, 0.0), goal=(-1.5, 0.0))
    env.reset(seed=0)
    for _ in range(20):
        _, _, term, trunc, info = env.step(np.array([0.22, 0.0]))
        if term:
            break
    assert term and not trunc and info["collision"]
    assert info["is_success"] is False
    assert info["reward_terms"]["collision"] == -env.config.reward.collision_penalty
    assert info["pose_true"][0] == pytest.approx(2.35 - ROBOT_RADIUS_M, abs=1e-3)


def test_reaching_the_goal_terminates_with_success() -> None:
    env = NavEnv(backend="kinematic", world="stage", start=(-1.5, 0.0, 0.0), goal=(-0.8, 0.0))
    env.reset(seed=0)
    for _ in range(40):
        _, _, term, _, info = env.step(np.array([0.2, 0.0]))
        if term:
            break
    assert term and info["is_success"] is True and not info["collision"]
    assert math.hypot(*(env.goal - info["pose_true"][:2])) <= 0.2
    assert info["reward_terms"]["success"] == env.config.reward.success_bonus


def test_without_ground_truth_the_env_judges_by_odometry() -> None:
    backend = KinematicBackend(stage_world(), odometry=OdometryNoiseConfig(enabled=False), sensing="ideal")
    backend.set_ground_truth_enabled(False)
    env = NavEnv(backend=backend, start=(-1.5, 0.0, 0.0), goal=(-0.8, 0.0))
    _, info = env.reset(seed=0)
    assert "pose_true" not in info and info["judge"] == "odometry"
    for _ in range(40):
        _, _, term, _, info = env.step(np.array([0.2, 0.0]))
        if term:
            break
    assert "pose_true" not in info and info["judge"] == "odometry"
    assert term and info["is_success"]
    # noise-free ticks: the env's dead reckoning is the true pose to tick resolution
    assert math.hypot(*(backend.pose[:2] - env.goal)) <= 0.2 + 1e-3


def test_reset_options_start_goal_world() -> None:
    env = NavEnv(backend="kinematic")
    _, info = env.reset(seed=0, options={"world": "stage", "start": (0.0, -1.5, 0.5), "goal": (1.5, 1.5)})
    assert env.world is not None and env.world.name == "stage" and env.backend.world is env.world
    np.testing.assert_allclose(info["pose_true"], (0.0, -1.5, 0.5))
    np.testing.assert_array_equal(env.goal, (1.5, 1.5))
    # only the goal fixed: the start is sampled, reachable and far enough
    _, info = env.reset(seed=1, options={"goal": (1.5, 1.5)})
    assert math.hypot(*(info["start_pose"][:2] - (1.5, 1.5))) >= env.config.min_start_goal_distance_m
    assert env.world.is_free(info["start_pose"][:2], env.config.start_margin_m)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"pose": (0, 0, 0)})
    with pytest.raises(ValueError, match="unknown NavEnv option"):
        NavEnv(backend="kinematic", goal_tolerance=0.3)
    with pytest.raises(ValueError, match="goal_tolerance_m"):
        NavConfig(goal_tolerance_m=-1.0)


# ------------------------------------------------------------------------------ rendering
def test_rgb_array_frame_shows_robot_and_goal() -> None:
    env = NavEnv(backend="kinematic", world="stage", render_mode="rgb_array", start=(-1.5, 0.0, 0.0), goal=(1.5, 1.5))
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.2, 0.3]))
    img = env.render()
    assert img is not None and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    r = env._renderer
    assert r is not None
    pose = env.last_frame.pose_true
    behind = pose[:2] - 0.5 * ROBOT_RADIUS_M * np.array([np.cos(pose[2]), np.sin(pose[2])])  # off the heading tick
    (rr, rc), (gr, gc) = r.to_pixels(np.array([behind, env.goal]))
    assert tuple(img[rr, rc]) == ROBOT_RGB and tuple(img[gr, gc]) == GOAL_RGB
    # at least one scan endpoint pixel is drawn red at the first valid beam's hit point
    f = env.last_frame
    i = int(np.flatnonzero(f.valid)[0])
    th = f.pose_true[2]
    hit = (
        f.pose_true[:2]
        + SCAN_OFFSET_X_M * np.array([np.cos(th), np.sin(th)])
        + f.scan[i] * np.array([np.cos(th + np.deg2rad(i)), np.sin(th + np.deg2rad(i))])
    )
    ((hr, hc),) = r.to_pixels(hit[None])
    assert tuple(img[hr, hc]) == (220, 30, 30)


def test_backend_without_world_needs_a_goal_and_judges_by_odometry() -> None:
    backend = NoWorldBackend(stage_world(), (-1.5, 0.0, 0.0))
    env = NavEnv(backend=backend, render_mode="rgb_array")  # type: ignore[arg-type]
    assert env.world is None and env.metadata["render_modes"] == ["rgb_array"]
    with pytest.raises(ValueError, match="needs a goal"):
        env.reset(seed=0)
    _, info = env.reset(seed=0, options={"goal": (0.7, 0.0)})  # 0.7 m ahead in the odometry frame
    assert backend.reset_options[-1] in (None, {})  # no start or world pushed onto a real robot
    np.testing.assert_array_equal(info["start_pose"], np.zeros(3)) and info["judge"] == "odometry"
    for _ in range(40):
        _, _, term, _, info = env.step(np.array([0.2, 0.0]))
        if term:
            break
    assert term and info["is_success"] and "pose_true" not in info
    img = env.render()
    assert img is not None and img.dtype == np.uint8 and img.shape[2] == 3


def test_asking_for_the_current_world_by_name_keeps_it() -> None:
    from navgym.envs.nav_env import NavEnv

    env = NavEnv(backend="kinematic", world="turtlebot3_world")
    try:
        env.reset(seed=0, options={"world": "stage"})
        stage = env.world
        env.reset(seed=1, options={"world": "stage"})
        assert env.world is stage and env.backend.world is stage  # no rebuild
        env.reset(seed=2, options={"world": "random-4"})
        assert env.world is not stage and env.world.name == "random-4"
    finally:
        env.close()
