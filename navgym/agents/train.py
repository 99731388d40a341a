"""``navgym train``: the SB3 baseline from the command line (extra: rl)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["TrainSummary", "learning_curve_png", "train_baseline"]


def learning_curve_png(eval_npz: Path, out_png: Path) -> Path:
    """Mean evaluation return and success rate against training steps, from EvalCallback's log. Drawn on an
    Agg canvas through the object API: the caller's matplotlib backend and pyplot figures are untouched."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    data = np.load(eval_npz)
    steps, results = data["timesteps"], data["results"]
    fig = Figure(figsize=(7, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(steps, results.mean(axis=1), "o-", color="tab:blue", label="mean return")
    ax.fill_between(steps, results.min(axis=1), results.max(axis=1), color="tab:blue", alpha=0.15)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("evaluation return", color="tab:blue")
    if "successes" in data.files and data["successes"].size:
        ax2 = ax.twinx()
        ax2.plot(steps, data["successes"].mean(axis=1), "s--", color="tab:green", label="success rate")
        ax2.set_ylim(-0.02, 1.02)
        ax2.set_ylabel("success rate", color="tab:green")
    ax.set_title("SB3 baseline learning curve")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=120)
    return out_png


@dataclass(frozen=True)
class TrainSummary:
    model_path: Path
    learning_curve: Path | None  # learning_curve.png, when the run logged an evaluation
    final_success_rate: float  # of the last evaluation (NaN without one)


def train_baseline(
    env_id: str = "EKFNavFast-v0",
    algo: str = "ppo",
    *,
    timesteps: int = 200_000,
    n_envs: int = 2,
    seed: int = 0,
    out: str | Path = "runs/ppo",
    hyperparams: str | Path | None = None,
    progress: bool = True,
) -> TrainSummary:
    """Train with :func:`navgym.agents.sb3.train` (evaluating 20 times over the run, 10 episodes each) and
    draw ``learning_curve.png`` next to the model."""
    from navgym.agents.sb3 import train

    if timesteps < 1 or n_envs < 1:
        raise ValueError(f"timesteps and n_envs must be >= 1, got {timesteps} and {n_envs}")
    res = train(
        env_id,
        algo,
        timesteps=timesteps,
        n_envs=n_envs,
        seed=seed,
        out_dir=out,
        hyperparams=hyperparams,
        eval_freq=max(2_000, timesteps // 20),
        eval_episodes=10,
        progress=progress,
    )
    if res.eval_log is None:
        return TrainSummary(res.model_path, None, float("nan"))
    png = learning_curve_png(res.eval_log, Path(out) / "learning_curve.png")
    data = np.load(res.eval_log)
    sr = data["successes"].mean(axis=1) if data["successes"].size else np.zeros(1)
    return TrainSummary(res.model_path, png, float(sr[-1]))
