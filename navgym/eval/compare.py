"""``navgym compare``: every agent on the same fixed, seeded episode suite, under the same estimate.

An episode is (world, seed): the env's reset(seed) draws the start and goal, so every agent faces the
same task. Episodes run in a process pool (or as Ray tasks with ``--ray ADDRESS``); each worker builds
its own env and agent from plain specs and seeds from the episode, so results do not depend on where
an episode ran. Output: ``episodes.csv``, ``compare.md`` (means with 95 % confidence intervals) and
``compare.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from navgym.agents.base import Agent
from navgym.eval.episode import EpisodeRecord, env_id_for, progress_bar, run_episode
from navgym.eval.paired_stats import wilson_interval

log = logging.getLogger(__name__)

TRAIN_WORLD = "turtlebot3_world"
HELD_OUT_SEED0 = 9000  # random worlds from this seed on are never used in training


@dataclass(frozen=True, slots=True)
class EpisodeSpec:
    episode_id: int
    world: str
    seed: int


def make_suite(n_episodes: int = 100, seed: int = 0, held_out_fraction: float = 0.5) -> list[EpisodeSpec]:
    """``n_episodes`` specs: the first part in turtlebot3_world, the rest in held-out random worlds."""
    if n_episodes < 1 or not 0.0 <= held_out_fraction <= 1.0:
        raise ValueError(f"need n_episodes >= 1 and 0 <= held_out_fraction <= 1, got {n_episodes}, {held_out_fraction}")
    n_held = round(n_episodes * held_out_fraction)
    specs = [EpisodeSpec(i, TRAIN_WORLD, seed * 100_003 + i) for i in range(n_episodes - n_held)]
    for j in range(n_held):
        i = n_episodes - n_held + j
        specs.append(EpisodeSpec(i, f"random-{HELD_OUT_SEED0 + seed * 1000 + j // 5}", seed * 100_003 + i))
    return specs


PLANNER_AGENTS = ("astar", "dijkstra", "rrt", "rrtstar", "rrtconnect")
AGENT_SPECS = "astar, dijkstra, rrt, rrtstar, rrtconnect, gt-<planner> (pose_source='gt' upper bound) or sb3:PATH"


def check_agent_spec(agent_spec: str) -> None:
    """Raise ValueError (unknown name) or FileNotFoundError (no training output folder at an sb3 PATH),
    without building anything, so a bad spec fails before any episode runs."""
    if agent_spec.startswith("sb3:"):
        d = Path(agent_spec[4:])
        meta = (d.parent if d.suffix == ".zip" else d) / "meta.json"
        if not meta.is_file():
            raise FileNotFoundError(f"agent {agent_spec!r}: {meta} not found (not a navgym training output folder)")
    elif agent_spec.removeprefix("gt-") not in PLANNER_AGENTS:
        raise ValueError(f"unknown agent {agent_spec!r}; use {AGENT_SPECS}")


def build_agent(agent_spec: str) -> tuple[Agent, dict[str, Any]]:
    """An agent spec (one of :data:`AGENT_SPECS`) -> (agent, the env kwargs it needs)."""
    check_agent_spec(agent_spec)
    if agent_spec.startswith("sb3:"):
        from navgym.agents.sb3 import SB3Agent

        return SB3Agent.load(agent_spec[4:], name=f"sb3:{Path(agent_spec[4:]).name}"), {}
    from navgym.agents.planner_agent import PlannerAgent

    gt = agent_spec.startswith("gt-")
    agent = PlannerAgent(planner=agent_spec.removeprefix("gt-"))
    agent.name = agent_spec
    return agent, {"pose_source": "gt"} if gt else {}


def run_spec(spec: EpisodeSpec, agent_spec: str, backend: str = "kinematic", max_steps: int = 600) -> EpisodeRecord:
    """Run one agent on one episode; everything is rebuilt from the specs (safe in any process)."""
    import gymnasium as gym

    import navgym  # noqa: F401

    env_id = env_id_for(backend)
    agent, env_kwargs = build_agent(agent_spec)
    env = gym.make(env_id, world=spec.world, max_episode_steps=max_steps, **env_kwargs)
    try:
        rec = run_episode(env, agent, seed=spec.seed, episode=spec.episode_id)
    finally:
        env.close()
    return dataclasses.replace(rec, world=spec.world)  # the suite's name (a reseeded random world renames)


Runner = Callable[[Any, str, str], Any]  # (episode spec, agent spec, backend) -> a record with agent and episode
Job = tuple[Runner, Any, str, str]


def _run_star(job: Job) -> Any:
    runner, spec, agent_spec, backend = job
    return runner(spec, agent_spec, backend)


def run_suite(
    specs: Sequence[Any],
    agents: Sequence[str],
    *,
    backend: str = "kinematic",
    workers: int = 2,
    ray_address: str | None = None,
    progress: bool = True,
    runner: Runner = run_spec,
) -> list[Any]:
    """Every agent on every spec; results sorted by (agent order, episode id) whatever ran where.
    ``runner(spec, agent_spec, backend)`` runs one episode (a module-level function, so it pickles for the
    process pool and Ray) and returns its record (``agent`` and ``episode`` attributes): :func:`run_spec`
    (an :class:`EpisodeRecord`) for :class:`EpisodeSpec`, the scenario suite's own for its specs."""
    env_id_for(backend)  # fail here, not in every worker
    if not specs or not agents:
        raise ValueError(f"need at least one episode spec and one agent, got {len(specs)} and {len(agents)}")
    jobs: list[Job] = [(runner, s, a, backend) for a in agents for s in specs]
    results: list[Any]
    if ray_address is not None:
        results = _run_ray(jobs, ray_address, progress)
    elif workers <= 1:
        results = [_run_star(j) for j in progress_bar(jobs, progress, len(jobs), "episodes", "ep")]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            results = list(progress_bar(pool.map(_run_star, jobs, chunksize=1), progress, len(jobs), "episodes", "ep"))
    order = {a: i for i, a in enumerate(agents)}
    return sorted(results, key=lambda r: (order.get(r.agent, len(order)), r.episode))


def _run_ray(jobs: list[Job], address: str, progress: bool) -> list[Any]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the optional extra
        raise RuntimeError("--ray needs the 'ray' extra: pip install 'navgym[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        ray.init(
            address=None if address == "local" else address,
            include_dashboard=False,
            log_to_driver=False,
            ignore_reinit_error=True,
        )
    try:
        task: Callable[..., Any] = ray.remote(_run_star)
        refs = [task.remote(j) for j in jobs]
        out: list[Any] = []
        pending = list(refs)
        bar = progress_bar(range(len(refs)), progress, len(refs), "episodes", "ep")
        it = iter(bar)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            out.extend(ray.get(done))
            next(it, None)
        return out
    finally:
        if started:
            ray.shutdown()


BINARY_METRICS = ("success", "collision", "timeout")
METRICS = (*BINARY_METRICS, "spl", "sct", "path_length_m", "time_s", "min_clearance_m", "ate_m")
# column of episodes.csv / metric name -> EpisodeRecord field ("ate_m": the unaligned ATE of the estimate)
_FIELD = {"episode_id": "episode", "ate_m": "pose_rmse_m"}
CSV_COLUMNS = ("agent", "episode_id", "world", "seed", "success", "collision", "timeout", "path_length_m")
CSV_COLUMNS += ("shortest_m", "time_s", "spl", "sct", "min_clearance_m", "ate_m", "steps")


def record_value(r: EpisodeRecord, key: str) -> Any:
    """The value of column or metric ``key`` (a name of :data:`CSV_COLUMNS` or :data:`METRICS`) of ``r``."""
    return getattr(r, _FIELD.get(key, key))


def _mean_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Mean and its 95 % confidence interval (Student t): (mean, low, high)."""
    from scipy import stats

    x = x[np.isfinite(x)]
    if len(x) == 0:
        return float("nan"), float("nan"), float("nan")
    if len(x) == 1:
        return float(x[0]), float("nan"), float("nan")
    h = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return float(x.mean()), float(x.mean()) - h, float(x.mean()) + h


def summarize(results: Sequence[EpisodeRecord]) -> list[dict[str, Any]]:
    rows = []
    for agent in dict.fromkeys(r.agent for r in results):
        rs = [r for r in results if r.agent == agent]
        row: dict[str, Any] = {"agent": agent, "episodes": len(rs)}
        for key in METRICS:
            if key in BINARY_METRICS:
                row[key] = wilson_interval(sum(bool(record_value(r, key)) for r in rs), len(rs))
                continue
            vals = np.array([float(record_value(r, key)) for r in rs])
            if key in ("path_length_m", "time_s"):  # over successful episodes only
                vals = np.array([float(record_value(r, key)) for r in rs if r.success])
            row[key] = _mean_ci(vals)
        rows.append(row)
    return rows


def world_family(world: str) -> str:
    """'turtlebot3_world' (the training world) or 'held-out' (random worlds from HELD_OUT_SEED0 on)."""
    return TRAIN_WORLD if world == TRAIN_WORLD else "held-out"


def summarize_by_world(results: Sequence[EpisodeRecord]) -> list[dict[str, Any]]:
    """:func:`summarize` per (agent, world family); the agent column reads 'agent @ family'."""
    rows: list[dict[str, Any]] = []
    for family in dict.fromkeys(world_family(r.world) for r in results):
        for row in summarize([r for r in results if world_family(r.world) == family]):
            rows.append({**row, "agent": f"{row['agent']} @ {family}"})
    return rows


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    cols = list(METRICS)
    head = "| agent | n | " + " | ".join(cols) + " |\n|---|---|" + "---|" * len(cols) + "\n"
    body = ""
    for r in rows:
        cells = []
        for c in cols:
            m, lo, hi = r[c]
            if not math.isfinite(m):
                cells.append("n/a")
            elif not math.isfinite(lo):
                cells.append(f"{m:.3f}")
            elif c in BINARY_METRICS:
                cells.append(f"{m:.2f} [{lo:.2f}, {hi:.2f}]")
            else:
                cells.append(f"{m:.3f} ± {(hi - lo) / 2:.3f}")
        body += f"| {r['agent']} | {r['episodes']} | " + " | ".join(cells) + " |\n"
    return head + body


def write_outputs(results: Sequence[EpisodeRecord], out: Path) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "episodes.csv"
    with open(csv_path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for r in results:
            w.writerow({c: record_value(r, c) for c in CSV_COLUMNS})
    rows = summarize(results)
    md = out / "compare.md"
    md.write_text(
        "Rates with 95 % Wilson intervals [low, high]; other metrics as mean ± the 95 % Student-t half-width "
        "(path length and time over successful episodes).\n\n"
        + markdown_table(rows)
        + "\nBy world family (the training world vs random worlds never used in training):\n\n"
        + markdown_table(summarize_by_world(results)),
        encoding="utf-8",
    )
    png = out / "compare.png"
    _plot(rows, png)
    return {"csv": csv_path, "md": md, "png": png}


def _plot(rows: Sequence[dict[str, Any]], png: Path) -> None:
    # the object API on an Agg canvas: no pyplot, so the caller's matplotlib backend and figures are untouched
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    metrics = [("success", "success rate"), ("spl", "SPL"), ("sct", "SCT"), ("collision", "collision rate")]
    fig = Figure(figsize=(4 * len(metrics), 3.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(metrics))
    names = [r["agent"] for r in rows]
    for ax, (key, label) in zip(axes, metrics, strict=True):
        m = np.array([r[key][0] for r in rows])
        lo = np.array([r[key][1] if math.isfinite(r[key][1]) else r[key][0] for r in rows])
        hi = np.array([r[key][2] if math.isfinite(r[key][2]) else r[key][0] for r in rows])
        ax.bar(
            names,
            m,
            yerr=np.clip(np.vstack([m - lo, hi - m]), 0.0, None),
            capsize=4,
            color=colormaps["tab10"](np.arange(len(names)) % 10),
        )
        ax.set_ylim(0, 1.05)
        ax.set_title(label)
        ax.tick_params(axis="x", rotation=30)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Agents on the same seeded episodes (95 % CI)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def run_compare(
    out: str | Path,
    agents: Sequence[str],
    *,
    episodes: int = 100,
    seed: int = 0,
    backend: str = "kinematic",
    workers: int = 2,
    ray_address: str | None = None,
    progress: bool = True,
) -> str:
    """``navgym compare``: every agent spec on the suite of ``episodes``; writes ``episodes.csv``,
    ``compare.md`` and ``compare.png`` into ``out`` and returns ``compare.md``'s text. Every agent spec,
    the backend and ``out`` are checked before any episode runs."""
    from navgym.eval.outputs import writable_dir

    if not agents:
        raise ValueError("agents is empty: name at least one agent")
    for a in agents:
        check_agent_spec(a)
    env_id_for(backend)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out_dir = writable_dir(out)
    specs = make_suite(episodes, seed)
    results = run_suite(specs, agents, backend=backend, workers=workers, ray_address=ray_address, progress=progress)
    return write_outputs(results, out_dir)["md"].read_text(encoding="utf-8")
