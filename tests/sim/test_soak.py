"""Soak bound (issue 16): making and closing PyBullet envs does not grow the process (not timed; the
measurements with all backends are in ``benchmarks/bench_soak.py``)."""

from __future__ import annotations

import ctypes
import gc
import logging
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import navgym  # noqa: F401  (registers the ids)
from navgym.sim.scene import prism_mesh, write_obj
from navgym.worlds import turtlebot3_world

CYCLES = 30
WARMUP = 3
WORLD = turtlebot3_world()  # its pillars make the large mesh (3564 vertices) that leaked; built once
MAX_GROWTH_MB_PER_CYCLE = 0.05
# Stepping: interpreter blocks (sys.getallocatedblocks) read right after a reset. After the first episode the
# kinematic env held them flat to +-2 blocks over 6000 steps (120 episodes, measured); a record kept per step
# adds >= 1 block a step, one kept per episode >= 1 an episode (STEPS / EPISODE_STEPS >= 24 of them here)
STEP_WARMUP = 300
STEPS = 1200
EPISODE_STEPS = 50
MAX_BLOCKS_GROWTH = 8

try:
    _LIBC: ctypes.CDLL | None = ctypes.CDLL("libc.so.6")
except OSError:
    _LIBC = None


def _live_mb() -> float:
    """RSS after gc and glibc's malloc_trim: memory still allocated, not free pages kept for reuse."""
    gc.collect()
    assert _LIBC is not None
    _LIBC.malloc_trim(0)
    with open("/proc/self/status", encoding="ascii") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024.0


def _fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def _cycle(env_id: str) -> None:
    env = gym.make(env_id, world=WORLD)
    env.reset(seed=0)
    env.step(np.array([0.1, 0.3], dtype=np.float32))
    env.close()


@pytest.mark.skipif(_LIBC is None or not Path("/proc/self/status").exists(), reason="needs Linux /proc and glibc")
def test_thirty_pybullet_envs_do_not_grow_the_process() -> None:
    """Before the fix each env kept its world mesh inside PyBullet (+1.45 MB per make/close)."""
    for _ in range(WARMUP):
        _cycle("TurtleBot3Nav-v0")
    mb0, fds0, threads0 = _live_mb(), _fds(), threading.active_count()
    for _ in range(CYCLES):
        _cycle("TurtleBot3Nav-v0")
    growth = (_live_mb() - mb0) / CYCLES
    assert growth <= MAX_GROWTH_MB_PER_CYCLE, f"{growth:.3f} MB per make/close cycle"
    assert _fds() == fds0
    assert threading.active_count() == threads0


def test_obj_writer_round_trips_the_mesh_exactly(tmp_path: Path) -> None:
    """The scene reaches PyBullet through this file (see navgym.sim.scene): same vertices, same triangles."""
    rng = np.random.default_rng(0)
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) * rng.uniform(0.1, 3.0) + rng.normal(size=2)
    verts, idx = prism_mesh([poly, poly + 5.0], [0.5, 0.25])
    path = tmp_path / "m.obj"
    write_obj(str(path), verts, idx)
    v, f = [], []
    for line in path.read_text(encoding="ascii").splitlines():
        tag, *rest = line.split()
        (v if tag == "v" else f).append([float(x) for x in rest] if tag == "v" else [int(x) - 1 for x in rest])
    np.testing.assert_array_equal(np.array(v), verts)
    np.testing.assert_array_equal(np.array(f).reshape(-1), idx)


def _blocks_growth(env: gym.Env) -> int:
    """Interpreter blocks gained from the first reset after STEP_WARMUP steps to the first after STEPS more
    (random actions, a reset whenever an episode ends)."""
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low, env.action_space.high
    env.reset(seed=0)
    k, k0, blocks0 = 0, -1, 0
    # pytest keeps every LogRecord it captures, and the first record with a float argument fills ABC caches
    logging.disable(logging.CRITICAL)
    try:
        while True:
            _, _, term, trunc, _ = env.step((lo + rng.random(2) * (hi - lo)).astype(np.float32))
            k += 1
            if not (term or trunc):
                continue
            env.reset()
            if k < STEP_WARMUP:
                continue
            gc.collect()
            if k0 < 0:
                k0, blocks0 = k, sys.getallocatedblocks()
            elif k - k0 >= STEPS:
                return sys.getallocatedblocks() - blocks0
    finally:
        logging.disable(logging.NOTSET)


class _EpisodeLog(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """A record kept per episode (one float): the leak the stepping bound must see."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.kept: list[float] = []

    def reset(self, **kwargs: object) -> tuple[np.ndarray, dict[str, object]]:
        self.kept.append(float(len(self.kept)) + 0.5)
        return self.env.reset(**kwargs)  # type: ignore[arg-type]


def _kinematic(wrap: Callable[[gym.Env], gym.Env] = lambda e: e) -> gym.Env:
    return wrap(gym.make("TurtleBot3Nav-v0", backend="kinematic", world=WORLD, max_episode_steps=EPISODE_STEPS))


def test_stepping_with_resets_does_not_grow_the_interpreter_heap() -> None:
    """NavEnv + the kinematic backend over STEPS steps with resets: no Python record kept per step or per
    episode (benchmarks/bench_soak.py measures every backend the same way over 2 x 10k steps)."""
    env = _kinematic()
    try:
        growth = _blocks_growth(env)
    finally:
        env.close()
    assert growth <= MAX_BLOCKS_GROWTH, f"{growth} interpreter blocks over {STEPS} steps"


def test_the_stepping_bound_sees_one_record_per_episode() -> None:
    env = _kinematic(_EpisodeLog)
    try:
        growth = _blocks_growth(env)
    finally:
        env.close()
    assert growth > MAX_BLOCKS_GROWTH, f"a per-episode record added only {growth} blocks"


def test_the_ekf_block_index_keeps_nothing_per_landmark_count() -> None:
    """EKFNav soak (issue 16): an index cached per landmark count first seen grew the interpreter's live blocks
    through every long run; the index must be the same rows without keeping anything per count."""
    from navgym.slam.ekf_update import _block_index

    counts = range(1, 201)
    _block_index(1)  # the call path's own one-time objects
    gc.collect()
    blocks0 = sys.getallocatedblocks()
    for n in counts:
        idx = _block_index(n)
        expected = np.column_stack([np.zeros(n), np.ones(n), np.full(n, 2), 3 + 2 * np.arange(n), 4 + 2 * np.arange(n)])
        np.testing.assert_array_equal(idx, expected)
        assert not idx.flags.writeable
    del idx, expected
    gc.collect()
    grown = sys.getallocatedblocks() - blocks0
    assert grown <= MAX_BLOCKS_GROWTH, f"{grown} interpreter blocks kept over {len(counts)} landmark counts"
