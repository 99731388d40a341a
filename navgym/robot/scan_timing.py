"""When each beam of a revolution was measured, and where the robot was then (split from
:mod:`navgym.robot.sensing_models`, which re-exports ``beam_times`` and ``PoseTrack``).

:func:`beam_times` gives the acquisition time of every beam of an LDS-01 revolution; :class:`PoseTrack` keeps
the true pose track of the last revolutions and interpolates it along constant-twist SE(2) geodesics, so a
simulator casts each beam from the pose at its own time (the skew a rotating lidar sees while driving).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_SCAN_PERIOD_S

__all__ = ["PoseTrack", "beam_times"]

FloatArray = NDArray[np.float64]


def beam_times(t_end_s: float, beams: int, period_s: float = LIDAR_SCAN_PERIOD_S) -> FloatArray:
    """Acquisition time of each beam of a revolution stamped ``t_end_s``: device sample n = B - 1 - i
    (beam i) at t_end - T + (n + 0.5) T / B, as ``navgym.real.backend.deskew_scan`` assumes."""
    n = beams - 1 - np.arange(beams)
    return t_end_s - period_s + (n + 0.5) * period_s / beams


@numba.njit(cache=True)
def _s_c(w: float) -> tuple[float, float]:
    """sin(w)/w and (1 - cos(w))/w, by series near 0."""
    if abs(w) < 1e-6:
        return 1.0 - w * w / 6.0, 0.5 * w
    return math.sin(w) / w, (1.0 - math.cos(w)) / w


@numba.njit(cache=True)
def _interp_kernel(track: FloatArray, times: FloatArray) -> FloatArray:
    """Poses at ``times`` on the constant-twist SE(2) geodesics between the samples of ``track`` (K >= 2
    rows of t, x, y, theta; t increasing): for the segment k-1 -> k, rho = V(w)^-1 (p0^-1 (+) p1) is its
    SE(2) log, and p0 (+) exp(f (rho, w)) the pose a fraction f of the way along it."""
    nk = track.shape[0]
    out = np.empty((times.shape[0], 3))
    seg = -1
    x0 = y0 = th0 = c0 = s0 = rx = ry = w = t0 = dt = 0.0
    for i in range(times.shape[0]):
        t = times[i]
        lo, hi = 1, nk - 1  # the first k in [1, nk - 1] with track[k, 0] > t (else nk - 1)
        while lo < hi:
            mid = (lo + hi) // 2
            if track[mid, 0] > t:
                hi = mid
            else:
                lo = mid + 1
        k = lo
        if k != seg:  # the log of segment k-1 -> k, once per segment
            seg = k
            t0, dt = track[k - 1, 0], max(track[k, 0] - track[k - 1, 0], 1e-12)
            x0, y0, th0 = track[k - 1, 1], track[k - 1, 2], track[k - 1, 3]
            c0, s0 = math.cos(th0), math.sin(th0)
            gx, gy = track[k, 1] - x0, track[k, 2] - y0
            bx, by = c0 * gx + s0 * gy, -s0 * gx + c0 * gy  # p0^-1 (+) p1: translation in p0's frame
            w = (track[k, 3] - th0 + math.pi) % (2.0 * math.pi) - math.pi
            s, c = _s_c(w)
            det = s * s + c * c
            rx, ry = (s * bx + c * by) / det, (-c * bx + s * by) / det
        f = min(max((t - t0) / dt, 0.0), 1.0)
        sf, cf = _s_c(f * w)
        qx, qy = f * (sf * rx - cf * ry), f * (cf * rx + sf * ry)  # V(f w) f rho (SE(2) exp)
        out[i, 0] = x0 + c0 * qx - s0 * qy
        out[i, 1] = y0 + s0 * qx + c0 * qy
        out[i, 2] = th0 + f * w
    return out


class PoseTrack:
    """Poses (x, y, theta) at increasing times; :meth:`at` interpolates along the constant-twist SE(2)
    geodesic between neighbouring samples (exact for a diff-drive whose wheel rates are constant
    between samples, as the kinematic integrator's pieces are). Samples older than ``keep_s`` before
    the newest (but the last one before that) are dropped. Rows live in one preallocated buffer."""

    def __init__(self, keep_s: float = 2.0 * LIDAR_SCAN_PERIOD_S, capacity: int = 1024) -> None:
        self.keep_s = float(keep_s)
        self._buf = np.zeros((capacity, 4))  # t, x, y, theta
        self._lo = 0
        self._n = 0

    def reset(self, t_s: float, pose: FloatArray) -> None:
        self._buf[0, 0] = float(t_s)
        self._buf[0, 1:] = np.asarray(pose, dtype=np.float64).reshape(3)
        self._lo, self._n = 0, 1

    def extend(self, t_s: FloatArray, poses: FloatArray) -> None:
        """Append samples (times after the newest one; samples at or after the first new time are replaced)."""
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        m = len(t)
        if m == 0:
            return
        while self._n > self._lo and self._buf[self._n - 1, 0] >= t[0]:
            self._n -= 1
        if self._n + m > len(self._buf):  # compact the live rows to the front (or grow)
            live = self._buf[self._lo : self._n].copy()
            if len(live) + m > len(self._buf):
                self._buf = np.zeros((2 * (len(live) + m), 4))
            self._buf[: len(live)] = live
            self._lo, self._n = 0, len(live)
        self._buf[self._n : self._n + m, 0] = t
        self._buf[self._n : self._n + m, 1:] = p
        self._n += m
        times = self._buf[self._lo : self._n, 0]
        self._lo += max(int(np.searchsorted(times, times[-1] - self.keep_s, side="right")) - 1, 0)

    @property
    def times(self) -> FloatArray:
        return self._buf[self._lo : self._n, 0].copy()

    def at(self, times_s: FloatArray) -> FloatArray:
        """(B, 3) poses at ``times_s``; times outside the track take its first / last pose."""
        t = np.ascontiguousarray(times_s, dtype=np.float64).reshape(-1)
        if self._n == 0:
            raise RuntimeError("PoseTrack.at() before reset()")
        if self._n - self._lo == 1:
            return np.broadcast_to(self._buf[self._lo, 1:], (len(t), 3)).copy()
        return _interp_kernel(self._buf[self._lo : self._n], t)  # type: ignore[no-any-return]
