"""Moving people as data: each pedestrian walks a closed loop of waypoints at a constant speed.

The one motion model of the moving obstacles: the scenario suite samples them
(:mod:`navgym.scenarios.crowd`), both simulators move them with sim time (:mod:`navgym.sim.kinematic`,
:mod:`navgym.sim.backend`), and a scorer can ask where they were. It lives in ``worlds/`` because it is
world data that ``sim/`` and ``scenarios/`` both read, and neither may import the other.

:class:`PedestrianTable` packs a crowd into padded arrays once, so a simulator evaluates every walker at
once per call, in one compiled loop (a simulator asks every step: numpy's fancy indexing cost ~0.15 ms per
call for 6 walkers, a third of a kinematic step).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

PERSON_RADIUS_M = 0.25  # a person's footprint as a cylinder (shoulder width ~0.5 m)
SPEED_RANGE_MPS = (0.3, 1.2)  # slow stroll to brisk walk

__all__ = ["PERSON_RADIUS_M", "SPEED_RANGE_MPS", "Pedestrian", "PedestrianTable", "positions_at", "trajectories"]


@dataclass(frozen=True, eq=False)
class Pedestrian:
    """A closed loop through ``waypoints`` (K >= 2, (K, 2) [m]) walked at ``speed_mps``, ``phase_m`` along
    the loop at t = 0 (the loop closes from the last waypoint back to the first)."""

    waypoints: FloatArray
    speed_mps: float
    radius_m: float = PERSON_RADIUS_M
    phase_m: float = 0.0

    def __post_init__(self) -> None:
        wp = np.asarray(self.waypoints, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2 or not np.all(np.isfinite(wp)):
            raise ValueError(f"waypoints must be a finite (K >= 2, 2) array, got shape {wp.shape}")
        seg = np.linalg.norm(np.roll(wp, -1, axis=0) - wp, axis=1)
        if np.any(seg <= 0):
            raise ValueError("consecutive waypoints (and the last and the first) must differ")
        for name in ("speed_mps", "radius_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
                raise ValueError(f"{name} must be a real number, got {v!r}")
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not math.isfinite(self.phase_m):
            raise ValueError(f"phase_m must be finite, got {self.phase_m!r}")
        object.__setattr__(self, "waypoints", wp)

    @property
    def loop_length_m(self) -> float:
        return float(np.linalg.norm(np.roll(self.waypoints, -1, axis=0) - self.waypoints, axis=1).sum())

    @property
    def period_s(self) -> float:
        return self.loop_length_m / self.speed_mps


@numba.njit(cache=True)
def _positions_kernel(
    a: FloatArray,
    e: FloatArray,
    leg: FloatArray,
    cum_end: FloatArray,
    n_legs: NDArray[np.int64],
    loop: FloatArray,
    speed: FloatArray,
    phase: FloatArray,
    t: FloatArray,
) -> FloatArray:
    """(T, P, 2): walker p at time t[i] is ``s = (phase + speed t) mod loop`` along its loop, on the first leg
    whose end lies beyond s, ``(s - leg start) / leg length`` of the way along it."""
    n_t, n_p = t.shape[0], speed.shape[0]
    out = np.empty((n_t, n_p, 2))
    for i in range(n_t):
        for p in range(n_p):
            s = (phase[p] + speed[p] * t[i]) % loop[p]  # arc length along the loop (Python's mod: in [0, loop))
            k = 0
            while k < n_legs[p] - 1 and cum_end[p, k] <= s:
                k += 1
            f = (s - (cum_end[p, k] - leg[p, k])) / leg[p, k]
            out[i, p, 0] = a[p, k, 0] + f * e[p, k, 0]
            out[i, p, 1] = a[p, k, 1] + f * e[p, k, 1]
    return out


@dataclass(frozen=True, eq=False)
class PedestrianTable:
    """P pedestrians packed into arrays padded to the longest loop (Kmax legs): leg starts ``a`` and leg
    vectors ``e`` (P, Kmax, 2), cumulative arc length at each leg's end ``cum_end`` (P, Kmax; +inf on
    padding), loop lengths, speeds, phases and radii (P,). Build it with :meth:`of`."""

    pedestrians: tuple[Pedestrian, ...]
    a: FloatArray
    e: FloatArray
    leg_m: FloatArray
    cum_end: FloatArray
    n_legs: NDArray[np.int64]
    loop_m: FloatArray
    speed_mps: FloatArray
    phase_m: FloatArray
    radii_m: FloatArray

    @classmethod
    def of(cls, pedestrians: Sequence[Pedestrian]) -> PedestrianTable:
        """Pack ``pedestrians``; ValueError naming the first item that is not a :class:`Pedestrian`."""
        peds = tuple(pedestrians)
        for i, p in enumerate(peds):
            if not isinstance(p, Pedestrian):
                raise ValueError(f"pedestrians[{i}] must be a navgym Pedestrian, got {type(p).__name__}")
        n = len(peds)
        kmax = max((len(p.waypoints) for p in peds), default=1)
        a = np.zeros((n, kmax, 2))
        e = np.zeros((n, kmax, 2))
        leg = np.ones((n, kmax))  # padding: 1 m, never selected (its cum_end is inf)
        cum_end = np.full((n, kmax), np.inf)
        n_legs = np.zeros(n, dtype=np.int64)
        for i, p in enumerate(peds):
            wp = p.waypoints
            k = len(wp)
            a[i, :k] = wp
            e[i, :k] = np.roll(wp, -1, axis=0) - wp
            leg[i, :k] = np.linalg.norm(e[i, :k], axis=1)
            cum_end[i, :k] = np.cumsum(leg[i, :k])
            n_legs[i] = k
        loop = np.array([cum_end[i, n_legs[i] - 1] for i in range(n)], dtype=np.float64)
        return cls(
            peds,
            a,
            e,
            leg,
            cum_end,
            n_legs,
            loop,
            np.array([p.speed_mps for p in peds], dtype=np.float64),
            np.array([p.phase_m for p in peds], dtype=np.float64),
            np.array([p.radius_m for p in peds], dtype=np.float64),
        )

    def __len__(self) -> int:
        return len(self.pedestrians)

    def at_times(self, t_s: FloatArray) -> FloatArray:
        """(T, P, 2) centres of every pedestrian at each time of ``t_s`` (T,) [s], t = 0 the episode start."""
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(t)):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if len(self.pedestrians) == 0:
            return np.zeros((len(t), 0, 2))
        return _positions_kernel(  # type: ignore[no-any-return]
            self.a, self.e, self.leg_m, self.cum_end, self.n_legs, self.loop_m, self.speed_mps, self.phase_m, t
        )

    def at(self, t_s: float) -> FloatArray:
        """(P, 2) centres at ``t_s`` [s]."""
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        return self.at_times(np.array([float(t_s)]))[0]

    def cylinders_at(self, t_s: float) -> FloatArray:
        """(P, 3) cylinders (x, y, radius) at ``t_s`` [s], the form a ray caster reads."""
        return np.hstack([self.at(t_s), self.radii_m[:, None]])


def positions_at(pedestrians: Sequence[Pedestrian], t_s: float) -> FloatArray:
    """(P, 2) centres [m] of every pedestrian at time ``t_s`` [s] (t = 0: the episode start)."""
    if not math.isfinite(t_s):
        raise ValueError(f"t_s must be finite, got {t_s!r}")
    return PedestrianTable.of(pedestrians).at(t_s)


def trajectories(pedestrians: Sequence[Pedestrian], t_s: FloatArray) -> FloatArray:
    """(P, T, 2) centres of every pedestrian at each time of ``t_s`` (T,)."""
    return np.transpose(PedestrianTable.of(pedestrians).at_times(t_s), (1, 0, 2))
