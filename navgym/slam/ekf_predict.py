"""The prediction step of :class:`navgym.slam.ekf.EKFSLAM` (design document Algorithm 1 lines 2-4, eq.
3.19-3.22): the encoders' motion, optionally fused with the gyro's heading change (:mod:`navgym.slam.gyro`),
with the bias cross-covariance C of the consider parameters (:mod:`navgym.slam.ekf_update`) carried on."""

from __future__ import annotations

import math

import numpy as np

from navgym.geometry import FloatArray
from navgym.slam.ekf_config import EKFConfig
from navgym.slam.ekf_update import N_BIAS
from navgym.slam.gyro import fuse_heading_increment
from navgym.slam.motion import (
    motion_jacobian,
    motion_jacobian_control,
    motion_model,
    ticks_to_wheel_increments,
    wheel_process_noise,
)

__all__ = ["MotionPrediction"]


class MotionPrediction:
    """Mixin over the filter's buffers (x, P, C), its config and the wheel-to-twist Jacobian."""

    config: EKFConfig
    _jt: FloatArray
    _x: FloatArray
    _P: FloatArray
    _C: FloatArray
    _Sb: FloatArray | None
    _n_lm: int

    def predict(self, dticks: object, gyro: tuple[float, float] | None = None) -> None:
        """Prediction with encoder tick increments (left, right) since the last call (``gyro``: see
        :meth:`predict_wheels`)."""
        self.predict_wheels(ticks_to_wheel_increments(dticks), gyro)

    def predict_wheels(self, dphi: object, gyro: tuple[float, float] | None = None) -> None:
        """Prediction with wheel angle increments (left, right) [rad] (Algorithm 1 lines 2-4). ``gyro``:
        (heading change [rad] integrated from the gyro over the step, the step's duration [s]), fused with
        the encoders' heading change in control space (:mod:`navgym.slam.gyro`; needs
        ``config.gyro_noise_density`` > 0)."""
        d = np.asarray(dphi, dtype=np.float64).reshape(-1)
        if d.shape != (2,) or not (math.isfinite(d[0]) and math.isfinite(d[1])):
            raise ValueError(f"dphi must be 2 finite wheel increments [rad], got {dphi!r}")
        if np.abs(d).max() > self.config.max_wheel_increment_rad:
            raise ValueError(
                f"wheel increment {d.tolist()} rad exceeds "
                f"max_wheel_increment_rad = {self.config.max_wheel_increment_rad}"
            )
        n = 3 + 2 * self._n_lm
        x, P = self._x, self._P
        pose = x[:3].copy()
        u = self._jt @ d  # eq. 3.19: u = V_b dt = (dtheta, dx)
        q_u = self._jt @ wheel_process_noise(d, self.config.motion_noise) @ self._jt.T  # Q in control space
        g_u = np.zeros((2, N_BIAS))  # d(error of u)/d beta: the radii scale the increments, the track divides dtheta
        g_u[:, 2:4] = self._jt * d[None, :]
        g_u[0, 4] = -u[0]
        if gyro is not None:
            u, q_u, g_u = self._fuse_gyro(u, q_u, g_u, gyro)
        A = motion_jacobian(pose, u)  # eq. 3.22
        mu = motion_jacobian_control(pose, u)  # dg/du
        x[:3] = motion_model(pose, u)  # eq. 3.20/3.21
        p_rr = A @ P[:3, :3] @ A.T + mu @ q_u @ mu.T  # eq. 3.8 on the pose block
        if self._Sb is not None:
            G = mu @ g_u  # e+ = A e + G beta + w
            ac_g = A @ self._C[:3] @ G.T
            p_rr += ac_g + ac_g.T + G @ self._Sb @ G.T
        P[:3, :3] = 0.5 * (p_rr + p_rr.T)
        if n > 3:
            # A P_rm with A = I + e0 a + e1 b on column theta: O(N); landmark blocks untouched.
            P[0, 3:n] += A[0, 2] * P[2, 3:n]
            P[1, 3:n] += A[1, 2] * P[2, 3:n]
            if self._Sb is not None:
                P[:3, 3:n] += G @ self._C[3:n].T  # cov(e_pose+, e_m) = A P_rm + G cov(beta, e_m)
            P[3:n, :3] = P[:3, 3:n].T
        if self._Sb is not None:
            self._C[:3] = A @ self._C[:3] + G @ self._Sb

    def _fuse_gyro(
        self, u: FloatArray, q_u: FloatArray, g_u: FloatArray, gyro: tuple[float, float]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        z, dt = (float(v) for v in gyro)
        if not (math.isfinite(z) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"gyro must be (finite heading change [rad], duration > 0 [s]), got {gyro!r}")
        c = self.config
        if c.gyro_noise_density <= 0.0:
            raise ValueError("a gyro increment needs EKFConfig.gyro_noise_density > 0 (its white rate noise)")
        t = np.zeros(N_BIAS)
        t[5] = dt  # the bias b [rad/s] adds b * dt to the integrated heading change
        return fuse_heading_increment(u, q_u, g_u, self._Sb, z, c.gyro_noise_density**2 * dt, t)
