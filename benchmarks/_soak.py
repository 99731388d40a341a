"""Readings for the soak benchmark (``bench_soak``): process probes and the growth trend with its noise.

Memory is read from ``/proc/<pid>/status`` (VmRSS; Linux). Each reading follows ``gc.collect()`` and glibc's
``malloc_trim(0)``, so it counts memory still allocated, not free pages the allocator keeps for reuse.
"Threads" is the kernel's count for the process (``Threads:``), so native threads (BLAS, numba, pybullet)
count as well as Python ones. ``sys.getallocatedblocks()`` counts the interpreter's live memory blocks: it does
not wander with the allocator's pages as RSS does, so a per-step Python record shows in it at once.

A growth figure is the least-squares slope of readings taken along a run, with its standard error and the
readings' residual spread beside it (:func:`fit`), so a table states the noise each verdict was judged against.
"""

from __future__ import annotations

import ctypes
import gc
import math
import os
import sys
import threading
import time
import types
import weakref
from collections import Counter
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

try:
    _LIBC: ctypes.CDLL | None = ctypes.CDLL("libc.so.6")
except OSError:  # not glibc: readings include the allocator's free pages
    _LIBC = None

PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 2**20  # the RSS reading's resolution


def status_kb(key: str, pid: int | str = "self") -> int:
    """A ``kB`` field of ``/proc/<pid>/status``. Read in binary: a text-mode open leaves the interpreter a few
    more live blocks per call for hundreds of calls (its free lists filling), a false slope in the blocks."""
    with open(f"/proc/{pid}/status", "rb") as f:
        text = f.read()
    tag = key.encode("ascii") + b":"
    for line in text.splitlines():
        if line.startswith(tag):
            return int(line.split()[1])
    raise KeyError(key)


@dataclass(frozen=True)
class Probe:
    rss_mb: float
    fds: int
    threads: int
    py_threads: int
    blocks: int  # sys.getallocatedblocks()

    @staticmethod
    def now() -> Probe:
        gc.collect()
        if _LIBC is not None:
            _LIBC.malloc_trim(0)
        return Probe(
            status_kb("VmRSS") / 1024.0,
            len(os.listdir("/proc/self/fd")),
            status_kb("Threads"),
            threading.active_count(),
            sys.getallocatedblocks(),
        )


def settle(before: Probe, timeout_s: float = 2.0) -> Probe:
    """A probe once the thread count is back to ``before`` (threads that were told to stop may take a
    moment to exit), or after ``timeout_s``."""
    t_end = time.perf_counter() + timeout_s
    p = Probe.now()
    while (p.threads > before.threads or p.py_threads > before.py_threads) and time.perf_counter() < t_end:
        time.sleep(0.05)
        p = Probe.now()
    return p


def children() -> set[int]:
    path = f"/proc/{os.getpid()}/task/{os.getpid()}/children"
    with open(path, encoding="ascii") as f:
        return {int(p) for p in f.read().split()}


def _type_cache_entry(o: object) -> bool:
    """A weak reference to a class (or its bound callback): what ``isinstance`` puts in an ABC's caches the first
    time it sees a type (once per ABC and type: the first logging call with a float argument adds ~20, as
    ``LogRecord`` asks ``isinstance(args[0], Mapping)``). As in tests/real/test_soak_real.py: type() only."""
    if type(o) is types.BuiltinMethodType:
        o = getattr(o, "__self__", None)
    return issubclass(type(o), weakref.ref) and issubclass(type(o()), type)  # type: ignore[operator]


def live_types() -> Counter[str]:
    """Live gc-tracked objects by type name (after a collection), ABC cache entries left out."""
    gc.collect()
    return Counter(type(o).__qualname__ for o in gc.get_objects() if not _type_cache_entry(o))


def most_grown(before: Counter[str], after: Counter[str], ignore: frozenset[str] = frozenset()) -> tuple[str, int]:
    """The type whose live count grew most from ``before`` to ``after`` (types in ``ignore`` left out: the
    reader's own), and by how many; ``("-", 0)`` if none grew."""
    grown = [(n - before[t], t) for t, n in after.items() if t not in ignore and n > before[t]]
    if not grown:
        return "-", 0
    n, t = max(grown)
    return t, n


@dataclass(frozen=True)
class Trend:
    """A reading's growth over a run: least-squares slope and its standard error, both per 10k steps, and the
    readings' residual standard deviation about the line (the reading's noise), over ``samples`` readings."""

    per10k: float
    se_per10k: float
    spread: float
    samples: int

    def flat(self, resolution_per10k: float) -> bool:
        """No growth within the noise: the slope is not above two standard errors (a one-sided ~2.3 % false
        alarm for independent noise) or is below the reading's resolution (one unit over the whole run)."""
        return self.per10k <= max(2.0 * self.se_per10k, resolution_per10k)


def fit(steps: list[int] | np.ndarray, values: list[float] | np.ndarray) -> Trend:
    """Ordinary least squares ``v = a + b k``; ``b`` and its standard error ``sqrt(s^2 / Sxx)`` with
    ``s^2`` the residual variance over ``n - 2`` degrees of freedom."""
    k = np.asarray(steps, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if k.shape != v.shape or k.ndim != 1 or k.size < 3:
        raise ValueError(f"fit needs >= 3 (step, value) pairs of equal length, got {k.shape} and {v.shape}")
    kc = k - k.mean()
    sxx = float(kc @ kc)
    if sxx == 0.0:
        raise ValueError(f"fit needs readings at more than one step, got all at step {k[0]:.0f}")
    slope = float(kc @ (v - v.mean())) / sxx
    resid = v - v.mean() - slope * kc
    s2 = float(resid @ resid) / (k.size - 2)
    return Trend(slope * 1e4, math.sqrt(s2 / sxx) * 1e4, math.sqrt(s2), int(k.size))


RSS, BLOCKS = 1, 2  # columns of Readings


class Readings:
    """(step, RSS [MB], interpreter blocks) readings along one run, split in two halves at :meth:`mark_mid`.
    Kept in an array allocated up front: keeping a reading allocates nothing a later reading counts (a list of
    Probe objects added ~5 interpreter blocks per reading: a false slope in the blocks)."""

    def __init__(self, capacity: int) -> None:
        if capacity < 5:
            raise ValueError(f"capacity must be >= 5 readings (>= 3 per half), got {capacity}")
        self._a = np.zeros((capacity, 3))
        self.n = 0
        self.mid = -1

    def add(self, step: int, rss_mb: float, blocks: int) -> None:
        if self.n == len(self._a):
            raise RuntimeError(f"Readings is full ({self.n} readings)")
        self._a[self.n] = (step, rss_mb, blocks)
        self.n += 1

    def mark_mid(self) -> None:
        """The last reading added ends the first half and starts the second."""
        self.mid = self.n - 1

    def _half(self, half: int) -> np.ndarray:
        if not 0 < self.mid < self.n - 1:
            raise RuntimeError(f"the middle reading ({self.mid}) must lie strictly inside the {self.n} readings")
        return self._a[: self.mid + 1] if half == 0 else self._a[self.mid : self.n]

    def trend(self, half: int, column: int) -> Trend:
        h = self._half(half)
        return fit(h[:, 0], h[:, column])

    def span(self, half: int) -> float:
        """Steps between the half's first and last reading."""
        h = self._half(half)
        return float(h[-1, 0] - h[0, 0])

    def value(self, i: int, column: int) -> float:
        return float(self._a[: self.n][i, column])


class WorkerProbe(gym.Wrapper[Any, Any, Any, Any]):
    """Wraps each ``make_vec`` worker's env so ``venv.call("soak_probe")`` reads the worker's own process
    (trimmed RSS and interpreter blocks, as :class:`Probe`): from outside, a worker's RSS keeps the free pages
    its allocator holds."""

    def soak_probe(self) -> tuple[float, int]:
        p = Probe.now()
        return p.rss_mb, p.blocks
