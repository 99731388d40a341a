"""What ``NavEnv`` accepts, checked before it touches the backend: its config (``NavConfig`` and keyword
overrides), actions, goals and reset options, and the episode's start and goal drawn from them; and what a
backend hands back, made to fit the observation space (``sanitised_scan``). Every refusal is a ValueError
naming the bad value and what is allowed (inputs fail closed)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.checks import check_fields, finite_nonnegative, finite_positive
from navgym.constants import LIDAR_SCAN_PERIOD_S, MAX_ANGULAR_RADPS, MAX_LINEAR_MPS, ROBOT_RADIUS_M
from navgym.envs.reward import RewardWeights
from navgym.geometry import as_pose
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.worlds import World, check_reachable, sample_start_goal

FloatArray = NDArray[np.float64]

ACTION_LOW = np.array([-MAX_LINEAR_MPS, -MAX_ANGULAR_RADPS])
ACTION_HIGH = np.array([MAX_LINEAR_MPS, MAX_ANGULAR_RADPS])
GOAL_BOUND_M = 100.0  # |goal x|, |goal y| bound of the observation space (any indoor world fits)
RESET_OPTIONS = ("start", "goal", "world", "pedestrians")


@dataclass(frozen=True)
class NavConfig:
    """Everything NavEnv does that is not the backend or the world (see the env docstring)."""

    goal_tolerance_m: float = 0.2
    reward: RewardWeights = field(default_factory=RewardWeights)
    start: tuple[float, float, float] | None = None  # fixed start pose; None: sampled per reset
    goal: tuple[float, float] | None = None  # fixed goal; None: sampled per reset
    min_start_goal_distance_m: float = 1.0
    start_margin_m: float = ROBOT_RADIUS_M + 0.1  # sampled starts/goals keep this clearance
    control_period_s: float = LIDAR_SCAN_PERIOD_S
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odometry: OdometryNoiseConfig = field(default_factory=OdometryNoiseConfig)
    sensing: str = "datasheet"  # simulated sensor/odometry error profile (navgym.robot.sensing)
    world_seed: int = 0  # for world="random"
    render_resolution_m: float = 0.02
    backend_kwargs: Mapping[str, Any] = field(default_factory=dict)  # e.g. {"physics_hz": 240}

    def __post_init__(self) -> None:
        positive = ("goal_tolerance_m", "control_period_s", "render_resolution_m")
        check_fields(self, positive, finite_positive, "a finite number > 0")
        check_fields(self, ("min_start_goal_distance_m", "start_margin_m"), finite_nonnegative, "a finite number >= 0")
        if self.start is not None:
            object.__setattr__(self, "start", tuple(float(v) for v in as_pose(self.start)))
        if self.goal is not None:
            g = np.asarray(self.goal, dtype=np.float64).reshape(-1)
            if g.shape != (2,) or not np.all(np.isfinite(g)):
                raise ValueError(f"goal must be a finite (x, y), got {self.goal!r}")
            object.__setattr__(self, "goal", (float(g[0]), float(g[1])))
        # plain mappings (JSON from an EnvSpec) become the config objects
        for name, cls in (("reward", RewardWeights), ("lidar", LidarConfig), ("odometry", OdometryNoiseConfig)):
            v = getattr(self, name)
            if isinstance(v, Mapping):
                object.__setattr__(self, name, cls(**v))
        if not isinstance(self.reward, RewardWeights):
            raise ValueError(f"reward must be a RewardWeights, got {type(self.reward).__name__}")


def nav_config(config: NavConfig | None, overrides: Mapping[str, Any]) -> NavConfig:
    """``config`` (default ``NavConfig()``) with the keyword ``overrides`` of its fields applied."""
    base = config or NavConfig()
    if not isinstance(base, NavConfig):
        raise ValueError(f"config must be a NavConfig, got {type(base).__name__}")
    allowed = {f.name for f in dataclasses.fields(NavConfig)}
    bad = set(overrides) - allowed
    if bad:
        raise ValueError(f"unknown NavEnv option(s) {sorted(bad)}; allowed: {sorted(allowed)}")
    return dataclasses.replace(base, **overrides) if overrides else base


def reset_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """A copy of the reset ``options``, refusing any key not in RESET_OPTIONS."""
    opts = dict(options or {})
    bad = set(opts) - set(RESET_OPTIONS)
    if bad:
        raise ValueError(f"unknown reset option(s) {sorted(bad)}; allowed: {', '.join(map(repr, RESET_OPTIONS))}")
    return opts


def _as_action(action: Any) -> FloatArray:
    """The action as float64, refusing what only looks numeric: strings, mappings, booleans, complex."""
    what = "action must be (v [m/s], omega [rad/s]) as 2 real numbers"
    if isinstance(action, (str, bytes, Mapping, bool, complex, np.bool_)):
        raise ValueError(f"{what}, got a {type(action).__name__}: {action!r}")
    try:
        a = np.asarray(action)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what}, got {type(action).__name__}: {exc}") from None
    if a.dtype.kind not in "iuf":  # b (bool), c (complex), U/S (strings), O (objects, e.g. dicts in a list)
        raise ValueError(f"{what}, got an array of dtype {a.dtype} ({type(action).__name__})")
    return a.astype(np.float64)


def clipped_action(action: Any) -> tuple[FloatArray, bool]:
    """(the action clipped to [ACTION_LOW, ACTION_HIGH], whether clipping changed it); a wrong shape, a
    non-finite or a non-numeric value raises."""
    a = _as_action(action)
    if a.shape != (2,):
        raise ValueError(f"action must have shape (2,) = (v [m/s], omega [rad/s]), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a.tolist()}")
    clipped = np.clip(a, ACTION_LOW, ACTION_HIGH)
    return clipped, bool(np.any(clipped != a))


def as_goal(g: Any) -> FloatArray:
    """A goal (x, y) [m] inside the observation space's bound."""
    a = np.asarray(g, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > GOAL_BOUND_M):
        raise ValueError(f"goal must be a finite (x, y) with |x|, |y| <= {GOAL_BOUND_M} m, got {g!r}")
    return a


def pick_start_goal(
    world: World | None, config: NavConfig, rng: np.random.Generator, start: Any, goal: Any
) -> tuple[FloatArray, FloatArray]:
    """The episode's start pose and goal: each given one is checked (reachable in ``world``), a missing one
    drawn with ``rng`` (a goal reachable from a fixed start, a start with a random heading reachable from a
    fixed goal). Without a world (real robot) a goal is required and the start defaults to the origin."""
    c = config
    s = None if start is None else as_pose(start)
    g = None if goal is None else as_goal(goal)
    if s is not None and g is not None:
        if world is not None:
            check_reachable(world, s, g, tolerance_m=c.goal_tolerance_m)
        return s, g
    if world is None:
        if g is None:
            raise ValueError("a backend without a world (real robot) needs a goal: config.goal or options['goal']")
        return (np.zeros(3) if s is None else s), g
    kw = {"min_distance_m": c.min_start_goal_distance_m, "margin_m": c.start_margin_m}
    if s is not None:  # fixed start: sample a goal reachable from it (a start outside the world is an error)
        _, g = sample_start_goal(world, rng, start=tuple(s), **kw)  # type: ignore[arg-type]
        return s, g
    if g is not None:  # fixed goal: a start reachable from the goal, with a random heading
        check_reachable(world, g, g, tolerance_m=c.goal_tolerance_m)  # inside the world, not in a wall
        _, s_xy = sample_start_goal(world, rng, start=(g[0], g[1], 0.0), **kw)
        return np.array([s_xy[0], s_xy[1], rng.uniform(-np.pi, np.pi)]), g
    return sample_start_goal(world, rng, **kw)  # type: ignore[arg-type]


def sanitised_scan(
    scan: NDArray[np.floating[Any]], valid: NDArray[np.bool_], max_range_m: float
) -> tuple[NDArray[np.float32], NDArray[np.bool_], int]:
    """A backend's scan inside the observation space: a NaN, infinite, negative or beyond-max range (a
    backend fault) reads as no return (0.0, not valid); returns how many beams were changed."""
    r = np.asarray(scan, dtype=np.float32)
    v = np.asarray(valid, dtype=bool)
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(r) | (r < 0) | (r > max_range_m)
    if not bad.any():
        return r.copy(), v.copy(), 0
    return np.where(bad, np.float32(0.0), r), v & ~bad, int(bad.sum())
