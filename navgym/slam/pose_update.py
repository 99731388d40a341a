"""EKF corrections of the robot pose block of the joint state from a full-pose measurement and from the gyro.

The state is xi = [x, y, theta, m1x, m1y, ...] (eq. 4.1) with covariance P, as in
:mod:`navgym.slam.ekf_update`; these functions update (x, P) in place (views of the filter's buffers are
fine) and return the NIS so the caller can gate. Both use the expanded Joseph form of eq. 3.12,

    P <- P - K L^T - L K^T + K S K^T,      L = P H^T,  S = H P H^T + R,  K = L S^-1   (eq. 3.10)

which equals (I - K H) P (I - K H)^T + K R K^T for any K and keeps P symmetric positive semi-definite.

1. ``pose_update_inplace``: z = (x, y, theta) in the map frame with covariance R (a scan match,
   :mod:`navgym.slam.scan_match`); h(xi) = xi[:3], H = [I_3, 0]; heading innovation wrapped.
2. ``relative_heading_update_inplace``: the gyro yaw rate integrated over an interval is a measurement of
   the heading change over it, z = theta_k - theta_a + n. The heading theta_a at the start of the interval
   is cloned (``heading_anchor``: its value, variance and cross-covariance column P[:, 2]); the filter then
   predicts as usual. Every prediction's Jacobian (eq. 3.22) is the identity except dg_x/dtheta = -dy and
   dg_y/dtheta = dx (the step's world displacement), and a product of such is the same form with the total
   displacement, so cov(xi_k, theta_a) = A_total P_a[:, 2] is rebuilt from the pose change alone; the
   clone is updated jointly and marginalised (stochastic cloning, exact for the linearised model). The
   anchor must be taken right before the predictions and used right after them, before any other
   correction or new landmark (which would change the cross-covariance); a dimension change raises.
   Gyro bias: unknown, not estimated. The simplest honest choice: the integrated rate's error over an
   interval T is white noise (density N [rad/s/sqrt(Hz)]) plus a bias b held over the interval, with b
   treated as zero-mean of std sigma_b, so var = N^2 T + (sigma_b T)^2 (``gyro_increment_variance``). The
   bias is correlated from one interval to the next, which this ignores: with many intervals per second,
   keep sigma_b at the bias's real spread (do not average it down) so the heading is not over-trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navgym.geometry import FloatArray
from navgym.slam.motion import wrap_scalar

__all__ = [
    "HeadingAnchor",
    "PoseUpdateResult",
    "gyro_heading_increment",
    "gyro_increment_variance",
    "heading_anchor",
    "pose_update_inplace",
    "relative_heading_update_inplace",
    "yaw_from_quaternion_wxyz",
]

_ROW_BLOCK = 64  # as in ekf_update: row blocks keep OpenBLAS from starting threads on an (n x 6)(6 x n) product


@dataclass(frozen=True, slots=True)
class PoseUpdateResult:
    """``nis`` = nu^T S^-1 nu of the innovation (chi-square with ``dof`` degrees of freedom if consistent);
    ``accepted`` False when the gate rejected it (then x and P are unchanged)."""

    nis: float
    accepted: bool
    dof: int


@dataclass(frozen=True, slots=True)
class HeadingAnchor:
    """A clone of the heading at the start of a gyro interval: theta_a, var(theta_a), P[:, 2] and (x, y)
    then (the pose change since rebuilds the prediction Jacobian)."""

    theta_rad: float
    var_rad2: float
    cross: FloatArray
    xy: FloatArray


def _check_state(x: FloatArray, P: FloatArray) -> int:
    n = x.shape[0] if x.ndim == 1 else -1
    if n < 3 or P.shape != (n, n):
        raise ValueError(f"need a state x (n >= 3,) and covariance P (n, n), got {x.shape} and {P.shape}")
    if not (np.all(np.isfinite(x[:3])) and np.all(np.isfinite(P[:3, :3]))):
        raise ValueError("the pose block of x and P must be finite")
    return n


def _joseph_inplace(
    x: FloatArray, P: FloatArray, L: FloatArray, S: FloatArray, nu: FloatArray, work: FloatArray | None
) -> None:
    """x += K nu; P <- P - K L^T - L K^T + K S K^T with K = L S^-1 (eq. 3.10-3.12, Joseph form), in place."""
    K = np.linalg.solve(S, L.T).T  # eq. 3.10: K = P H^T S^-1
    x += K @ nu  # eq. 3.11
    x[2] = wrap_scalar(float(x[2]))
    m = 0.5 * (K @ S) - L  # K M^T + M K^T = K S K^T - K L^T - L K^T
    left = np.concatenate((K, m), axis=1)
    right_t = np.concatenate((m, K), axis=1).T
    n = P.shape[0]
    buf = np.empty((n, n)) if work is None else work
    for r0 in range(0, n, _ROW_BLOCK):
        np.matmul(left[r0 : r0 + _ROW_BLOCK], right_t, out=buf[r0 : r0 + _ROW_BLOCK])
    P += buf
    np.add(P, P.T, out=buf)
    np.multiply(buf, 0.5, out=P)


def _check_spd(R: object, dim: int, name: str) -> FloatArray:
    arr = np.asarray(R, dtype=np.float64)
    r = arr.reshape(dim, dim) if arr.size == dim * dim else None
    if r is None or not np.all(np.isfinite(r)) or not np.allclose(r, r.T, rtol=1e-9, atol=1e-15):
        raise ValueError(f"{name} must be a finite symmetric {dim}x{dim} matrix, got {R!r}")
    if np.linalg.eigvalsh(r)[0] <= 0.0:
        raise ValueError(f"{name} must be positive definite, got eigenvalues {np.linalg.eigvalsh(r).tolist()}")
    return r


def pose_update_inplace(
    x: FloatArray,
    P: FloatArray,
    z: object,
    R: object,
    work: FloatArray | None = None,
    *,
    gate_d2: float | None = None,
) -> PoseUpdateResult:
    """Correct (x, P) with a full-pose measurement z = (x, y, theta) of covariance R (3x3 SPD).

    h(xi) = xi[:3], H = [I_3, 0]: nu = z - xi[:3] with the heading wrapped (eq. 3.9), S = P_rr + R,
    L = P[:, :3]. With ``gate_d2`` (e.g. chi2.ppf(0.99, 3) = 11.34) a measurement whose NIS exceeds it is
    rejected and nothing changes. ``work``: an optional (n, n) scratch buffer.
    """
    n = _check_state(x, P)
    zz = np.asarray(z, dtype=np.float64).reshape(-1)
    if zz.shape != (3,) or not np.all(np.isfinite(zz)):
        raise ValueError(f"z must be a finite (x, y, theta), got {z!r}")
    r = _check_spd(R, 3, "R")
    nu = zz - x[:3]  # innovation, eq. 3.9
    nu[2] = wrap_scalar(float(nu[2]))
    S = P[:3, :3] + r  # S = H P H^T + R
    S = 0.5 * (S + S.T)
    nis = float(nu @ np.linalg.solve(S, nu))
    if gate_d2 is not None and not nis <= gate_d2:
        return PoseUpdateResult(nis, False, 3)
    L = P[:, :3].copy()  # P H^T
    _joseph_inplace(x, P, L, S, nu, work if work is not None and work.shape == (n, n) else None)
    return PoseUpdateResult(nis, True, 3)


def heading_anchor(x: FloatArray, P: FloatArray) -> HeadingAnchor:
    """Clone the current heading (take it right before the predictions of a gyro interval)."""
    _check_state(x, P)
    return HeadingAnchor(float(x[2]), float(P[2, 2]), P[:, 2].copy(), x[:2].copy())


def relative_heading_update_inplace(
    x: FloatArray,
    P: FloatArray,
    anchor: HeadingAnchor,
    dtheta_rad: float,
    var_rad2: float,
    work: FloatArray | None = None,
    *,
    gate_d2: float | None = None,
) -> PoseUpdateResult:
    """Correct (x, P) with a measured heading change ``dtheta_rad`` (gyro, variance ``var_rad2``) since the
    ``anchor`` (see the module docstring: stochastic cloning of theta_a, cross-covariance from eq. 3.22).

    On the augmented state [xi_k, theta_a]: h = theta_k - theta_a, H = [e_theta, -1];
    c = cov(xi_k, theta_a) = A P_a[:, 2] with A from the displacement since the anchor, L = P[:, 2] - c,
    S = P[2, 2] - 2 c[2] + var(theta_a) + var_rad2; the clone is then dropped (marginalised).
    """
    n = _check_state(x, P)
    if anchor.cross.shape != (n,):
        raise ValueError(
            f"the state has {n} entries but the anchor was taken with {anchor.cross.size}: take the anchor "
            "right before the predictions and update before adding landmarks"
        )
    if not math.isfinite(dtheta_rad):
        raise ValueError(f"dtheta_rad must be finite, got {dtheta_rad}")
    if not (math.isfinite(var_rad2) and var_rad2 > 0.0):
        raise ValueError(f"var_rad2 must be finite and > 0, got {var_rad2}")
    dx, dy = float(x[0] - anchor.xy[0]), float(x[1] - anchor.xy[1])
    c = anchor.cross.copy()  # cov(xi_k, theta_a) = A_total P_a[:, 2] (eq. 3.22 form, landmark rows unchanged)
    c[0] -= dy * anchor.cross[2]
    c[1] += dx * anchor.cross[2]
    nu = np.array([wrap_scalar(dtheta_rad - wrap_scalar(float(x[2]) - anchor.theta_rad))])  # eq. 3.9
    S = np.array([[float(P[2, 2]) - 2.0 * c[2] + anchor.var_rad2 + var_rad2]])  # H P_aug H^T + R
    if not S[0, 0] > 0.0:
        raise ValueError(f"innovation variance {S[0, 0]} <= 0: the anchor does not belong to this state")
    nis = float(nu[0] ** 2 / S[0, 0])
    if gate_d2 is not None and not nis <= gate_d2:
        return PoseUpdateResult(nis, False, 1)
    L = (P[:, 2] - c).reshape(n, 1)  # P_aug H^T, rows of xi_k
    _joseph_inplace(x, P, L, S, nu, work if work is not None and work.shape == (n, n) else None)
    return PoseUpdateResult(nis, True, 1)


def gyro_heading_increment(yaw_rates_radps: object, dt_s: object) -> float:
    """Heading change [rad] over consecutive samples: sum of rate_i * dt_i (rectangle rule; the OpenCR
    reports the rate at each read and dt_i is the time to the next read)."""
    w = np.asarray(yaw_rates_radps, dtype=np.float64).reshape(-1)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=np.float64), w.shape)
    if w.size == 0 or not (np.all(np.isfinite(w)) and np.all(np.isfinite(dt)) and np.all(dt >= 0.0)):
        raise ValueError(f"need finite yaw rates and finite dt >= 0, got {yaw_rates_radps!r}, {dt_s!r}")
    return float(np.sum(w * dt))


def gyro_increment_variance(duration_s: float, noise_density_radps_rthz: float, bias_std_radps: float) -> float:
    """Variance [rad^2] of an integrated yaw rate over ``duration_s``: white noise N^2 T plus a bias of std
    sigma_b held over the interval, (sigma_b T)^2 (the bias is an unknown, not a state)."""
    vals = (duration_s, noise_density_radps_rthz, bias_std_radps)
    if not all(math.isfinite(v) and v >= 0.0 for v in vals) or duration_s <= 0.0:
        raise ValueError(f"need duration_s > 0 and noise figures >= 0, got {vals}")
    v = noise_density_radps_rthz**2 * duration_s + (bias_std_radps * duration_s) ** 2
    if v <= 0.0:
        raise ValueError("the gyro noise figures are both 0: a perfect gyro is not a measurement model")
    return v


def yaw_from_quaternion_wxyz(q: object) -> float:
    """Yaw [rad] of a unit quaternion (w, x, y, z) (the OpenCR's fused IMU orientation): the rotation about
    z of the ZYX Euler angles, atan2(2 (w z + x y), 1 - 2 (y^2 + z^2)). The wrapped difference of two reads
    is a heading change for :func:`relative_heading_update_inplace`, like the integrated gyro rate."""
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.shape != (4,) or not np.all(np.isfinite(a)) or abs(float(a @ a) - 1.0) > 1e-3:
        raise ValueError(f"q must be a finite unit quaternion (w, x, y, z), got {q!r}")
    w, x, y, z = a
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
