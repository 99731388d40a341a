"""``navgym slam-eval`` and ``navgym navigate``: the multi-seed acceptance runs behind the README tables."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def run_slam_eval(args: argparse.Namespace) -> int:
    """SLAM vs odometry over ``--seeds`` tours (issue 4 acceptance); prints the table and the checks."""
    from navgym.eval.slam_eval import evaluate_slam

    ev = evaluate_slam(range(args.seeds), args.minutes, args.backend, world=args.world, progress=True)
    text = (
        f"{args.seeds} seeds x {args.minutes:g} simulated minutes, backend {args.backend}, world {args.world}\n\n"
        f"{ev.table()}\n\nMonte-Carlo ANEES {ev.anees_mc:.2f}, "
        f"95 % band {ev.anees_band[0]:.2f}-{ev.anees_band[1]:.2f}, "
        f"steps with per-step ANEES in band: {ev.anees_steps_inside:.1%}\n\nchecks: "
        + ", ".join(f"{k}={'pass' if v else 'FAIL'}" for k, v in ev.checks.items())
    )
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "slam_eval.md").write_text(text + "\n", encoding="utf-8")
    return 0 if ev.passed else 1


def run_navigate(args: argparse.Namespace) -> int:
    """PlannerAgent on ``--episodes`` seeded episodes per planner (issue 5 acceptance)."""
    from navgym.eval.navigation import run_navigation_episodes, summarize_navigation

    rows = [
        "| planner | episodes | success | collisions | timeouts | SPL | path [m] | time [s] "
        "| plan median [ms] | plan p95 [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    summaries = {}
    for planner in [p.strip() for p in args.planners.split(",") if p.strip()]:
        recs = run_navigation_episodes(
            args.episodes, env_id=args.env, planner=planner, seed=args.seed, world=args.world, progress=True
        )
        s = summarize_navigation(recs)
        summaries[planner] = s
        rows.append(
            f"| {planner} | {int(s['episodes'])} | {s['success_rate']:.0%} | {s['collision_rate']:.0%} | "
            f"{s['timeout_rate']:.0%} | {s['spl']:.3f} | {s['path_length_m']:.2f} | {s['time_s']:.1f} | "
            f"{s['plan_time_median_ms']:.1f} | {s['plan_time_p95_ms']:.1f} |"
        )
    text = f"{args.env}, world {args.world}, seeds {args.seed}..{args.seed + args.episodes - 1}\n\n" + "\n".join(rows)
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "navigate.md").write_text(text + "\n", encoding="utf-8")
        (out / "navigate.json").write_text(json.dumps(summaries, indent=2), encoding="utf-8")
    return 0
