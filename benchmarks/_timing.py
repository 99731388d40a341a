"""Timing helpers shared by the benchmark modules (not a benchmark itself: ``__main__`` runs ``bench_*``)."""

from __future__ import annotations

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
