"""The (f, -g) binary heap shared by the grid kernels (grid_queues._heap_push / _heap_pop / _heap_sift_last):
rows leave in the order of Python's sort on (f, -g), for random keys with many ties, interleaved pushes and pops."""

from __future__ import annotations

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.planners.grid_queues import _heap_pop, _heap_push


@numba.njit(cache=False)
def _run(ops: np.ndarray, f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Apply ops (1: push row k of (f, g), 0: pop) to an empty heap; the popped node ids in order."""
    cap = ops.shape[0] + 1
    hf, hg, hn = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int32)
    out = np.full(ops.shape[0], -1, dtype=np.int64)
    size, k, m = 0, 0, 0
    for op in ops:
        if op == 1:
            size = _heap_push(hf, hg, hn, size, f[k], g[k], k)
            k += 1
        elif size > 0:
            _, n, size = _heap_pop(hf, hg, hn, size)
            out[m] = n
            m += 1
    while size > 0:
        _, n, size = _heap_pop(hf, hg, hn, size)
        out[m] = n
        m += 1
    return out[:m]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 200), distinct=st.integers(1, 6))
def test_pops_follow_the_sorted_order_of_f_then_larger_g(seed: int, n: int, distinct: int) -> None:
    rng = np.random.default_rng(seed)
    f = rng.integers(0, distinct, n).astype(np.float64)  # few distinct values: many ties on f, and on (f, g)
    g = rng.integers(0, distinct, n).astype(np.float64)
    ops = rng.permutation(np.r_[np.ones(n, dtype=np.int64), np.zeros(n // 2, dtype=np.int64)])
    popped = _run(ops, f, g)
    assert sorted(popped.tolist()) == list(range(n))  # every row leaves exactly once
    # a pop returns the minimum of what is in the heap at that moment: replay with a sorted list as the oracle
    heap: list[tuple[float, float, int]] = []
    want, k = [], 0
    for op in ops:
        if op == 1:
            heap.append((f[k], -g[k], k))
            k += 1
        elif heap:
            heap.sort(key=lambda t: (t[0], t[1]))
            want.append(heap.pop(0))
    want += sorted(heap, key=lambda t: (t[0], t[1]))
    keys = [(f[i], -g[i]) for i in popped]
    assert keys == [(w[0], w[1]) for w in want]  # same (f, -g) sequence (ties between equal keys in any order)
