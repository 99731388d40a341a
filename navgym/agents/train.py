"""``navgym train`` / ``navgym evaluate``: the SB3 baseline from the command line (extra: rl)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def learning_curve_png(eval_npz: Path, out_png: Path) -> Path:
    """Mean evaluation return and success rate against training steps, from EvalCallback's log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(eval_npz)
    steps, results = data["timesteps"], data["results"]
    fig, ax = plt.subplots(figsize=(7, 4))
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
    plt.close(fig)
    return out_png


def run(args: argparse.Namespace) -> int:
    from navgym.agents.sb3 import train

    res = train(
        args.env,
        args.algo,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        out_dir=args.out,
        hyperparams=args.hyperparams,
        eval_freq=max(2_000, args.timesteps // 20),
        eval_episodes=10,
    )
    if res.eval_log is not None:
        png = learning_curve_png(res.eval_log, Path(args.out) / "learning_curve.png")
        data = np.load(res.eval_log)
        sr = data["successes"].mean(axis=1) if data["successes"].size else np.zeros(1)
        log.info("learning curve: %s (final success rate %.2f)", png, float(sr[-1]))
    log.info("model saved to %s", res.model_path)
    return 0


def evaluate(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from navgym.agents.sb3 import SB3Agent

    agent = SB3Agent.load(args.model)
    env = gym.make(args.env)
    successes = []
    try:
        for ep in range(args.episodes):
            obs, info = env.reset(seed=args.seed + ep)
            agent.reset(env, obs, info)
            done = False
            while not done:
                obs, _r, term, trunc, info = env.step(agent.act(obs))
                done = term or trunc
            successes.append(bool(info.get("is_success", False)))
    finally:
        env.close()
    rate = float(np.mean(successes))
    log.info("%s on %s: success %.2f over %d episodes", args.model, args.env, rate, len(successes))
    return 0
