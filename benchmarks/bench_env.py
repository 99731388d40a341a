"""NavEnv speed over both backends, and the kinematic backend's analytic ray caster.

Table 1: NavEnv.step rate (unwrapped, and through ``gym.make`` with its wrappers) for the kinematic and
the PyBullet backend, driving random actions in turtlebot3_world (episodes that end are reset outside the
timed loop), and the kinematic/PyBullet ratio against the 10x target.
Table 2: mean reset time per backend (start/goal sampling dominates on the kinematic backend).
Table 3: 360-beam cast time of ``FastRayCaster`` against ``World.ray_cast`` (the numpy reference).

Run: ``.venv/bin/python -m benchmarks env``.
"""

from __future__ import annotations

import importlib.util
import time

import gymnasium as gym
import numpy as np

import navgym  # noqa: F401  (registers the ids)
from benchmarks._timing import best_rate
from navgym.envs.nav_env import NavEnv
from navgym.sim.kinematic import FastRayCaster
from navgym.worlds import turtlebot3_world

TARGET_RATIO = 10.0
POSES = [(-2.0, -0.5), (0.55, 0.55), (-0.55, 0.3), (1.6, -0.6), (0.0, -1.7)]


def _env_rate(env: gym.Env, n: int, repeats: int = 3) -> float:
    """Best of ``repeats`` runs of n timed steps (the machine is shared: the best run is the least disturbed)."""
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low, env.action_space.high
    actions = (lo + rng.random((n, 2)) * (hi - lo)).astype(np.float32)
    env.reset(seed=0)
    best = 0.0
    for _ in range(repeats):
        spent = 0.0
        for a in actions:
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(a)
            spent += time.perf_counter() - t0
            if term or trunc:
                env.reset()
        best = max(best, n / spent)
    return best


def _reset_ms(env: gym.Env, n: int = 20) -> float:
    """Mean wall time of a reset (start/goal sampling + backend reset)."""
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(n):
        env.reset()
    return (time.perf_counter() - t0) / n * 1e3


def main() -> None:
    have_pybullet = importlib.util.find_spec("pybullet") is not None and importlib.util.find_spec("navgym.sim.backend")
    rows: list[tuple[str, float]] = []
    resets: list[tuple[str, float]] = []
    for backend, n in (("kinematic", 3000), ("pybullet", 300)):
        if backend == "pybullet" and not have_pybullet:
            continue
        env = NavEnv(backend=backend)
        rows.append((f"NavEnv({backend!r}) unwrapped", _env_rate(env, n)))
        resets.append((backend, _reset_ms(env)))
        env.close()
        wrapped = gym.make("TurtleBot3Nav-v0", backend=backend)
        rows.append((f'gym.make("TurtleBot3Nav-v0", backend={backend!r})', _env_rate(wrapped, n)))
        wrapped.close()
    print("| env | steps/s | ms/step |")
    print("|---|---:|---:|")
    for name, rate in rows:
        print(f"| {name} | {rate:,.0f} | {1e3 / rate:.3f} |")
    print()
    print("| reset (sample_start_goal + backend.reset) | ms |")
    print("|---|---:|")
    for name, ms in resets:
        print(f"| {name} | {ms:.1f} |")
    if have_pybullet:
        k_un, k_wr, p_un, p_wr = (r for _, r in rows)
        print()
        print("| ratio kinematic / pybullet | value | target |")
        print("|---|---:|---:|")
        for name, ratio in (("unwrapped", k_un / p_un), ("gym.make", k_wr / p_wr)):
            verdict = "ok" if ratio >= TARGET_RATIO else "MISSED"
            print(f"| {name} | {ratio:.1f}x | >= {TARGET_RATIO:.0f}x ({verdict}) |")

    world = turtlebot3_world()
    caster = FastRayCaster(world)
    ang = np.arange(360) * np.pi / 180.0
    caster.ray_cast(POSES[0], ang, 3.5)  # compile / load the numba kernel outside the timing
    ref_rate = np.mean([best_rate(lambda p=p: world.ray_cast(p, ang, 3.5), 200) for p in POSES])
    fast_rate = np.mean([best_rate(lambda p=p: caster.ray_cast(p, ang, 3.5), 2000) for p in POSES])
    errs = []
    for p in POSES:
        ref, got = world.ray_cast(p, ang, 3.5), caster.ray_cast(p, ang, 3.5)
        f = np.isfinite(ref)
        errs.append(float(np.max(np.abs(ref[f] - got[f]))) if f.any() else 0.0)
    err = max(errs)
    print()
    print("| 360-beam cast, turtlebot3_world | us/scan | speed-up | max abs diff [m] |")
    print("|---|---:|---:|---:|")
    print(f"| World.ray_cast (numpy reference) | {1e6 / ref_rate:.1f} | 1.0x | - |")
    print(f"| FastRayCaster (numba, culled) | {1e6 / fast_rate:.1f} | {fast_rate / ref_rate:.1f}x | {err:.1e} |")


if __name__ == "__main__":
    main()
