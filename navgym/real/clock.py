"""Clocks the drivers, the backend and the emulators share, so tests can run faster than real time.

``MonotonicClock`` is wall time. ``ScaledClock(rate)`` runs ``rate`` times faster than the wall:
everything on the same clock (control period, 100 ms heartbeat, 500 ms firmware watchdog, 300 rpm
lidar) keeps its relative timing while the test takes ``1/rate`` of the wall time.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on this clock (monotonic)."""
        ...

    def sleep(self, duration_s: float) -> None:
        """Block for ``duration_s`` of this clock's time."""
        ...

    def wait(self, event: threading.Event, duration_s: float) -> bool:
        """``event.wait`` for ``duration_s`` of this clock's time; True if the event was set."""
        ...


class ScaledClock:
    """Monotonic time scaled by ``rate`` (1.0 = real time)."""

    def __init__(self, rate: float = 1.0, *, epoch_s: float | None = None) -> None:
        """``epoch_s``: the ``time.monotonic()`` reading at which this clock reads 0 (default: now). The
        monotonic clock is system-wide, so processes given the same ``rate`` and ``epoch_s`` share one clock
        (an emulator in a child process, the backend in its parent)."""
        if not (rate > 0 and rate < 1e3):
            raise ValueError(f"rate must be in (0, 1000), got {rate}")
        if epoch_s is not None and not (math.isfinite(epoch_s) and epoch_s <= time.monotonic()):
            raise ValueError(f"epoch_s must be a finite time.monotonic() reading not in the future, got {epoch_s}")
        self.rate = float(rate)
        self._t0 = time.monotonic() if epoch_s is None else float(epoch_s)

    @property
    def epoch_s(self) -> float:
        """The ``time.monotonic()`` reading at which this clock read 0."""
        return self._t0

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.rate

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s / self.rate)

    def sleep_until(self, t: float) -> None:
        self.sleep(t - self.now())

    def wait(self, event: threading.Event, duration_s: float) -> bool:
        return event.wait(max(duration_s, 0.0) / self.rate)


class MonotonicClock(ScaledClock):
    """Real (wall) time."""

    def __init__(self) -> None:
        super().__init__(1.0)


def sleep_until(clock: Clock, t: float) -> None:
    """Sleep until ``clock.now() >= t``."""
    clock.sleep(t - clock.now())
