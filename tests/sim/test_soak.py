"""Soak bound (issue 16): making and closing PyBullet envs does not grow the process (not timed; the
measurements with all backends are in ``benchmarks/bench_soak.py``)."""

from __future__ import annotations

import ctypes
import gc
import os
import threading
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
