"""Cost of ``--mcap``: EKFNavFast-v0 steps with and without the rosbag recorder (RosbagRecordWrapper).

Baseline measured in the same run: the same seeded episode and actions without the wrapper. Each variant
runs ``STEPS`` steps after a warm-up reset; the best of ``REPEATS`` runs counts (the least disturbed by the
other processes on the machine). Target: recording adds at most 50 % to a step of the fast (kinematic)
SLAM env, i.e. ratio <= 1.5 (the PyBullet env's step is slower, so its relative overhead is smaller).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

STEPS = 300
REPEATS = 3
TARGET_RATIO = 1.5


def _run(record: bool, folder: Path, k: int) -> tuple[float, int]:
    """(seconds for STEPS steps, messages written)."""
    import gymnasium as gym

    import navgym  # noqa: F401
    from navgym.eval.ros_record import RosbagRecordWrapper

    env = gym.make("EKFNavFast-v0", max_episode_steps=10 * STEPS)
    if record:
        env = RosbagRecordWrapper(env, folder / f"bag{k}")
    env.reset(seed=3)
    action = np.array([0.12, 0.25], dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(STEPS):
        _obs, _r, term, trunc, _info = env.step(action)
        if term or trunc:
            env.reset(seed=3)
    elapsed = time.perf_counter() - t0
    env.close()  # finishes the bag (metadata), not counted: once per run
    n = sum(env.recorder.counts.values()) if record else 0
    return elapsed, n


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        _run(False, folder, -1)  # warm-up: imports and compiled kernels
        plain = min(_run(False, folder, k)[0] for k in range(REPEATS))
        rec = [_run(True, folder, k) for k in range(REPEATS)]
        recorded, messages = min(r[0] for r in rec), rec[0][1]
        size_mb = sum(p.stat().st_size for p in (folder / "bag0").rglob("*")) / 1e6
    ratio = recorded / plain
    print("| variant | ms / step | messages | bag size [MB] |")
    print("|---|---|---|---|")
    print(f"| EKFNavFast-v0 (baseline) | {1e3 * plain / STEPS:.3f} | - | - |")
    print(f"| + RosbagRecordWrapper (MCAP) | {1e3 * recorded / STEPS:.3f} | {messages} | {size_mb:.2f} |")
    verdict = "met" if ratio <= TARGET_RATIO else "MISSED"
    print(f"\nratio recorded / baseline: {ratio:.2f} (target <= {TARGET_RATIO}: {verdict})")
