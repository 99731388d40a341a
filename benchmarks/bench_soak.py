"""Soak: nothing grows with the number of envs made, episodes run or steps taken (issue 16).

Table 1, per backend: resident memory (RSS), open file descriptors and live threads before and after N
``gym.make(...); reset(); step(); close()`` cycles that follow a warm-up, and the growth per cycle.
Table 2: one env stepped with random actions and a reset whenever an episode ends: a warm-up, then two halves
of ``n`` steps. Readings (trimmed RSS and the interpreter's live blocks, see ``benchmarks._soak``) are taken
right after a reset about every ``n / 20`` steps, so an episode's own state (the EKF's landmarks, the path
drawn so far) is not counted as growth. Each half's growth is the fitted slope per 10k steps; the second
half's is shown with its standard error and the readings' spread (the noise it is judged against).
Table 3: ``gymnasium.make_vec(..., vectorization_mode="async")`` workers over many short episodes, read the
same way inside each worker (``venv.call("soak_probe")``), and the parent's fds/threads/child processes before
``make_vec`` and after ``close()``.

Verdict of a stepping row: PASS when, in the second half (after the stated warm-up and the first half), neither
RSS nor the interpreter's blocks grow beyond two standard errors of their slope (or one unit of the reading
over the half: a 4 kB page, one block), and no object type's live count grows by more than
``MAX_TYPE_GROWTH`` (a per-episode record would add one per episode). The first half is shown so a plateau
(allocator arenas, pybullet's caches, bounded deques filling) can be told from growth.

The real backend (TurtleBot3Real-v0) talks to the OpenCR and LDS-01 emulators on ptys; they run in a child
process (:class:`navgym.real.emulators.child.EmulatorProcess`), so this process's RSS is the product's alone
(backend, drivers, NavEnv). The child's RSS is printed beside each real row (``emulators``, information only).

Targets: <= 0.05 MB per make/close cycle; none per 10k steps; no fd, thread or child process left after
``close()``.

Measured (2026-12-18, load 5-7 on 2 cores): every stepping row's second half is flat in RSS within its noise
(PyBullet +0.010 +- 0.012 MB/10k, EKFNav +0.004 +- 0.015, kinematic 0, real -0.009 +- 0.012); the first halves
(PyBullet +0.016, EKFNav +0.17, real +0.11) are the warm-up the old single-window figures included. The two EKF
rows still gained 12-16 interpreter blocks per 10k steps in the second half (a few kB), in part from
ekf_update's landmark block index (an lru_cache, one array per landmark count first seen: 29 -> 35 entries over
20k steps, ~3 blocks each); it is now one table sliced per call. EKFNavFast-v0 alone in a fresh process (readings
as in table 2, one run each): second half +289 +- 31 -> +94 +- 8 blocks/10k; what is left comes in rare
steps (first-time code paths), not re-measured in this bench yet. The async-worker rows' block slope is not
the env's: the same TurtleBot3Nav-v0 (kinematic) with the same 25-step episodes and fixed action, read every 500
steps over 2 x 10k, holds +2 +- 5 blocks/10k stepped in-process or in a SyncVectorEnv, but +53 +- 6 (first half
+119) inside a one-worker AsyncVectorEnv read through WorkerProbe, and it grows too when the worker is read only
twice, 8000 steps apart (+280 to +370 blocks from step 4000), so the probe's call is not the cause. tracemalloc
in the worker puts most new traces under multiprocessing's pickling of each step's send and recv (indicative
only: it also traces numpy's raw-malloc caches, which the block count leaves out). Unresolved; the slope
decelerates (not a per-step or per-episode record).

Run: ``.venv/bin/python -m benchmarks soak`` (~40 min on a loaded 2-core machine; ``SOAK_REAL_STEPS=10000``
for 10k-step halves on the real backend: ~40 min more).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import navgym  # noqa: F401  (registers the ids)
from benchmarks._soak import (
    BLOCKS,
    PAGE_MB,
    RSS,
    Probe,
    Readings,
    Trend,
    WorkerProbe,
    children,
    live_types,
    most_grown,
    settle,
)
from benchmarks._soak_real import Make, error_row, on_emulators, real_cycle, real_env

CYCLE_TARGET_MB = 0.05
MAX_TYPE_GROWTH = 8  # live objects of one type over a stepping row's second half
REAL_WARMUP = 1000
REAL_STEPS = int(os.environ.get("SOAK_REAL_STEPS", "2000"))
SAMPLES_PER_HALF = 20
# the bench's own objects a reading makes (the readings kept, the type counts)
_OWN_TYPES = frozenset({"Counter", "Probe"})


def _action(env: gym.Env) -> np.ndarray:
    return np.array([0.1, 0.3], dtype=np.float32) if env.action_space.shape == (2,) else env.action_space.sample()


def _sim_cycle(env_id: str, **kw: object) -> Callable[[], None]:
    def cycle() -> None:
        env = gym.make(env_id, **kw)
        env.reset(seed=0)
        env.step(_action(env))
        env.close()

    return cycle


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


# ---------------------------------------------------------------------------------------------- table 1
def _cycles(cycle: Callable[[], None], warmup: int, n: int) -> tuple[Probe, Probe, float]:
    for _ in range(warmup):
        cycle()
    before = Probe.now()
    t0 = time.perf_counter()
    for _ in range(n):
        cycle()
    spent = time.perf_counter() - t0
    return before, settle(before), spent / n


def _cycle_row(name: str, cycle: Callable[[], None], warmup: int, n: int) -> bool:
    try:
        b, a, s = _cycles(cycle, warmup, n)
    except Exception as e:  # a backend that cannot run here is a failed row, not a lost table
        return error_row(name, e)
    growth = (a.rss_mb - b.rss_mb) / n
    ok = growth <= CYCLE_TARGET_MB and a.fds <= b.fds and a.threads <= b.threads and a.py_threads <= b.py_threads
    print(
        f"| {name:30s} | {warmup:7d} | {n:3d} | {b.rss_mb:9.1f} / {a.rss_mb:9.1f} | {growth:+8.4f} | "
        f"{b.fds:3d}/{a.fds:3d} | {b.threads:4d}/{a.threads:4d}  | {s:7.3f} | {_verdict(ok):7s} |"
    )
    return ok


def _cycle_table() -> list[bool]:
    cases: list[tuple[str, Callable[[], None], int, int]] = [
        ("TurtleBot3Nav-v0 (pybullet)", _sim_cycle("TurtleBot3Nav-v0"), 20, 60),
        ("EKFNav-v0 (pybullet)", _sim_cycle("EKFNav-v0"), 10, 30),
        ("TurtleBot3Nav-v0 (kinematic)", _sim_cycle("TurtleBot3Nav-v0", backend="kinematic"), 20, 100),
        ("EKFNavFast-v0 (kinematic)", _sim_cycle("EKFNavFast-v0"), 10, 30),
    ]
    print("Table 1: make/reset/step/close cycles after a warm-up")
    print(
        f"| {'env (backend)':30s} | warm-up | N   | RSS before/after [MB] | MB/cycle | fds b/a | threads b/a "
        "| s/cycle | verdict |"
    )
    print("|" + "|".join(["-" * 32, "-" * 9, "-" * 5, "-" * 23, "-" * 10, "-" * 9, "-" * 13, "-" * 9, "-" * 9]) + "|")
    results = [_cycle_row(name, cycle, warmup, n) for name, cycle, warmup, n in cases]
    name, warmup, n = "TurtleBot3Real-v0 (emulators)", 5, 20
    with on_emulators(name, lambda: warmup + n, "per cycle") as emu:
        results.append(False if emu is None else _cycle_row(name, real_cycle(emu), warmup, n))
    return results


# ---------------------------------------------------------------------------------------------- table 2
@dataclass(frozen=True)
class Run:
    readings: Readings
    episodes: int
    grown_type: tuple[str, int]  # the type whose live count grew most over the second half, and by how many


def _stepping_run(env: gym.Env, warmup: int, n: int) -> Run:
    """Random actions; a reset whenever an episode ends. The first reading is at the first reset after
    ``warmup`` steps; the next ones at the first reset at least ``n / SAMPLES_PER_HALF`` steps after the one
    before, and at the first reset after ``n`` and after ``2 n`` more steps (the run's middle and end)."""
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low, env.action_space.high
    every = max(1, n // SAMPLES_PER_HALF)
    readings = Readings(2 * SAMPLES_PER_HALF + 4)
    env.reset(seed=0)
    k = k0 = last = episodes = 0
    types_mid = None
    while True:
        _, _, term, trunc, _ = env.step((lo + rng.random(2) * (hi - lo)).astype(np.float32))
        k += 1
        if not (term or trunc):
            continue
        env.reset()
        if k < warmup:
            continue
        episodes += readings.n > 0
        done = readings.n > 0 and k - k0 >= 2 * n
        at_mid = types_mid is None and readings.n > 0 and k - k0 >= n
        if readings.n > 0 and k - last < every and not (done or at_mid):
            continue
        if at_mid:  # counted before the reading, so the Counter it keeps is in every second-half reading
            types_mid = live_types()
        p = Probe.now()
        readings.add(k, p.rss_mb, p.blocks)
        k0, last = (k, k) if readings.n == 1 else (k0, k)
        if at_mid:
            readings.mark_mid()
        if done and types_mid is not None:
            return Run(readings, episodes, most_grown(types_mid, live_types(), ignore=_OWN_TYPES))


def _sim_env(env_id: str, **kw: object) -> Make:
    def make() -> tuple[gym.Env, Callable[[], None]]:
        env = gym.make(env_id, **kw)
        return env, env.close

    return make


def _growth_cells(h1: Trend, h2: Trend, fmt: str) -> str:
    return (
        f"{h1.per10k:{fmt}} | {h2.per10k:{fmt}} +- {h2.se_per10k:{fmt.lstrip('+')}} (sd {h2.spread:{fmt.lstrip('+')}})"
    )


def _stepping_row(name: str, make: Make, warmup: int, n: int) -> bool:
    try:
        env, close = make()
        try:
            run = _stepping_run(env, warmup, n)
        finally:
            close()
        r = run.readings
        rss = [r.trend(h, RSS) for h in (0, 1)]
        blocks = [r.trend(h, BLOCKS) for h in (0, 1)]
    except Exception as e:  # a backend that cannot run here is a failed row, not a lost table
        return error_row(name, e)
    span = r.span(1)
    type_name, type_n = run.grown_type
    ok = rss[1].flat(PAGE_MB * 1e4 / span) and blocks[1].flat(1e4 / span) and type_n <= MAX_TYPE_GROWTH
    print(
        f"| {name:30s} | {warmup:7d} | 2 x {n:6d} | {run.episodes:8d} | "
        f"{r.value(0, RSS):7.2f} / {r.value(-1, RSS):7.2f} | "
        f"{_growth_cells(rss[0], rss[1], '+.3f')} | {_growth_cells(blocks[0], blocks[1], '+.0f')} | "
        f"{type_name} {type_n:+d} | "
        f"{_verdict(ok):7s} |"
    )
    return ok


def _stepping_table() -> list[bool]:
    cases: list[tuple[str, Make, int, int]] = [
        ("TurtleBot3Nav-v0 (pybullet)", _sim_env("TurtleBot3Nav-v0"), 2000, 10_000),
        ("EKFNav-v0 (pybullet)", _sim_env("EKFNav-v0"), 2000, 10_000),
        ("TurtleBot3Nav-v0 (kinematic)", _sim_env("TurtleBot3Nav-v0", backend="kinematic"), 2000, 10_000),
        ("EKFNavFast-v0 (kinematic)", _sim_env("EKFNavFast-v0"), 2000, 10_000),
    ]
    print(
        "\nTable 2: one env, random actions, reset when an episode ends; warm-up, then 2 halves; readings right "
        f"after a reset, ~{SAMPLES_PER_HALF} per half.\nGrowth per 10k steps = fitted slope; 2nd half: +- its "
        "standard error (sd: the readings' spread about the line). PASS: 2nd-half RSS and blocks slopes <= "
        f"max(2 SE, one page / one block per half) and no type's live count up by more than {MAX_TYPE_GROWTH}."
    )
    print(
        f"| {'env (backend)':30s} | warm-up | steps      | episodes | RSS 1st/last [MB] | RSS MB/10k: 1st half "
        "| 2nd half | blocks/10k: 1st half | 2nd half | most grown type (2nd half) | verdict |"
    )
    print("|" + "|".join(["-" * 32, "-" * 9, "-" * 12, "-" * 10, "-" * 19, "-" * 22, "-" * 30, "-" * 22, "-" * 26,
                          "-" * 28, "-" * 9]) + "|")  # fmt: skip
    results = [_stepping_row(name, make, warmup, n) for name, make, warmup, n in cases]
    name = "TurtleBot3Real-v0 (emulators)"
    with on_emulators(name, lambda: (REAL_WARMUP + 2 * REAL_STEPS) / 10_000, "per 10k steps (warm-up in)") as emu:
        results.append(False if emu is None else _stepping_row(name, real_env(emu), REAL_WARMUP, REAL_STEPS))
    return results


# ---------------------------------------------------------------------------------------------- table 3
def _vector_run(venv: Any, num_envs: int, warmup: int, n: int) -> list[Readings]:
    """Fixed actions (autoreset ends the episodes); each worker read every ``n / SAMPLES_PER_HALF`` steps
    after ``warmup`` steps, through :class:`WorkerProbe`."""
    actions = np.tile(np.array([0.15, 0.5], dtype=np.float32), (num_envs, 1))
    every = max(1, n // SAMPLES_PER_HALF)
    runs = [Readings(2 * SAMPLES_PER_HALF + 4) for _ in range(num_envs)]
    venv.reset(seed=0)
    for _ in range(warmup):
        venv.step(actions)
    for k in range(2 * n + 1):
        if k % every == 0 or k in (n, 2 * n):
            for readings, (rss_mb, blocks) in zip(runs, venv.call("soak_probe"), strict=True):
                readings.add(warmup + k, rss_mb, blocks)
                if k == n:
                    readings.mark_mid()
        if k < 2 * n:
            venv.step(actions)
    return runs


def _vector_table() -> list[bool]:
    cases = [
        ("TurtleBot3Nav-v0 (pybullet)", {}, 2, 2000, 10_000),
        ("TurtleBot3Nav-v0 (kinematic)", {"backend": "kinematic"}, 2, 2000, 10_000),
    ]
    episode_steps = 25
    print(
        f"\nTable 3: make_vec(vectorization_mode='async'), {episode_steps}-step episodes, autoreset; each worker "
        f"read inside its process every n/{SAMPLES_PER_HALF} steps; growth as in table 2, worst worker shown."
    )
    print(
        f"| {'env (backend)':30s} | workers | warm-up | steps      | episodes | RSS MB/10k: 1st half | 2nd half "
        "| blocks/10k: 1st half | 2nd half | parent fds b/a | threads b/a | children b/a | verdict |"
    )
    print("|" + "|".join(["-" * 32, "-" * 9, "-" * 9, "-" * 12, "-" * 10, "-" * 22, "-" * 30, "-" * 22, "-" * 26,
                          "-" * 16, "-" * 13, "-" * 14, "-" * 9]) + "|")  # fmt: skip
    results = []
    for name, kw, num_envs, warmup, n in cases:
        # multiprocessing keeps one shared-memory heap arena per process (2 fds, reused by every later
        # make_vec): make it exist before the baseline
        gym.make_vec("TurtleBot3Nav-v0", num_envs=1, vectorization_mode="async", **kw).close()
        before, kids0 = Probe.now(), children()
        try:
            venv = gym.make_vec(
                "TurtleBot3Nav-v0",
                num_envs=num_envs,
                vectorization_mode="async",
                max_episode_steps=episode_steps,
                wrappers=[WorkerProbe],
                **kw,
            )
            try:
                runs = _vector_run(venv, num_envs, warmup, n)
            finally:
                venv.close()
        except Exception as e:
            results.append(error_row(name, e))
            continue
        del venv  # gymnasium 1.4's closed AsyncVectorEnv holds 6 pipe fds until it is collected
        after, kids1 = settle(before), children()
        span = runs[0].span(1)
        ok = after.fds <= before.fds and after.threads <= before.threads and kids1 <= kids0
        worst: dict[int, list[Trend]] = {}
        for column, unit in ((RSS, PAGE_MB), (BLOCKS, 1.0)):
            trends = [[r.trend(h, column) for h in (0, 1)] for r in runs]
            ok = ok and all(t[1].flat(unit * 1e4 / span) for t in trends)
            worst[column] = max(trends, key=lambda t: t[1].per10k - 2.0 * t[1].se_per10k)
        episodes = num_envs * (warmup + 2 * n) // episode_steps
        print(
            f"| {name:30s} | {num_envs:7d} | {warmup:7d} | 2 x {n:6d} | {episodes:8d} | "
            f"{_growth_cells(worst[RSS][0], worst[RSS][1], '+.3f')} | "
            f"{_growth_cells(worst[BLOCKS][0], worst[BLOCKS][1], '+.0f')} | "
            f"{before.fds:6d}/{after.fds:<7d} | {before.threads:4d}/{after.threads:<6d} | "
            f"{len(kids0):5d}/{len(kids1):<6d} | {_verdict(ok):7s} |"
        )
        results.append(ok)
    return results


def main() -> None:
    results = _cycle_table() + _stepping_table() + _vector_table()
    print(f"\n{sum(results)}/{len(results)} rows PASS")


if __name__ == "__main__":
    main()
