"""Soak: nothing grows with the number of envs made, episodes run or steps taken (issue 16).

Table 1, per backend: resident memory (RSS), open file descriptors and live threads before and after N
``gym.make(...); reset(); step(); close()`` cycles that follow a warm-up, and the growth per cycle.
Table 2: one env stepped for many steps with a reset whenever an episode ends (growth per 10k steps).
Table 3: ``gymnasium.make_vec(..., vectorization_mode="async")`` over many short episodes: the workers'
RSS, and the parent's fds/threads/child processes before ``make_vec`` and after ``close()``.

The real backend (TurtleBot3Real-v0) talks to the OpenCR and LDS-01 emulators on ptys; they run in a child
process (:class:`navgym.real.emulators.child.EmulatorProcess`), so this process's RSS is the product's alone
(backend, drivers, NavEnv). In one process the emulators' bounded test records (``SENT_KEPT`` revolutions,
``LOG_KEPT`` command/heartbeat/torque records) fill over the first ~2000 steps and were read as backend
growth. The child's RSS is printed beside each real row (``emulators``, information only).

Memory is read from ``/proc/<pid>/status`` (VmRSS; Linux). Each reading follows ``gc.collect()`` and glibc's
``malloc_trim(0)``, so it counts memory still allocated, not free pages the allocator keeps for reuse
(those plateau: without the trim the PyBullet cycle rises ~3 MB over its first ~40 cycles, then stays flat).
"Threads" is the kernel's count for the process (``Threads:`` in /proc/self/status), so native threads
(BLAS, numba, pybullet) count as well as Python ones.

Targets: <= 0.05 MB per make/close cycle; no growth per 10k steps (PASS below 0.5 MB per 10k steps: one
measurement's page/arena noise); no fd, thread or child process left after ``close()``.

Run: ``.venv/bin/python -m benchmarks soak`` (``SOAK_REAL_STEPS=10000`` for a 10k-step real row: ~20 min).
"""

from __future__ import annotations

import ctypes
import functools
import gc
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import navgym  # noqa: F401  (registers the ids)

CYCLE_TARGET_MB = 0.05
STEP_TARGET_MB_PER_10K = 0.5
# emulated seconds per wall second on the emulators, as in tests/real (at 4x the LDS-01 stream misses
# the backend's 0.6 s stale-scan limit on a loaded machine)
REAL_CLOCK_SCALE = 2.0

try:
    _LIBC: ctypes.CDLL | None = ctypes.CDLL("libc.so.6")
except OSError:  # not glibc: readings include the allocator's free pages
    _LIBC = None


@dataclass(frozen=True)
class Probe:
    rss_mb: float
    fds: int
    threads: int
    py_threads: int

    @staticmethod
    def now() -> Probe:
        gc.collect()
        if _LIBC is not None:
            _LIBC.malloc_trim(0)
        return Probe(
            _status_kb("VmRSS") / 1024.0,
            len(os.listdir("/proc/self/fd")),
            _status_kb("Threads"),
            threading.active_count(),
        )


def _status_kb(key: str, pid: int | str = "self") -> int:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise KeyError(key)


def _settle(before: Probe, timeout_s: float = 2.0) -> Probe:
    """A probe once the thread count is back to ``before`` (threads that were told to stop may take a
    moment to exit), or after ``timeout_s``."""
    t_end = time.perf_counter() + timeout_s
    p = Probe.now()
    while (p.threads > before.threads or p.py_threads > before.py_threads) and time.perf_counter() < t_end:
        time.sleep(0.05)
        p = Probe.now()
    return p


def _action(env: gym.Env) -> np.ndarray:
    return np.array([0.1, 0.3], dtype=np.float32) if env.action_space.shape == (2,) else env.action_space.sample()


def _sim_cycle(env_id: str, **kw: object) -> Callable[[], None]:
    def cycle() -> None:
        env = gym.make(env_id, **kw)
        env.reset(seed=0)
        env.step(_action(env))
        env.close()

    return cycle


def _emulators() -> Any:
    """A started :class:`EmulatorProcess`: an emulated TurtleBot3 on the fixed-scan plant, in a child process.

    Not in a world: driven at random through turtlebot3_world the robot ends against a wall, where the
    plant's wheels stop and the backend rightly raises WheelStallError; the fixed scan (1.5 m all round) has
    no walls, so the run measures memory, not how long random driving survives."""
    from navgym.real.emulators.child import EmulatorProcess
    from navgym.real.emulators.rig import EmulatedTurtleBot3

    return EmulatorProcess(functools.partial(EmulatedTurtleBot3), rate=REAL_CLOCK_SCALE).start()


def _real_config(emu: Any) -> Any:
    """The backend's config on ``emu``'s ptys, with two fault detectors relaxed: the soak measures memory, and a
    loaded machine (load average 15-18 on 2 cores while this was measured) made the rig, not the product, fail.
    The fixed scan repeats while the robot moves, which the frozen-scan detector reports: off. A revolution came
    0.72-1.15 s late and a heartbeat late enough for the firmware's 500 ms watchdog to stop the wheels, which the
    stall detector (1 s) reported: the stale-scan and stall limits are 3 s. No allocation depends on them."""
    return emu.backend_config(frozen_scan_steps=None, stale_scan_s=3.0, stall_timeout_s=3.0)


def _real_cycle(emu: Any) -> Callable[[], None]:
    """TurtleBot3Real-v0 connecting to the emulators in ``emu``'s child process; close() disconnects (the
    emulated robot keeps running, as a real one stays powered between sessions)."""

    def cycle() -> None:
        env = gym.make("TurtleBot3Real-v0", backend_config=_real_config(emu), clock=emu.clock, goal=(1.0, 0.0))
        env.reset(seed=0)
        env.step(np.array([0.1, 0.0], dtype=np.float32))
        env.close()

    return cycle


def _cycles(cycle: Callable[[], None], warmup: int, n: int) -> tuple[Probe, Probe, float]:
    for _ in range(warmup):
        cycle()
    before = Probe.now()
    t0 = time.perf_counter()
    for _ in range(n):
        cycle()
    spent = time.perf_counter() - t0
    return before, _settle(before), spent / n


def _error_row(name: str, e: Exception) -> bool:
    msg = " ".join(str(e).split())
    print(f"| {name:30s} | ERROR {type(e).__name__}: {msg[:150]} |")
    return False


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _child_row(label: str, pid: int, mb0: float, units: float, per: str) -> None:
    """The emulator child's RSS over the same run (the test rig, not the product: information only)."""
    mb1 = _status_kb("VmRSS", pid) / 1024.0
    print(
        f"| {label:30s} | child pid {pid}: RSS {mb0:.1f} -> {mb1:.1f} MB, {(mb1 - mb0) / units:+.4f} MB {per} | info |"
    )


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
    name = "TurtleBot3Real-v0 (emulators)"
    try:
        emu = _emulators()
    except Exception as e:
        return [*results, _error_row(name, e)]
    try:
        warmup, n = 5, 20
        child0 = _status_kb("VmRSS", emu.pid) / 1024.0
        results.append(_cycle_row(name, _real_cycle(emu), warmup, n))
        _child_row("  emulators (test rig)", emu.pid, child0, warmup + n, "per cycle")
    finally:
        emu.stop()
    return results


def _cycle_row(name: str, cycle: Callable[[], None], warmup: int, n: int) -> bool:
    try:
        b, a, s = _cycles(cycle, warmup, n)
    except Exception as e:  # a backend that cannot run here is a failed row, not a lost table
        return _error_row(name, e)
    growth = (a.rss_mb - b.rss_mb) / n
    ok = growth <= CYCLE_TARGET_MB and a.fds <= b.fds and a.threads <= b.threads and a.py_threads <= b.py_threads
    print(
        f"| {name:30s} | {warmup:7d} | {n:3d} | {b.rss_mb:9.1f} / {a.rss_mb:9.1f} | {growth:+8.4f} | "
        f"{b.fds:3d}/{a.fds:3d} | {b.threads:4d}/{a.threads:4d}  | {s:7.3f} | {_verdict(ok):7s} |"
    )
    return ok


def _stepping_run(env: gym.Env, warmup: int, n: int) -> tuple[Probe, Probe, int, int]:
    """Random actions; a reset whenever an episode ends. Probes are taken right after a reset (the first
    one after ``warmup`` steps, the first one after ``warmup + n``), so an episode's own state (the EKF's
    landmarks, the path drawn so far) is not counted as growth. Returns (before, after, steps, episodes)."""
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low, env.action_space.high
    env.reset(seed=0)
    before: Probe | None = None
    k = k0 = episodes = 0
    while True:
        _, _, term, trunc, _ = env.step((lo + rng.random(2) * (hi - lo)).astype(np.float32))
        k += 1
        if term or trunc:
            env.reset()
            if before is None and k >= warmup:
                before, k0 = Probe.now(), k
            elif before is not None:
                episodes += 1
                if k - k0 >= n:
                    return before, Probe.now(), k - k0, episodes


def _real_env(emu: Any) -> Callable[[], tuple[gym.Env, Callable[[], None]]]:
    """TurtleBot3Real-v0 on the emulators in ``emu``'s child process."""

    def make() -> tuple[gym.Env, Callable[[], None]]:
        env: gym.Env = gym.make(
            "TurtleBot3Real-v0",
            backend_config=_real_config(emu),
            clock=emu.clock,
            goal=(1.0, 0.0),
            max_episode_steps=100,
        )
        return env, env.close

    return make


def _sim_env(env_id: str, **kw: object) -> Callable[[], tuple[gym.Env, Callable[[], None]]]:
    def make() -> tuple[gym.Env, Callable[[], None]]:
        env = gym.make(env_id, **kw)
        return env, env.close

    return make


def _stepping_table() -> list[bool]:
    cases: list[tuple[str, Callable[[], tuple[gym.Env, Callable[[], None]]], int, int]] = [
        ("TurtleBot3Nav-v0 (pybullet)", _sim_env("TurtleBot3Nav-v0"), 1000, 10_000),
        ("EKFNav-v0 (pybullet)", _sim_env("EKFNav-v0"), 600, 3_000),
        ("TurtleBot3Nav-v0 (kinematic)", _sim_env("TurtleBot3Nav-v0", backend="kinematic"), 1000, 10_000),
        ("EKFNavFast-v0 (kinematic)", _sim_env("EKFNavFast-v0"), 600, 3_000),
    ]
    print("\nTable 2: one env, random actions, reset when an episode ends; probes right after a reset")
    print(
        f"| {'env (backend)':30s} | warm-up | steps  | episodes | RSS before/after [MB] | MB per 10k steps | verdict |"
    )
    print("|" + "|".join(["-" * 32, "-" * 9, "-" * 8, "-" * 10, "-" * 23, "-" * 18, "-" * 9]) + "|")
    results = [_stepping_row(name, make, warmup, n) for name, make, warmup, n in cases]
    name = "TurtleBot3Real-v0 (emulators)"
    try:
        emu = _emulators()
    except Exception as e:
        return [*results, _error_row(name, e)]
    try:
        child0 = _status_kb("VmRSS", emu.pid) / 1024.0
        n = int(os.environ.get("SOAK_REAL_STEPS", "2000"))
        results.append(_stepping_row(name, _real_env(emu), 500, n))
        _child_row("  emulators (test rig)", emu.pid, child0, (500 + n) / 10_000, "per 10k steps (warm-up included)")
    finally:
        emu.stop()
    return results


def _stepping_row(name: str, make: Callable[[], tuple[gym.Env, Callable[[], None]]], warmup: int, n: int) -> bool:
    try:
        env, close = make()
        try:
            b, a, n, episodes = _stepping_run(env, warmup, n)
        finally:
            close()
    except Exception as e:
        return _error_row(name, e)
    per10k = (a.rss_mb - b.rss_mb) * 10_000 / n
    ok = per10k <= STEP_TARGET_MB_PER_10K
    print(
        f"| {name:30s} | {warmup:7d} | {n:6d} | {episodes:8d} | {b.rss_mb:9.1f} / {a.rss_mb:9.1f} | "
        f"{per10k:+16.3f} | {_verdict(ok):7s} |"
    )
    return ok


def _children() -> set[int]:
    path = f"/proc/{os.getpid()}/task/{os.getpid()}/children"
    with open(path, encoding="ascii") as f:
        return {int(p) for p in f.read().split()}


def _vector_table() -> list[bool]:
    cases = [
        ("TurtleBot3Nav-v0 (pybullet)", {}, 2, 2000),
        ("TurtleBot3Nav-v0 (kinematic)", {"backend": "kinematic"}, 2, 6000),
    ]
    episode_steps = 25
    print(f"\nTable 3: make_vec(vectorization_mode='async'), {episode_steps}-step episodes, autoreset")
    print(
        f"| {'env (backend)':30s} | workers | steps | episodes | worker RSS after warm-up / end [MB] "
        "| MB per 10k steps | parent fds b/a | threads b/a | children b/a | verdict |"
    )
    print(
        "|"
        + "|".join(["-" * 32, "-" * 9, "-" * 7, "-" * 10, "-" * 37, "-" * 18, "-" * 16, "-" * 13, "-" * 14, "-" * 9])
        + "|"
    )
    results = []
    for name, kw, num_envs, n in cases:
        # multiprocessing keeps one shared-memory heap arena per process (2 fds, reused by every later
        # make_vec): make it exist before the baseline
        gym.make_vec("TurtleBot3Nav-v0", num_envs=1, vectorization_mode="async", **kw).close()
        before, kids0 = Probe.now(), _children()
        venv = gym.make_vec(
            "TurtleBot3Nav-v0", num_envs=num_envs, vectorization_mode="async", max_episode_steps=episode_steps, **kw
        )
        try:
            pids = [p.pid for p in venv.unwrapped.processes]  # type: ignore[attr-defined]
            venv.reset(seed=0)
            actions = np.tile(np.array([0.15, 0.5], dtype=np.float32), (num_envs, 1))
            warmup = n // 5
            for _ in range(warmup):
                venv.step(actions)
            rss0 = [_status_kb("VmRSS", p) / 1024.0 for p in pids]
            for _ in range(n):
                venv.step(actions)
            rss1 = [_status_kb("VmRSS", p) / 1024.0 for p in pids]
        finally:
            venv.close()
        del venv  # gymnasium 1.4's closed AsyncVectorEnv holds 6 pipe fds until it is collected
        after, kids1 = _settle(before), _children()
        per10k = max(b - a for a, b in zip(rss0, rss1, strict=True)) * 10_000 / n
        ok = per10k <= STEP_TARGET_MB_PER_10K and after.fds <= before.fds and after.threads <= before.threads
        ok = ok and kids1 <= kids0
        results.append(ok)
        episodes = num_envs * (warmup + n) // episode_steps
        rss = " ".join(f"{a:.1f}/{b:.1f}" for a, b in zip(rss0, rss1, strict=True))
        print(
            f"| {name:30s} | {num_envs:7d} | {n:5d} | {episodes:8d} | {rss:35s} | {per10k:+16.3f} | "
            f"{before.fds:6d}/{after.fds:<7d} | {before.threads:4d}/{after.threads:<6d} | "
            f"{len(kids0):5d}/{len(kids1):<6d} | {_verdict(ok):7s} |"
        )
    return results


def main() -> None:
    results = _cycle_table() + _stepping_table() + _vector_table()
    print(f"\n{sum(results)}/{len(results)} rows PASS")


if __name__ == "__main__":
    main()
