"""``EKFNav-v0``: the navigation env seen through EKF-SLAM and occupancy-grid mapping.

The SLAM itself is :class:`navgym.slam.pipeline.SlamPipeline` (pure numpy, usable without Gymnasium); the
wrapper registers it as NavEnv's pose estimator (NavEnv hands it every ``SensorFrame``: encoder ticks
and the scan, what a real robot has) and only builds the observation and ``info`` from it.
"""

from __future__ import annotations

import dataclasses
import logging
import operator
from collections.abc import Mapping
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from navgym.envs.nav_env import NavConfig
from navgym.envs.render import TopDownRenderer
from navgym.envs.slam_observation import ObservationSettings, build_info, build_observation, observation_space
from navgym.geometry import FloatArray
from navgym.robot.backend import RobotBackend, SensorFrame
from navgym.robot.sensing import SensingProfile, resolve_sensing
from navgym.slam.ekf import EKFSLAM, EKFConfig
from navgym.slam.grid import OccupancyGrid
from navgym.slam.landmarks import LandmarkConfig
from navgym.slam.pipeline import SlamPipeline
from navgym.slam.settings import POSE_SOURCES, SlamSettings
from navgym.slam.types import Detection
from navgym.worlds import World

__all__ = ["POSE_SOURCES", "EKFSLAMWrapper", "ObservationSettings", "make_ekf_nav"]

log = logging.getLogger(__name__)

PoseSource = Literal["ekf", "odom", "gt"]


def _rotating_scan(sensing: str | SensingProfile) -> bool:
    """Whether the simulated lidar of this sensing profile measures its beams over the revolution."""
    lid = resolve_sensing(sensing).lidar
    return lid is not None and lid.rotation_skew


def _split_options(options: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Flat keywords -> (SlamSettings fields, ObservationSettings fields, the rest)."""
    slam_f, obs_f = SlamSettings.field_names(), ObservationSettings.field_names()
    slam = {k: v for k, v in options.items() if k in slam_f}
    obs = {k: v for k, v in options.items() if k in obs_f}
    rest = {k: v for k, v in options.items() if k not in slam_f and k not in obs_f}
    return slam, obs, rest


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
    1. Termination: the wrapped env's (collision; goal within tolerance judged from ground truth in
       sim). The wrapper registers its pipeline as NavEnv's pose estimator, so without ground truth (real
       robot) NavEnv judges the goal and the progress reward from the SLAM estimate
       (``info["judge"] = "slam"``); the wrapper never changes reward or termination.
    2. Truncation: the time limit of the registration (600 steps = 120 s).

    ## Information
    Adds ``pose_est`` / ``pose_est_cov`` (EKF), ``pose_odom`` (dead reckoning from the same ticks), ``pose_obs``
    (the pose in the observation), ``pose_error_m`` and ``nees`` (sim only; ``nees`` is left out while the pose
    covariance is numerically singular, i.e. the first steps after the known start), ``nis`` (list, one per
    associated detection this step), ``n_landmarks`` (in the filter: confirmed + tentative), ``n_confirmed``,
    ``n_tentative``, ``merged`` / ``pruned`` (landmarks this step), ``associated``, ``new``, ``rejected``,
    ``n_detections``, ``pose_sources`` (what updated the pose this step: "odometry", "landmarks"), ``lost``
    and ``steps_since_localised``, and ``noise_model`` ("nominal" or the "oracle" ablation).

    ## Arguments
    ```python
    env = gym.make("EKFNav-v0")                        # PyBullet backend, turtlebot3_world
    env = gym.make("EKFNavFast-v0", pose_source="odom", local_map_size=64, grid_margin_m=1.0)
    ```
    Every field of :class:`~navgym.slam.settings.SlamSettings` (``pose_source``, ``noise_model``,
    ``ekf_config``, ``landmark_config``, ``grid_resolution_m``, ``grid_margin_m``, ``real_grid_size_m``,
    ``landmark_max_range_m``, landmark management and lost-flag settings) and of
    :class:`ObservationSettings` can be given as a keyword, or whole as ``settings=`` / ``observation=``
    (the object or a plain dict of its fields, nested configs as dicts: JSON-safe, so
    ``EnvSpec.from_json(env.spec.to_json())`` rebuilds the env). The remaining keywords of ``gym.make``
    go to ``NavEnv``.

    | Argument | Default | Meaning |
    |---|---|---|
    | ``pose_source`` | "ekf" | pose fed to the observation and the map: "ekf", "odom" or "gt" |
    | ``noise_model`` | "nominal" | filter Q / R from nominal values; "oracle" matches them to the simulator |
    | ``local_map_size`` | 0 | side N [cells] of the egocentric patch; 0 disables it |
    | ``local_map_resolution_m`` | 0.05 | patch cell size [m] |
    | ``scan_downsample`` | 1 | beams per observed beam (must divide 360) |
    | ``flat_cov`` | False | ``pose_cov`` as (9,) instead of (3, 3) |
    | ``ekf_config`` / ``landmark_config`` | per ``noise_model`` | filter and detector settings |
    | ``grid_resolution_m`` / ``grid_margin_m`` | 0.05 / 0.5 | grid cell and margin around the world bounds |
    | ``real_grid_size_m`` | 20.0 | grid side centred on the start when there is no world (real robot) |
    | ``landmark_max_range_m`` | 2.5 | detections farther than this are dropped (wall fragments at 3.5 m pass as arcs) |
    | ``deskew`` | "auto" | de-skew rotating scans with the odometry ("auto": off for sensing="ideal", real robot) |
    | ``scan_match`` | "auto" | fuse scan-to-grid matches as pose measurements (the source without pillars): "auto" |
    | | | in steps where no landmark was associated, "on" every step, "off" |

    ## Version History
    * v0: initial version.
    """

    judge_name = "slam"  # NavEnv's info["judge"] when this estimate judges the episode (no ground truth)

    def __init__(
        self,
        env: gym.Env[Any, Any],
        settings: SlamSettings | Mapping[str, Any] | None = None,
        observation: ObservationSettings | Mapping[str, Any] | None = None,
        **options: Any,
    ) -> None:
        slam_kw, obs_kw, rest = _split_options(options)
        if rest:
            allowed = sorted(SlamSettings.field_names() | ObservationSettings.field_names())
            raise ValueError(f"unknown EKFSLAMWrapper option(s) {sorted(rest)}; allowed: {allowed}")
        self.settings = SlamSettings.from_mapping(settings, **slam_kw)
        self.observation_settings = ObservationSettings.from_mapping(observation, **obs_kw)
        # recorded as plain JSON data, so env.spec serialises and gym.make(spec) rebuilds the same wrapper
        gym.utils.RecordConstructorArgs.__init__(
            self, settings=self.settings.to_dict(), observation=self.observation_settings.to_dict()
        )
        gym.Wrapper.__init__(self, env)
        n_beams = int(env.observation_space["scan"].shape[0])  # type: ignore[index]
        # checks scan_downsample against the beam count before the pipeline is built
        self.observation_space = observation_space(self.observation_settings, n_beams, env.action_space)  # type: ignore[arg-type]
        odometry = lidar = sensing = None
        cfg = env.get_wrapper_attr("config")
        if self.settings.noise_model == "oracle":  # the explicit ablation: told the simulator's error models
            if not isinstance(cfg, NavConfig):
                raise ValueError("noise_model='oracle' needs a NavEnv (its config holds the simulator's error models)")
            odometry, lidar, sensing = cfg.odometry, cfg.lidar, cfg.sensing
        pipe_settings = self.settings
        if pipe_settings.deskew == "auto" and isinstance(cfg, NavConfig):
            # scan timing, not an error magnitude: the "ideal" simulator casts every beam at the frame's end,
            # and the real robot's backend (no world) de-skews its scans itself (navgym.real.backend)
            if env.get_wrapper_attr("world") is None or not _rotating_scan(cfg.sensing):
                pipe_settings = dataclasses.replace(pipe_settings, deskew="off")
        self.pipeline = SlamPipeline(
            pipe_settings,
            odometry=odometry,
            lidar=lidar,
            sensing=sensing,
            angles_rad=np.asarray(np.arange(n_beams) * (2.0 * np.pi / n_beams), dtype=np.float64),
        )
        try:
            register = env.get_wrapper_attr("set_pose_estimator")
        except AttributeError as e:
            raise ValueError(f"EKFSLAMWrapper needs a NavEnv underneath (set_pose_estimator), got {env!r}") from e
        register(self)

        self._true: FloatArray | None = None
        self._goal = np.zeros(2)
        self._last_action = np.zeros(2, dtype=np.float32)
        self._keep_map = False
        self._has_reset = False
        self._est_path: list[FloatArray] = []
        self._belief_renderer: TopDownRenderer | None = None

    # ------------------------------------------------------------------ settings, read-only
    pose_source = property(lambda self: self.settings.pose_source, doc="Pose fed to the observation and map.")
    local_map_size = property(lambda self: self.observation_settings.local_map_size)
    local_map_resolution_m = property(lambda self: self.observation_settings.local_map_resolution_m)
    scan_downsample = property(lambda self: self.observation_settings.scan_downsample)
    flat_cov = property(lambda self: self.observation_settings.flat_cov)

    # ------------------------------------------------------------------ attributes for agents / planners
    est_pose = _copy_of("pipeline.pose", "EKF pose (x, y, theta) in the world frame.")
    odom_pose = _copy_of("pipeline.odom_pose", "Dead-reckoning pose from the same ticks and motion model.")
    odom_pose_cov = _copy_of("pipeline.odom_pose_cov", "Covariance (3, 3) of ``odom_pose``.")
    landmarks = _copy_of("pipeline.landmarks", "Confirmed EKF landmark positions (M, 2) in the world frame.")
    landmark_covs = _copy_of("pipeline.landmark_covs", "Covariances (M, 2, 2) of ``landmarks``.")
    goal_xy = _copy_of("_goal", "Goal position (x, y) in the world frame.")

    @property
    def slam(self) -> EKFSLAM:
        """The filter (all landmarks in its state, confirmed and tentative)."""
        return self.pipeline.ekf

    @property
    def occupancy_grid(self) -> OccupancyGrid:
        return self.pipeline.grid

    @property
    def ekf_config(self) -> EKFConfig:
        return self.pipeline.ekf_config

    @property
    def landmark_config(self) -> LandmarkConfig:
        return self.pipeline.landmark_config

    @property
    def angles_rad(self) -> FloatArray:
        return self.pipeline.angles_rad.copy()

    @property
    def obs_pose(self) -> tuple[FloatArray, FloatArray]:
        """(pose, covariance) that the observation and the map use (per ``pose_source``)."""
        return self.pipeline.map_pose()

    def detect(self, scan: FloatArray, valid: NDArray[np.bool_]) -> list[Detection]:
        """The pipeline's landmark detections of one scan (robot frame)."""
        return self.pipeline.detect(scan, valid)

    # ------------------------------------------------------------------ PoseEstimator (called by NavEnv)
    def on_reset(self, frame: SensorFrame, start_pose: FloatArray, world: World | None) -> FloatArray:
        if self._keep_map:
            return self.pipeline.resume(frame).pose
        bounds = None if world is None else tuple(float(v) for v in world.bounds)
        return self.pipeline.reset(frame, start_pose, bounds).pose  # type: ignore[arg-type]

    def on_step(self, frame: SensorFrame) -> FloatArray:
        return self.pipeline.step(frame).pose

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
            here = self._true if self._true is not None else self.pipeline.pose  # sim: where the robot truly is
            opts["start"] = tuple(float(v) for v in here)
        self._keep_map = keep_map
        try:
            obs, info = self.env.reset(seed=seed, options=opts or None)  # NavEnv calls on_reset
        finally:
            self._keep_map = False
        self._has_reset = True
        self._last_action = np.zeros(2, dtype=np.float32)
        self._goal = np.asarray(self.env.get_wrapper_attr("goal"), dtype=np.float64).copy()
        self._true = self._pose_true(info)
        self._est_path = [self.pipeline.pose[:2].copy()]
        self._belief_renderer = None  # the canvas follows the episode's start and goal
        return self._observation(obs), self._info(info)

    def step(self, action: NDArray[np.float32]) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)  # NavEnv calls on_step, then judges
        act = self.env.action_space
        self._last_action = np.clip(np.asarray(action, dtype=np.float32).reshape(2), act.low, act.high)  # type: ignore[attr-defined]
        self._true = self._pose_true(info)
        self._est_path.append(self.pipeline.pose[:2].copy())
        return self._observation(obs), reward, terminated, truncated, self._info(info)

    def render(self) -> Any:
        """``rgb_array``: what the agent believes (the SLAM grid, the estimated pose with its 3-sigma
        ellipse, the confirmed landmarks with theirs, the estimated path, the goal; the true pose as a grey
        ring in simulation), not the ground-truth world. Other modes: the wrapped env's render."""
        if self.render_mode != "rgb_array" or not self._has_reset:
            return self.env.render()
        if self._belief_renderer is None:
            start = np.asarray(self._est_path[0])
            centre = 0.5 * (start + self._goal)
            half = 0.5 * float(np.hypot(*(self._goal - start))) + 4.0
            res = float(self.env.get_wrapper_attr("config").render_resolution_m)
            self._belief_renderer = TopDownRenderer(None, res, centre_xy=centre, half_extent_m=half)
        est = self.pipeline.last
        return self._belief_renderer.render_belief(
            self.occupancy_grid,
            est.pose,
            est.pose_cov,
            landmarks=self.landmarks,
            landmark_covs=self.landmark_covs,
            true_pose=self._true,
            path_xy=np.asarray(self._est_path),
            goal_xy=self._goal,
        )

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _pose_true(info: Mapping[str, Any]) -> FloatArray | None:
        p = info.get("pose_true")
        return None if p is None else np.asarray(p, dtype=np.float64).copy()

    def _observation(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        pose, cov = self.obs_pose
        return build_observation(
            self.observation_settings, obs, pose, cov, self._goal, self._last_action, self.occupancy_grid
        )

    def _info(self, info: Mapping[str, Any]) -> dict[str, Any]:
        return build_info(info, self.pipeline.last, int(self.slam.n_landmarks), self.settings.noise_model, self._true)


def make_ekf_nav(
    backend: str | RobotBackend = "pybullet",
    world: str | World | None = "turtlebot3_world",
    render_mode: str | None = None,
    *,
    settings: SlamSettings | Mapping[str, Any] | None = None,
    observation: ObservationSettings | Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> EKFSLAMWrapper:
    """Gymnasium entry point of ``EKFNav-v0`` / ``EKFNavFast-v0``: ``NavEnv(backend, world, ...)`` wrapped
    in :class:`EKFSLAMWrapper`. Keywords that are SlamSettings or ObservationSettings fields go to the
    wrapper, the rest to ``NavEnv`` (its NavConfig fields: ``lidar``, ``odometry``, ``start``, ...)."""
    from navgym.envs.nav_env import NavEnv

    slam_kw, obs_kw, nav_kw = _split_options(kwargs)
    nav_fields = {f.name for f in dataclasses.fields(NavConfig)} | {"config"}
    bad = sorted(set(nav_kw) - nav_fields)
    if bad:
        allowed = sorted(SlamSettings.field_names() | ObservationSettings.field_names() | nav_fields)
        raise ValueError(f"unknown EKFNav option(s) {bad}; allowed: {allowed}")
    slam = SlamSettings.from_mapping(settings, **slam_kw)  # validated before any env is built
    obs = ObservationSettings.from_mapping(observation, **obs_kw)
    env = NavEnv(backend=backend, world=world, render_mode=render_mode, **nav_kw)
    try:
        return EKFSLAMWrapper(env, slam, obs)
    except BaseException:
        env.close()
        raise
