"""The gyro's heading change fused with the encoders' in the prediction (control space).

The encoders give the step's body motion u = (dtheta, dx) (eq. 3.19) with an error eps = u_true - u_hat
that is white noise e ~ N(0, Q_u) (wheel slip, eq. 3.22's Q mapped through du/dphi) plus constant biases
G_u beta (the consider parameters of :mod:`navgym.slam.ekf_update`: wheel radii, track). The gyro
integrated over the step measures the same heading change,

    z = dtheta_true + T b + n,      n ~ N(0, N^2 T)

with b the gyro's yaw-rate bias (the sixth consider parameter, ``t = T e_b``) and N its white rate noise
density. The innovation nu = z - u_hat[0] = eps[0] + t . beta + n. The fused control is u+ = u_hat + k nu
with the gain that minimises the error covariance of u+ while beta stays unestimated (Schmidt):

    k = cov(eps, nu) / var(nu),   cov(eps, nu) = Q_u[:, 0] + G_u S_b (G_u[0] + t),
    var(nu) = Q_u[0, 0] + (G_u[0] + t) S_b (G_u[0] + t) + N^2 T,

and its error is eps+ = (M G_u - k t^T) beta + M e - k n with M = I - k h^T, h = (1, 0): a white part
Q+ = M Q_u M^T + k k^T N^2 T and a bias part G+ = M G_u - k t^T. The prediction (eq. 3.22) then maps Q+
and G+ through dg/du like the encoder-only ones, so the gyro bias's correlation with the state is carried
from step to step. Fusing in control space needs no clone of the heading (the gyro interval is the
prediction step), and the state itself is not corrected by the gyro's innovation (a choice: the
covariance stays exact for it, it only forgoes what the innovation says about b through its
correlation with the state).
"""

from __future__ import annotations

import math

import numpy as np

from navgym.geometry import FloatArray

__all__ = ["fuse_heading_increment"]


def fuse_heading_increment(
    u: FloatArray,
    q_u: FloatArray,
    g_u: FloatArray,
    sb: FloatArray | None,
    z_rad: float,
    white_var_rad2: float,
    bias_gain: FloatArray | None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(u+, Q+, G+) from the encoder control ``u`` (2,), its white covariance ``q_u`` (2, 2) and bias
    Jacobian ``g_u`` (2, nb), the consider covariance ``sb`` (nb, nb) or None (no biases), and the gyro's
    heading change ``z_rad`` with white variance ``white_var_rad2`` and bias coefficients ``bias_gain``
    (nb,) (T at the gyro bias's index) or None. See the module docstring for the equations."""
    if not (math.isfinite(z_rad) and math.isfinite(white_var_rad2) and white_var_rad2 > 0.0):
        raise ValueError(f"need a finite heading change and a white variance > 0, got {z_rad}, {white_var_rad2}")
    d = g_u[0].copy() if bias_gain is None else g_u[0] + bias_gain  # beta's coefficients in nu
    var_nu = float(q_u[0, 0]) + white_var_rad2
    cov = q_u[:, 0].copy()
    if sb is not None:
        var_nu += float(d @ sb @ d)
        cov += g_u @ sb @ d
    k = cov / var_nu
    nu = math.remainder(z_rad - float(u[0]), 2.0 * math.pi)
    u_new = u + k * nu
    m = np.eye(2)
    m[:, 0] -= k  # M = I - k h^T
    q_new = m @ q_u @ m.T + np.outer(k, k) * white_var_rad2
    g_new = m @ g_u
    if bias_gain is not None:
        g_new -= np.outer(k, bias_gain)
    return u_new, 0.5 * (q_new + q_new.T), g_new
