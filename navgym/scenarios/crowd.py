"""Moving people as data: each pedestrian walks a closed loop of seeded waypoints at a constant speed.

The simulators do not render moving obstacles yet; this module defines them and the pure function
:func:`positions_at` (and :func:`world_at`, the static world plus every pedestrian as a cylinder at time
``t``) that a simulator or a scorer can call each step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from navgym.scenarios.paths import segment_clearance_m
from navgym.worlds.world import FloatArray, World

PERSON_RADIUS_M = 0.25  # a person's footprint as a cylinder (shoulder width ~0.5 m)
SPEED_RANGE_MPS = (0.3, 1.2)  # slow stroll to brisk walk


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


def _position(p: Pedestrian, t_s: FloatArray) -> FloatArray:
    """(T, 2) positions of one pedestrian at times ``t_s`` (T,)."""
    wp = p.waypoints
    nxt = np.roll(wp, -1, axis=0)
    seg = np.linalg.norm(nxt - wp, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.mod(p.phase_m + p.speed_mps * t_s, cum[-1])  # arc length along the loop
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    f = (s - cum[k]) / seg[k]
    return wp[k] + f[:, None] * (nxt[k] - wp[k])


def positions_at(pedestrians: Sequence[Pedestrian], t_s: float) -> FloatArray:
    """(P, 2) centres [m] of every pedestrian at time ``t_s`` [s] (t = 0: the episode start)."""
    if not math.isfinite(t_s):
        raise ValueError(f"t_s must be finite, got {t_s!r}")
    t = np.array([float(t_s)])
    return np.array([_position(p, t)[0] for p in pedestrians]).reshape(-1, 2)


def trajectories(pedestrians: Sequence[Pedestrian], t_s: FloatArray) -> FloatArray:
    """(P, T, 2) centres of every pedestrian at each time of ``t_s`` (T,)."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise ValueError("t_s must be finite")
    return np.array([_position(p, t) for p in pedestrians]).reshape(len(pedestrians), len(t), 2)


def world_at(world: World, pedestrians: Sequence[Pedestrian], t_s: float) -> World:
    """``world`` with every pedestrian added as a cylinder at its position at ``t_s``."""
    xy = positions_at(pedestrians, t_s)
    r = np.array([p.radius_m for p in pedestrians]).reshape(-1, 1)
    cyl = np.vstack([world.cylinders, np.hstack([xy, r])]) if len(xy) else world.cylinders
    return dataclasses.replace(world, cylinders=cyl)


def sample_pedestrians(
    world: World,
    rng: np.random.Generator,
    n: int,
    keep_clear_xy: Sequence[FloatArray] = (),
    keep_clear_m: float = 1.0,
) -> tuple[Pedestrian, ...]:
    """``n`` pedestrians on loops of 3-5 waypoints whose every leg keeps ``radius + 0.05`` m from the static
    world, speeds uniform in SPEED_RANGE_MPS, random phase; at t = 0 each is at least ``keep_clear_m`` from
    the points ``keep_clear_xy`` (the robot's start). Fewer than ``n`` when the room cannot hold them."""
    xmin, ymin, xmax, ymax = world.bounds
    need = PERSON_RADIUS_M + 0.05
    out: list[Pedestrian] = []
    clear = [np.asarray(c, dtype=np.float64)[:2] for c in keep_clear_xy]
    for _ in range(n):
        for _try in range(30):
            k = int(rng.integers(3, 6))
            wp = np.column_stack([rng.uniform(xmin + need, xmax - need, k), rng.uniform(ymin + need, ymax - need, k)])
            if np.any(world.clearance(wp) < need):
                continue
            legs = zip(wp, np.roll(wp, -1, axis=0), strict=True)
            if any(np.hypot(*(b - a)) < 0.5 or segment_clearance_m(world, a, b) < need for a, b in legs):
                continue
            p = Pedestrian(wp, float(rng.uniform(*SPEED_RANGE_MPS)), PERSON_RADIUS_M, 0.0)
            p = dataclasses.replace(p, phase_m=float(rng.uniform(0.0, p.loop_length_m)))
            at0 = positions_at([p], 0.0)[0]
            if any(np.hypot(*(at0 - c)) < keep_clear_m for c in clear):
                continue
            out.append(p)
            break
    return tuple(out)
