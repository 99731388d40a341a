"""Range-bearing measurement model, its inverse, Mahalanobis association and the O(N^2) update.

Pure functions over the EKF arrays (design document eq. 3.23-3.24, 4.3, Algorithm 1 lines 9-18).
The state is xi = [x, y, theta, m1x, m1y, ...] (eq. 4.1); landmark j occupies rows 3+2j, 4+2j.
Nothing here forms the full 2x(3+2N) Jacobian or inverts anything larger than 2x2: an observation
touches the pose and one landmark (a 2x5 block), and the covariance update is a rank-4 product.

Biases as consider parameters (Schmidt-Kalman filter; beyond the design document). A lidar's range scale
s and offset b, each wheel's effective radius and the track are fixed for a run, so every range and every
odometry step carries the same error: treated as white noise they average away over repeated
observations and the filter becomes over-confident. beta = (s, b, k_l, k_r, k_track) ~ N(0, Sb). The
range biases enter as z_r = d + s (d - lever) + b (lever: the landmark radius, since a pillar's range is
its surface range plus the radius), i.e. z = h(xi) + D beta + v with D's range row ``bias_row`` and a
zero bearing row; the wheel biases enter the prediction (:meth:`navgym.slam.ekf.EKFSLAM.predict_wheels`).
beta is not estimated; the filter carries C = cov(e, beta) (e = xi - xi_hat) beside P, and

    S = H P H^T + H C D^T + D C^T H^T + D Sb D^T + R,   L = P H^T + C D^T,   K = L S^-1
    x += K nu,   P <- P - K L^T - L K^T + K S K^T,   C <- C - K (H C + D Sb)

(the Joseph form of P holds for any K; with C = 0 and Sb = 0 this is the plain update).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from navgym.geometry import FloatArray
from navgym.slam.motion import TWO_PI, wrap_scalar

__all__ = [
    "N_BIAS",
    "bias_row",
    "inverse_measurement",
    "joseph_update_inplace",
    "landmark_index",
    "mahalanobis_all",
    "measurement_jacobian",
    "measurement_model",
    "symmetrize_inplace",
]

# Landmarks closer to the robot than this give an undefined bearing (q -> 0 in eq. 3.24).
MIN_LANDMARK_DISTANCE_M = 1e-6
_ROW_BLOCK = 64
N_BIAS = 6  # consider parameters: range scale, range offset, left / right wheel radius, track, gyro bias


def bias_row(z_range_m: float, lever_m: float) -> FloatArray:
    """dz_r / d beta (N_BIAS,): the range scale acts on the range beyond the lever, the offset adds."""
    row = np.zeros(N_BIAS)
    row[0], row[1] = z_range_m - lever_m, 1.0
    return row


def landmark_index(j: int) -> int:
    """Row of landmark j's x coordinate in the state vector (eq. 4.1)."""
    return 3 + 2 * j


def measurement_model(pose: FloatArray, landmark: FloatArray) -> FloatArray:
    """h: (range, bearing) of a landmark seen from pose, eq. 3.23; bearing wrapped to (-pi, pi]."""
    dx, dy = landmark[0] - pose[0], landmark[1] - pose[1]
    return np.array([math.hypot(dx, dy), wrap_scalar(math.atan2(dy, dx) - float(pose[2]))])


def measurement_jacobian(pose: FloatArray, landmark: FloatArray) -> FloatArray:
    """The non-zero 2x5 block of H (eq. 3.24), columns [x, y, theta, m_x, m_y]."""
    dx, dy = landmark[0] - pose[0], landmark[1] - pose[1]
    q = dx * dx + dy * dy  # "d" in eq. 3.24
    rho = math.sqrt(q)
    return np.array(
        [
            [-dx / rho, -dy / rho, 0.0, dx / rho, dy / rho],
            [dy / q, -dx / q, -1.0, -dy / q, dx / q],
        ]
    )


def inverse_measurement(pose: FloatArray, z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """h^-1: landmark position from pose and z = (r, phi), with G_x = dm/dpose (2x3), G_z = dm/dz (2x2)."""
    r, phi = float(z[0]), float(z[1])
    a = float(pose[2]) + phi
    ca, sa = math.cos(a), math.sin(a)
    m = np.array([pose[0] + r * ca, pose[1] + r * sa])  # Algorithm 1 line 11: invert eq. 3.23
    g_x = np.array([[1.0, 0.0, -r * sa], [0.0, 1.0, r * ca]])
    g_z = np.array([[ca, -r * sa], [sa, r * ca]])
    return m, g_x, g_z


def mahalanobis_all(
    x: FloatArray,
    P: FloatArray,
    n_landmarks: int,
    z: FloatArray,
    R: FloatArray,
    *,
    C: FloatArray | None = None,
    Sb: FloatArray | None = None,
    lever_m: float = 0.0,
) -> FloatArray:
    """Squared Mahalanobis distance (eq. 4.3) of each detection to each landmark, vectorised.

    x (3+2N,), P (3+2N, 3+2N) the active state; z (D, 2) or (2,), R (D, 2, 2) or (2, 2). Returns
    D^2 (D, N) (or (N,) for one detection), inf where undefined. Psi_j = H_j P H_j^T + R is built
    from the 2x5 block H_s of each landmark and the 5x5 block of P on [pose, landmark j] only. O(D N).
    ``C`` (3+2N, 2), ``Sb`` (2, 2), ``lever_m``: the range-bias consider terms (module docstring).
    """
    zz = np.asarray(z, dtype=np.float64)
    rr = np.asarray(R, dtype=np.float64)
    single = zz.ndim == 1
    zz = zz.reshape(-1, 2)
    rr = np.broadcast_to(rr, (zz.shape[0], 2, 2))
    n = 3 + 2 * n_landmarks
    lm = x[3:n].reshape(n_landmarks, 2)
    delta = lm - x[:2]
    q = np.einsum("ij,ij->i", delta, delta)
    ok = q > MIN_LANDMARK_DISTANCE_M**2
    q[~ok] = 1.0
    rho = np.sqrt(q)
    bearing = np.arctan2(delta[:, 1], delta[:, 0]) - x[2]
    # H_s (N, 2, 5) on [x, y, theta, m_x, m_y] (eq. 3.24) and the matching blocks of P (N, 5, 5).
    h = np.empty((n_landmarks, 2, 5))
    h[:, 0, 3:5] = delta / rho[:, None]
    h[:, 1, 3] = -delta[:, 1] / q
    h[:, 1, 4] = delta[:, 0] / q
    h[:, :, 0:2] = -h[:, :, 3:5]
    h[:, 0, 2] = 0.0
    h[:, 1, 2] = -1.0
    idx = _block_index(n_landmarks)
    hph = h @ P[idx[:, :, None], idx[:, None, :]] @ h.transpose(0, 2, 1)  # (N, 2, 2)

    nu_r = zz[:, 0:1] - rho  # innovation, eq. 3.9 (D, N)
    nu_b = np.remainder(zz[:, 1:2] - bearing + math.pi, TWO_PI) - math.pi
    a = hph[:, 0, 0] + rr[:, 0, 0:1]  # Psi = H P H^T + R
    b = hph[:, 0, 1] + 0.5 * (rr[:, 0, 1:2] + rr[:, 1, 0:1])
    d = hph[:, 1, 1] + rr[:, 1, 1:2]
    if C is not None and Sb is not None:  # + H C D^T + D C^T H^T + D Sb D^T (D's bearing row is zero)
        dvec = np.zeros((zz.shape[0], C.shape[1]))
        dvec[:, 0], dvec[:, 1] = zz[:, 0] - lever_m, 1.0  # bias_row of each detection
        M = h @ C[idx]  # H_j C (N, 2, p)
        md = np.einsum("nab,ib->ina", M, dvec)  # (D, N, 2)
        a = a + 2.0 * md[..., 0] + np.einsum("ia,ab,ib->i", dvec, Sb, dvec)[:, None]
        b = b + md[..., 1]
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        d2 = (nu_r * nu_r * d - 2.0 * nu_r * nu_b * b + nu_b * nu_b * a) / det
    d2[~(ok & (det > 0.0) & np.isfinite(d2))] = np.inf
    return d2[0] if single else d2


def _new_block_index(n_landmarks: int) -> NDArray[np.intp]:
    k = 3 + 2 * np.arange(n_landmarks)
    idx = np.empty((n_landmarks, 5), dtype=np.intp)
    idx[:, 0:3] = (0, 1, 2)
    idx[:, 3] = k
    idx[:, 4] = k + 1
    idx.flags.writeable = False
    return idx


# One table made at import, sliced per call: the lru_cache it replaces kept one array per landmark count first
# seen (29 -> 35 entries over 20k soak steps), a slow slope in the interpreter's live blocks (issue 16)
_BLOCK_INDEX_ROWS = 256
_BLOCK_INDEX = _new_block_index(_BLOCK_INDEX_ROWS)


def _block_index(n_landmarks: int) -> NDArray[np.intp]:
    """Rows [x, y, theta, m_jx, m_jy] for every landmark j, (N, 5), read-only; keeps nothing per call."""
    if n_landmarks <= _BLOCK_INDEX_ROWS:
        return _BLOCK_INDEX[:n_landmarks]
    return _new_block_index(n_landmarks)


def joseph_update_inplace(
    x: FloatArray,
    P: FloatArray,
    j: int,
    z: FloatArray,
    R: FloatArray,
    work: FloatArray,
    symmetrize: bool = True,
    *,
    C: FloatArray | None = None,
    Sb: FloatArray | None = None,
    lever_m: float = 0.0,
) -> float | None:
    """One sequential EKF correction with landmark j (Algorithm 1 lines 14-18), in place; returns NIS.
    With ``C`` (n, 2) and ``Sb`` (2, 2) the range bias is a consider parameter (module docstring): L and
    Psi gain its terms and C is updated in place.

    x (n,), P (n, n) are the active state (views are fine) and work an (n, n) scratch buffer. With
    the 2x5 block H_s on columns idx = [x, y, theta, m_jx, m_jy]:
        L = P H^T = P[:, idx] H_s^T              (n x 2, O(n))
        Psi = H P H^T + R = H_s L[idx] + R       (2 x 2, eq. 4.3)
        K = L Psi^-1                             (eq. 3.10)
        x += K nu                                (eq. 3.11)
        P <- P - K L^T - L K^T + K Psi K^T       (expanded Joseph form of eq. 3.12, O(n^2))
    which equals (I - K H) P (I - K H)^T + K R K^T exactly; the last line is one rank-4 product
    [K, M] [M, K]^T with M = K Psi / 2 - L; then P is symmetrised (``symmetrize``). Returns None (nothing changed)
    if the landmark sits on the robot or Psi is not positive definite in floating point.
    """
    k = landmark_index(j)
    px, py, pt = float(x[0]), float(x[1]), float(x[2])
    dx, dy = float(x[k]) - px, float(x[k + 1]) - py
    q = dx * dx + dy * dy  # "d" in eq. 3.24
    if q <= MIN_LANDMARK_DISTANCE_M**2:
        return None
    rho = math.sqrt(q)
    h_s = np.array([[-dx / rho, -dy / rho, 0.0, dx / rho, dy / rho], [dy / q, -dx / q, -1.0, -dy / q, dx / q]])
    idx = [0, 1, 2, k, k + 1]
    L = P[:, idx] @ h_s.T  # P H^T
    (a, b), (c, d) = (h_s @ L[idx]).tolist()  # H P H^T
    if C is not None and Sb is not None:
        dvec = bias_row(float(z[0]), lever_m)  # the bearing does not depend on beta
        M = h_s @ C[idx]  # H C (2 x p)
        md = M @ dvec  # H C D^T's first column
        L[:, 0] += C @ dvec  # L = P H^T + C D^T
        a += 2.0 * float(md[0]) + float(dvec @ Sb @ dvec)
        b += float(md[1])
        c += float(md[1])
    a += float(R[0, 0])
    d += float(R[1, 1])
    b = 0.5 * (b + c) + 0.5 * float(R[0, 1] + R[1, 0])  # Psi, eq. 4.3, symmetric
    det = a * d - b * b
    if not (det > 0.0 and a > 0.0 and math.isfinite(det)):
        return None
    nu_r = float(z[0]) - rho  # innovation, eq. 3.9, bearing wrapped
    nu_b = wrap_scalar(float(z[1]) - (math.atan2(dy, dx) - pt))
    nis = (nu_r * nu_r * d - 2.0 * nu_r * nu_b * b + nu_b * nu_b * a) / det
    psi_inv = np.array([[d, -b], [-b, a]]) / det
    K = L @ psi_inv  # eq. 3.10
    x += K @ np.array([nu_r, nu_b])  # eq. 3.11
    x[2] = wrap_scalar(float(x[2]))
    m = 0.5 * (K @ np.array([[a, b], [b, d]])) - L
    left = np.concatenate((K, m), axis=1)
    right_t = np.concatenate((m, K), axis=1).T
    n = P.shape[0]
    # K M^T + M K^T = K Psi K^T - K L^T - L K^T (expanded Joseph form), in row blocks: one (n x 4)(4 x n)
    # call makes OpenBLAS start threads, which costs 10-40x more than the product on a shared machine.
    for r0 in range(0, n, _ROW_BLOCK):
        np.matmul(left[r0 : r0 + _ROW_BLOCK], right_t, out=work[r0 : r0 + _ROW_BLOCK])
    P += work
    if C is not None and Sb is not None:
        hc_dsb = M.copy()
        hc_dsb[0] += dvec @ Sb  # H C + D Sb
        C -= K @ hc_dsb
    if symmetrize:
        symmetrize_inplace(P, work)
    return float(nis)


def symmetrize_inplace(P: FloatArray, work: FloatArray) -> None:
    """P <- (P + P^T) / 2 using the scratch buffer work (same shape)."""
    np.add(P, P.T, out=work)
    np.multiply(work, 0.5, out=P)
