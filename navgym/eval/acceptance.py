"""``navgym slam-eval`` (and its ``--matrix``), ``navgym navigate`` and ``navgym evaluate``: the multi-seed
acceptance runs behind the README tables. Each returns its report as text (the CLI prints it) and writes it
when given a folder."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navgym.agents.base import Agent
from navgym.eval.outputs import writable_dir

__all__ = ["SlamEvalReport", "evaluate_model", "navigate_report", "slam_eval_report", "stress_matrix_report"]


@dataclass(frozen=True)
class SlamEvalReport:
    text: str
    passed: bool  # every acceptance check held


def slam_eval_report(
    seeds: int,
    minutes: float,
    *,
    backend: str = "pybullet",
    world: str = "turtlebot3_world",
    out: str | Path | None = None,
    progress: bool = True,
    **env_kwargs: Any,
) -> SlamEvalReport:
    """SLAM vs odometry over ``seeds`` tours (issue 4 acceptance): the table and the checks; also
    ``slam_eval.md`` in ``out`` when given (checked before the tours run). ``env_kwargs`` (e.g.
    ``sensing``, ``scan_match``) go to the env."""
    from navgym.eval.slam_eval import evaluate_slam

    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    out_dir = writable_dir(out) if out is not None else None
    ev = evaluate_slam(range(seeds), minutes, backend, world=world, progress=progress, **env_kwargs)
    extra = "".join(f", {k}={v}" for k, v in sorted(env_kwargs.items()))
    text = (
        f"{seeds} seeds x {minutes:g} simulated minutes, backend {backend}, world {world}{extra}\n\n"
        f"{ev.table()}\n\nMonte-Carlo ANEES {ev.anees_mc:.2f}, "
        f"95 % band {ev.anees_band[0]:.2f}-{ev.anees_band[1]:.2f}, "
        f"steps with per-step ANEES in band: {ev.anees_steps_inside:.1%}\n\nchecks: "
        + ", ".join(f"{k}={'pass' if v else 'FAIL'}" for k, v in ev.checks.items())
    )
    if out_dir is not None:
        (out_dir / "slam_eval.md").write_text(text + "\n", encoding="utf-8")
    return SlamEvalReport(text, bool(ev.passed))


def stress_matrix_report(
    seeds: int,
    minutes: float,
    *,
    first_seed: int = 0,
    sensing: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
    backends: Sequence[str] | None = None,
    jobs: int = 2,
    slam: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    progress: bool = True,
) -> SlamEvalReport:
    """The SLAM stress matrix (issue 11): sensing x worlds x backends, ``seeds`` tours each, in ``jobs``
    processes; the markdown table and issue 11's targets. With ``out`` (checked before anything runs):
    ``stress.csv`` (one row per tour, written as each finishes) and ``stress.md`` (the report and every tour)."""
    from navgym.eval import stress
    from navgym.eval.stress_report import CsvSink, check_targets, markdown_table, runs_table, targets_table

    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    out_dir = writable_dir(out) if out is not None else None
    cases = stress.matrix_cases(
        range(first_seed, first_seed + seeds),
        sensing=tuple(sensing or stress.STRESS_SENSING),
        worlds=tuple(worlds or stress.STRESS_WORLDS),
        backends=tuple(backends or stress.STRESS_BACKENDS),
        minutes=minutes,
        slam=dict(slam or {}),
    )
    with ExitStack() as es:
        sink = es.enter_context(CsvSink(out_dir / "stress.csv")) if out_dir is not None else None
        runs = stress.run_matrix(cases, jobs=jobs, on_result=sink, progress=progress)
    checks = check_targets(runs)
    settings = ", ".join(f"{k}={v}" for k, v in sorted((slam or {}).items())) or "defaults"
    text = (
        f"SLAM stress matrix: {len(runs)} tours, seeds {first_seed}..{first_seed + seeds - 1} x {minutes:g} "
        f"simulated minutes, noise model {runs[0].noise_model}, SLAM settings: {settings}\n\n"
        f"{markdown_table(runs)}\n\nIssue 11 targets (stated for PyBullet):\n\n{targets_table(checks)}"
    )
    if out_dir is not None:
        (out_dir / "stress.md").write_text(f"{text}\n\nEvery tour:\n\n{runs_table(runs)}\n", encoding="utf-8")
    return SlamEvalReport(text, all(c.passed for c in checks))


def navigate_report(
    episodes: int,
    planners: Sequence[str],
    *,
    env_id: str = "EKFNav-v0",
    world: str = "turtlebot3_world",
    seed: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
    mcap: str | Path | None = None,
) -> str:
    """PlannerAgent on ``episodes`` seeded episodes per planner (issue 5 acceptance): the table; also
    ``navigate.md`` and ``navigate.json`` in ``out`` when given (checked before the episodes run). ``mcap``:
    every episode of every planner, in order, also goes into one rosbag2/MCAP there (only if all finish)."""
    from navgym.eval.navigation import run_navigation_episodes, summarize_navigation
    from navgym.planners import make_planner

    if not planners:
        raise ValueError("planners is empty: name at least one planner")
    for p in planners:
        make_planner(p)  # an unknown name fails here, before any episode (ValueError naming the choices)
    out_dir = writable_dir(out) if out is not None else None
    rows = [
        "| planner | episodes | success | collisions | timeouts | SPL | path [m] | time [s] "
        "| plan median [ms] | plan p95 [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    summaries: dict[str, dict[str, float]] = {}
    bag = None
    with ExitStack() as stack:
        if mcap is not None:
            from navgym.eval.ros_export import RosbagRecorder

            bag = stack.enter_context(RosbagRecorder(mcap))  # finished on success, deleted on any error
        for planner in planners:
            recs = run_navigation_episodes(
                episodes, env_id=env_id, planner=planner, seed=seed, world=world, progress=progress, recorder=bag
            )
            summaries[planner] = summarize_navigation(recs)
    for planner, s in summaries.items():
        rows.append(
            f"| {planner} | {int(s['episodes'])} | {s['success_rate']:.0%} | {s['collision_rate']:.0%} | "
            f"{s['timeout_rate']:.0%} | {s['spl']:.3f} | {s['path_length_m']:.2f} | {s['time_s']:.1f} | "
            f"{s['plan_time_median_ms']:.1f} | {s['plan_time_p95_ms']:.1f} |"
        )
    text = f"{env_id}, world {world}, seeds {seed}..{seed + episodes - 1}\n\n" + "\n".join(rows)
    if bag is not None:
        text += f"\n\nrosbag2/MCAP: {bag.path} ({sum(bag.counts.values())} messages)"
    if out_dir is not None:
        (out_dir / "navigate.md").write_text(text + "\n", encoding="utf-8")
        (out_dir / "navigate.json").write_text(json.dumps(summaries, indent=2), encoding="utf-8")
    return text


def evaluate_model(
    model_dir: str | Path,
    episodes: int,
    *,
    env_id: str = "EKFNavFast-v0",
    world: str = "turtlebot3_world",
    seed: int = 1000,
    progress: bool = True,
) -> str:
    """A saved SB3 model (a ``navgym train`` output folder) on ``episodes`` episodes seeded ``seed, ...``,
    scored by the shared runner; returns one line: success rate, collisions, SPL (extra: rl)."""
    from navgym.eval.compare import check_agent_spec
    from navgym.eval.navigation import run_navigation_episodes, summarize_navigation

    check_agent_spec(f"sb3:{model_dir}")  # a missing folder fails before torch is imported
    from navgym.agents.sb3 import SB3Agent

    agent: Agent = SB3Agent.load(model_dir)  # one policy, reset per episode
    recs = run_navigation_episodes(
        episodes, env_id=env_id, world=world, seed=seed, make_agent=lambda: agent, progress=progress
    )
    s = summarize_navigation(recs)
    return (
        f"{model_dir} on {env_id}: success {s['success_rate']:.2f}, collisions {s['collision_rate']:.2f}, "
        f"SPL {s['spl']:.3f} over {len(recs)} episodes"
    )
