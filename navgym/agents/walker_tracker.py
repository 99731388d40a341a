"""Moving obstacles from consecutive scans, for the planner agent's local layer: person-sized clusters of
returns tracked from scan to scan with a constant-velocity model, and their predicted positions over the
next seconds, which the agent marks into its planning costmap like scan returns (so it plans behind a
walker, or out of its way, instead of into the place it is about to occupy).

Clusters: returns in beam order split where consecutive points are more than ``split_gap_m`` apart (the
first and last cluster joined when they meet across beam 0); a cluster whose bounding box diagonal is at
most ``max_extent_m`` is a candidate (a wall fragment seen through a gap can be one; it does not move, so it
is never predicted). Association: each track's predicted centroid to the nearest unclaimed candidate
within ``gate_m``; velocity v <- alpha * (displacement / dt) + (1 - alpha) * v. A track predicts once seen
in ``min_hits`` consecutive scans and faster than ``min_speed_mps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["Track", "WalkerTracker", "clusters"]


def clusters(pts_xy: FloatArray, split_gap_m: float, max_extent_m: float) -> FloatArray:
    """Centroids (C, 2) of the small clusters of ``pts_xy`` (K, 2), points in beam order (see module doc)."""
    p = np.asarray(pts_xy, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return np.zeros((0, 2))
    gap = np.hypot(*np.diff(p, axis=0).T) > split_gap_m
    starts = np.concatenate([[0], np.nonzero(gap)[0] + 1])
    ends = np.concatenate([starts[1:], [len(p)]])
    groups = [np.arange(a, b) for a, b in zip(starts, ends, strict=True)]
    if len(groups) > 1 and math.hypot(*(p[0] - p[-1])) <= split_gap_m:  # one cluster across beam 0
        groups[0] = np.concatenate([groups[-1], groups[0]])
        groups.pop()
    out = [p[g].mean(axis=0) for g in groups if len(g) >= 2 and math.hypot(*np.ptp(p[g], axis=0)) <= max_extent_m]
    return np.array(out).reshape(-1, 2)


@dataclass(slots=True)
class Track:
    """One tracked cluster: centroid ``xy`` [m], velocity ``v`` [m/s], consecutive ``hits``."""

    xy: FloatArray
    v: FloatArray
    hits: int = 1


class WalkerTracker:
    """Tracks small clusters between scans ``dt_s`` apart; :meth:`predicted` gives where the moving ones
    will be."""

    def __init__(
        self,
        dt_s: float = 0.2,
        *,
        split_gap_m: float = 0.2,
        max_extent_m: float = 0.8,
        gate_m: float = 0.5,
        alpha: float = 0.5,
        min_hits: int = 3,
        min_speed_mps: float = 0.25,
    ) -> None:
        for name, v in (("dt_s", dt_s), ("split_gap_m", split_gap_m), ("max_extent_m", max_extent_m)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(gate_m) and gate_m > 0) or not 0 < alpha <= 1 or min_hits < 1 or min_speed_mps < 0:
            raise ValueError(
                f"need gate_m > 0, 0 < alpha <= 1, min_hits >= 1, min_speed_mps >= 0; got {gate_m}, {alpha}, "
                f"{min_hits}, {min_speed_mps}"
            )
        self.dt_s, self.split_gap_m, self.max_extent_m = float(dt_s), float(split_gap_m), float(max_extent_m)
        self.gate_m, self.alpha, self.min_hits, self.min_speed_mps = (
            float(gate_m),
            float(alpha),
            min_hits,
            min_speed_mps,
        )
        self.tracks: list[Track] = []

    def reset(self) -> None:
        self.tracks = []

    def update(self, pts_xy: FloatArray) -> None:
        """One scan's returns (K, 2), world frame, beam order."""
        cand = clusters(pts_xy, self.split_gap_m, self.max_extent_m)
        free = np.ones(len(cand), dtype=bool)
        kept: list[Track] = []
        for t in self.tracks:
            if not free.any():
                break
            guess = t.xy + t.v * self.dt_s
            d = np.where(free, np.hypot(cand[:, 0] - guess[0], cand[:, 1] - guess[1]), np.inf)
            j = int(np.argmin(d))
            if d[j] > self.gate_m:
                continue  # not seen this scan: dropped
            free[j] = False
            v_meas = (cand[j] - t.xy) / self.dt_s
            kept.append(Track(cand[j].copy(), self.alpha * v_meas + (1 - self.alpha) * t.v, t.hits + 1))
        kept += [Track(c.copy(), np.zeros(2)) for c in cand[free]]
        self.tracks = kept

    def moving(self) -> list[Track]:
        """Tracks confirmed (``min_hits``) and faster than ``min_speed_mps``."""
        return [t for t in self.tracks if t.hits >= self.min_hits and float(np.hypot(*t.v)) >= self.min_speed_mps]

    def predicted(self, horizon_s: float, step_s: float = 0.2) -> FloatArray:
        """(M, 2) centroids of every moving track at 0, step_s, ..., horizon_s from now (constant velocity)."""
        tau = np.arange(0.0, horizon_s + 1e-9, step_s)
        m = self.moving()
        if not m:
            return np.zeros((0, 2))
        xy = np.array([t.xy for t in m])
        v = np.array([t.v for t in m])
        return (xy[:, None, :] + v[:, None, :] * tau[None, :, None]).reshape(-1, 2)
