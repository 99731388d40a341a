"""The blackout test (issue 11): a long stretch with no scan, then the map seen again.

The scripted tour is driven on ground truth (so the robot keeps moving through the blackout instead of
steering into a wall on dead reckoning), while the SLAM pipeline gets frames whose scans have no returns
between ``before_s`` and ``before_s + blackout_s``: no landmark and no scan-match update, odometry only.
Afterwards it re-observes the map it built before. Judged (GROUND TRUTH, scoring only): no duplicate map
(landmarks matched to the true pillars, duplicates and spurious ones counted as in the stress matrix),
and either the pose error falls back under ``recovered_m`` within ``recover_within_s`` after the scans
return, or the lost flag was raised.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from navgym.constants import LIDAR_SCAN_PERIOD_S
from navgym.eval.metrics import landmark_score
from navgym.eval.tour import WaypointFollower, tour_goal, tour_waypoints
from navgym.robot.backend import RobotBackend, SensorFrame, Twist

__all__ = ["BlackoutResult", "BlindBackend", "run_blackout"]


class BlindBackend:
    """A backend whose frames carry no lidar return (scan 0, valid False) while ``start_s <= t - t_reset <
    start_s + duration_s``; everything else (odometry, ground truth, collisions) passes through."""

    def __init__(self, inner: RobotBackend, start_s: float, duration_s: float) -> None:
        for name, v in (("start_s", start_s), ("duration_s", duration_s)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        self.inner = inner
        self.start_s, self.duration_s = float(start_s), float(duration_s)
        self._t0 = 0.0
        self.blind_frames = 0

    @property
    def has_ground_truth(self) -> bool:
        return self.inner.has_ground_truth

    @property
    def world(self) -> Any:
        return self.inner.world

    def __getattr__(self, name: str) -> Any:  # world_true, sensing_truth, ... of the simulator
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def blind_at(self, stamp_s: float) -> bool:
        t = stamp_s - self._t0
        return self.start_s <= t < self.start_s + self.duration_s

    def _mask(self, frame: SensorFrame) -> SensorFrame:
        if not self.blind_at(frame.stamp_s):
            return frame
        self.blind_frames += 1
        return dataclasses.replace(frame, scan=np.zeros_like(frame.scan), valid=np.zeros_like(frame.valid))

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame:
        frame = self.inner.reset(seed=seed, options=options)
        self._t0 = frame.stamp_s
        self.blind_frames = 0
        return self._mask(frame)

    def step(self, cmd: Twist, duration_s: float) -> SensorFrame:
        return self._mask(self.inner.step(cmd, duration_s))

    def stop(self) -> None:
        self.inner.stop()

    def close(self) -> None:
        self.inner.close()


@dataclass(frozen=True, slots=True)
class BlackoutResult:
    """One blackout run. Errors are position errors of the SLAM estimate [m] (ground truth, scoring)."""

    seed: int
    world: str
    backend: str
    blackout_s: float
    error_before_m: float  # at the start of the blackout
    error_end_blackout_m: float  # when the scans return
    error_final_m: float
    recovered_after_s: float  # first time after the blackout with error < recovered_m for 5 s (inf: never)
    lost_raised: bool  # the lost flag was up at some step from the blackout's start on
    relocalisations: int
    landmarks: int  # confirmed at the end
    duplicates: int
    spurious: int
    collided: bool

    def passed(self, recover_within_s: float = 30.0) -> bool:
        """No duplicate or spurious landmark, no collision, and re-localised in time (``recovered_after_s``,
        measured against run_blackout's ``recovered_m``) or flagged lost."""
        no_dup = self.duplicates == 0 and self.spurious == 0
        return no_dup and not self.collided and (self.recovered_after_s <= recover_within_s or self.lost_raised)


def run_blackout(
    seed: int,
    *,
    world: str = "turtlebot3_world",
    backend: str = "kinematic",
    before_s: float = 60.0,
    blackout_s: float = 600.0,
    after_s: float = 60.0,
    recovered_m: float = 0.05,
    progress: Callable[[int], None] | None = None,
    **env_kwargs: Any,
) -> BlackoutResult:
    """Drive the tour of ``world`` on ground truth for ``before_s + blackout_s + after_s`` seconds with the
    scans blanked during the blackout; ``env_kwargs`` (e.g. ``sensing``) go to the backend and the env."""
    from navgym.envs.slam_wrapper import make_ekf_nav  # the env stack is imported only when a run starts
    from navgym.sim.factory import make_backend
    from navgym.worlds import make_world

    w = make_world(world)
    backend_kw = {k: env_kwargs.pop(k) for k in ("sensing", "lidar", "odometry") if k in env_kwargs}
    blind = BlindBackend(make_backend(backend, w, **backend_kw), before_s, blackout_s)
    try:
        env = make_ekf_nav(backend=blind, world=w, **env_kwargs)
    except BaseException:
        blind.close()
        raise
    try:
        _, info = env.reset(seed=seed, options={"start": tuple(w.default_start), "goal": tour_goal(world, w)})
        follower = WaypointFollower(tour_waypoints(world))
        follower.reset(np.asarray(info["pose_true"]))
        dt = LIDAR_SCAN_PERIOD_S
        n = round((before_s + blackout_s + after_s) / dt)
        t_end_blind = before_s + blackout_s
        err, lost, reloc, t = [], [], 0, []
        collided = False
        for k in range(n):
            _obs, _, terminated, truncated, info = env.step(follower.act(np.asarray(info["pose_true"])))
            tk = (k + 1) * dt
            t.append(tk)
            err.append(float(np.hypot(*(np.asarray(info["pose_est"])[:2] - np.asarray(info["pose_true"])[:2]))))
            lost.append(bool(info.get("lost", False)) and tk >= before_s)
            reloc += "relocalisation" in info.get("pose_sources", ())
            if progress is not None:
                progress(1)
            if terminated or truncated:  # a collision (or the estimate drifting onto the env's goal) ends it
                collided = bool(info.get("collision", False))
                break
        ta, ea = np.array(t), np.array(err)
        after = ta >= t_end_blind
        recovered = math.inf
        hold = round(5.0 / dt)
        ok = ea < recovered_m
        for i in np.flatnonzero(after & ok):
            if np.all(ok[i : i + hold]) and i + hold <= len(ok):
                recovered = float(ta[i] - t_end_blind)
                break
        truth = env.get_wrapper_attr("backend").world_true
        lm = landmark_score(env.get_wrapper_attr("landmarks"), truth.cylinders[:, :2])

        def at(time_s: float) -> float:
            i = int(np.searchsorted(ta, time_s))
            return float(ea[min(i, len(ea) - 1)]) if len(ea) else math.nan

        return BlackoutResult(
            seed=seed,
            world=world,
            backend=backend,
            blackout_s=blackout_s,
            error_before_m=at(before_s),
            error_end_blackout_m=at(t_end_blind),
            error_final_m=float(ea[-1]) if len(ea) else math.nan,
            recovered_after_s=recovered,
            lost_raised=bool(np.any(lost)),
            relocalisations=reloc,
            landmarks=len(env.get_wrapper_attr("landmarks")),
            duplicates=lm.duplicates,
            spurious=lm.spurious,
            collided=collided,
        )
    finally:
        env.close()


def blackout_report(
    seeds: int,
    blackout_min: float,
    *,
    first_seed: int = 0,
    backend: str = "kinematic",
    world: str = "turtlebot3_world",
    **env_kwargs: Any,
) -> tuple[str, bool]:
    """Markdown table of ``seeds`` blackout runs (``blackout_min`` minutes without scans, 1 minute before and
    after) and whether every run passed (:meth:`BlackoutResult.passed`)."""
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    if not (math.isfinite(blackout_min) and blackout_min > 0):
        raise ValueError(f"blackout minutes must be finite and > 0, got {blackout_min!r}")
    rows = [
        "| seed | error at blackout start / end [m] | final error [m] | re-localised after [s] | lost flag | "
        "re-localisations | landmarks (dup, spur) | collided | passed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    env_kwargs.pop("progress", None)  # the CLI's progress flag: a run is minutes of simulated time, not shown
    ok = True
    for s in range(first_seed, first_seed + seeds):
        r = run_blackout(s, world=world, backend=backend, blackout_s=60.0 * blackout_min, **dict(env_kwargs))
        ok &= r.passed()
        rows.append(
            f"| {s} | {r.error_before_m:.3f} / {r.error_end_blackout_m:.3f} | {r.error_final_m:.3f} | "
            f"{r.recovered_after_s:.1f} | {'raised' if r.lost_raised else 'no'} | {r.relocalisations} | "
            f"{r.landmarks} ({r.duplicates}, {r.spurious}) | {r.collided} | {r.passed()} |"
        )
    head = (
        f"Blackout: {blackout_min:g} min without scans on the {world} tour ({backend}), driven on ground truth; "
        "passed = no duplicate or spurious landmark and (error < 0.05 m within 30 s after the scans return, "
        "or the lost flag raised)."
    )
    return head + "\n\n" + "\n".join(rows) + "\n", ok
