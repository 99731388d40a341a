"""Map-policy training throughput (issue 15, extra: rl): where a PPO step of ``navgym train --algo ppo-map`` goes.

Rows, each measured in this run (best of 3, interleaved so machine load hits every row alike):
env steps/s without and with the 64 x 64 local map and with the map wrappers; the policy's forward for
a 2-env batch; rollout collection with 2 envs in one process (DummyVecEnv) against SubprocVecEnv; one PPO
update on a 2048-step rollout with the old settings (10 epochs of 256) against ppo_map.yml's (4 of 512).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

STEPS = 150


def _best(fn: Callable[[], float], reps: int = 3) -> float:
    return max(fn() for _ in range(reps))


def _env_rate(make: Callable[[], Any]) -> Callable[[], float]:
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run() -> float:
        t0 = time.perf_counter()
        for _ in range(STEPS):
            _o, _r, term, trunc, _i = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            if term or trunc:
                env.reset()
        return STEPS / (time.perf_counter() - t0)

    return run


def _model(n_epochs: int, batch_size: int, subproc: bool) -> tuple[Any, Any]:
    import tempfile
    from pathlib import Path

    import yaml

    from navgym.agents.map_policy import PPO_MAP_YAML, build_map_ppo

    table = yaml.safe_load(PPO_MAP_YAML.read_text())
    table["EKFNavFast-v0"].update(n_epochs=n_epochs, batch_size=batch_size)
    p = Path(tempfile.mkdtemp()) / "ppo_map.yml"
    p.write_text(yaml.safe_dump(table))
    return build_map_ppo(n_envs=2, subproc=subproc, hyperparams=p, curriculum={"weights": {"tb3": 1.0}})


def _collect_rate(model: Any, venv: Any) -> Callable[[], float]:
    obs = venv.reset()

    def run() -> float:
        nonlocal obs
        t0 = time.perf_counter()
        for _ in range(STEPS // 2):
            a, _ = model.predict(obs, deterministic=False)
            obs, *_rest = venv.step(a)
        return STEPS / (time.perf_counter() - t0)

    return run


def _update_s(model: Any) -> Callable[[], float]:
    """Seconds of one ``model.train()`` over a full rollout buffer (filled once with random data)."""
    buf = model.rollout_buffer
    rng = np.random.default_rng(0)
    for key, arr in buf.observations.items():
        buf.observations[key] = rng.integers(0, 255, arr.shape).astype(arr.dtype) if key == "local_map" else arr
    buf.full, buf.pos = True, buf.buffer_size
    buf.generator_ready = False
    model._current_progress_remaining = 1.0
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, [""]))

    def run() -> float:  # the buffer is flattened by the first get() and reused as is afterwards
        t0 = time.perf_counter()
        model.train()
        return -(time.perf_counter() - t0)  # negated: _best keeps the fastest

    return run


def main() -> None:
    import gymnasium as gym
    import torch

    import navgym  # noqa: F401
    from navgym.agents.map_policy import wrap_map_env

    torch.set_num_threads(1)
    kw = {"local_map_size": 64, "local_map_resolution_m": 0.1}
    env_rows = {
        "EKFNavFast-v0, no local map": _env_rate(lambda: gym.make("EKFNavFast-v0")),
        "EKFNavFast-v0, 64 x 64 local map": _env_rate(lambda: gym.make("EKFNavFast-v0", **kw)),
        "  + MapObservation, RescaleAction": _env_rate(lambda: wrap_map_env(gym.make("EKFNavFast-v0", **kw))),
    }
    old, old_env = _model(10, 256, subproc=False)
    new, new_env = _model(4, 512, subproc=False)
    sub, sub_env = _model(4, 512, subproc=True)
    obs = new_env.reset()
    try:
        fwd = {"policy forward, 2-env batch (calls/s)": lambda: _calls(lambda: new.predict(obs), 100)}
        collect = {
            "collect, 2 envs DummyVecEnv (steps/s)": _collect_rate(new, new_env),
            "collect, 2 envs SubprocVecEnv (steps/s)": _collect_rate(sub, sub_env),
        }
        upd = {
            "PPO update of 2048 steps, 10 epochs x 256 (s)": _update_s(old),
            "PPO update of 2048 steps, 4 epochs x 512 (s)": _update_s(new),
        }
        rows = {**env_rows, **fwd, **collect, **upd}
        res = {k: 0.0 for k in rows}
        for _ in range(3):  # interleaved best of 3
            for k, fn in rows.items():
                v = fn()
                res[k] = v if res[k] == 0.0 else max(res[k], v)
    finally:
        for v in (old_env, new_env, sub_env):
            v.close()
    print("| measurement | value |")
    print("|---|---:|")
    for k, v in res.items():
        print(f"| {k} | {abs(v):.2f} |")
    u_old = abs(res["PPO update of 2048 steps, 10 epochs x 256 (s)"])
    u_new = abs(res["PPO update of 2048 steps, 4 epochs x 512 (s)"])
    c = res["collect, 2 envs DummyVecEnv (steps/s)"]
    print(f"\nupdate ratio old/new: {u_old / u_new:.2f}x")
    for name, u in (("old", u_old), ("new", u_new)):
        print(f"training steps/s, {name} settings (2048 / (2048 / collect + update)): {2048 / (2048 / c + u):.1f}")


def _calls(fn: Callable[[], Any], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


if __name__ == "__main__":
    main()
