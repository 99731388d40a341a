"""Detectors of real-robot faults the drivers alone cannot see, kept apart from the I/O so each rule is
tested on synthetic input. :class:`~navgym.real.backend.TurtleBot3Backend` feeds them every state read
and every revolution.

- :class:`TickGuard`: an OpenCR reboot (brown-out, USB power glitch) restarts ``millis`` and the wheel
  encoders at 0. An increment that the wheels cannot have made in the elapsed time, or an uptime that ran
  backwards (or further than the host clock), is rejected: the baseline is re-zeroed, nothing integrated.
- :class:`StallMonitor`: a wheel commanded to turn whose encoder stays still for more than ``timeout_s``
  (a jammed wheel, servo torque lost).
- :class:`BatteryMonitor`: the median of the last readings (a sag under load or one bad sample decides
  nothing) against the low-battery level and the cut-off.
- :class:`FrozenScanMonitor`: a lidar that sends one identical revolution again and again while odometry
  says the robot moves.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from navgym.constants import TICK_TO_RAD
from navgym.real.opencr_data import wrap_tick_delta

_UINT32 = 2**32


@dataclass(slots=True)
class FaultStats:
    """What the backend's detectors saw (also in every frame's ``extras``)."""

    reboots: int = 0
    stalls: int = 0
    frozen_scans: int = 0
    battery_low: bool = False
    log: list[str] = field(default_factory=list)

    def note(self, message: str) -> None:
        self.log.append(message)
        del self.log[:-50]


class TickGuard:
    """Wrap-safe tick increments that are physically possible; anything else is an OpenCR reboot."""

    def __init__(self, max_wheel_radps: float, slack_ticks: int = 64, clock_slack_s: float = 0.5) -> None:
        if not (math.isfinite(max_wheel_radps) and max_wheel_radps > 0):
            raise ValueError(f"max_wheel_radps must be a finite number > 0, got {max_wheel_radps}")
        if slack_ticks < 0 or not clock_slack_s >= 0:
            raise ValueError(f"slack_ticks and clock_slack_s must be >= 0, got {slack_ticks}, {clock_slack_s}")
        self.max_ticks_per_s = max_wheel_radps / TICK_TO_RAD
        self.slack_ticks = int(slack_ticks)
        self.clock_slack_s = float(clock_slack_s)
        self._request = 0.0
        self._millis = 0
        self._ticks = np.zeros(2, dtype=np.int64)

    def reset(self, stamp_s: float, millis: int, ticks: NDArray[np.int64], request_s: float | None = None) -> None:
        """Baseline: a read whose request went out at ``request_s`` (default ``stamp_s``)."""
        self._request = stamp_s if request_s is None else request_s
        self._millis, self._ticks = int(millis), np.asarray(ticks, dtype=np.int64).copy()

    def update(
        self, stamp_s: float, millis: int, ticks: NDArray[np.int64], request_s: float | None = None
    ) -> tuple[NDArray[np.int64], str | None]:
        """(increment to integrate, None) or (zeros, why this read is a reboot). The baseline always moves on.
        ``stamp_s``: host time the reply arrived; the board sampled both reads between the previous request
        and this reply, so that span bounds its uptime and wheel motion however late the host thread ran."""
        dt = max(0.0, stamp_s - self._request)
        board_ms = (int(millis) - self._millis) % _UINT32  # the uptime counter wraps after 49.7 days
        d = wrap_tick_delta(np.asarray(ticks, dtype=np.int64), self._ticks)
        why: str | None = None
        if board_ms > (dt + self.clock_slack_s) * 1000.0:
            why = f"board uptime went from {self._millis} ms to {int(millis)} ms in {dt:.3f} s of host time"
        else:
            limit = self.max_ticks_per_s * dt + self.slack_ticks  # the fastest wheel over the elapsed time
            if np.any(np.abs(d) > limit):
                why = f"tick increment {d.tolist()} in {dt:.3f} s exceeds what the wheels can do ({limit:.0f})"
        self.reset(stamp_s, millis, ticks, request_s)
        return (np.zeros(2, dtype=np.int64), why) if why else (d, None)


class StallMonitor:
    """Per wheel: commanded to turn, yet at most ``max_ticks`` of encoder motion for more than ``timeout_s``."""

    def __init__(self, timeout_s: float = 1.0, max_ticks: int = 2) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0) or max_ticks < 0:
            raise ValueError(f"need timeout_s > 0 and max_ticks >= 0, got {timeout_s}, {max_ticks}")
        self.timeout_s = float(timeout_s)
        self.max_ticks = int(max_ticks)
        self._since: list[float | None] = [None, None]
        self._moved = np.zeros(2, dtype=np.int64)

    def clear(self) -> None:
        self._since = [None, None]
        self._moved[:] = 0

    def update(
        self, t_start_s: float, t_s: float, commanded: NDArray[np.bool_], dticks: NDArray[np.int64]
    ) -> str | None:
        """One read interval [t_start_s, t_s] in which ``commanded`` wheels should turn. Returns what
        stalled once a commanded wheel moved <= max_ticks for more than ``timeout_s``."""
        stalled = []
        for i in range(2):
            if not commanded[i]:
                self._since[i], self._moved[i] = None, 0
                continue
            self._moved[i] += abs(int(dticks[i]))
            if self._moved[i] > self.max_ticks:  # it turns: a new window starts after this interval
                self._since[i], self._moved[i] = None, 0
                continue
            if self._since[i] is None:
                self._since[i] = t_start_s
            since = self._since[i]
            if since is not None and t_s - since > self.timeout_s:
                stalled.append(i)
        if not stalled:
            return None
        names = " and ".join(("left", "right")[i] for i in stalled)
        held = max(t_s - s for s in self._since if s is not None)
        return f"{names} wheel{'s' if len(stalled) == 2 else ''} did not turn for {held:.2f} s"


class BatteryMonitor:
    """Median of the last ``window`` battery readings against ``low_v`` (warn) and ``cutoff_v`` (refuse)."""

    def __init__(self, low_v: float, cutoff_v: float, window: int = 5) -> None:
        if not (0 < cutoff_v < low_v) or window < 1:
            raise ValueError(f"need 0 < cutoff_v < low_v and window >= 1, got {cutoff_v}, {low_v}, {window}")
        self.low_v, self.cutoff_v = float(low_v), float(cutoff_v)
        self._v: deque[float] = deque(maxlen=window)

    def update(self, volts: float) -> float:
        self._v.append(float(volts))
        return self.voltage_v

    @property
    def voltage_v(self) -> float:
        return float(np.median(self._v)) if self._v else math.nan

    @property
    def low(self) -> bool:
        return bool(self._v) and self.voltage_v < self.low_v

    @property
    def below_cutoff(self) -> bool:
        return bool(self._v) and self.voltage_v < self.cutoff_v


class FrozenScanMonitor:
    """Counts consecutive new revolutions identical to the previous one while the pose moved between them."""

    def __init__(self, steps: int, min_motion_m: float = 0.01, min_motion_rad: float = 0.02, min_valid: int = 10):
        if steps < 2:
            raise ValueError(f"steps must be >= 2 (one repeat can be chance), got {steps}")
        self.steps = int(steps)
        self.min_motion_m, self.min_motion_rad, self.min_valid = min_motion_m, min_motion_rad, min_valid
        self._ranges: NDArray[np.float32] | None = None
        self._valid: NDArray[np.bool_] | None = None
        self._pose = np.zeros(3)
        self._seq = -1
        self.count = 0

    def clear(self) -> None:
        self._ranges, self._valid, self._seq, self.count = None, None, -1, 0

    def update(
        self, seq: int, ranges: NDArray[np.float32], valid: NDArray[np.bool_], pose: NDArray[np.float64]
    ) -> bool:
        """True once ``steps`` revolutions in a row repeated the previous one with the robot moving."""
        if seq == self._seq:
            return self.count >= self.steps
        same = (
            self._ranges is not None
            and self._valid is not None
            and int(np.count_nonzero(valid)) >= self.min_valid
            and np.array_equal(ranges, self._ranges)
            and np.array_equal(valid, self._valid)
        )
        self._seq = seq
        if not same:
            self._ranges, self._valid, self._pose, self.count = ranges.copy(), valid.copy(), pose.copy(), 0
            return False
        dth = abs(math.remainder(float(pose[2] - self._pose[2]), math.tau))
        if math.hypot(pose[0] - self._pose[0], pose[1] - self._pose[1]) >= self.min_motion_m or (
            dth >= self.min_motion_rad
        ):
            self.count += 1
            self._pose = pose.copy()
        return self.count >= self.steps
