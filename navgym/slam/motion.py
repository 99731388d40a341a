"""Differential-drive odometry model g(x, u) and its Jacobians (design document eq. 3.13-3.22).

Pipeline: encoder tick increments -> wheel angle increments dphi = (dphi_l, dphi_r) [rad] -> body
twist integrated over the step u = V_b dt = (dtheta, dx) by the forward kinematics (eq. 3.19) -> new
pose by the exact arc (eq. 3.21), which tends to the straight line (eq. 3.20) as dtheta -> 0.

The arc is written with the two smooth functions s(w) = sin(w)/w and c(w) = (1 - cos(w))/w:

    g_x = x + dx (cos(theta) s(w) - sin(theta) c(w))
    g_y = y + dx (sin(theta) s(w) + cos(theta) c(w))
    g_theta = wrap(theta + w)

which is algebraically eq. 3.21 for w != 0 and exactly eq. 3.20 at w = 0 (s = 1, c = 0). Near zero s
and c are evaluated by their Taylor series, so g and every Jacobian are smooth through w = 0: there is
no threshold at which the estimate or its covariance jumps.

Process noise lives in wheel space (each wheel's increment is perturbed independently) and is mapped
into the state by the Jacobian with respect to the wheel increments, W = dg/du du/dphi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from navgym.constants import HALF_TRACK_M, TICK_TO_RAD, WHEEL_RADIUS_M
from navgym.geometry import FloatArray

__all__ = [
    "MotionNoiseConfig",
    "arc_pose",
    "body_twist",
    "dead_reckon",
    "motion_jacobian",
    "motion_jacobian_control",
    "motion_jacobian_wheels",
    "motion_model",
    "motion_model_many",
    "ticks_to_wheel_increments",
    "twist_jacobian",
    "wheel_process_noise",
    "wrap_scalar",
]

# Below this |w| the series of s(w), c(w) and their derivatives are used; the truncation error of the
# series (terms up to w^5) is below 1e-22 there, far under float64 resolution of the closed forms.
_SERIES_BELOW_RAD = 1e-3
TWO_PI = 2.0 * math.pi


def wrap_scalar(a: float) -> float:
    """navgym.geometry.wrap_angle for one float, to (-pi, pi]; math.remainder is exact, -pi maps to pi."""
    r = math.remainder(a, TWO_PI)
    return r + TWO_PI if r <= -math.pi else r


@dataclass(frozen=True, slots=True)
class MotionNoiseConfig:
    """Wheel-space process noise: each wheel's increment error is zero-mean Gaussian with variance

        var_i = (wheel_noise_frac * |dphi_i|)^2 + wheel_noise_var_per_rad * |dphi_i| + wheel_noise_floor_rad^2

    ``wheel_noise_frac``: 1-sigma relative error per step (slip; the simulators' ``slip_std``).
    ``wheel_noise_var_per_rad`` [rad^2 per rad turned]: a random-walk term whose variance grows with
    the distance the wheel turned independent of the step length. ``wheel_noise_floor_rad``: 1-sigma
    floor (tick quantisation, unmodelled jitter) so a standing robot keeps a positive-definite Q.
    """

    wheel_noise_frac: float = 0.02
    wheel_noise_floor_rad: float = TICK_TO_RAD
    wheel_noise_var_per_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("wheel_noise_frac", "wheel_noise_floor_rad", "wheel_noise_var_per_rad"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.wheel_noise_floor_rad == 0.0 and self.wheel_noise_frac == 0.0 and self.wheel_noise_var_per_rad == 0.0:
            raise ValueError("MotionNoiseConfig with every term 0 gives Q = 0; set wheel_noise_floor_rad > 0")


def _as_vec2(a: object, name: str) -> FloatArray:
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    if v.shape != (2,) or not (math.isfinite(v[0]) and math.isfinite(v[1])):
        raise ValueError(f"{name} must be 2 finite numbers, got {a!r}")
    return v


def _as_pose3(a: object) -> FloatArray:
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not (math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])):
        raise ValueError(f"pose must be 3 finite numbers (x, y, theta), got {a!r}")
    return v


def ticks_to_wheel_increments(dticks: object) -> FloatArray:
    """Encoder tick increments (left, right) -> wheel angle increments [rad] (4096 ticks per rev)."""
    t = np.asarray(dticks)
    if t.shape != (2,) or not (np.issubdtype(t.dtype, np.integer) or np.issubdtype(t.dtype, np.floating)):
        raise ValueError(f"dticks must be 2 numbers (left, right), got {dticks!r}")
    t = t.astype(np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"dticks must be finite, got {dticks!r}")
    return t * TICK_TO_RAD


@numba.njit(cache=True)
def arc_pose(
    x: float,
    y: float,
    th: float,
    dphi_l: float,
    dphi_r: float,
    wheel_radius_m: float = WHEEL_RADIUS_M,
    half_track_m: float = HALF_TRACK_M,
) -> tuple[float, float, float]:
    """Exact constant-twist motion from wheel angle increments (eq. 3.19, then eq. 3.21 / 3.20).

    The one scalar implementation of arc odometry: the kinematic simulator (inside its compiled
    integrator), NavEnv's dead reckoning, the real backend and the emulator plants call it; the filter's
    :func:`motion_model` is the same map written for its Jacobians (a test holds them equal). Written as
    chord = ds sin(dth/2)/(dth/2) along th + dth/2, algebraically eq. 3.21, tending to eq. 3.20 as
    dth -> 0 without a switch. theta is returned unwrapped."""
    ds = 0.5 * wheel_radius_m * (dphi_l + dphi_r)  # v_bx dt, eq. 3.19
    dth = 0.5 * wheel_radius_m / half_track_m * (dphi_r - dphi_l)  # omega_b dt, eq. 3.19
    h = 0.5 * dth
    chord = ds * (math.sin(h) / h if abs(h) > 1e-9 else 1.0 - h * h / 6.0)
    a = th + h
    return x + chord * math.cos(a), y + chord * math.sin(a), th + dth


def dead_reckon(
    pose: FloatArray,
    dticks: object,
    wheel_radius_m: float = WHEEL_RADIUS_M,
    half_track_m: float = HALF_TRACK_M,
) -> FloatArray:
    """Pose (x, y, theta wrapped) after encoder tick increments (left, right): dphi = dticks 2 pi / 4096,
    then :func:`arc_pose` (eq. 3.19-3.21)."""
    dl, dr = ticks_to_wheel_increments(dticks)
    x, y, th = arc_pose(float(pose[0]), float(pose[1]), float(pose[2]), dl, dr, wheel_radius_m, half_track_m)
    return np.array([x, y, wrap_scalar(th)])


def twist_jacobian(wheel_radius_m: float, half_track_m: float) -> FloatArray:
    """d(dtheta, dx)/d(dphi_l, dphi_r): the first two rows of the forward kinematics, eq. 3.19."""
    r, d = float(wheel_radius_m), float(half_track_m)
    if not (math.isfinite(r) and r > 0 and math.isfinite(d) and d > 0):
        raise ValueError(f"wheel_radius_m and half_track_m must be finite and > 0, got {r}, {d}")
    return np.array([[-r / (2.0 * d), r / (2.0 * d)], [r / 2.0, r / 2.0]])


def body_twist(dphi: object, wheel_radius_m: float = WHEEL_RADIUS_M, half_track_m: float = HALF_TRACK_M) -> FloatArray:
    """Wheel increments (dphi_l, dphi_r) [rad] -> u = V_b dt = (dtheta [rad], dx [m]); eq. 3.19 (v_y = 0)."""
    return twist_jacobian(wheel_radius_m, half_track_m) @ _as_vec2(dphi, "dphi")


def _arc_terms(w: float) -> tuple[float, float, float, float]:
    """s(w) = sin w / w, c(w) = (1 - cos w)/w and their derivatives s'(w), c'(w), smooth through 0."""
    if abs(w) < _SERIES_BELOW_RAD:
        w2 = w * w
        s = 1.0 - w2 / 6.0 + w2 * w2 / 120.0
        c = w * (0.5 - w2 / 24.0 + w2 * w2 / 720.0)
        ds = w * (-1.0 / 3.0 + w2 / 30.0)
        dc = 0.5 - w2 / 8.0 + w2 * w2 / 144.0
        return s, c, ds, dc
    sw, cw = math.sin(w), math.cos(w)
    s = sw / w
    c = (1.0 - cw) / w
    ds = (w * cw - sw) / (w * w)
    dc = (w * sw - (1.0 - cw)) / (w * w)
    return s, c, ds, dc


def motion_model(pose: object, u: object) -> FloatArray:
    """g(x, u): pose (x, y, theta) after the body motion u = (dtheta, dx); eq. 3.21, -> eq. 3.20 as dtheta -> 0."""
    p = _as_pose3(pose)
    w, dx = _as_vec2(u, "u")
    s, c, _, _ = _arc_terms(w)
    ct, st = math.cos(p[2]), math.sin(p[2])
    # eq. 3.21: (dx/w)(sin(th + w) - sin th) = dx (cos th s(w) - sin th c(w)); likewise for y.
    return np.array([p[0] + dx * (ct * s - st * c), p[1] + dx * (st * s + ct * c), wrap_scalar(p[2] + w)])


def motion_model_many(pose: object, u: FloatArray) -> FloatArray:
    """g(pose, u_k) for K body motions u (K, 2) from one pose: (K, 3), the arithmetic of :func:`motion_model`
    vectorised (the same series below ``_SERIES_BELOW_RAD``)."""
    p = _as_pose3(pose)
    uu = np.asarray(u, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(uu)):
        raise ValueError("u must be finite")
    w, dx = uu[:, 0], uu[:, 1]
    small = np.abs(w) < _SERIES_BELOW_RAD
    w2 = w * w
    safe = np.where(small, 1.0, w)
    s = np.where(small, 1.0 - w2 / 6.0 + w2 * w2 / 120.0, np.sin(w) / safe)
    c = np.where(small, w * (0.5 - w2 / 24.0 + w2 * w2 / 720.0), (1.0 - np.cos(w)) / safe)
    ct, st = math.cos(p[2]), math.sin(p[2])
    th = np.remainder(p[2] + w + math.pi, TWO_PI) - math.pi
    th = np.where(th <= -math.pi, th + TWO_PI, th)
    return np.stack([p[0] + dx * (ct * s - st * c), p[1] + dx * (st * s + ct * c), th], axis=1)


def motion_jacobian(pose: object, u: object) -> FloatArray:
    """A_k = dg/dx at (pose, u), eq. 3.22: identity except dg_x/dtheta = -dy_world, dg_y/dtheta = dx_world."""
    p = _as_pose3(pose)
    w, dx = _as_vec2(u, "u")
    s, c, _, _ = _arc_terms(w)
    ct, st = math.cos(p[2]), math.sin(p[2])
    a = np.eye(3)
    a[0, 2] = -dx * (st * s + ct * c)  # d/dtheta [dx (cos th s - sin th c)]
    a[1, 2] = dx * (ct * s - st * c)  # d/dtheta [dx (sin th s + cos th c)]
    return a


def motion_jacobian_control(pose: object, u: object) -> FloatArray:
    """dg/du (3x2) with u = (dtheta, dx), smooth through dtheta = 0."""
    p = _as_pose3(pose)
    w, dx = _as_vec2(u, "u")
    s, c, ds, dc = _arc_terms(w)
    ct, st = math.cos(p[2]), math.sin(p[2])
    return np.array(
        [
            [dx * (ct * ds - st * dc), ct * s - st * c],
            [dx * (st * ds + ct * dc), st * s + ct * c],
            [1.0, 0.0],
        ]
    )


def motion_jacobian_wheels(
    pose: object, dphi: object, wheel_radius_m: float = WHEEL_RADIUS_M, half_track_m: float = HALF_TRACK_M
) -> FloatArray:
    """W = dg/d(dphi_l, dphi_r) (3x2) = dg/du du/dphi (eq. 3.19 chained into eq. 3.21)."""
    jt = twist_jacobian(wheel_radius_m, half_track_m)
    u = jt @ _as_vec2(dphi, "dphi")
    return motion_jacobian_control(pose, u) @ jt


def wheel_process_noise(dphi: object, config: MotionNoiseConfig | None = None) -> FloatArray:
    """Q in wheel space (2x2 diagonal) for the measured increments dphi (see MotionNoiseConfig)."""
    cfg = config or MotionNoiseConfig()
    a = np.abs(_as_vec2(dphi, "dphi"))
    var = (cfg.wheel_noise_frac * a) ** 2 + cfg.wheel_noise_var_per_rad * a + cfg.wheel_noise_floor_rad**2
    return np.diag(var)
