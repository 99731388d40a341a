"""Paired tests between two agents run on the same episodes (issue 15).

Agents that face the same episodes are compared pair by pair, which removes the episode-to-episode spread
that unpaired intervals carry:

* success: the exact McNemar test, a two-sided binomial test with p = 1/2 on the discordant pairs (episodes
  one agent solved and the other did not); concordant pairs carry no information about the difference;
* SPL (or any per-episode score): a seeded paired bootstrap percentile interval for the mean difference,
  resampling whole episodes;
* single rates: the Wilson score interval of ``navgym.eval.compare``.

The bootstrap is written out (a few numpy lines) rather than taken from ``scipy.stats.bootstrap`` so that a
seed gives the same interval under every scipy version the package allows (its resampling stream and
seeding keyword changed across versions); the tests check it against scipy's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float, float]:
    """(k / n, low, high): a proportion and its Wilson score interval (sensible at 0 % and 100 %, unlike
    mean +- t); ``navgym compare`` reports rates with it. NaNs for n = 0."""
    if isinstance(k, bool) or isinstance(n, bool) or not (0 <= int(k) <= int(n)):
        raise ValueError(f"need integers 0 <= k <= n, got k={k!r}, n={n!r}")
    k, n = int(k), int(n)
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # at k = 0 or k = n a bound equals the rate mathematically; float arithmetic can land one ulp inside it
    # (high = 0.9999999999999999 at k = n), so the interval is closed over the rate
    return p, min(max(0.0, centre - half), p), max(min(1.0, centre + half), p)


@dataclass(frozen=True, slots=True)
class McNemarResult:
    n: int  # pairs
    a_only: int  # episodes A solved and B did not
    b_only: int  # episodes B solved and A did not
    p_value: float  # two-sided exact

    @property
    def discordant(self) -> int:
        return self.a_only + self.b_only


def _bools(x: ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if a.dtype != np.bool_:
        if not np.all(np.isin(a, (0, 1))):
            raise ValueError(f"{name} must hold booleans (or 0/1), got values {np.unique(a)[:5]}")
        a = a.astype(bool)
    return a


def mcnemar_exact(a_success: ArrayLike, b_success: ArrayLike) -> McNemarResult:
    """Exact McNemar test on paired outcomes (episode i of A paired with episode i of B).

    Under H0 (equal success probability) each discordant pair is A's with probability 1/2, so with
    b = #A-only, c = #B-only, n_d = b + c: p = min(1, 2 P[X <= min(b, c)]), X ~ Binomial(n_d, 1/2);
    p = 1 without discordant pairs."""
    a, b = _bools(a_success, "a_success"), _bools(b_success, "b_success")
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes need equal lengths, got {a.shape[0]} and {b.shape[0]}")
    a_only, b_only = int(np.sum(a & ~b)), int(np.sum(~a & b))
    nd = a_only + b_only
    p = 1.0 if nd == 0 else min(1.0, 2.0 * float(stats.binom.cdf(min(a_only, b_only), nd, 0.5)))
    return McNemarResult(int(a.shape[0]), a_only, b_only, p)


@dataclass(frozen=True, slots=True)
class BootstrapResult:
    n: int  # pairs used (both values finite)
    mean_diff: float  # mean of a - b
    low: float
    high: float
    confidence: float
    n_resamples: int
    seed: int

    @property
    def significant(self) -> bool:
        """The interval excludes 0."""
        return self.low > 0.0 or self.high < 0.0


def paired_bootstrap(
    a: ArrayLike,
    b: ArrayLike,
    *,
    n_resamples: int = 10_000,
    confidence: float = 0.95,
    seed: int = 0,
    statistic: Callable[[np.ndarray], np.ndarray] | None = None,
) -> BootstrapResult:
    """Percentile interval of the mean difference a - b over paired episodes, resampling pairs with
    replacement ``n_resamples`` times from ``np.random.default_rng(seed)``. Pairs with a non-finite value
    on either side are dropped (e.g. SPL of an unreachable episode). ``statistic`` maps (R, n) resampled
    differences to (R,), default the mean over axis 1."""
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(f"a and b must be 1-D of equal length, got shapes {x.shape} and {y.shape}")
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, int) or n_resamples < 100:
        raise ValueError(f"n_resamples must be an integer >= 100, got {n_resamples!r}")
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    ok = np.isfinite(x) & np.isfinite(y)
    d = x[ok] - y[ok]
    n = int(d.shape[0])
    if n == 0:
        return BootstrapResult(0, math.nan, math.nan, math.nan, confidence, n_resamples, seed)
    stat = statistic or (lambda m: m.mean(axis=1))
    rng = np.random.default_rng(seed)
    means = np.empty(n_resamples)
    chunk = max(1, 2_000_000 // n)  # bound the (R, n) index block to ~16 MB
    for s in range(0, n_resamples, chunk):
        idx = rng.integers(0, n, size=(min(chunk, n_resamples - s), n))
        means[s : s + idx.shape[0]] = stat(d[idx])
    alpha = 1.0 - confidence
    low, high = np.quantile(means, [alpha / 2, 1.0 - alpha / 2])
    centre = float(stat(d[None, :])[0])
    return BootstrapResult(n, centre, float(low), float(high), confidence, n_resamples, seed)


@dataclass(frozen=True, slots=True)
class PairedComparison:
    agent_a: str
    agent_b: str
    n: int  # shared episodes
    success_a: tuple[float, float, float]  # Wilson (rate, low, high)
    success_b: tuple[float, float, float]
    mcnemar: McNemarResult
    spl: BootstrapResult  # SPL(A) - SPL(B)

    def row(self) -> dict[str, Any]:
        """A flat dict for tables (rates in %, p-value, SPL difference with its interval)."""
        return {
            "a": self.agent_a,
            "b": self.agent_b,
            "episodes": self.n,
            "success_a_%": 100 * self.success_a[0],
            "success_b_%": 100 * self.success_b[0],
            "a_only": self.mcnemar.a_only,
            "b_only": self.mcnemar.b_only,
            "mcnemar_p": self.mcnemar.p_value,
            "spl_diff": self.spl.mean_diff,
            "spl_diff_low": self.spl.low,
            "spl_diff_high": self.spl.high,
            "spl_significant": self.spl.significant,
        }


def _default_key(r: Any) -> Hashable:
    return (getattr(r, "world", ""), r.seed)


def compare_pair(
    records: Iterable[Any],
    agent_a: str,
    agent_b: str,
    *,
    key: Callable[[Any], Hashable] = _default_key,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> PairedComparison:
    """Pair the episode records (objects with ``agent``, ``success``, ``spl`` and what ``key`` reads; by
    default ``world`` and ``seed``, as :class:`navgym.eval.episode.EpisodeRecord`) of two agents on their
    shared episodes and test them. ValueError when an agent has an episode twice or they share none."""
    by: dict[str, dict[Hashable, Any]] = {agent_a: {}, agent_b: {}}
    for r in records:
        if r.agent in by:
            k = key(r)
            if k in by[r.agent]:
                raise ValueError(f"agent {r.agent!r} has episode {k!r} twice: pairing needs one record per episode")
            by[r.agent][k] = r
    shared = [k for k in by[agent_a] if k in by[agent_b]]
    if not shared:
        raise ValueError(f"agents {agent_a!r} and {agent_b!r} share no episode")
    ra = [by[agent_a][k] for k in shared]
    rb = [by[agent_b][k] for k in shared]
    sa = np.array([bool(r.success) for r in ra])
    sb = np.array([bool(r.success) for r in rb])
    return PairedComparison(
        agent_a,
        agent_b,
        len(shared),
        wilson_interval(int(sa.sum()), len(sa)),
        wilson_interval(int(sb.sum()), len(sb)),
        mcnemar_exact(sa, sb),
        paired_bootstrap([float(r.spl) for r in ra], [float(r.spl) for r in rb], n_resamples=n_resamples, seed=seed),
    )


def compare_all_pairs(
    records: Sequence[Any], agents: Sequence[str] | None = None, **kwargs: Any
) -> list[PairedComparison]:
    """:func:`compare_pair` for every unordered pair of ``agents`` (default: all, in order of appearance).
    The p-values are per pair, not corrected for the number of pairs."""
    names = list(agents) if agents is not None else list(dict.fromkeys(r.agent for r in records))
    return [compare_pair(records, a, b, **kwargs) for i, a in enumerate(names) for b in names[i + 1 :]]
