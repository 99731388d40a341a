"""The SLAM stress matrix (issue 11, item 5): sensing profile x world (with and without pillars) x backend
x seed, one scripted tour each, scored against the episode's *true* world (the drawn pillar radii).

``run_case`` drives and scores one tour and returns a flat :class:`StressRun` (a CSV row); ``run_matrix``
runs many cases in a process pool, calling back as each finishes (so a caller can write rows as they
come). The tables and the issue's targets are in :mod:`navgym.eval.stress_report`.

NEES consistency per run: the mean NEES of one run is a mean of *autocorrelated* chi-square(3) values
(the pose error drifts slowly between corrections), so the band of a mean of n independent values
(chi2_band(3, n)) is far too narrow. The run's band uses the effective sample size n_eff = n / tau,
tau = 1 + 2 sum_k rho_k the integrated autocorrelation time (Sokal's self-consistent window: the sum
stops at the first lag M >= c tau(M), c = 5), read as the mean of n_eff independent chi2(3) values.
Also reported: the ratio of the mean NEES to its expectation 3, and the fraction of steps whose NEES
lies in the per-step 95 % band of chi2(3).
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from navgym.eval.slam_eval import run_tour, score_tour
from navgym.geometry import FloatArray

log = logging.getLogger(__name__)

__all__ = [
    "STRESS_BACKENDS",
    "STRESS_SENSING",
    "STRESS_WORLDS",
    "StressCase",
    "StressRun",
    "integrated_autocorr_time",
    "matrix_cases",
    "nees_run_stats",
    "run_case",
    "run_matrix",
]

STRESS_SENSING = ("ideal", "datasheet", "harsh")
STRESS_WORLDS = ("turtlebot3_world", "turtlebot3_world-nopillars", "random-0-p0", "office")
STRESS_BACKENDS = ("kinematic", "pybullet")
NEES_DOF = 3


@dataclass(frozen=True, slots=True)
class StressCase:
    """One cell of the matrix and one seed; ``slam`` holds SlamSettings fields (e.g. scan_match) as pairs."""

    backend: str
    world: str
    sensing: str
    seed: int
    minutes: float = 5.0
    slam: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.backend not in STRESS_BACKENDS:
            raise ValueError(f"backend must be one of {STRESS_BACKENDS}, got {self.backend!r}")
        if self.sensing not in STRESS_SENSING:
            raise ValueError(f"sensing must be one of {STRESS_SENSING}, got {self.sensing!r}")
        if not (np.isfinite(self.minutes) and self.minutes > 0):
            raise ValueError(f"minutes must be finite and > 0, got {self.minutes}")


@dataclass(frozen=True, slots=True)
class StressRun:
    """The scores of one tour, flat (one CSV row). ATE is the RMSE [m], aligned by SE(2) unless marked."""

    backend: str
    world: str
    sensing: str
    seed: int
    minutes: float
    noise_model: str
    scan_match: str  # "auto", "on" or "off" (SlamSettings.scan_match)
    steps: int
    distance_m: float
    ate_slam_m: float
    ate_slam_unaligned_m: float
    ate_odom_m: float
    ate_odom_unaligned_m: float
    ate_ratio: float  # ate_odom_m / ate_slam_m
    nees_mean: float
    nees_ratio: float  # nees_mean / 3
    nees_steps_in_band: float  # fraction of steps with NEES in the per-step 95 % chi2(3) band
    nees_tau: float  # integrated autocorrelation time [steps]
    nees_n_eff: float
    nees_band_lo: float  # 95 % band of the run mean with n_eff samples
    nees_band_hi: float
    nees_in_band: bool
    true_landmarks: int
    landmarks: int  # confirmed
    landmarks_matched: int
    duplicates: int
    spurious: int
    landmark_rmse_m: float
    iou_occupied: float
    collided: bool
    lost_steps: int
    lost_events: int  # times the lost flag was raised
    relocalisations: int
    scan_match_updates: int
    wall_s: float
    ended: str = "unrecorded"  # how the tour ended: "time", "collision", "goal", "truncated" (older CSVs: unrecorded)

    @classmethod
    def columns(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def row(self) -> dict[str, Any]:
        return asdict(self)


def matrix_cases(
    seeds: Sequence[int],
    *,
    sensing: Sequence[str] = STRESS_SENSING,
    worlds: Sequence[str] = STRESS_WORLDS,
    backends: Sequence[str] = STRESS_BACKENDS,
    minutes: float = 5.0,
    slam: dict[str, Any] | None = None,
) -> list[StressCase]:
    """Every (backend, sensing, world, seed) combination, backends in the given order (the faster first)."""
    if not seeds or not sensing or not worlds or not backends:
        raise ValueError(f"seeds, sensing, worlds and backends must be non-empty, got {seeds}, {sensing}, {worlds}, "
                         f"{backends}")  # fmt: skip
    from navgym.eval.tour import tour_waypoints

    for w in worlds:
        tour_waypoints(w)  # an unknown world or one without a tour fails here, before any run
    kw = tuple(sorted((slam or {}).items()))
    return [
        StressCase(b, w, s, int(seed), float(minutes), kw)
        for b in backends
        for s in sensing
        for w in worlds
        for seed in seeds
    ]


def integrated_autocorr_time(x: FloatArray, c: float = 5.0) -> float:
    """tau = 1 + 2 sum_{k=1}^{M} rho_k with Sokal's window (the smallest M >= c tau(M)); 1 for white noise.
    ``x`` is a 1-D series (NaNs removed by the caller); at least 2 values."""
    v = np.asarray(x, dtype=np.float64).ravel()
    if len(v) < 2 or not np.all(np.isfinite(v)):
        raise ValueError(f"need >= 2 finite values, got {len(v)} (finite: {int(np.sum(np.isfinite(v)))})")
    d = v - v.mean()
    n = len(d)
    f = np.fft.rfft(d, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    if acf[0] <= 0:
        return 1.0  # a constant series: no variance, nothing correlated
    rho = acf / acf[0]
    taus = 2.0 * np.cumsum(rho) - 1.0  # tau(M) = 1 + 2 sum_{k=1}^{M} rho_k
    window = np.arange(n) >= c * taus
    m = int(np.argmax(window)) if window.any() else n - 1
    return float(max(1.0, taus[m]))


def nees_run_stats(nees: FloatArray, dof: int = NEES_DOF, prob: float = 0.95) -> dict[str, float | bool]:
    """Mean NEES of one run, its ratio to ``dof``, the fraction of steps in the per-step band, and the
    run mean's band from the effective sample size (see the module docstring)."""
    v = np.asarray(nees, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    nan = float("nan")
    if len(v) < 2:
        return dict.fromkeys(("mean", "ratio", "in_step_band", "tau", "n_eff", "lo", "hi"), nan) | {"in_band": False}
    lo1, hi1 = chi2.ppf([(1 - prob) / 2, (1 + prob) / 2], dof)
    tau = integrated_autocorr_time(v)
    n_eff = len(v) / tau
    lo, hi = chi2.ppf([(1 - prob) / 2, (1 + prob) / 2], dof * n_eff) / n_eff  # n_eff * mean ~ chi2(dof n_eff)
    mean = float(v.mean())
    return {
        "mean": mean,
        "ratio": mean / dof,
        "in_step_band": float(np.mean((v >= lo1) & (v <= hi1))),
        "tau": tau,
        "n_eff": float(n_eff),
        "lo": float(lo),
        "hi": float(hi),
        "in_band": bool(lo <= mean <= hi),
    }


def _raised(flags: NDArray[np.bool_] | FloatArray) -> int:
    f = np.asarray(flags, dtype=bool)
    return int(np.sum(f[1:] & ~f[:-1]) + (1 if len(f) and f[0] else 0))


# StressRun columns that are the tour score's fields of the same name, copied as they are
_FROM_SCORE = (
    "ate_slam_m",
    "ate_slam_unaligned_m",
    "ate_odom_m",
    "ate_odom_unaligned_m",
    "true_landmarks",
    "landmarks",
    "landmarks_matched",
    "duplicates",
    "spurious",
    "landmark_rmse_m",
    "collided",
)


def run_case(case: StressCase) -> StressRun:
    """Drive and score one tour (closes its env on every path)."""
    t0 = time.perf_counter()
    slam = dict(case.slam)
    tour = run_tour(
        case.seed, case.minutes, backend=case.backend, world=case.world, close=False, sensing=case.sensing, **slam
    )
    try:
        s = score_tour(tour)
        settings = tour.env.get_wrapper_attr("settings")
    finally:
        tour.env.close()
    ns = nees_run_stats(tour.nees)
    lost = tour.lost if tour.lost is not None else np.zeros(0, dtype=bool)
    return StressRun(
        backend=case.backend,
        world=case.world,
        sensing=case.sensing,
        seed=case.seed,
        minutes=case.minutes,
        noise_model=str(settings.noise_model),
        scan_match=str(settings.scan_match),
        steps=tour.steps,
        distance_m=tour.distance_m,
        ate_ratio=s.ate_odom_m / s.ate_slam_m if s.ate_slam_m > 0 else float("inf"),
        nees_mean=float(ns["mean"]),
        nees_ratio=float(ns["ratio"]),
        nees_steps_in_band=float(ns["in_step_band"]),
        nees_tau=float(ns["tau"]),
        nees_n_eff=float(ns["n_eff"]),
        nees_band_lo=float(ns["lo"]),
        nees_band_hi=float(ns["hi"]),
        nees_in_band=bool(ns["in_band"]),
        iou_occupied=s.map.iou_occupied,
        lost_steps=int(np.sum(lost)),
        lost_events=_raised(lost),
        relocalisations=tour.relocalisations,
        scan_match_updates=tour.scan_match_updates,
        wall_s=time.perf_counter() - t0,
        ended=tour.ended,
        **{name: getattr(s, name) for name in _FROM_SCORE},
    )


def run_matrix(
    cases: Iterable[StressCase],
    *,
    jobs: int = 2,
    on_result: Callable[[StressRun], None] | None = None,
    progress: bool = False,
) -> list[StressRun]:
    """Run ``cases`` in ``jobs`` processes (1: in this process), in order of submission; ``on_result`` is
    called with each run as it finishes. Results come back in the order of ``cases``. A failing case
    raises after the pool is shut down (no further cases start)."""
    todo = list(cases)
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    out: dict[int, StressRun] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="tour", desc="SLAM stress matrix")
    try:
        for i, run in _execute(todo, jobs):
            out[i] = run
            if on_result is not None:
                on_result(run)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{run.backend}/{run.sensing}/{run.world}/{run.seed}")
    finally:
        if bar is not None:
            bar.close()
    return [out[i] for i in range(len(todo))]


def _execute(todo: list[StressCase], jobs: int) -> Iterator[tuple[int, StressRun]]:
    if jobs == 1:
        for i, c in enumerate(todo):
            yield i, run_case(c)
        return
    # spawn, not fork: a forked child would inherit whatever PyBullet/numba state the parent holds
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        pending: dict[Future[StressRun], int] = {}
        it = iter(enumerate(todo))
        try:
            for i, c in it:  # keep the pool exactly full, so a failure stops what has not started
                pending[pool.submit(run_case, c)] = i
                if len(pending) >= jobs:
                    break
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = pending.pop(fut)
                    yield i, fut.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        pending[pool.submit(run_case, nxt[1])] = nxt[0]
        finally:
            for fut in pending:
                fut.cancel()
