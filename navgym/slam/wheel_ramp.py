"""The robot's motion inside one control period, for de-skewing the scan taken over it.

The wheel controllers (both simulators, and the OpenCR's profile acceleration on the robot) move each
wheel's rate from where it was to its new setpoint with a bounded acceleration a, then hold it. A scan's
beams are measured over the period, so interpolating the pose linearly between the period's end points
(constant velocity) misplaces the beams measured while a wheel was still ramping: a change from +1 to
-1 rad/s of yaw rate takes 64 ms at the TurtleBot3's limit (2.5 m/s^2 at the rim) and leaves heading
errors of up to 0.045 rad mid-scan. Per wheel, from its rate w0 at the start of the period and its mean
rate m = dphi / T over it (the encoders), a ramp at a from w0 to w1 lasting tau = |w1 - w0| / a <= T has

    m = w0 + d - d |d| / (2 a T),     d = w1 - w0,

so d = sign(D) a T (1 - sqrt(1 - 2 |D| / (a T))) with D = m - w0 when |D| <= a T / 2 (the smaller root:
the ramp ends within the period); a larger D (the start rate was misjudged, or the limit is not the
robot's) is taken as a constant acceleration over the whole period, d = 2 D. The wheel angles over the
period follow, and the poses by arc odometry (eq. 3.19-3.21). w1 is the next period's w0; the error of a
misjudged w0 shrinks from one period to the next (dw1/dw0 = -|D| / (a T), below 1/2 in magnitude).
With a = 0 the rates are constant over the period (the linear interpolation).
"""

from __future__ import annotations

import math

import numpy as np

from navgym.geometry import FloatArray, wrap_angle
from navgym.slam.motion import motion_model_many, twist_jacobian

__all__ = ["intra_step_poses", "ramp_wheel_angles"]


def ramp_wheel_angles(
    w0_radps: FloatArray, dphi_rad: FloatArray, period_s: float, accel_radps2: float, times_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Wheel angle increments (K, 2) at ``times_s`` (K,) in [0, period] since the period's start, and each
    wheel's rate at its end (2,), for start rates ``w0_radps`` and increments ``dphi_rad`` over the period
    (see the module docstring)."""
    if not (math.isfinite(period_s) and period_s > 0.0 and math.isfinite(accel_radps2) and accel_radps2 >= 0.0):
        raise ValueError(f"need period_s > 0 and accel_radps2 >= 0, got {period_s}, {accel_radps2}")
    t = np.clip(np.asarray(times_s, dtype=np.float64), 0.0, period_s)
    w0 = np.asarray(w0_radps, dtype=np.float64).reshape(2)
    m = np.asarray(dphi_rad, dtype=np.float64).reshape(2) / period_s
    out = np.empty((t.size, 2))
    w1 = np.empty(2)
    for j in range(2):
        if accel_radps2 == 0.0:
            out[:, j], w1[j] = m[j] * t, m[j]
            continue
        big_d = m[j] - w0[j]
        if abs(big_d) <= 0.5 * accel_radps2 * period_s:
            frac = max(0.0, 1.0 - 2.0 * abs(big_d) / (accel_radps2 * period_s))
            d = math.copysign(accel_radps2 * period_s * (1.0 - math.sqrt(frac)), big_d)
            tau, acc = abs(d) / accel_radps2, math.copysign(accel_radps2, d)
        else:
            d = 2.0 * big_d
            tau, acc = period_s, d / period_s
        w1[j] = w0[j] + d
        tt = np.minimum(t, tau)
        out[:, j] = w0[j] * tt + 0.5 * acc * tt * tt + w1[j] * (t - tt)
    return out, w1


def intra_step_poses(
    pose_start: FloatArray,
    pose_end: FloatArray,
    dphi_rad: FloatArray,
    w0_radps: FloatArray,
    period_s: float,
    accel_radps2: float,
    wheel_radius_m: float,
    half_track_m: float,
    n_samples: int = 8,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(times since the period's start (n+1,), poses (n+1, 3), wheel rates at its end (2,)): the ramped
    wheel motion (:func:`ramp_wheel_angles`) by arc odometry from ``pose_start``, with the difference between
    its end and ``pose_end`` (the filter's prediction, which may fuse the gyro) spread linearly in time,
    so the samples run exactly from ``pose_start`` to ``pose_end``."""
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1, got {n_samples}")
    ts = np.linspace(0.0, period_s, n_samples + 1)
    phis, w1 = ramp_wheel_angles(w0_radps, dphi_rad, period_s, accel_radps2, ts)
    start = np.asarray(pose_start, dtype=np.float64)
    poses = motion_model_many(start, phis @ twist_jacobian(wheel_radius_m, half_track_m).T)  # eq. 3.19-3.21
    corr = np.asarray(pose_end, dtype=np.float64) - poses[-1]
    corr[2] = float(wrap_angle(corr[2]))
    poses += (ts / period_s)[:, None] * corr[None, :]
    poses[:, 2] = wrap_angle(poses[:, 2])
    return ts, poses, w1
