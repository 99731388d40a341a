"""Navigation evaluation of the planner-following agent on ``EKFNav-v0`` (issue 5's agent check).

:func:`run_navigation_episodes` runs :class:`~navgym.agents.PlannerAgent` over N seeded episodes (the env's
``reset(seed=...)`` draws start and goal) and returns one :class:`NavEpisodeRecord` each: success,
collision, timeout, the driven ground-truth path length, time, SPL and planning times. SPL (Anderson et
al. 2018) is S * l / max(p, l) with l the shortest collision-free length -- Dijkstra on the world's
ground-truth raster inflated by the robot radius -- and p the driven length. Ground truth is read here,
for scoring only; the agent never sees it. :func:`navigation_plot` draws ``navigation.png``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navgym.constants import ROBOT_RADIUS_M
from navgym.geometry import FloatArray

log = logging.getLogger(__name__)

__all__ = [
    "DrivenEpisode",
    "NavEpisodeRecord",
    "NavTrace",
    "drive_episode",
    "navigation_plot",
    "navigation_table",
    "run_navigation_episodes",
    "score_episode",
    "shortest_path_length_m",
    "summarize_navigation",
]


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
class NavEpisodeRecord:
    """One episode's outcome (lengths in m, times in s)."""

    episode: int
    seed: int
    planner: str
    start_xy: tuple[float, float]  # true start
    goal_xy: tuple[float, float]
    success: bool
    collision: bool
    timeout: bool
    steps: int
    time_s: float  # simulated time: steps x control period
    path_length_m: float  # driven, from ground truth
    shortest_m: float  # Dijkstra on the inflated ground-truth raster
    spl: float
    final_distance_m: float  # true distance to the goal at the end
    pose_rmse_m: float  # RMSE of the SLAM position estimate over the episode
    n_plans: int
    n_recoveries: int
    plan_times_s: tuple[float, ...]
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


@dataclass(frozen=True)
class DrivenEpisode:
    """What :func:`drive_episode` saw: the last step's output and the positions along the way."""

    obs: Any  # the last observation
    info: dict[str, Any]  # the last info
    terminated: bool
    truncated: bool
    steps: int
    collision: bool  # ``info["collision"]`` on any step
    true_xy: FloatArray  # (steps + 1, 2) ``info["pose_true"]`` from the reset on: scoring only
    est_xy: FloatArray  # (steps + 1, 2) the agent-side position estimate (see ``estimate``)


def _obs_pose(obs: Any, _info: Mapping[str, Any]) -> Any:
    return obs["pose"]


def drive_episode(
    env: Any,
    agent: Any,
    obs: Any,
    info: Mapping[str, Any],
    *,
    max_steps: int | None = None,
    estimate: Callable[[Any, Mapping[str, Any]], Any] = _obs_pose,
    on_step: Callable[[], None] | None = None,
) -> DrivenEpisode:
    """Step ``env`` with ``agent.act(obs)`` from the reset output ``(obs, info)`` until the episode
    terminates or truncates, or after ``max_steps`` steps (None: no limit of its own).

    Records ``info["pose_true"]`` and ``estimate(obs, info)`` (default ``obs["pose"]``) after the reset and
    after every step; ``on_step()`` is called after every step.
    """
    if max_steps is not None and int(max_steps) < 1:
        raise ValueError(f"max_steps must be >= 1 or None, got {max_steps}")
    true_xy = [np.asarray(info["pose_true"], dtype=np.float64)[:2]]
    est_xy = [np.asarray(estimate(obs, info), dtype=np.float64)[:2]]
    term = trunc = collision = False
    steps = 0
    while not (term or trunc) and (max_steps is None or steps < max_steps):
        obs, _r, term, trunc, info = env.step(agent.act(obs))
        steps += 1
        true_xy.append(np.asarray(info["pose_true"], dtype=np.float64)[:2])
        est_xy.append(np.asarray(estimate(obs, info), dtype=np.float64)[:2])
        collision |= bool(info.get("collision", False))
        if on_step is not None:
            on_step()
    return DrivenEpisode(
        obs, dict(info), bool(term), bool(trunc), steps, collision, np.asarray(true_xy), np.asarray(est_xy)
    )


def score_episode(
    ep: DrivenEpisode,
    agent: Any,
    world: Any,
    start: FloatArray,
    goal: FloatArray,
    *,
    episode: int,
    seed: int,
    dt_s: float,
    timeout: bool,
    keep_trace: bool = True,
    grid: Any = None,
) -> NavEpisodeRecord:
    """Score a driven episode against ground truth: success (the env's ``is_success`` and no collision), the
    driven and shortest lengths, SPL, the final distance to ``goal``, the RMSE of the SLAM position, and
    ``agent``'s plans (a :class:`PlannerAgent`). ``keep_trace`` adds a :class:`NavTrace` holding ``grid``."""
    t, e = ep.true_xy, ep.est_xy
    length = float(np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1)))
    success = bool(ep.info.get("is_success", False)) and not ep.collision
    shortest = shortest_path_length_m(world, start[:2], goal)
    plans = tuple(p.path for p in agent.plans if p.path is not None)
    return NavEpisodeRecord(
        episode=episode,
        seed=seed,
        planner=agent.planner_name,
        start_xy=(float(start[0]), float(start[1])),
        goal_xy=(float(goal[0]), float(goal[1])),
        success=success,
        collision=ep.collision,
        timeout=timeout,
        steps=ep.steps,
        time_s=ep.steps * dt_s,
        path_length_m=length,
        shortest_m=shortest,
        spl=spl(success, shortest, length),
        final_distance_m=float(np.hypot(*(t[-1] - goal))),
        pose_rmse_m=float(np.sqrt(np.mean(np.sum((e - t) ** 2, axis=1)))),
        n_plans=len(agent.plans),
        n_recoveries=agent.recoveries,
        plan_times_s=tuple(agent.plan_times_s),
        trace=NavTrace(start, goal.copy(), plans, e, t, grid) if keep_trace else None,
    )


def _progress(it: Iterable[int], enabled: bool, total: int) -> Iterable[int]:
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc="navigation", unit="episode")


def run_navigation_episodes(
    n_episodes: int = 50,
    *,
    env_id: str = "EKFNav-v0",
    planner: str | Any = "astar",
    seed: int = 0,
    world: str = "turtlebot3_world",
    agent_config: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    max_steps: int | None = None,
    keep_traces: bool = False,
    progress: bool = False,
) -> list[NavEpisodeRecord]:
    """Run :class:`PlannerAgent` with ``planner`` on ``env_id`` for episodes seeded ``seed .. seed+n-1``.

    One env serves all episodes (``reset(seed=seed + i)`` draws each start/goal). ``keep_traces`` stores a
    :class:`NavTrace` (paths and final map) in every record for :func:`navigation_plot`.
    """
    import gymnasium as gym

    import navgym  # noqa: F401  (registers the ids)
    from navgym.agents import PlannerAgent

    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    kw: dict[str, Any] = {"world": world, **(env_kwargs or {})}
    if max_steps is not None:
        kw["max_episode_steps"] = int(max_steps)
    env = gym.make(env_id, **kw)
    records: list[NavEpisodeRecord] = []
    try:
        base: Any = env.unwrapped
        dt = float(getattr(getattr(base, "config", None), "control_period_s", 0.2))
        for i in _progress(range(n_episodes), progress, n_episodes):
            agent = PlannerAgent(planner, agent_config)
            obs, info = env.reset(seed=seed + i)
            agent.reset(env, obs, info)
            goal = np.asarray(env.get_wrapper_attr("goal_xy"), dtype=np.float64).reshape(-1)[:2]
            start = np.asarray(info["pose_true"], dtype=np.float64)[:3].copy()  # scoring only
            ep = drive_episode(env, agent, obs, info)
            grid = None
            if keep_traces:
                grid = env.get_wrapper_attr("occupancy_grid")
                grid = grid.copy() if hasattr(grid, "copy") else grid
            rec = score_episode(
                ep,
                agent,
                base.world,
                start,
                goal,
                episode=i,
                seed=seed + i,
                dt_s=dt,
                timeout=ep.truncated and not ep.terminated,
                keep_trace=keep_traces,
                grid=grid,
            )
            log.info(
                "episode %d seed %d: success=%s collision=%s len=%.2f/%.2f spl=%.3f",
                i,
                rec.seed,
                rec.success,
                rec.collision,
                rec.path_length_m,
                rec.shortest_m,
                rec.spl,
            )
            records.append(rec)
    finally:
        env.close()
    return records


def summarize_navigation(records: Sequence[NavEpisodeRecord]) -> dict[str, float]:
    """Rates and means over episodes; planning times pooled over all calls (median and p95 in ms)."""
    if not records:
        raise ValueError("records is empty")
    pt = np.concatenate([np.asarray(r.plan_times_s, dtype=np.float64) for r in records] or [np.zeros(0)])
    return {
        "episodes": float(len(records)),
        "success_rate": float(np.mean([r.success for r in records])),
        "collision_rate": float(np.mean([r.collision for r in records])),
        "timeout_rate": float(np.mean([r.timeout for r in records])),
        "spl": float(np.mean([r.spl for r in records])),
        "path_length_m": float(np.mean([r.path_length_m for r in records])),
        "time_s": float(np.mean([r.time_s for r in records])),
        "plans_per_episode": float(np.mean([r.n_plans for r in records])),
        "plan_time_median_ms": float(np.median(pt) * 1e3) if len(pt) else math.nan,
        "plan_time_p95_ms": float(np.percentile(pt, 95) * 1e3) if len(pt) else math.nan,
    }


def navigation_table(records: Sequence[NavEpisodeRecord]) -> str:
    """Markdown: one row per episode / goal (success, path length, time, collisions, SPL)."""
    rows = [
        "| # | seed | success | collision | driven [m] | shortest [m] | SPL | time [s] | plans | median plan [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        med = float(np.median(r.plan_times_s)) * 1e3 if r.plan_times_s else math.nan
        rows.append(
            f"| {r.episode} | {r.seed} | {'yes' if r.success else 'no'} | {'yes' if r.collision else 'no'} | "
            f"{r.path_length_m:.2f} | {r.shortest_m:.2f} | {r.spl:.3f} | {r.time_s:.1f} | {r.n_plans} | {med:.2f} |"
        )
    return "\n".join(rows)


def draw_world_outline(ax: Any, world: Any, colour: str) -> None:
    """The true obstacles of ``world`` (polygons and cylinders) as thin unfilled outlines on ``ax``."""
    from matplotlib.patches import Circle, Polygon

    for poly in world.polygons:
        ax.add_patch(Polygon(poly, closed=True, fill=False, edgecolor=colour, lw=0.6, zorder=1))
    for x, y, r in world.cylinders:
        ax.add_patch(Circle((x, y), r, fill=False, edgecolor=colour, lw=0.6, zorder=1))


def frame_world_axes(ax: Any, world: Any = None) -> None:
    """Limits to ``world.bounds`` plus 0.1 m (when a world is given), equal aspect, axes labelled in m."""
    if world is not None:
        xmin, ymin, xmax, ymax = world.bounds
        ax.set_xlim(xmin - 0.1, xmax + 0.1)
        ax.set_ylim(ymin - 0.1, ymax + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def navigation_plot(
    path: str | Path,
    traces: Sequence[NavTrace],
    world: Any = None,
    grid: Any = None,
    title: str | None = None,
) -> Path:
    """``navigation.png``: the SLAM map (the last trace's, unless ``grid`` is given), the world outline,
    every planned path (thin, dashed), the driven SLAM path (blue) and true path (black), starts and goals."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 6.5), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    grid = grid if grid is not None else (traces[-1].grid if traces else None)
    if grid is not None:
        v = np.asarray(grid.to_ros(), dtype=np.float64)
        img = np.where(v < 0, 0.75, 1.0 - v / 100.0)  # unknown grey, free white, occupied black
        ax.imshow(img, origin="lower", extent=grid.extent_m, cmap="gray", vmin=0.0, vmax=1.0, zorder=0)
    if world is not None:
        draw_world_outline(ax, world, "#d08000")
    for k, tr in enumerate(traces):
        lab = k == 0
        for j, p in enumerate(tr.planned_paths):
            ax.plot(
                p[:, 0], p[:, 1], "--", color="#2ca02c", lw=0.6, alpha=0.5, label="planned" if lab and j == 0 else None
            )
        ax.plot(tr.true_xy[:, 0], tr.true_xy[:, 1], "-", color="#222222", lw=1.2, label="true" if lab else None)
        ax.plot(tr.est_xy[:, 0], tr.est_xy[:, 1], "-", color="#1f77b4", lw=1.0, label="SLAM" if lab else None)
        ax.plot(*tr.start[:2], "o", color="#222222", ms=5, label="start" if lab else None)
        ax.plot(*tr.goal, "*", color="#d62728", ms=10, label="goal" if lab else None)
    frame_world_axes(ax, world)
    ax.set_title(title or f"navigation: {len(traces)} goal(s)")
    ax.legend(loc="upper right", fontsize=7)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
