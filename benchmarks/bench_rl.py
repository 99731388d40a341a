"""SB3 training throughput: environment steps per second with 1 and 2 parallel envs (extra: rl)."""

from __future__ import annotations

import time


def _steps_per_s(n_envs: int, total: int) -> float:
    from navgym.agents.sb3 import make_rl_vec_env

    venv = make_rl_vec_env("EKFNavFast-v0", n_envs, seed=0, subproc=n_envs > 1)
    try:
        venv.reset()
        import numpy as np

        rng = np.random.default_rng(0)
        for _ in range(20):  # warm-up (numba caches, process start)
            venv.step(rng.uniform(-1, 1, size=(n_envs, 2)).astype(np.float32))
        t0 = time.perf_counter()
        steps = 0
        while steps < total:
            venv.step(rng.uniform(-1, 1, size=(n_envs, 2)).astype(np.float32))
            steps += n_envs
        return steps / (time.perf_counter() - t0)
    finally:
        venv.close()


def _ppo_steps_per_s(n_envs: int, total: int) -> float:
    from stable_baselines3 import PPO

    from navgym.agents.sb3 import make_rl_vec_env

    venv = make_rl_vec_env("EKFNavFast-v0", n_envs, seed=0, subproc=n_envs > 1)
    try:
        model = PPO("MultiInputPolicy", venv, n_steps=256, batch_size=128, n_epochs=2, seed=0, device="cpu")
        model.learn(256 * n_envs)  # warm-up
        t0 = time.perf_counter()
        model.learn(total)
        return total / (time.perf_counter() - t0)
    finally:
        venv.close()


def main() -> None:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("stable-baselines3 not installed (extra 'rl'): skipped")
        return
    rows = []
    for n in (1, 2):
        rows.append((n, _steps_per_s(n, 1500), _ppo_steps_per_s(n, 2048)))
    print("| envs | env steps/s (random actions, VecEnv) | PPO training steps/s | speed-up vs 1 env |")
    print("|---|---|---|---|")
    for n, env_sps, ppo_sps in rows:
        print(f"| {n} | {env_sps:.0f} | {ppo_sps:.0f} | {ppo_sps / rows[0][2]:.2f}x |")


if __name__ == "__main__":
    main()
