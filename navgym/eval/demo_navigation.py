"""The navigation part of ``navgym demo``: after the SLAM tour, the planner agent visits a fixed sequence
of goals in the *same* env, on the same live SLAM map (issue 5's "make demo now navigates").

Each goal is one episode started with ``reset(options={"keep_map": True, "goal": g})``: the filter, the
landmarks and the occupancy grid carry over and the robot starts where the previous leg ended. The agent
(:class:`~navgym.agents.PlannerAgent`) sees only the estimated pose, the scan and the wrapper's map; ground
truth is read here for scoring only (driven length, shortest length, SPL, final error), as in
:func:`navgym.eval.navigation.run_navigation_episodes`: both run :func:`navgym.eval.episode.run_episode`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from navgym.eval.episode import EpisodeRecord, run_episode
from navgym.eval.navigation import draw_world_outline, frame_world_axes
from navgym.geometry import FloatArray

if TYPE_CHECKING:
    from navgym.eval.ros_record import RosbagRecordWrapper

log = logging.getLogger(__name__)

__all__ = ["DEMO_GOALS", "demo_goals", "goal_table", "navigation_figure", "run_goal_sequence"]

# Goals spread over each arena, visited in order after the tour; every one keeps >= 0.28 m clearance.
# turtlebot3_world: between the pillars ({-1.1, 0, 1.1}^2), the outer corners, then back to the start.
DEMO_GOALS: dict[str, tuple[tuple[float, float], ...]] = {
    "turtlebot3_world": ((0.55, 0.55), (1.65, 1.65), (-1.65, 1.65), (-0.55, -0.55), (1.65, -1.65), (-2.0, -0.5)),
    "stage": ((1.75, 1.75), (-1.75, 1.75), (1.0, 0.0), (-1.75, -1.75), (1.75, -1.75), (0.0, 0.0)),
}


def demo_goals(world_name: str, n: int | None = None) -> FloatArray:
    """The first ``n`` (all when None) demo goals of ``world_name`` as a (K, 2) array."""
    if world_name not in DEMO_GOALS:
        raise ValueError(f"no demo goals for world {world_name!r}; available: {sorted(DEMO_GOALS)}")
    goals = np.array(DEMO_GOALS[world_name], dtype=np.float64)
    if n is not None:
        if not 1 <= int(n) <= len(goals):
            raise ValueError(f"n must be in [1, {len(goals)}] for {world_name!r}, got {n}")
        goals = goals[: int(n)]
    return goals


def run_goal_sequence(
    env: Any,
    goals: Sequence[Sequence[float]] | FloatArray,
    *,
    planner: str | Any = "astar",
    agent_config: Any = None,
    max_steps_per_goal: int = 600,
    progress: Callable[[int], None] | None = None,
    recorder: RosbagRecordWrapper | None = None,
) -> list[EpisodeRecord]:
    """Drive ``env`` (an open, already reset ``EKFSLAMWrapper`` in sim) to each goal in turn, one
    ``keep_map`` episode per goal of at most ``max_steps_per_goal`` steps (timeout past that).

    Returns one :class:`EpisodeRecord` per attempted goal, each with its :class:`NavTrace` (planned paths,
    SLAM and true positions; ``grid`` is None, the final map is ``env.get_wrapper_attr("occupancy_grid")``).
    A collision ends the sequence: the robot touches an obstacle and cannot be re-placed there, so the
    remaining goals are not attempted (logged). ``progress(n)`` is called with every step and, at the end
    of a goal, with its unused step budget, so a bar of total ``len(goals) * max_steps_per_goal`` fills up.
    ``recorder``: the :class:`~navgym.eval.ros_record.RosbagRecordWrapper` in ``env``'s stack, told to record
    each leg's agent's plans (``/plan``).
    """
    from navgym.agents import PlannerAgent
    from navgym.eval.warmup import warm_up_kernels

    g_all = np.asarray(goals, dtype=np.float64)
    if g_all.ndim != 2 or g_all.shape[1] != 2 or len(g_all) == 0 or not np.all(np.isfinite(g_all)):
        raise ValueError(f"goals must be a finite (K >= 1, 2) array, got shape {g_all.shape}")
    if int(max_steps_per_goal) < 1:
        raise ValueError(f"max_steps_per_goal must be >= 1, got {max_steps_per_goal}")
    warm_up_kernels([planner] if isinstance(planner, str) else [])  # no compile inside a timed plan
    records: list[EpisodeRecord] = []
    tick = None if progress is None else partial(progress, 1)
    for k, goal in enumerate(g_all):
        agent = PlannerAgent(planner, agent_config)
        if recorder is not None:
            recorder.follow(agent)
        rec = run_episode(
            env,
            agent,
            options={"keep_map": True, "goal": (float(goal[0]), float(goal[1]))},
            episode=k + 1,
            max_steps=max_steps_per_goal,
            on_step=tick,
            keep_trace=True,
        )
        if progress is not None and rec.steps < max_steps_per_goal:
            progress(max_steps_per_goal - rec.steps)
        records.append(rec)
        log.info(
            "goal %d (%.2f, %.2f): success=%s collision=%s %.2f m (shortest %.2f) in %.1f s",
            k + 1,
            goal[0],
            goal[1],
            rec.success,
            rec.collision,
            rec.path_length_m,
            rec.shortest_m,
            rec.time_s,
        )
        if rec.collision:
            log.warning("collision on the way to goal %d: goals %d..%d not attempted", k + 1, k + 2, len(g_all))
            if progress is not None:
                progress(max_steps_per_goal * (len(g_all) - k - 1))
            break
    return records


def goal_table(records: Sequence[EpisodeRecord]) -> str:
    """Markdown, one row per goal: success, collision, driven / shortest length, SPL, time, SLAM pose
    error (RMSE over the leg), plans and planning time (median, max)."""
    rows = [
        "| goal | x, y [m] | reached | collision | driven [m] | shortest [m] | SPL | time [s] | "
        "SLAM error RMSE [m] | plans | recoveries | plan time median / max [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        pt = np.asarray(r.plan_times_s, dtype=np.float64) * 1e3
        med, mx = (float(np.median(pt)), float(pt.max())) if len(pt) else (math.nan, math.nan)
        rows.append(
            f"| {r.episode} | {r.goal_xy[0]:+.2f}, {r.goal_xy[1]:+.2f} | {'yes' if r.success else 'no'} | "
            f"{'yes' if r.collision else 'no'} | {r.path_length_m:.2f} | {r.shortest_m:.2f} | {r.spl:.3f} | "
            f"{r.time_s:.1f} | {r.pose_rmse_m:.4f} | {r.n_plans} | {r.n_recoveries} | {med:.1f} / {mx:.1f} |"
        )
    return "\n".join(rows)


def navigation_figure(
    path: str | Path,
    records: Sequence[EpisodeRecord],
    goals: Sequence[Sequence[float]] | FloatArray,
    *,
    world: Any = None,
    grid: Any = None,
    title: str | None = None,
) -> Path:
    """``navigation.png`` of a goal sequence: the final SLAM map (map_server shades), the true obstacle
    outlines, per leg (one colour each) the planned paths (dotted) and the driven SLAM path over the true
    path (wide grey), the numbered goals (red: not reached) and the start of the sequence."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    g_all = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    fig = Figure(figsize=(10.4, 6.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    if grid is not None:
        img = np.where(grid.observed, 1.0 - grid.probability(), 0.8)  # as map.png: white free, grey unknown
        ax.imshow(img, origin="lower", extent=grid.extent_m, cmap="gray", vmin=0.0, vmax=1.0, interpolation="nearest")
    handles: list[Any] = []
    if world is not None:
        draw_world_outline(ax, world, "#ff7f0e")
        handles.append(Line2D([], [], color="#ff7f0e", lw=0.8, label="true obstacles"))
    colours = [f"C{i}" for i in (0, 2, 4, 1, 9, 6, 5, 8)]  # tab10 without red (failures) and grey (truth)
    for k, r in enumerate(records):
        c, tr = colours[k % len(colours)], r.trace
        if tr is None:
            continue
        for p in tr.planned_paths:
            ax.plot(p[:, 0], p[:, 1], ":", color=c, lw=0.9, alpha=0.6, zorder=2)
        ax.plot(tr.true_xy[:, 0], tr.true_xy[:, 1], color="#9a9a9a", lw=3.5, solid_capstyle="round", zorder=3)
        ax.plot(tr.est_xy[:, 0], tr.est_xy[:, 1], color=c, lw=1.4, zorder=4)
        verdict = "reached" if r.success else ("collision" if r.collision else "not reached")
        handles.append(
            Line2D([], [], color=c, lw=1.6, label=f"leg {k + 1}: {r.path_length_m:.1f} m, {r.time_s:.0f} s, {verdict}")
        )
    handles += [
        Line2D([], [], color="#9a9a9a", lw=3.5, label="true path (SLAM path on top)"),
        Line2D([], [], color="k", ls=":", lw=0.9, label="planned paths (every replan)"),
    ]
    if records and records[0].trace is not None:
        ax.plot(*records[0].trace.start[:2], "s", color="k", ms=7, zorder=6)
        handles.append(Line2D([], [], marker="s", color="k", ls="", ms=7, label="start (end of the SLAM tour)"))
    for k, g in enumerate(g_all):
        reached = k < len(records) and records[k].success
        edge = colours[k % len(colours)] if reached else "#d62728"
        ax.plot(*g, "o", ms=15, mfc="white" if reached else "#fde0e0", mec=edge, mew=2.0, zorder=7)
        ax.text(
            float(g[0]),
            float(g[1]),
            str(k + 1),
            ha="center",
            va="center",
            fontsize=9,
            fontweight="bold",
            color="k" if reached else "#d62728",
            zorder=8,
        )
    handles.append(Line2D([], [], marker="o", ms=11, mfc="white", mec="k", mew=1.5, ls="", label="goal k (in order)"))
    if sum(r.success for r in records) < len(g_all):
        handles.append(
            Line2D([], [], marker="o", ms=11, mfc="#fde0e0", mec="#d62728", mew=1.5, ls="", label="goal not reached")
        )
    frame_world_axes(ax, world)
    ok = sum(r.success for r in records)
    ax.set_title(
        title
        or f"Navigation on the SLAM map: {ok} / {len(g_all)} goals reached, "
        f"{sum(r.path_length_m for r in records):.1f} m, {sum(r.collision for r in records)} collision(s)"
    )
    fig.legend(handles=handles, loc="outside right upper", fontsize=9, framealpha=0.95)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
