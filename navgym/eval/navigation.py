"""Navigation evaluation of an agent on ``EKFNav`` envs (issue 5's agent check).

:func:`run_navigation_episodes` runs an agent (by default :class:`~navgym.agents.PlannerAgent` with one
planner) over N seeded episodes (the env's ``reset(seed=...)`` draws start and goal) through the shared
runner :func:`navgym.eval.episode.run_episodes` and returns one
:class:`~navgym.eval.episode.EpisodeRecord` each: success, collision, timeout, driven length, time, SPL and
planning times. :func:`summarize_navigation` and :func:`navigation_table` summarise them,
:func:`navigation_plot` draws ``navigation.png``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from navgym.agents.base import Agent, PlanningAgent
from navgym.eval.episode import EpisodeRecord, NavTrace, run_episodes, shortest_path_length_m, spl

if TYPE_CHECKING:
    from navgym.eval.ros_export import RosbagRecorder

log = logging.getLogger(__name__)

__all__ = [
    "NavEpisodeRecord",
    "NavTrace",
    "navigation_plot",
    "navigation_table",
    "run_navigation_episodes",
    "shortest_path_length_m",
    "spl",
    "summarize_navigation",
]

NavEpisodeRecord = EpisodeRecord  # the name this module's records had before the shared runner


def run_navigation_episodes(
    n_episodes: int = 50,
    *,
    env_id: str = "EKFNav-v0",
    planner: str | Any = "astar",
    seed: int = 0,
    world: str = "turtlebot3_world",
    agent_config: Any = None,
    make_agent: Callable[[], Agent] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    max_steps: int | None = None,
    keep_traces: bool = False,
    progress: bool = False,
    recorder: RosbagRecorder | None = None,
) -> list[EpisodeRecord]:
    """Run an agent on ``env_id`` for episodes seeded ``seed .. seed+n-1``: ``make_agent()`` (a fresh agent
    per episode), or else :class:`PlannerAgent` with ``planner`` and ``agent_config``.

    One env serves all episodes (``reset(seed=seed + i)`` draws each start/goal). ``keep_traces`` stores a
    :class:`NavTrace` (paths and final map) in every record for :func:`navigation_plot`. ``recorder``: also
    record every episode, one after another, into this open rosbag2 (:mod:`navgym.eval.ros_export`; the
    caller finishes or aborts it), with each agent's plans on ``/plan``.
    """
    import gymnasium as gym

    import navgym  # noqa: F401  (registers the ids)

    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    if make_agent is None:
        from navgym.agents import PlannerAgent

        def make_agent() -> Agent:
            return PlannerAgent(planner, agent_config)

        from navgym.eval.warmup import warm_up_kernels

        warm_up_kernels([planner] if isinstance(planner, str) else [])
    kw: dict[str, Any] = {"world": world, **(env_kwargs or {})}
    if max_steps is not None:
        kw["max_episode_steps"] = int(max_steps)
    env = gym.make(env_id, **kw)
    if recorder is not None:
        from navgym.eval.ros_record import RosbagRecordWrapper

        env = bag_env = RosbagRecordWrapper(env, recorder=recorder)
        unrecorded = make_agent

        def make_agent() -> Agent:
            agent = unrecorded()
            bag_env.follow(agent if isinstance(agent, PlanningAgent) else None)
            return agent

    try:
        return run_episodes(
            env,
            make_agent,
            range(seed, seed + n_episodes),
            keep_traces=keep_traces,
            progress=progress,
            desc="navigation",
        )
    finally:
        env.close()


def summarize_navigation(records: Sequence[EpisodeRecord]) -> dict[str, float]:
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


def navigation_table(records: Sequence[EpisodeRecord]) -> str:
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
