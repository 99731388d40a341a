"""One episode runner and scorer, shared by ``navgym navigate``, the demo's goal sequence, ``navgym compare``
and ``navgym evaluate``.

:func:`run_episode` resets an env, lets an :class:`~navgym.agents.base.Agent` act until the episode ends
(or a step budget runs out) and scores the result into one :class:`EpisodeRecord`. Everything the scorer
needs comes from the env's public surface: the world and the goal are public attributes of ``NavEnv``
(``env.get_wrapper_attr("world")``, ``"goal"``), the start and the driven path are ``info["pose_true"]``,
simulated time is ``info["stamp_s"]``, the SLAM estimate ``info["pose_est"]``. Ground truth is read for
scoring only; the agent never sees it.

SPL (Anderson et al. 2018) is S * l / max(p, l), SCT (Yokoyama et al. 2021) S * t / max(T, t), with l the
shortest collision-free length -- Dijkstra on the world's ground-truth raster inflated by the robot radius,
shortcut by line of sight -- p the driven length, t = l / v_max and T the episode's simulated time.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from navgym.agents.base import Agent, PlanningAgent
from navgym.constants import FIRMWARE_MAX_LINEAR_MPS, ROBOT_RADIUS_M
from navgym.geometry import FloatArray

log = logging.getLogger(__name__)

__all__ = [
    "ENV_IDS",
    "EpisodeRecord",
    "NavTrace",
    "env_id_for",
    "progress_bar",
    "run_episode",
    "run_episodes",
    "sct",
    "shortest_path_length_m",
    "spl",
]

ENV_IDS = {"kinematic": "EKFNavFast-v0", "pybullet": "EKFNav-v0"}  # backend -> the EKF-SLAM env on it


def env_id_for(backend: str) -> str:
    """The registered EKF-SLAM env id of ``backend`` ('kinematic' or 'pybullet')."""
    if backend not in ENV_IDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {sorted(ENV_IDS)}")
    return ENV_IDS[backend]


@dataclass(frozen=True)
class NavTrace:
    """What one navigation leg looked like: for ``navigation.png``."""

    start: FloatArray  # (3,) true start pose
    goal: FloatArray  # (2,)
    planned_paths: tuple[FloatArray, ...]  # every successful plan, in order
    est_xy: FloatArray  # (T, 2) SLAM pose estimates
    true_xy: FloatArray  # (T, 2) ground truth
    grid: Any = None  # the final OccupancyGrid (copy), or None


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode's outcome (lengths in m, times in s). The planning fields are empty for agents that do
    not plan (see :class:`~navgym.agents.base.PlanningAgent`)."""

    episode: int
    seed: int | None  # the reset seed (None: not reseeded, e.g. a keep_map leg of the demo)
    agent: str
    start_xy: tuple[float, float]  # true start
    goal_xy: tuple[float, float]
    success: bool  # the env's is_success and no collision on any step
    collision: bool  # info["collision"] on any step
    timeout: bool  # ended without termination (time limit or the caller's step budget)
    steps: int
    time_s: float  # simulated time: info["stamp_s"] at the end minus at the reset
    path_length_m: float  # driven, from ground truth
    shortest_m: float  # Dijkstra on the inflated ground-truth raster, shortcut (NaN: unreachable)
    spl: float
    final_distance_m: float  # true distance to the goal at the end
    pose_rmse_m: float  # RMSE of info["pose_est"] against ground truth after every step (NaN: no estimate)
    n_plans: int = 0
    n_recoveries: int = 0
    plan_times_s: tuple[float, ...] = field(default=(), compare=False)  # wall time per call: not an outcome
    world: str = ""
    sct: float = 0.0
    min_clearance_m: float = math.nan  # smallest gap between the robot's disc and an obstacle on the true path
    trace: NavTrace | None = field(default=None, repr=False, compare=False)


def shortest_path_length_m(
    world: Any,
    start_xy: Sequence[float] | FloatArray,
    goal_xy: Sequence[float] | FloatArray,
    *,
    resolution_m: float = 0.05,
    inflation_radius_m: float = ROBOT_RADIUS_M,
) -> float:
    """Shortest collision-free length [m]: Dijkstra (Algorithm 4) on ``world.raster`` inflated by the robot
    radius, no cost gradient, then line-of-sight shortcutting on the same costmap, so the figure is close to
    the any-angle geodesic rather than the 8-connected cost (which overstates it by up to ~8 % and would
    flatter SPL). NaN when start or goal is blocked or unreachable."""
    from navgym.planners import DijkstraPlanner, PlanningError, path_length
    from navgym.planners.costmap import CostmapConfig, build_costmap
    from navgym.planners.rrt import shortcut

    occ, origin = world.raster(resolution_m)
    cm = build_costmap(
        np.where(occ, 100, 0), resolution_m, origin, CostmapConfig(inflation_radius_m=inflation_radius_m)
    )
    try:
        res = DijkstraPlanner().plan(cm, start_xy, goal_xy)
        return float(min(res.cost_m, path_length(shortcut(cm, res.path))))
    except PlanningError as e:
        log.warning("no ground-truth shortest path: %s", e)
        return math.nan


def spl(success: bool, shortest_m: float, driven_m: float) -> float:
    """Success weighted by (normalised inverse) Path Length: S * l / max(p, l); 0 when l is unknown."""
    if not success or not math.isfinite(shortest_m) or shortest_m <= 0:
        return 0.0
    return float(shortest_m / max(driven_m, shortest_m))


def sct(success: bool, shortest_m: float, time_s: float, max_speed_mps: float = FIRMWARE_MAX_LINEAR_MPS) -> float:
    """Success weighted by Completion Time: S * t / max(T, t) with t = l / v_max; 0 when l is unknown."""
    if not success or not math.isfinite(shortest_m) or shortest_m <= 0:
        return 0.0
    t_opt = shortest_m / max_speed_mps
    return float(t_opt / max(time_s, t_opt))


def _xy(v: Any) -> FloatArray:
    return np.asarray(v, dtype=np.float64).reshape(-1)[:2]


def run_episode(
    env: gym.Env[Any, Any],
    agent: Agent,
    *,
    seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    episode: int = 0,
    max_steps: int | None = None,
    on_step: Callable[[], None] | None = None,
    keep_trace: bool = False,
    keep_grid: bool = False,
) -> EpisodeRecord:
    """Reset ``env`` (``seed``, ``options``), let ``agent`` act until the episode terminates or truncates,
    or after ``max_steps`` steps (None: no budget of its own), and score it against ground truth.

    ``on_step()`` is called after every step. ``keep_trace`` adds a :class:`NavTrace` (planned paths, SLAM
    and true positions); ``keep_grid`` also puts a copy of the final ``occupancy_grid`` into it. Raises
    ValueError when the env has no ground truth (a real robot cannot be scored here).
    """
    if max_steps is not None and int(max_steps) < 1:
        raise ValueError(f"max_steps must be >= 1 or None, got {max_steps}")
    obs, info = env.reset(seed=seed, options=dict(options) if options is not None else None)
    world = env.get_wrapper_attr("world")
    if world is None or "pose_true" not in info:
        raise ValueError("episodes are scored against ground truth: the env needs a simulated world")
    agent.reset(env, obs, info)
    start = np.asarray(info["pose_true"], dtype=np.float64)[:3].copy()  # scoring only
    goal = _xy(env.get_wrapper_attr("goal")).copy()
    t0 = float(info["stamp_s"])
    has_est = "pose_est" in info
    true_xy, est_xy = [start[:2].copy()], [_xy(info["pose_est"])] if has_est else []
    term = trunc = collision = False
    steps = 0
    while not (term or trunc) and (max_steps is None or steps < max_steps):
        obs, _r, term, trunc, info = env.step(agent.act(obs))
        steps += 1
        true_xy.append(_xy(info["pose_true"]))
        if has_est:
            est_xy.append(_xy(info["pose_est"]))
        collision |= bool(info.get("collision", False))
        if on_step is not None:
            on_step()
    grid = None
    if keep_grid:
        g = env.get_wrapper_attr("occupancy_grid")
        grid = g.copy() if hasattr(g, "copy") else g
    return _score(
        agent,
        world,
        start,
        goal,
        np.asarray(true_xy),
        np.asarray(est_xy).reshape(-1, 2),
        episode=episode,
        seed=seed,
        steps=steps,
        time_s=float(info["stamp_s"]) - t0,
        success=bool(info.get("is_success", False)) and not collision,
        collision=collision,
        timeout=not term,
        keep_trace=keep_trace or keep_grid,
        grid=grid,
    )


def _score(
    agent: Agent,
    world: Any,
    start: FloatArray,
    goal: FloatArray,
    true_xy: FloatArray,
    est_xy: FloatArray,
    *,
    episode: int,
    seed: int | None,
    steps: int,
    time_s: float,
    success: bool,
    collision: bool,
    timeout: bool,
    keep_trace: bool,
    grid: Any,
) -> EpisodeRecord:
    length = float(np.sum(np.linalg.norm(np.diff(true_xy, axis=0), axis=1)))
    shortest = shortest_path_length_m(world, start[:2], goal)
    has_est = len(est_xy) == len(true_xy)
    if not has_est:
        rmse = math.nan
    elif steps == 0:
        rmse = 0.0
    else:  # the estimate after every step (a fresh episode's reset pose is the known start)
        rmse = float(np.sqrt(np.mean(np.sum((est_xy[1:] - true_xy[1:]) ** 2, axis=1))))
    planning = isinstance(agent, PlanningAgent)
    plans = tuple(p.path for p in agent.plans if p.path is not None) if planning else ()
    trace = None
    if keep_trace:
        trace = NavTrace(start, goal.copy(), plans, est_xy if has_est else true_xy[:0], true_xy, grid)
    return EpisodeRecord(
        episode=episode,
        seed=seed,
        agent=agent.name,
        start_xy=(float(start[0]), float(start[1])),
        goal_xy=(float(goal[0]), float(goal[1])),
        success=success,
        collision=collision,
        timeout=timeout,
        steps=steps,
        time_s=time_s,
        path_length_m=length,
        shortest_m=shortest,
        spl=spl(success, shortest, length),
        final_distance_m=float(np.hypot(*(true_xy[-1] - goal))),
        pose_rmse_m=rmse,
        n_plans=len(agent.plans) if planning else 0,
        n_recoveries=int(agent.recoveries) if planning else 0,
        plan_times_s=tuple(float(t) for t in agent.plan_times_s) if planning else (),
        world=str(world.name),
        sct=sct(success, shortest, time_s),
        min_clearance_m=float(np.min(world.clearance(true_xy)) - ROBOT_RADIUS_M),
        trace=trace,
    )


def progress_bar(it: Iterable[Any], enabled: bool, total: int, desc: str, unit: str = "episode") -> Iterable[Any]:
    """``it`` behind a tqdm bar when ``enabled`` (the CLI's ``--no-progress`` turns it off), else ``it``."""
    if not enabled:
        return it
    from tqdm.auto import tqdm

    return tqdm(it, total=total, desc=desc, unit=unit)


def run_episodes(
    env: gym.Env[Any, Any],
    make_agent: Callable[[], Agent],
    seeds: Sequence[int],
    *,
    keep_traces: bool = False,
    progress: bool = False,
    desc: str = "episodes",
) -> list[EpisodeRecord]:
    """One :func:`run_episode` per seed on the same env, each with a fresh ``make_agent()``; episode i is
    reset with ``seeds[i]`` (which draws its start and goal). ``keep_traces`` keeps paths and final maps."""
    if len(seeds) < 1:
        raise ValueError("seeds is empty: need at least one episode")
    records: list[EpisodeRecord] = []
    for i in progress_bar(range(len(seeds)), progress, len(seeds), desc):
        rec = run_episode(env, make_agent(), seed=int(seeds[i]), episode=i, keep_grid=keep_traces)
        log.info(
            "episode %d seed %d: success=%s collision=%s len=%.2f/%.2f spl=%.3f",
            i,
            seeds[i],
            rec.success,
            rec.collision,
            rec.path_length_m,
            rec.shortest_m,
            rec.spl,
        )
        records.append(rec)
    return records
