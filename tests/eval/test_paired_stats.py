"""Paired tests between agents: McNemar against scipy's binomial test, the bootstrap against scipy's and
the normal approximation, Wilson bounds against their defining equation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats

from navgym.eval.paired_stats import (
    compare_all_pairs,
    compare_pair,
    mcnemar_exact,
    paired_bootstrap,
    wilson_interval,
)


def _pairs(a_only: int, b_only: int, both: int, neither: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([True] * a_only + [False] * b_only + [True] * both + [False] * neither)
    b = np.array([False] * a_only + [True] * b_only + [True] * both + [False] * neither)
    return a, b


@pytest.mark.parametrize(("a_only", "b_only"), [(0, 0), (1, 0), (5, 1), (3, 9), (10, 10), (0, 7), (25, 12)])
def test_mcnemar_is_the_binomial_test_on_discordant_pairs(a_only: int, b_only: int) -> None:
    a, b = _pairs(a_only, b_only, both=40, neither=7)
    r = mcnemar_exact(a, b)
    assert (r.a_only, r.b_only, r.n) == (a_only, b_only, a_only + b_only + 47)
    want = 1.0 if a_only + b_only == 0 else stats.binomtest(a_only, a_only + b_only, 0.5).pvalue
    assert r.p_value == pytest.approx(want, rel=1e-12)
    assert mcnemar_exact(b, a).p_value == pytest.approx(r.p_value, rel=1e-12)  # symmetric


def test_mcnemar_known_cases() -> None:
    # 6 discordant pairs all one way: p = 2 / 2^6 = 1/32; concordant pairs do not change it
    assert mcnemar_exact(*_pairs(6, 0, 0, 0)).p_value == pytest.approx(1 / 32)
    assert mcnemar_exact(*_pairs(6, 0, 500, 500)).p_value == pytest.approx(1 / 32)
    # 1 vs 1: P[X <= 1] = 3/4 of Binomial(2, 1/2), doubled then capped at 1
    assert mcnemar_exact(*_pairs(1, 1, 3, 0)).p_value == 1.0
    with pytest.raises(ValueError, match="equal lengths"):
        mcnemar_exact([True, False], [True])
    with pytest.raises(ValueError, match="booleans"):
        mcnemar_exact([0.5, 1.0], [1, 0])


def test_bootstrap_is_seeded_and_matches_scipy_and_the_normal_interval() -> None:
    rng = np.random.default_rng(4)
    a = np.clip(rng.normal(0.80, 0.15, 400), 0, 1)
    b = np.clip(a - 0.05 + rng.normal(0.0, 0.10, 400), 0, 1)
    r = paired_bootstrap(a, b, n_resamples=20_000, seed=3)
    assert r == paired_bootstrap(a, b, n_resamples=20_000, seed=3)
    assert r != paired_bootstrap(a, b, n_resamples=20_000, seed=4)
    d = a - b
    assert r.mean_diff == pytest.approx(d.mean(), rel=1e-12)
    ref = stats.bootstrap((d,), np.mean, n_resamples=20_000, method="percentile", random_state=np.random.default_rng(0))
    se = d.std(ddof=1) / math.sqrt(len(d))
    assert r.low == pytest.approx(ref.confidence_interval.low, abs=0.05 * se)  # Monte-Carlo error of the quantiles
    assert r.high == pytest.approx(ref.confidence_interval.high, abs=0.05 * se)
    assert r.low == pytest.approx(d.mean() - 1.96 * se, abs=0.1 * se)
    assert r.significant and r.low > 0
    swapped = paired_bootstrap(b, a, n_resamples=20_000, seed=3)
    assert swapped.mean_diff == pytest.approx(-r.mean_diff)


def test_bootstrap_degenerate_and_unpaired_values() -> None:
    r = paired_bootstrap([0.5, 0.7, 0.9], [0.4, 0.6, 0.8], n_resamples=200)
    assert r.low == pytest.approx(0.1) and r.high == pytest.approx(0.1) and r.significant
    r = paired_bootstrap([0.5, math.nan, 0.7], [0.5, 0.1, 0.7], n_resamples=200)
    assert r.n == 2 and r.mean_diff == 0.0 and not r.significant
    assert math.isnan(paired_bootstrap([math.nan], [1.0], n_resamples=200).mean_diff)
    with pytest.raises(ValueError, match="equal length"):
        paired_bootstrap([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="n_resamples"):
        paired_bootstrap([1.0], [1.0], n_resamples=10)
    with pytest.raises(ValueError, match="confidence"):
        paired_bootstrap([1.0], [1.0], confidence=1.0)


def test_bootstrap_interval_covers_the_true_difference_at_about_95_percent() -> None:
    rng = np.random.default_rng(11)
    cover = 0
    trials = 300
    for i in range(trials):
        d = rng.normal(0.03, 0.2, 60)
        r = paired_bootstrap(d, np.zeros(60), n_resamples=1000, seed=i)
        cover += r.low <= 0.03 <= r.high
    # binomial spread of 300 trials at 0.95: sd 1.3 %; percentile intervals at n = 60 run slightly narrow
    assert 0.90 <= cover / trials <= 0.99


@pytest.mark.parametrize(("k", "n"), [(0, 10), (10, 10), (3, 10), (81, 263), (1, 1)])
def test_wilson_bounds_solve_the_score_equation(k: int, n: int) -> None:
    p, lo, hi = wilson_interval(k, n)
    z = 1.959963984540054
    assert p == k / n
    for bound in (lo, hi):  # (p_hat - p)^2 = z^2 p (1 - p) / n at both bounds
        if 0.0 < bound < 1.0 or (bound == 0.0 and k == 0) or (bound == 1.0 and k == n):
            assert (k / n - bound) ** 2 == pytest.approx(z * z * bound * (1 - bound) / n, abs=1e-12)
    assert lo <= p <= hi
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(11, 10)


@dataclass(frozen=True)
class _Rec:
    agent: str
    world: str
    seed: int
    success: bool
    spl: float


def test_compare_pair_pairs_by_episode_not_by_order() -> None:
    recs = [_Rec("astar", "office", s, True, 0.9) for s in range(20)]
    recs += [_Rec("rrt", "office", s, s % 4 != 0, 0.7 if s % 4 else 0.0) for s in reversed(range(20))]
    recs += [_Rec("rrt", "office", 99, True, 1.0)]  # an episode only one agent ran: left out
    c = compare_pair(recs, "astar", "rrt", n_resamples=1000)
    assert c.n == 20 and (c.mcnemar.a_only, c.mcnemar.b_only) == (5, 0)
    assert c.mcnemar.p_value == pytest.approx(2 / 32)
    assert c.success_a[0] == 1.0 and c.success_b[0] == 0.75
    assert c.spl.mean_diff == pytest.approx(0.9 - (15 * 0.7) / 20)
    assert c.row()["mcnemar_p"] == c.mcnemar.p_value
    assert len(compare_all_pairs(recs, n_resamples=1000)) == 1
    with pytest.raises(ValueError, match="twice"):
        compare_pair([*recs, recs[0]], "astar", "rrt")
    with pytest.raises(ValueError, match="share no episode"):
        compare_pair(recs, "astar", "dijkstra")
