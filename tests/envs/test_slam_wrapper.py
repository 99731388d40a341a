"""EKFSLAMWrapper / EKFNav-v0: the Gymnasium contract, determinism, pickling, vectorisation, no ground
truth leak, the known-start frame, pose sources, observation geometry and the real-robot path."""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import navgym  # noqa: F401  (registers the ids)
from navgym.envs.nav_env import NavEnv
from navgym.envs.slam_support import local_map_patch
from navgym.envs.slam_wrapper import EKFSLAMWrapper, make_ekf_nav
from navgym.geometry import wrap_angle
from navgym.robot.sensor_models import OdometryNoiseConfig
from navgym.sim.kinematic import KinematicBackend
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import turtlebot3_world
from tests.envs.helpers import BACKENDS, NOT_NORMALISED, NoWorldBackend, pybullet_skip_reason

# check_env is given the wrapper itself: the SLAM wrapper *is* the env under test
WRAPPED = "ignore:.*different from the unwrapped version.*:UserWarning"
START, GOAL = (-2.0, -0.5, 0.0), (-2.5, 0.0)


def _actions(n: int, seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.array([rng.uniform(0.0, 0.2), rng.uniform(-1.0, 1.0)], dtype=np.float32) for _ in range(n)]


def _rollout(env: gym.Env, seed: int, n: int, options: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    obs, _ = env.reset(seed=seed, options=dict(options) if options else None)
    out = [obs]
    for a in _actions(n):
        obs, _, term, trunc, _ = env.step(a)
        out.append(obs)
        if term or trunc:
            break
    return out


def _assert_same_obs(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert len(a) == len(b)
    for oa, ob in zip(a, b, strict=True):
        assert oa.keys() == ob.keys()
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)


# ------------------------------------------------------------------------------ gymnasium contract
@pytest.mark.filterwarnings(NOT_NORMALISED, WRAPPED)
@pytest.mark.filterwarnings("ignore:.*Not able to test alternative render modes.*:UserWarning")
@pytest.mark.parametrize("backend", BACKENDS)
def test_gymnasium_check_env(backend: str) -> None:
    env = make_ekf_nav(backend=backend, local_map_size=16)
    try:
        check_env(env)
    finally:
        env.close()


@pytest.mark.filterwarnings(NOT_NORMALISED, WRAPPED)
@pytest.mark.parametrize("backend", BACKENDS)
def test_sb3_check_env(backend: str) -> None:
    """flat_cov=True is the SB3-ready variant (1D pose_cov); the default (3, 3) covariance passes too but SB3
    recommends flattening it (its only remark, checked in the second run)."""
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make_ekf_nav(backend=backend, flat_cov=True)
    try:
        sb3_checker.check_env(env, warn=True)
    finally:
        env.close()
    env = make_ekf_nav(backend=backend)
    try:
        with pytest.warns(UserWarning, match="pose_cov has an unconventional shape"):
            sb3_checker.check_env(env, warn=True)
    finally:
        env.close()


@pytest.mark.parametrize(("env_id", "backend"), [("EKFNavFast-v0", "kinematic"), ("EKFNav-v0", "pybullet")])
def test_registered_ids_build_the_wrapper(env_id: str, backend: str) -> None:
    if backend == "pybullet" and pybullet_skip_reason() is not None:
        pytest.skip(str(pybullet_skip_reason()))
    env = gym.make(env_id)
    try:
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert type(env.unwrapped.backend).__name__ == (
            "KinematicBackend" if backend == "kinematic" else "PyBulletBackend"
        )
        assert isinstance(env.get_wrapper_attr("occupancy_grid"), OccupancyGrid)
        assert env.get_wrapper_attr("pose_source") == "ekf" and env.spec is not None
        assert env.spec.max_episode_steps == 600
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    finally:
        env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_rollout(backend: str) -> None:
    e1, e2 = make_ekf_nav(backend=backend), make_ekf_nav(backend=backend)
    try:
        a = _rollout(e1, 3, 20)
        _assert_same_obs(a, _rollout(e2, 3, 20))
        _assert_same_obs(a, _rollout(e1, 3, 20))  # again on the same instance
        assert not np.array_equal(_rollout(e1, 4, 0)[0]["goal_polar"], a[0]["goal_polar"])
    finally:
        e1.close()
        e2.close()


def test_pickle_round_trip_gives_the_same_rollout() -> None:
    env = make_ekf_nav(backend="kinematic", pose_source="odom", local_map_size=8)
    try:
        _rollout(env, 0, 3)
        clone = pickle.loads(pickle.dumps(env))
        assert isinstance(clone, EKFSLAMWrapper) and clone.pose_source == "odom" and clone.local_map_size == 8
        _assert_same_obs(_rollout(env, 7, 10), _rollout(clone, 7, 10))
        clone.close()
    finally:
        env.close()


def test_make_vec_async_two_envs() -> None:
    envs = gym.make_vec("EKFNavFast-v0", num_envs=2, vectorization_mode="async")
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs["pose"].shape == (2, 3) and obs["pose_cov"].shape == (2, 3, 3)
        assert not np.array_equal(obs["pose"][0], obs["pose"][1])  # different seeds, different starts
        for _ in range(3):
            obs, _, _, _, infos = envs.step(np.tile(np.array([0.1, 0.3], dtype=np.float32), (2, 1)))
        assert envs.observation_space.contains(obs)
        assert np.all(np.isfinite(infos["pose_error_m"]))
    finally:
        envs.close()


# ------------------------------------------------------------------------------ what the agent may know
def test_no_ground_truth_leak() -> None:
    """The same run with the backend's ground truth switched off gives the same observations."""
    envs = []
    for gt in (True, False):
        backend = KinematicBackend(turtlebot3_world())
        backend.set_ground_truth_enabled(gt)
        envs.append(EKFSLAMWrapper(NavEnv(backend=backend, start=START, goal=GOAL), local_map_size=12))
    try:
        with_gt, without = (_rollout(e, 11, 40) for e in envs)
        _assert_same_obs(with_gt, without)
        np.testing.assert_array_equal(envs[0].occupancy_grid.log_odds, envs[1].occupancy_grid.log_odds)
        np.testing.assert_array_equal(envs[0].landmarks, envs[1].landmarks)
        _, _, _, _, info = envs[1].step(np.zeros(2, dtype=np.float32))
        assert "pose_true" not in info and info["judge"] == "slam" and "nees" not in info
    finally:
        for e in envs:
            e.close()


def test_filter_starts_at_the_known_start_with_zero_covariance() -> None:
    env = make_ekf_nav(backend="kinematic")
    try:
        obs, info = env.reset(seed=5, options={"start": (-0.55, -0.55, 2.0)})  # among the pillars
        np.testing.assert_allclose(obs["pose"], info["start_pose"], atol=1e-6)
        np.testing.assert_array_equal(obs["pose_cov"], np.zeros((3, 3)))
        np.testing.assert_allclose(info["pose_true"], info["start_pose"])
        assert info["n_landmarks"] == info["new"] > 0  # the first scan initialises the landmark map
        assert env.occupancy_grid.observed.any()
        # the grid covers the world's bounds
        xmin, xmax, ymin, ymax = env.occupancy_grid.extent_m
        bx0, by0, bx1, by1 = env.unwrapped.world.bounds
        assert xmin <= bx0 and ymin <= by0 and xmax >= bx1 and ymax >= by1
        assert env.occupancy_grid.resolution_m == 0.05
    finally:
        env.close()


def test_observation_geometry_and_info() -> None:
    env = make_ekf_nav(backend="kinematic", scan_downsample=4)
    try:
        obs, _ = env.reset(seed=2, options={"start": START, "goal": GOAL})
        act = np.array([0.5, -0.4], dtype=np.float32)  # v beyond the limit: clipped
        obs, _, _, _, info = env.step(act)
        np.testing.assert_allclose(obs["last_action"], [0.22, -0.4], rtol=1e-6)
        pose, goal = obs["pose"].astype(np.float64), env.get_wrapper_attr("goal_xy")
        d = goal - pose[:2]
        assert np.isclose(obs["goal_polar"][0], np.hypot(*d), atol=1e-5)
        assert np.isclose(obs["goal_polar"][1], wrap_angle(np.arctan2(d[1], d[0]) - pose[2]), atol=1e-5)
        np.testing.assert_allclose(pose, info["pose_est"], atol=1e-5)
        np.testing.assert_allclose(obs["pose_cov"], info["pose_est_cov"], rtol=1e-5, atol=1e-12)
        assert np.isclose(info["pose_error_m"], np.hypot(*(info["pose_est"][:2] - info["pose_true"][:2])))
        assert len(info["nis"]) == info["associated"] and info["n_detections"] >= info["associated"]
        # scan_downsample=4: min over each group of 4 valid beams
        raw = env.unwrapped.last_frame
        s = np.where(raw.valid, raw.scan, np.inf).reshape(90, 4).min(axis=1)
        np.testing.assert_array_equal(obs["valid"], raw.valid.reshape(90, 4).any(axis=1))
        np.testing.assert_array_equal(obs["scan"], np.where(np.isfinite(s), s, 0.0).astype(np.float32))
    finally:
        env.close()


@pytest.mark.parametrize("source", ["ekf", "odom", "gt"])
def test_pose_source_feeds_observation_and_map(source: str) -> None:
    env = make_ekf_nav(backend="kinematic", pose_source=source)
    try:
        env.reset(seed=1, options={"start": START, "goal": GOAL})
        for a in _actions(10):
            obs, _, _, _, info = env.step(a)
        key = {"ekf": "pose_est", "odom": "pose_odom", "gt": "pose_true"}[source]
        np.testing.assert_allclose(obs["pose"], info[key], atol=1e-5)
        np.testing.assert_allclose(info["pose_obs"], info[key])
        if source == "gt":
            np.testing.assert_array_equal(obs["pose_cov"], 0.0)
    finally:
        env.close()


def test_odometry_is_dead_reckoning_of_the_same_ticks() -> None:
    """Noise-free encoders: the odometry pose follows the truth to tick resolution over 10 s."""
    env = make_ekf_nav(
        backend="kinematic", sensing="ideal", odometry=OdometryNoiseConfig(enabled=False), noise_model="oracle"
    )
    try:
        env.reset(seed=0, options={"start": START, "goal": GOAL})
        for _ in range(50):
            _, _, _, _, info = env.step(np.array([0.1, 0.2], dtype=np.float32))
        assert np.hypot(*(info["pose_odom"][:2] - info["pose_true"][:2])) < 0.01
        # the oracle ablation matches the filter's motion noise to the odometry model: no slip modelled
        assert env.ekf_config.motion_noise.wheel_noise_frac == 0.0
        assert info["noise_model"] == "oracle"
    finally:
        env.close()


def test_local_map_patch_is_egocentric() -> None:
    grid = OccupancyGrid(4.0, 4.0, 0.05, origin_xy=(-2.0, -2.0))
    occ = grid.world_to_cell(np.array([1.0, 0.0]))  # one occupied cell 1 m east of the origin, the rest free
    grid.log_odds[:] = -4.0
    grid.log_odds[occ[0], occ[1]] = 4.0
    grid.observed[:] = True
    n = 64
    facing_east = local_map_patch(grid, np.array([0.0, 0.0, 0.0]), n, 0.05)
    facing_north = local_map_patch(grid, np.array([0.0, 0.0, np.pi / 2]), n, 0.05)
    r, c = np.unravel_index(np.argmax(facing_east), facing_east.shape)
    assert r < n / 2 - 15 and abs(c - (n - 1) / 2) <= 1  # straight ahead = up
    r, c = np.unravel_index(np.argmax(facing_north), facing_north.shape)
    assert c > n / 2 + 15 and abs(r - (n - 1) / 2) <= 1  # east is on the right when facing north
    assert facing_east.dtype == np.uint8 and facing_east.min() == np.rint(255 * grid.probability().min())  # P x 255
    unknown = local_map_patch(OccupancyGrid(1.0, 1.0, 0.05), np.zeros(3), 8, 0.05)
    assert np.all(unknown == 128)


def test_invalid_arguments_raise() -> None:
    with pytest.raises(ValueError, match="pose_source"):
        make_ekf_nav(backend="kinematic", pose_source="lidar")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="scan_downsample"):
        make_ekf_nav(backend="kinematic", scan_downsample=7)
    with pytest.raises(ValueError, match="local_map_size"):
        make_ekf_nav(backend="kinematic", local_map_size=-1)


# ------------------------------------------------------------------------------ a sequence of goals on one map
@pytest.mark.parametrize("backend", BACKENDS)
def test_keep_map_reset_is_one_more_update_at_the_same_pose(backend: str) -> None:
    """reset(keep_map=True): nothing is re-initialised; the reset's scan is one more EKF update and one
    more grid ray-cast at the pose the robot stands at, and the next steps predict from the new ticks."""
    import copy

    env = make_ekf_nav(backend=backend)
    try:
        env.reset(seed=2, options={"start": START, "goal": GOAL})
        for a in _actions(25):
            _, _, term, _, info = env.step(a)
            assert not term
        true_before = info["pose_true"].copy()
        slam_ref, grid_ref = copy.deepcopy(env.slam), env.occupancy_grid.copy()
        odom_before = env.odom_pose
        obs, info = env.reset(options={"keep_map": True, "goal": (1.65, 1.65)})
        # the robot stays where it was (PyBullet lets it settle for a few physics steps)
        np.testing.assert_allclose(info["pose_true"][:2], true_before[:2], atol=2e-3)
        np.testing.assert_allclose(info["start_pose"], true_before)
        np.testing.assert_array_equal(env.goal_xy, [1.65, 1.65])
        np.testing.assert_array_equal(env.odom_pose, odom_before)  # dead reckoning continues
        scan, valid = obs["scan"].astype(np.float64), obs["valid"].astype(bool)
        slam_ref.update(env.detect(scan, valid))
        np.testing.assert_array_equal(env.slam.mean, slam_ref.mean)
        np.testing.assert_array_equal(env.slam.cov, slam_ref.cov)
        assert np.linalg.norm(env.slam.pose_cov) > 0  # not the known-start zero covariance
        grid_ref.update(
            env.slam.pose, scan, valid, angles_rad=env.angles_rad, sensor_offset_xy=env.landmark_config.sensor_offset_xy
        )
        np.testing.assert_array_equal(env.occupancy_grid.log_odds, grid_ref.log_odds)
        np.testing.assert_array_equal(obs["goal_polar"][0], np.float32(np.hypot(*(env.goal_xy - env.est_pose[:2]))))
        err_at_reset = info["pose_error_m"]
        for _ in range(10):  # the encoders restart at the reset: no jump in the prediction
            _, _, _, _, info = env.step(np.array([0.1, 0.0], dtype=np.float32))
        assert info["pose_error_m"] < err_at_reset + 0.02
        assert np.hypot(*(info["pose_true"][:2] - true_before[:2])) > 0.1  # it did drive
        # without keep_map the next reset starts afresh at the known start
        obs, info = env.reset(seed=2, options={"start": START, "goal": GOAL})
        np.testing.assert_array_equal(obs["pose_cov"], np.zeros((3, 3)))
        assert env.slam.n_landmarks == info["new"]
    finally:
        env.close()


def test_keep_map_reset_rejects_what_it_cannot_do() -> None:
    env = make_ekf_nav(backend="kinematic")
    try:
        with pytest.raises(ValueError, match="previous reset"):
            env.reset(options={"keep_map": True, "goal": GOAL})
        env.reset(seed=0, options={"start": START, "goal": GOAL})
        with pytest.raises(ValueError, match="start"):
            env.reset(options={"keep_map": True, "start": START})
        _, info = env.reset(options={"keep_map": True})  # no goal: NavEnv samples one reachable from here
        np.testing.assert_allclose(info["start_pose"], START)
        assert np.hypot(*(env.goal_xy - np.array(START[:2]))) >= env.unwrapped.config.min_start_goal_distance_m
    finally:
        env.close()


# ------------------------------------------------------------------------------ the real-robot path
def test_real_robot_path_default_grid_and_slam_judge() -> None:
    # the user gives no start: odometry (and the filter) start at the origin of the map frame
    env = EKFSLAMWrapper(NavEnv(backend=NoWorldBackend(turtlebot3_world(), START), world=None, goal=(0.3, 0.0)))
    try:
        obs, info = env.reset(seed=0)
        np.testing.assert_array_equal(obs["pose"], 0.0)
        xmin, xmax, ymin, ymax = env.occupancy_grid.extent_m
        assert np.allclose([xmin, xmax, ymin, ymax], [-10.0, 10.0, -10.0, 10.0])
        for _ in range(20):
            _, reward, term, _, info = env.step(np.array([0.1, 0.0], dtype=np.float32))
            if term:
                break
        assert term and info["judge"] == "slam" and info["is_success"]
        assert np.hypot(*(env.est_pose[:2] - env.goal_xy)) <= 0.2
        assert np.isclose(reward, sum(info["reward_terms"].values()))
    finally:
        env.close()


# ------------------------------------------------------------------------------ settings through gym.make
def test_documented_slam_keywords_reach_the_pipeline() -> None:
    env = gym.make("EKFNavFast-v0", grid_margin_m=1.0, landmark_max_range_m=1.2, confirm_hits=2)
    try:
        env.reset(seed=0, options={"start": START, "goal": GOAL})
        xmin, _, ymin, _ = env.get_wrapper_attr("occupancy_grid").extent_m
        bx0, by0, _, _ = env.get_wrapper_attr("world").bounds
        assert np.isclose(xmin, bx0 - 1.0) and np.isclose(ymin, by0 - 1.0)  # margin 1.0 m, not 0.5
        frame = env.get_wrapper_attr("last_frame")
        dets = env.get_wrapper_attr("detect")(frame.scan.astype(np.float64), frame.valid.astype(bool))
        assert all(d.z[0] <= 1.2 for d in dets)
        assert env.get_wrapper_attr("settings").confirm_hits == 2
    finally:
        env.close()
    with pytest.raises(ValueError, match="grid_margn_m"):
        gym.make("EKFNavFast-v0", grid_margn_m=1.0)


def test_env_spec_json_round_trip_rebuilds_the_env() -> None:
    from gymnasium.envs.registration import EnvSpec

    env = gym.make(
        "EKFNavFast-v0",
        grid_margin_m=1.0,
        local_map_size=8,
        landmark_config={"range_floor_m": 0.004},
        odometry={"wheel_scale_std": 0.003, "slip_std": 0.02, "enabled": True},
    )
    try:
        spec = EnvSpec.from_json(env.spec.to_json())  # type: ignore[union-attr]
        clone = gym.make(spec)
        try:
            assert clone.get_wrapper_attr("settings") == env.get_wrapper_attr("settings")
            assert clone.get_wrapper_attr("landmark_config").range_floor_m == 0.004
            _assert_same_obs(_rollout(env, 3, 5), _rollout(clone, 3, 5))
        finally:
            clone.close()
    finally:
        env.close()


def test_estimator_settings_do_not_depend_on_the_constructor_or_the_simulator() -> None:
    """Nominal: the same Q and R whatever the sensing profile and whether built by make_ekf_nav or by
    hand; the oracle ablation follows the simulator and says so in info."""
    a = make_ekf_nav(backend="kinematic", sensing="harsh")
    b = EKFSLAMWrapper(NavEnv(backend="kinematic", sensing="ideal", lidar={"noise": "gaussian"}))
    c = make_ekf_nav(backend="kinematic", sensing="harsh", noise_model="oracle")
    try:
        assert a.ekf_config == b.ekf_config and a.landmark_config == b.landmark_config
        assert c.landmark_config != a.landmark_config and c.ekf_config != a.ekf_config
        assert a.reset(seed=0)[1]["noise_model"] == "nominal" and c.reset(seed=0)[1]["noise_model"] == "oracle"
    finally:
        for e in (a, b, c):
            e.close()


def test_info_reports_sources_landmark_management_and_lost() -> None:
    env = make_ekf_nav(backend="kinematic")
    try:
        _, info = env.reset(seed=2, options={"start": START, "goal": GOAL})
        assert info["pose_sources"] == [] and info["n_tentative"] == info["new"] and info["n_confirmed"] == 0
        for a in _actions(15):
            _, _, term, _, info = env.step(a)
            if term:
                break
        assert info["pose_sources"][0] == "odometry" and "landmarks" in info["pose_sources"]
        assert info["n_confirmed"] == len(env.landmarks) > 0  # the wrapper's landmarks are the confirmed ones
        assert info["n_landmarks"] == info["n_confirmed"] + info["n_tentative"]
        assert info["lost"] is False and isinstance(info["steps_since_localised"], int)
    finally:
        env.close()


def test_nav_env_judges_with_the_registered_estimator_without_ground_truth() -> None:
    """The one place an episode is judged: without ground truth NavEnv uses the estimator's pose."""

    class AtTheGoal:
        judge_name = "fake"

        def on_reset(self, frame: Any, start_pose: np.ndarray, world: Any) -> np.ndarray:
            return np.array([0.0, 0.0, 0.0])

        def on_step(self, frame: Any) -> np.ndarray:
            return np.array([0.3, 0.0, 0.0])  # claims to stand on the goal

    env = NavEnv(backend=NoWorldBackend(turtlebot3_world(), START), world=None, goal=(0.3, 0.0))
    env.set_pose_estimator(AtTheGoal())
    try:
        _, info = env.reset(seed=0)
        assert info["judge"] == "fake"
        _, reward, term, _, info = env.step(np.zeros(2, dtype=np.float32))
        assert term and info["is_success"] and info["judge"] == "fake" and info["goal_distance_m"] == 0.0
        assert np.isclose(reward, sum(info["reward_terms"].values())) and info["reward_terms"]["success"] > 0
    finally:
        env.close()
    with pytest.raises(ValueError, match="PoseEstimator"):
        env.set_pose_estimator(object())  # type: ignore[arg-type]


def test_scan_deskew_follows_the_simulated_scan_timing() -> None:
    """deskew='auto': a rotating scan (datasheet) is de-skewed, the 'ideal' one-instant scan is not; an
    explicit choice wins."""
    envs = [
        make_ekf_nav(backend="kinematic"),
        make_ekf_nav(backend="kinematic", sensing="ideal"),
        make_ekf_nav(backend="kinematic", sensing="ideal", deskew="on"),
        EKFSLAMWrapper(NavEnv(backend=NoWorldBackend(turtlebot3_world(), START), world=None, goal=(0.3, 0.0))),
    ]
    try:  # the last: no world = the real robot, whose backend de-skews its scans itself
        assert [e.pipeline.settings.deskew for e in envs] == ["auto", "off", "on", "off"]
        assert all(e.settings.deskew == d for e, d in zip(envs, ("auto", "auto", "on", "auto"), strict=True))
    finally:
        for e in envs:
            e.close()
