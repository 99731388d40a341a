"""Timing helpers shared by the benchmark modules (not a benchmark itself: ``__main__`` runs ``bench_*``)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable


def best_rate(fn: Callable[[], object], n: int, repeats: int = 3) -> float:
    """Calls per second of ``fn``: the best of ``repeats`` runs of ``n`` calls (the machine is shared: the
    best run is the least disturbed)."""
    if n < 1 or repeats < 1:
        raise ValueError(f"n and repeats must be >= 1, got n={n}, repeats={repeats}")
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = max(best, n / (time.perf_counter() - t0))
    return best


def time_per_call(fn: Callable[[], object], min_time_s: float = 0.3, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean time per call [s] of ``fn``, after one warm-up call: the number of calls per
    run doubles until a run takes ``min_time_s / repeats`` (the machine is shared: the best run is the least
    disturbed)."""
    if not (min_time_s > 0 and repeats >= 1):
        raise ValueError(f"min_time_s must be > 0 and repeats >= 1, got min_time_s={min_time_s}, repeats={repeats}")
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        if time.perf_counter() - t0 > min_time_s / repeats:
            break
        n *= 2
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best
