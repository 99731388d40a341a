"""The soak benchmark's readings (benchmarks/_soak.py): the growth fit against scipy, and a reading that keeps
nothing the next reading would count (a reader that allocates per reading makes a slope of its own)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from benchmarks._soak import BLOCKS, RSS, Probe, Readings, Trend, fit

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")


def test_fit_matches_scipy_linregress() -> None:
    rng = np.random.default_rng(3)
    k = np.sort(rng.uniform(0, 20_000, 41))
    v = 250.0 + 3e-6 * k + rng.normal(0, 0.02, k.size)
    got = fit(k, v)
    ref = stats.linregress(k, v)
    assert got.per10k == pytest.approx(ref.slope * 1e4, rel=1e-9)
    assert got.se_per10k == pytest.approx(ref.stderr * 1e4, rel=1e-9)
    resid = v - (ref.intercept + ref.slope * k)
    assert got.spread == pytest.approx(np.sqrt(resid @ resid / (k.size - 2)), rel=1e-9)
    assert got.samples == 41


def test_flat_means_within_two_standard_errors_or_the_resolution() -> None:
    assert Trend(0.019, 0.01, 0.0, 20).flat(0.004)
    assert not Trend(0.021, 0.01, 0.0, 20).flat(0.004)  # just past 2 SE
    assert Trend(0.004, 0.0, 0.0, 20).flat(0.004)  # one page over the run, nothing else moved
    assert not Trend(0.005, 0.0, 0.0, 20).flat(0.004)
    assert Trend(-1.0, 0.0, 0.0, 20).flat(0.0)


@pytest.mark.parametrize("k, v", [([0, 1], [0.0, 1.0]), ([5, 5, 5], [1.0, 2.0, 3.0]), ([0, 1, 2], [1.0, 2.0])])
def test_fit_rejects_too_few_or_degenerate_readings(k: list[int], v: list[float]) -> None:
    with pytest.raises(ValueError, match="fit needs"):
        fit(k, v)


def test_readings_keep_nothing_a_later_reading_counts() -> None:
    r = Readings(64)
    for i in range(64):
        p = Probe.now()
        r.add(i, p.rss_mb, p.blocks)
    r.mark_mid()  # not inside: the halves are undefined
    with pytest.raises(RuntimeError, match="middle reading"):
        r.trend(0, BLOCKS)
    with pytest.raises(RuntimeError, match="full"):
        r.add(64, 0.0, 0)
    blocks = np.array([r.value(i, BLOCKS) for i in range(8, 64)])  # the first few: one-time caches
    # a block kept per reading would raise the floor by one per reading (56 here); transient blocks of
    # other threads (pytest-xdist's I/O thread: +6 for one reading, then gone) do not raise the floor
    assert blocks[-16:].min() - blocks[:16].min() <= 2, blocks
    assert r.value(63, RSS) > 0


def test_readings_split_at_the_middle() -> None:
    r = Readings(9)
    for i in range(9):
        r.add(100 * i, 1.0 + (0.001 * i if i <= 4 else 0.004), 10 * i)
        if i == 4:
            r.mark_mid()
    assert r.span(0) == r.span(1) == 400
    assert r.trend(0, RSS).per10k == pytest.approx(0.1)  # 0.001 MB per 100 steps
    assert r.trend(1, RSS).per10k == pytest.approx(0.0, abs=1e-12)
    assert r.trend(1, BLOCKS).per10k == pytest.approx(1000.0)
