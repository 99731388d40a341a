"""``TurtleBot3Nav-v0``: goal-directed navigation of a TurtleBot3 Burger over any RobotBackend."""

from __future__ import annotations

import logging
import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from navgym.constants import LIDAR_SCAN_PERIOD_S, SCAN_OFFSET_X_M
from navgym.envs.judge import EpisodeJudge, PoseEstimator
from navgym.envs.nav_inputs import (
    ACTION_HIGH,
    ACTION_LOW,
    GOAL_BOUND_M,
    NavConfig,
    clipped_action,
    nav_config,
    pick_start_goal,
    reset_options,
    sanitised_scan,
)
from navgym.envs.render import TopDownRenderer
from navgym.envs.reward import goal_distance, reward_terms
from navgym.robot.backend import RobotBackend, SensorFrame, Twist
from navgym.sim.factory import make_backend
from navgym.worlds import World, make_world

# NavConfig and the bounds live in nav_inputs, PoseEstimator in judge; importable from here as before
__all__ = ["ACTION_HIGH", "ACTION_LOW", "FAULT_EXTRAS", "GOAL_BOUND_M", "NavConfig", "NavEnv", "PoseEstimator"]

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]

# SensorFrame.extras a real backend sets that a caller must see in info (navgym.real.backend)
FAULT_EXTRAS = (
    "opencr_reboot", "opencr_reboots", "opencr_retries", "opencr_data_glitches", "battery_low", "battery_v",
)  # fmt: skip


class NavEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """
    ## Description
    A TurtleBot3 Burger drives to a goal in a flat indoor world (PyBullet physics, a fast kinematic
    model, or the real robot: any :class:`~navgym.robot.backend.RobotBackend`). The agent sees what the
    robot sees: the LDS-01 scan, the cumulative wheel encoder ticks, and the goal in world coordinates;
    it must localise itself (dead reckoning, SLAM) to use the goal. Ground truth (pose, world) is only
    in ``info`` and the ``world`` attribute in simulation. One step is one control period (0.2 s, one
    LDS-01 revolution).

    ## Action Space
    ``Box(low=[-0.22, -2.84], high=[0.22, 2.84], dtype=float32)``: (v [m/s], omega [rad/s], + = CCW), the
    TurtleBot3's advertised limits. Out-of-bound values are clipped and ``info["action_clipped"]`` is True;
    NaN/inf or a wrong shape raise ``ValueError``. The backend applies the firmware clamps
    (0.2108 m/s, 2.635 rad/s), the wheel speed limit and a bounded wheel acceleration.

    ## Observation Space
    ``Dict`` with

    ``scan`` (360,) float32, beam i at i degrees CCW from the robot's +x, from base_scan:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | i   | range of beam i (0.0 = no return) | 0.0 | 3.5 | m |

    ``valid`` (360,) MultiBinary (int8):

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | i   | beam i returned (scan[i] in [0.12, 3.5]) | 0 | 1 | - |

    ``wheel_ticks`` (2,) int64, cumulative since reset, both increasing when driving forward:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0   | left wheel encoder  | -2^31 | 2^31-1 | tick (4096/rev) |
    | 1   | right wheel encoder | -2^31 | 2^31-1 | tick (4096/rev) |

    ``goal`` (2,) float32, world frame:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0   | goal x | -100 | 100 | m |
    | 1   | goal y | -100 | 100 | m |

    ## Rewards
    Per step, with d the distance from the robot centre to the goal (ground truth in sim, the env's dead
    reckoning otherwise), each term in ``info["reward_terms"]`` and the reward their sum:

    | term | formula | config key |
    |------|---------|------------|
    | progress  | w_p (d_prev - d)            | ``reward.progress_weight_per_m`` (10) |
    | success   | +b when the goal is reached | ``reward.success_bonus`` (10) |
    | collision | -c on contact               | ``reward.collision_penalty`` (10) |
    | time      | -k every step               | ``reward.time_penalty_per_step`` (0.01) |

    ## Starting State
    Start pose and goal are drawn with ``self.np_random`` among free cells of the world (clearance
    ``start_margin_m``), in one connected free component and at least ``min_start_goal_distance_m``
    apart; ``config.start`` / ``config.goal`` or the reset options ``start`` (x, y, theta), ``goal`` (x, y)
    fix them, ``world`` (name or World) switches the world (it stays switched), ``pedestrians`` (a sequence of
    :class:`~navgym.worlds.pedestrians.Pedestrian`; simulated backends only) sets the walkers the backend
    moves with sim time (:mod:`navgym.sim.reset_options`). The backend is reset with a
    seed drawn from ``self.np_random``: the same ``reset(seed=...)`` gives the same rollout exactly.
    ``info["start_pose"]`` is the known start (the odometry origin).

    ## Episode End
    1. Termination: collision (the backend's contact judgement, ``info["collision"]``; a simulated backend
       says what was hit in ``info["collision_with"]``: "obstacle" or "pedestrian").
    2. Termination: the goal is within ``goal_tolerance_m`` (0.2 m) of the robot centre; then
       ``info["is_success"]`` is True. Judged on ground truth (``info["judge"] == "ground_truth"``) when the
       backend provides it, else on the estimate of a registered :class:`PoseEstimator`
       (:meth:`set_pose_estimator`; the SLAM wrapper registers its pipeline: ``"slam"``), else on the
       env's own odometry of the ticks (``"odometry"``). This is the one place an episode is judged.
    3. Truncation: the time limit only (``max_episode_steps=600`` in the registration, 120 s); NavEnv itself
       never truncates.

    ## Arguments
    ```python
    import gymnasium as gym, navgym
    env = gym.make("TurtleBot3Nav-v0", backend="kinematic", world="turtlebot3_world", render_mode="rgb_array",
                   goal_tolerance_m=0.2)
    ```
    ``backend``: "pybullet" (default in the registration), "kinematic" or a RobotBackend instance;
    ``world``: "turtlebot3_world", "stage", "random", "random-<seed>" or a World; ``render_mode``:
    "rgb_array" (top-down uint8 frame, headless) or "human" (PyBullet GUI); ``config`` a :class:`NavConfig`,
    any of whose fields can also be given as a keyword:

    | key | default | meaning |
    |-----|---------|---------|
    | goal_tolerance_m | 0.2 | success radius |
    | reward | RewardWeights() | reward term weights |
    | start, goal | None | fixed start (x, y, theta) / goal (x, y) |
    | min_start_goal_distance_m | 1.0 | sampled pairs at least this far apart |
    | start_margin_m | 0.205 | sampled start/goal clearance |
    | control_period_s | 0.2 | one env step |
    | lidar, odometry | LidarConfig(), OdometryNoiseConfig() | sensor error models of sensing="ideal" (or dicts) |
    | sensing | "datasheet" | simulated error profile: "datasheet", "ideal" or "harsh" (navgym.robot.sensing) |
    | world_seed | 0 | seed of world="random" |
    | render_resolution_m | 0.02 | metres per pixel of rgb_array frames |
    | backend_kwargs | {} | extra keywords to the backend (e.g. physics_hz) |

    ## Version History
    * v0: initial version.
    """

    # gym.Env declares metadata an instance attribute (we narrow it per backend in __init__)
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array"],
        "render_fps": round(1.0 / LIDAR_SCAN_PERIOD_S),
    }

    def __init__(
        self,
        backend: str | RobotBackend = "pybullet",
        world: str | World | None = "turtlebot3_world",
        render_mode: str | None = None,
        config: NavConfig | None = None,
        **config_overrides: Any,
    ) -> None:
        self.config = nav_config(config, config_overrides)
        # "human" is the PyBullet GUI: only on that backend, and only where a display exists (without one
        # PyBullet's GUI exits the interpreter); other backends draw rgb_array frames only
        headless = not bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        if backend != "pybullet" or headless:
            self.metadata = {**type(self).metadata, "render_modes": ["rgb_array"]}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            why = " ('human' opens the PyBullet GUI, which needs a display: DISPLAY is not set)" if headless else ""
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None for backend {backend!r}, "
                f"got {render_mode!r}{why}"
            )
        self.render_mode = render_mode
        if isinstance(backend, str):
            self._backend_name: str | None = backend
            self._backend: RobotBackend | None = None
            self.world: World | None = self._resolve_world(world)
        else:
            if not isinstance(backend, RobotBackend):
                raise ValueError(f"backend must be 'pybullet', 'kinematic' or a RobotBackend, got {backend!r}")
            self._backend_name = None
            self._backend = backend
            # a simulated backend keeps its own world unless a World is passed; the real robot has none
            backend_world: World | None = backend.world
            self.world = world if isinstance(world, World) and backend_world is not None else backend_world
        lid = self.config.lidar
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "scan": spaces.Box(0.0, lid.max_range_m, shape=(lid.beams,), dtype=np.float32),
                "valid": spaces.MultiBinary(lid.beams),
                "wheel_ticks": spaces.Box(-(2**31), 2**31 - 1, shape=(2,), dtype=np.int64),
                "goal": spaces.Box(-GOAL_BOUND_M, GOAL_BOUND_M, shape=(2,), dtype=np.float32),
            }
        )
        self.action_space = spaces.Box(ACTION_LOW.astype(np.float32), ACTION_HIGH.astype(np.float32), dtype=np.float32)
        self.goal = np.zeros(2)
        self.start_pose = np.zeros(3)
        self.last_frame: SensorFrame | None = None
        self._judge = EpisodeJudge()
        self._distance = 0.0
        self._path: list[FloatArray] = []
        self._renderer: TopDownRenderer | None = None
        self._needs_reset = True

    # ------------------------------------------------------------------ construction helpers
    def _resolve_world(self, world: str | World | None) -> World:
        if isinstance(world, World):
            return world
        if isinstance(world, str):
            return make_world(world, seed=self.config.world_seed)
        raise ValueError(f"world must be a world name or a World, got {world!r}")

    @property
    def backend(self) -> RobotBackend:
        """The RobotBackend (built on first use so that the env pickles and vectorises cheaply)."""
        if self._backend is None:
            if self._backend_name is None or self.world is None:
                raise RuntimeError("NavEnv.backend: the backend was closed and cannot be rebuilt")
            c = self.config
            self._backend = make_backend(
                self._backend_name,
                self.world,
                lidar=c.lidar,
                odometry=c.odometry,
                sensing=c.sensing,
                control_period_s=c.control_period_s,
                render=self.render_mode == "human",
                **dict(c.backend_kwargs),
            )
        return self._backend

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        if self._backend_name is not None:  # our own backend: rebuilt on demand after unpickling
            state["_backend"] = None
            state["_needs_reset"] = True
        state["_renderer"] = None
        return state

    def set_pose_estimator(self, estimator: PoseEstimator | None) -> None:
        """Register the estimator that sees every frame and judges episodes without ground truth (None
        removes it). Takes effect at the next reset."""
        self._judge.set_estimator(estimator)
        self._needs_reset = True

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = reset_options(options)
        backend = self.backend
        backend_opts: dict[str, Any] = {}
        if options.get("pedestrians") is not None:
            if self.world is None:
                raise ValueError("this backend has no simulated world; options['pedestrians'] is not allowed")
            backend_opts["pedestrians"] = options["pedestrians"]  # the backend checks them
        if options.get("world") is not None:
            if self.world is None:
                raise ValueError("this backend has no simulated world; options['world'] is not allowed")
            req = options["world"]
            # a named world is immutable data: asking again for the current one keeps it (and the backend's
            # scene, caster and free-space caches) instead of rebuilding them on every reset
            same = isinstance(req, str) and self.world is not None and req == self.world.name
            new_world = self.world if same else self._resolve_world(req)
            if new_world is not self.world:
                self._renderer = None
            self.world = new_world
        if self.world is None:
            self._renderer = None  # no world: the canvas is centred on each episode's start and goal
        if self.world is not None and self.world is not backend.world:
            backend_opts["world"] = self.world
        start = options.get("start", self.config.start)
        goal = options.get("goal", self.config.goal)
        start_pose, goal_xy = pick_start_goal(self.world, self.config, self.np_random, start, goal)
        if self.world is not None:  # a real robot starts where it stands: start_pose is only our origin
            backend_opts["start"] = tuple(start_pose)
        frame = backend.reset(seed=int(self.np_random.integers(2**63 - 1)), options=backend_opts)
        self.start_pose, self.goal = start_pose, goal_xy
        self.last_frame = frame
        self._judge.reset(frame, start_pose, self.world)
        pose = self._judge.pose(frame)
        self._distance = goal_distance(pose, self.goal)
        self._path = [pose[:2].copy()]
        self._needs_reset = False
        info = self._info(frame, judge=self._judge.name(frame))
        info["is_success"] = False
        if frame.pose_true is not None and self.world is not None:
            info["world_name"] = self.world.name
        return self._obs(frame), info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("NavEnv.step() called before reset()")
        clipped, was_clipped = clipped_action(action)
        prev = self.last_frame
        if prev is None:
            raise RuntimeError("NavEnv.step() called before reset()")
        frame = self.backend.step(Twist(float(clipped[0]), float(clipped[1])), self.config.control_period_s)
        self._judge.step(frame, prev)
        self.last_frame = frame
        pose = self._judge.pose(frame)
        dist = goal_distance(pose, self.goal)
        reached = dist <= self.config.goal_tolerance_m
        collision = bool(frame.collision)
        terms = reward_terms(self._distance, dist, reached, collision, self.config.reward)
        self._distance = dist
        self._path.append(pose[:2].copy())
        info = self._info(frame, judge=self._judge.name(frame))
        info["reward_terms"] = terms
        info["is_success"] = bool(reached and not collision)
        info["action_clipped"] = was_clipped
        if reached or collision:  # episode over: a real robot must not keep driving its last command
            self.backend.stop()
        return self._obs(frame), float(sum(terms.values())), bool(reached or collision), False, info

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None  # "human": the PyBullet GUI draws itself
        if self._renderer is None:
            centre = 0.5 * (self.start_pose[:2] + self.goal)
            half = 0.5 * float(np.hypot(*(self.goal - self.start_pose[:2]))) + 4.0
            self._renderer = TopDownRenderer(
                self.world, self.config.render_resolution_m, centre_xy=centre, half_extent_m=half
            )
        frame = self.last_frame
        pose = self._judge.pose(frame) if frame is not None else None
        pts = None
        if frame is not None and pose is not None:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            o = pose[:2] + SCAN_OFFSET_X_M * np.array([c, s])
            ang = pose[2] + self.config.lidar.angles_rad[frame.valid]
            r = frame.scan[frame.valid].astype(np.float64)
            pts = o + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return self._renderer.render(
            pose,
            path_xy=np.array(self._path) if self._path else None,
            scan_points_xy=pts,
            goal_xy=self.goal if not self._needs_reset else None,
            goal_tolerance_m=self.config.goal_tolerance_m,
        )

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            if self._backend_name is not None:
                self._backend = None
        self._needs_reset = True

    # ------------------------------------------------------------------ internals
    def _obs(self, frame: SensorFrame) -> dict[str, np.ndarray]:
        scan, valid, _ = sanitised_scan(frame.scan, frame.valid, self.config.lidar.max_range_m)
        return {
            "scan": scan,
            "valid": valid.astype(np.int8),
            "wheel_ticks": np.asarray(frame.ticks, dtype=np.int64).copy(),
            "goal": self.goal.astype(np.float32),
        }

    def _info(self, frame: SensorFrame, *, judge: str) -> dict[str, Any]:
        info: dict[str, Any] = {
            "start_pose": self.start_pose.copy(),
            "collision": bool(frame.collision),
            "stamp_s": float(frame.stamp_s),
            "judge": judge,
            # who judged the collision: sim contact points, or the real robot's scan (radius + margin)
            "collision_judge": str(frame.extras.get("collision_source", "contacts")),
            "goal_distance_m": self._distance,
            "action_clipped": False,
            # NaN/inf/negative ranges a backend sent
            "scan_beams_sanitised": sanitised_scan(frame.scan, frame.valid, self.config.lidar.max_range_m)[2],
        }
        if "collision_with" in frame.extras:  # what a simulated backend's robot hit: "obstacle" or "pedestrian"
            info["collision_with"] = str(frame.extras["collision_with"])
        for key in FAULT_EXTRAS:  # what a real robot's backend flags (reboots, glitches, battery): passed on
            if key in frame.extras:
                info[key] = frame.extras[key]
        if frame.pose_true is not None:
            info["pose_true"] = np.asarray(frame.pose_true, dtype=np.float64).copy()
        return info
