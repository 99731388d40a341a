"""``EKFNav-v0``: the navigation env seen through EKF-SLAM and occupancy-grid mapping.

The wrapper reads only what a real robot has (encoder ticks and the scan in the observation), so it
works over every ``RobotBackend``: per step it predicts with the tick increments (Algorithm 1 lines 3-5,
eq. 3.19-3.22), extracts landmarks (section 4.2), associates and updates (lines 9-18, eq. 4.3), then
ray-casts the scan into the occupancy grid from the *corrected* pose (section 4.4, eq. 4.6-4.7).
"""

from __future__ import annotations

import logging
import operator
from collections.abc import Mapping
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from navgym.constants import LIDAR_MAX_RANGE_M
from navgym.envs.nav_env import GOAL_BOUND_M
from navgym.envs.reward import reward_terms
from navgym.envs.slam_support import (
    dead_reckoning_step,
    landmark_config_for,
    local_map_patch,
    motion_noise_for,
    pose_nees,
)
from navgym.geometry import FloatArray, wrap_angle
from navgym.robot.backend import RobotBackend
from navgym.slam.ekf import EKFSLAM, EKFConfig, UpdateStats
from navgym.slam.grid import OccupancyGrid
from navgym.slam.landmarks import LandmarkConfig, extract_landmarks
from navgym.slam.types import Detection
from navgym.worlds import World

log = logging.getLogger(__name__)

PoseSource = Literal["ekf", "odom", "gt"]
POSE_SOURCES = ("ekf", "odom", "gt")
_XY_BOUND_M = GOAL_BOUND_M  # |x|, |y| of any indoor pose (NavEnv's goal bound); values are clipped to it
_COV_BOUND = 1.0e4  # |covariance entries| in the observation, clipped (100 m / 100 rad 1-sigma)


def _f32(*v: float) -> NDArray[np.float32]:
    return np.array(v, dtype=np.float32)


def _copy_of(path: str, doc: str) -> Any:  # a property (typed Any: agents read it via get_wrapper_attr)
    """Read-only property: a copy of the array at a dotted attribute path of the instance (so a caller
    cannot change the filter's state through it)."""
    get = operator.attrgetter(path)
    return property(lambda self: get(self).copy(), doc=doc)


class EKFSLAMWrapper(
    gym.Wrapper[dict[str, Any], NDArray[np.float32], dict[str, Any], NDArray[np.float32]],
    gym.utils.RecordConstructorArgs,
):
    """
    ## Description
    Wraps a navigation env (``NavEnv`` over any ``RobotBackend``) in EKF-SLAM with cylinder landmarks and
    log-odds occupancy mapping, so an agent sees only what a real TurtleBot3 could know: its *estimated*
    pose and uncertainty, the goal relative to that estimate, and the scan. Everything lives in one world
    ("map") frame: the filter starts at the known start pose (``info["start_pose"]``) with zero pose
    covariance (design document section 4.1); the grid is mapped from the corrected pose (section 4.4).
    ``pose_source="odom"`` or ``"gt"`` feed the same observation and map from dead reckoning or ground
    truth instead (ablations; the EKF still runs and is reported in ``info``).

    ## Action Space
    The wrapped env's: ``Box([-0.22, -2.84], [0.22, 2.84], float32)``: v [m/s], omega [rad/s].

    ## Observation Space
    A flat ``Dict`` (B = 360 / ``scan_downsample`` beams):

    | Key | Num | Observation | Min | Max | Unit |
    |---|---|---|---|---|---|
    | ``scan`` | B | range: min over each group of ``scan_downsample`` valid beams (0 = none) | 0 | 3.5 | m |
    | ``valid`` | B | 1 where the beam (group) has a return | 0 | 1 | - |
    | ``pose`` | 3 | estimated x, y, theta in the world frame | -100 / -pi | 100 / pi | m, rad |
    | ``pose_cov`` | 3x3 (9 if ``flat_cov``) | covariance of ``pose`` (clipped) | -1e4 | 1e4 | m^2, m rad, rad^2 |
    | ``goal_polar`` | 2 | goal distance, bearing in the estimated robot frame | 0 / -pi | 283 / pi | m, rad |
    | ``last_action`` | 2 | last command after clipping (0 after reset) | action low | action high | m/s, rad/s |
    | ``local_map`` | NxN | if ``local_map_size`` = N > 0: egocentric P(occupied) x 255 | 0 | 255 | - |

    ``local_map``: row 0 is N/2 cells ahead of the robot, column 0 on its left, 128 = never observed.

    The full map, landmarks and covariances are attributes (``env.get_wrapper_attr(name)``):
    ``occupancy_grid``, ``slam``, ``est_pose``, ``odom_pose``, ``landmarks``, ``landmark_covs``, ``goal_xy``.

    ## Rewards
    Those of the wrapped env (``info["reward_terms"]``), unchanged.

    ## Starting State
    The wrapped env's start pose; the filter's mean is set to it with zero covariance and the first scan
    initialises the map and landmarks. ``reset(options={"keep_map": True, "goal": (x, y)})`` instead
    continues from where the robot stands with the same filter, landmarks and grid (a sequence of goals
    on one SLAM map; in sim the robot is re-placed at its current true pose, at rest).

    ## Episode End
    1. Termination: as the wrapped env (collision; goal within tolerance judged from ground truth in
       sim). Without ground truth (real robot) the goal is judged from the SLAM estimate
       (``info["judge"] = "slam"``).
    2. Truncation: the time limit of the registration (600 steps = 120 s).

    ## Information
    Adds ``pose_est`` (EKF), ``pose_odom`` (dead reckoning from the same ticks), ``pose_obs`` (the pose
    in the observation), ``pose_error_m`` and ``nees`` (sim only; ``nees`` is left out while the pose covariance is
    numerically singular, i.e. the first steps after the known start),
    ``nis`` (list, one per associated detection this step), ``n_landmarks``, ``associated``, ``new``,
    ``rejected``, ``n_detections``.

    ## Arguments
    ```python
    env = gym.make("EKFNav-v0")                        # PyBullet backend, turtlebot3_world
    env = gym.make("EKFNavFast-v0", pose_source="odom", local_map_size=64)
    ```
    | Argument | Default | Meaning |
    |---|---|---|
    | ``pose_source`` | "ekf" | pose fed to the observation and the map: "ekf", "odom" or "gt" |
    | ``local_map_size`` | 0 | side N [cells] of the egocentric patch; 0 disables it |
    | ``local_map_resolution_m`` | 0.05 | patch cell size [m] |
    | ``scan_downsample`` | 1 | beams per observed beam (must divide 360) |
    | ``flat_cov`` | False | ``pose_cov`` as (9,) instead of (3, 3) |
    | ``ekf_config`` / ``landmark_config`` | matched to the sim's noise | filter and detector settings |
    | ``grid_resolution_m`` / ``grid_margin_m`` | 0.05 / 0.5 | grid cell and margin around the world bounds |
    | ``real_grid_size_m`` | 20.0 | grid side centred on the start when there is no world (real robot) |
    | ``landmark_max_range_m`` | 2.5 | detections farther than this are dropped (wall fragments at 3.5 m pass as arcs) |

    ## Version History
    * v0: initial version.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        pose_source: PoseSource = "ekf",
        local_map_size: int = 0,
        local_map_resolution_m: float = 0.05,
        scan_downsample: int = 1,
        flat_cov: bool = False,
        ekf_config: EKFConfig | None = None,
        landmark_config: LandmarkConfig | None = None,
        grid_resolution_m: float = 0.05,
        grid_margin_m: float = 0.5,
        real_grid_size_m: float = 20.0,
        landmark_max_range_m: float = 2.5,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            pose_source=pose_source,
            local_map_size=local_map_size,
            local_map_resolution_m=local_map_resolution_m,
            scan_downsample=scan_downsample,
            flat_cov=flat_cov,
            ekf_config=ekf_config,
            landmark_config=landmark_config,
            grid_resolution_m=grid_resolution_m,
            grid_margin_m=grid_margin_m,
            real_grid_size_m=real_grid_size_m,
            landmark_max_range_m=landmark_max_range_m,
        )
        gym.Wrapper.__init__(self, env)
        if pose_source not in POSE_SOURCES:
            raise ValueError(f"pose_source must be one of {POSE_SOURCES}, got {pose_source!r}")
        n_beams = int(env.observation_space["scan"].shape[0])  # type: ignore[index]
        if not (isinstance(scan_downsample, int) and scan_downsample >= 1 and n_beams % scan_downsample == 0):
            raise ValueError(f"scan_downsample must be a positive divisor of {n_beams}, got {scan_downsample!r}")
        if not (isinstance(local_map_size, int) and local_map_size >= 0):
            raise ValueError(f"local_map_size must be an integer >= 0, got {local_map_size!r}")
        for name, v in (
            ("local_map_resolution_m", local_map_resolution_m),
            ("grid_resolution_m", grid_resolution_m),
            ("real_grid_size_m", real_grid_size_m),
            ("landmark_max_range_m", landmark_max_range_m),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (np.isfinite(grid_margin_m) and grid_margin_m >= 0):
            raise ValueError(f"grid_margin_m must be finite and >= 0, got {grid_margin_m!r}")
        self.pose_source: PoseSource = pose_source
        self.local_map_size = local_map_size
        self.local_map_resolution_m = float(local_map_resolution_m)
        self.scan_downsample = scan_downsample
        self.flat_cov = flat_cov
        self.grid_resolution_m = float(grid_resolution_m)
        self.grid_margin_m = float(grid_margin_m)
        self.real_grid_size_m = float(real_grid_size_m)
        self.landmark_max_range_m = float(landmark_max_range_m)
        base = env.unwrapped
        odo_cfg = getattr(getattr(base, "config", None), "odometry", None)
        self.ekf_config = ekf_config or EKFConfig(motion_noise=motion_noise_for(odo_cfg))
        self.landmark_config = landmark_config or LandmarkConfig()
        self._angles = np.arange(n_beams) * (2.0 * np.pi / n_beams)

        act = env.action_space
        b = n_beams // scan_downsample
        obs: dict[str, spaces.Space[Any]] = {
            "scan": spaces.Box(0.0, LIDAR_MAX_RANGE_M, (b,), np.float32),
            "valid": spaces.MultiBinary(b),
            "pose": spaces.Box(
                _f32(-_XY_BOUND_M, -_XY_BOUND_M, -np.pi), _f32(_XY_BOUND_M, _XY_BOUND_M, np.pi), (3,), np.float32
            ),
            "pose_cov": spaces.Box(-_COV_BOUND, _COV_BOUND, (9,) if flat_cov else (3, 3), np.float32),
            "goal_polar": spaces.Box(
                _f32(0.0, -np.pi), _f32(2.0 * np.hypot(_XY_BOUND_M, _XY_BOUND_M), np.pi), (2,), np.float32
            ),
            "last_action": spaces.Box(act.low, act.high, (2,), np.float32),  # type: ignore[attr-defined]
        }
        if local_map_size > 0:
            obs["local_map"] = spaces.Box(0, 255, (local_map_size, local_map_size), np.uint8)
        self.observation_space = spaces.Dict(obs)

        self.slam: EKFSLAM = EKFSLAM(np.zeros(3), self.ekf_config)
        self.occupancy_grid: OccupancyGrid = OccupancyGrid(1.0, 1.0, self.grid_resolution_m)
        self._odom = np.zeros(3)
        self._odom_cov = np.zeros((3, 3))
        self._true: FloatArray | None = None
        self._ticks = np.zeros(2, dtype=np.int64)
        self._goal = np.zeros(2)
        self._last_action = np.zeros(2, dtype=np.float32)
        self._goal_dist = 0.0
        self._n_detections = 0
        self._last_stats = UpdateStats()
        self._has_reset = False

    # ------------------------------------------------------------------ attributes for agents / planners
    est_pose = _copy_of("slam.pose", "EKF pose (x, y, theta) in the world frame.")
    odom_pose = _copy_of("_odom", "Dead-reckoning pose from the same ticks and motion model.")
    odom_pose_cov = _copy_of("_odom_cov", "Covariance (3, 3) of ``odom_pose``.")
    landmarks = _copy_of("slam.landmarks", "EKF landmark positions (M, 2) in the world frame.")
    landmark_covs = _copy_of("slam.landmark_covs", "Covariances (M, 2, 2) of ``landmarks``.")
    goal_xy = _copy_of("_goal", "Goal position (x, y) in the world frame.")

    @property
    def obs_pose(self) -> tuple[FloatArray, FloatArray]:
        """(pose, covariance) that the observation and the map use (per ``pose_source``)."""
        if self.pose_source == "ekf":
            return self.slam.pose, self.slam.pose_cov
        if self.pose_source == "odom":
            return self._odom, self._odom_cov
        if self._true is None:
            raise RuntimeError("pose_source='gt' needs a backend with ground truth (info['pose_true'])")
        return self._true, np.zeros((3, 3))

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode. ``options`` go to the wrapped env (``start``, ``goal``, ``world``), except
        ``keep_map`` (bool, default False): continue from where the robot stands with the same filter
        (pose, covariance, landmarks), dead reckoning and occupancy grid, toward a new ``goal`` (sampled
        when absent); a sequence of goals on one SLAM map. It needs a previous reset and rejects
        ``start`` / ``world``: in sim the robot is re-placed at its current true pose, at rest."""
        opts = dict(options or {})
        keep_map = bool(opts.pop("keep_map", False))
        if keep_map:
            if not self._has_reset:
                raise ValueError("options['keep_map'] needs a previous reset: there is no map to keep yet")
            bad = sorted(k for k in ("start", "world") if opts.get(k) is not None)
            if bad:
                raise ValueError(f"options['keep_map'] continues from the current pose; {bad} not allowed with it")
            here = self._true if self._true is not None else self.slam.pose  # sim: where the robot truly is
            opts["start"] = tuple(float(v) for v in here)
        obs, info = self.env.reset(seed=seed, options=opts or None)
        self._has_reset = True
        self._ticks = np.asarray(obs["wheel_ticks"], dtype=np.int64).copy()
        self._last_action = np.zeros(2, dtype=np.float32)
        if not keep_map:
            start = np.asarray(info.get("start_pose", (0.0, 0.0, 0.0)), dtype=np.float64)
            self.slam = EKFSLAM(start, self.ekf_config)  # known start: zero pose covariance (section 4.1)
            self._odom, self._odom_cov = start.copy(), np.zeros((3, 3))
            self._new_grid(start)
        self._true = self._pose_true(info)
        self._last_stats = self._perceive(obs)
        self._goal_dist = float(np.hypot(*(self._goal - self.slam.pose[:2])))
        return self._observation(obs), self._info(info, obs)

    def step(self, action: NDArray[np.float32]) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        act = self.env.action_space
        self._last_action = np.clip(np.asarray(action, dtype=np.float32).reshape(2), act.low, act.high)  # type: ignore[attr-defined]
        ticks = np.asarray(obs["wheel_ticks"], dtype=np.int64)
        dticks, self._ticks = ticks - self._ticks, ticks.copy()
        self._predict(dticks)
        self._true = self._pose_true(info)
        self._last_stats = self._perceive(obs)
        out = self._info(info, obs)
        if self._true is None:  # no ground truth (real robot): judge the goal and progress from the estimate
            dist = float(np.hypot(*(self._goal - self.slam.pose[:2])))
            reached = dist <= self._goal_tolerance()
            collision = bool(info.get("collision", False))
            weights = getattr(getattr(self.env.unwrapped, "config", None), "reward", None)
            if weights is not None:
                terms = reward_terms(self._goal_dist, dist, reached, collision, weights)
                out["reward_terms"], reward = terms, float(sum(terms.values()))
            self._goal_dist = dist
            out["judge"] = "slam"
            out["goal_distance_m"] = dist
            out["is_success"] = bool(reached and not collision)
            terminated = reached or collision
            if terminated:  # the episode is over: do not leave the real robot driving its last command
                stop = getattr(getattr(self.env.unwrapped, "backend", None), "stop", None)
                if callable(stop):
                    stop()
        return self._observation(obs), reward, bool(terminated), bool(truncated), out

    # ------------------------------------------------------------------ internals
    def _new_grid(self, start: FloatArray) -> None:
        world = getattr(self.env.unwrapped, "world", None)
        if world is not None:
            xmin, ymin, xmax, ymax = world.bounds
            m = self.grid_margin_m
            origin, w, h = (xmin - m, ymin - m), xmax - xmin + 2 * m, ymax - ymin + 2 * m
        else:
            half = self.real_grid_size_m / 2.0
            origin, w, h = (start[0] - half, start[1] - half), self.real_grid_size_m, self.real_grid_size_m
        g = self.occupancy_grid
        if (
            g.origin_xy == (float(origin[0]), float(origin[1]))
            and g.extent_m[1] - g.extent_m[0] >= w - 1e-9
            and (g.extent_m[3] - g.extent_m[2] >= h - 1e-9)
        ):
            g.log_odds[:] = 0.0
            g.observed[:] = False
        else:
            self.occupancy_grid = OccupancyGrid(w, h, self.grid_resolution_m, origin_xy=origin)

    def _predict(self, dticks: NDArray[np.int64]) -> None:
        self.slam.predict(dticks)  # Algorithm 1 lines 3-5
        # dead reckoning from the same ticks with the same motion model and noise (eq. 3.19-3.22)
        self._odom, self._odom_cov = dead_reckoning_step(self._odom, self._odom_cov, dticks, self.ekf_config)

    def detect(self, scan: FloatArray, valid: NDArray[np.bool_]) -> list[Detection]:
        """Landmark detections (section 4.2) whose centre is within ``landmark_max_range_m``. Far clusters
        are few points on a wall cut by the 3.5 m range limit and can pass the circle test. (Masking the
        far beams before extraction instead saves 0.4 ms but cuts walls into new fragments: it produced a
        spurious landmark in 1 of 10 evaluation tours, so the whole scan is used.)"""
        dets = extract_landmarks(scan, valid, self.landmark_config, angles_rad=self._angles)
        return [d for d in dets if d.z[0] <= self.landmark_max_range_m]

    def _perceive(self, obs: Mapping[str, Any]) -> UpdateStats:
        scan = np.asarray(obs["scan"], dtype=np.float64)
        valid = np.asarray(obs["valid"], dtype=bool)
        dets = self.detect(scan, valid)
        stats = self.slam.update(dets)  # Algorithm 1 lines 8-18
        self._n_detections = len(dets)
        pose, _ = self.obs_pose
        self.occupancy_grid.update(
            pose, scan, valid, angles_rad=self._angles, sensor_offset_xy=self.landmark_config.sensor_offset_xy
        )  # eq. 4.6-4.7: the grid from the corrected pose
        self._goal = np.asarray(getattr(self.env.unwrapped, "goal", obs["goal"]), dtype=np.float64).copy()
        return stats

    @staticmethod
    def _pose_true(info: Mapping[str, Any]) -> FloatArray | None:
        p = info.get("pose_true")
        return None if p is None else np.asarray(p, dtype=np.float64).copy()

    def _goal_tolerance(self) -> float:
        cfg = getattr(self.env.unwrapped, "config", None)
        return float(getattr(cfg, "goal_tolerance_m", 0.2))

    def _observation(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        pose, cov = self.obs_pose
        scan = np.asarray(obs["scan"], dtype=np.float32)
        valid = np.asarray(obs["valid"], dtype=bool)
        k = self.scan_downsample
        if k > 1:
            s, v = scan.reshape(-1, k), valid.reshape(-1, k)
            scan = np.where(v, s, np.inf).min(axis=1)
            valid = np.asarray(v.any(axis=1))
            scan = np.where(valid, scan, 0.0).astype(np.float32)
        d = self._goal - pose[:2]
        bearing = wrap_angle(np.arctan2(d[1], d[0]) - pose[2])
        xy = np.clip(pose[:2], -_XY_BOUND_M, _XY_BOUND_M)
        c = np.clip(cov, -_COV_BOUND, _COV_BOUND)
        out: dict[str, Any] = {
            "scan": scan,
            "valid": valid.astype(np.int8),
            "pose": np.array([xy[0], xy[1], wrap_angle(pose[2])], dtype=np.float32),
            "pose_cov": (c.reshape(9) if self.flat_cov else c).astype(np.float32),
            "goal_polar": np.array([np.hypot(*d), bearing], dtype=np.float32),
            "last_action": self._last_action.copy(),
        }
        if self.local_map_size > 0:
            out["local_map"] = local_map_patch(
                self.occupancy_grid, pose, self.local_map_size, self.local_map_resolution_m
            )
        return out

    def _info(self, info: Mapping[str, Any], obs: Mapping[str, Any]) -> dict[str, Any]:
        out = dict(info)
        st = self._last_stats
        est, cov = self.slam.pose.copy(), self.slam.pose_cov.copy()
        out.update(
            pose_est=est,
            pose_est_cov=cov,
            pose_odom=self._odom.copy(),
            pose_obs=self.obs_pose[0].copy(),
            nis=[float(v) for v in st.nis],
            n_landmarks=int(self.slam.n_landmarks),
            associated=int(st.associated),
            new=int(st.new),
            rejected=int(st.rejected),
            n_detections=int(self._n_detections),
        )
        if self._true is not None:
            e = est - self._true
            e[2] = wrap_angle(e[2])
            out["pose_error_m"] = float(np.hypot(e[0], e[1]))
            nees = pose_nees(e, cov)
            if nees is not None:  # undefined while the covariance is singular (the known start): left out
                out["nees"] = nees
        return out


def make_ekf_nav(
    backend: str | RobotBackend = "pybullet",
    world: str | World | None = "turtlebot3_world",
    pose_source: PoseSource = "ekf",
    render_mode: str | None = None,
    *,
    ekf_config: EKFConfig | None = None,
    landmark_config: LandmarkConfig | None = None,
    local_map_size: int = 0,
    local_map_resolution_m: float = 0.05,
    scan_downsample: int = 1,
    flat_cov: bool = False,
    grid_resolution_m: float = 0.05,
    real_grid_size_m: float = 20.0,
    **nav_kwargs: Any,
) -> EKFSLAMWrapper:
    """Gymnasium entry point of ``EKFNav-v0`` / ``EKFNavFast-v0``: ``NavEnv(backend, world, ...)`` wrapped
    in :class:`EKFSLAMWrapper`. Noise levels go to ``NavEnv`` (``lidar=LidarConfig(...)``,
    ``odometry=OdometryNoiseConfig(...)``); the filter's motion noise follows the odometry model unless
    ``ekf_config`` is given, and the detector's range noise follows the lidar model."""
    from navgym.envs.nav_env import NavEnv

    env = NavEnv(backend=backend, world=world, render_mode=render_mode, **nav_kwargs)
    lidar = getattr(env.config, "lidar", None)
    if landmark_config is None and lidar is not None:
        landmark_config = landmark_config_for(lidar)
    return EKFSLAMWrapper(
        env,
        pose_source=pose_source,
        local_map_size=local_map_size,
        local_map_resolution_m=local_map_resolution_m,
        scan_downsample=scan_downsample,
        flat_cov=flat_cov,
        ekf_config=ekf_config,
        landmark_config=landmark_config,
        grid_resolution_m=grid_resolution_m,
        real_grid_size_m=real_grid_size_m,
    )
