"""Circle fits for landmark extraction (design document section 4.2, eq. 4.2), compiled with numba.

The public functions (:func:`fit_circle`, :func:`fit_circle_known_radius`) validate their input and
call the compiled kernels (``*_nb``), which :func:`navgym.slam.landmarks.extract_landmarks` also calls
from its compiled per-cluster loop: one implementation for both. Kernels take C-contiguous (N, 2)
float64 point arrays in the scan frame (the sensor at the origin) and return plain floats / arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from navgym.slam.types import FloatArray

__all__ = [
    "CircleFit",
    "accept_circles_nb",
    "center_covariance_nb",
    "fit_circle",
    "fit_circle_known_radius",
    "fit_circle_known_radius_nb",
    "fit_circle_nb",
    "line_sse_nb",
    "mean_inscribed_angle_nb",
]


@dataclass(frozen=True, slots=True)
class CircleFit:
    """Fitted circle: ``center`` (2,) and ``radius_m`` in the points' frame; ``residual_m`` is the RMS
    geometric distance of the points to the circle. A collinear input gives radius inf, centre NaN."""

    center: FloatArray
    radius_m: float
    residual_m: float


# ---------------------------------------------------------------------------------------- kernels
@numba.njit(cache=True, nogil=True)
def _centroid_nb(p: FloatArray) -> tuple[float, float]:
    """Mean (x, y) of the rows of ``p`` (N >= 1, 2)."""
    mx, my = 0.0, 0.0
    for i in range(p.shape[0]):
        mx += p[i, 0]
        my += p[i, 1]
    return mx / p.shape[0], my / p.shape[0]


@numba.njit(cache=True, nogil=True)
def _rms_distance(p: FloatArray, cx: float, cy: float, radius: float) -> float:
    """sqrt(mean_i (|p_i - c| - R)^2)."""
    acc = 0.0
    for i in range(p.shape[0]):
        e = np.hypot(p[i, 0] - cx, p[i, 1] - cy) - radius
        acc += e * e
    return np.sqrt(acc / p.shape[0])


@numba.njit(cache=True, nogil=True)
def fit_circle_nb(p: FloatArray) -> tuple[float, float, float, float]:
    """(a, b, R, rms residual) of the hyper-accurate algebraic fit (see :func:`fit_circle`); a straight
    line or coincident points give (nan, nan, inf, inf)."""
    n = p.shape[0]
    mx, my = _centroid_nb(p)
    # rows [z, x, y, 1] on centroid-shifted coordinates; 3 points get a zero 4th row, so the SVD has the
    # null vector (the circle through them) instead of 3 singular vectors that do not contain it
    design = np.zeros((max(n, 4), 4))
    zm = 0.0
    for i in range(n):
        qx, qy = p[i, 0] - mx, p[i, 1] - my
        z = qx * qx + qy * qy
        zm += z
        design[i, 0], design[i, 1], design[i, 2], design[i, 3] = z, qx, qy, 1.0
    zm /= n
    _, s, vt = np.linalg.svd(design, full_matrices=False)
    if s[0] == 0.0:
        return np.nan, np.nan, np.inf, np.inf
    m = s.size
    coef = np.empty(4)
    if s[-1] < 1e-12 * s[0]:  # points exactly on a circle (or a line): null vector of the design
        coef[:] = vt[-1]
    else:
        y_mat = np.zeros((4, 4))  # Y = V S V^T
        for i in range(4):
            for j in range(4):
                for k in range(m):
                    y_mat[i, j] += vt[k, i] * s[k] * vt[k, j]
        n_inv = np.array([[0.0, 0.0, 0.0, 0.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.5, 0.0, 0.0, -2.0 * zm]])
        w, v = np.linalg.eigh(y_mat @ n_inv @ y_mat)  # Y N^-1 Y (Al-Sharadqah & Chernov 2009 "hyper" constraint)
        k = -1
        for i in range(4):
            if w[i] > 0:
                k = i
                break
        if k < 0:
            k = int(np.argmin(np.abs(w)))
        t = np.zeros(m)  # (V^T v_k) / s, then coef = V t: solves Y A = A*
        for i in range(m):
            for j in range(4):
                t[i] += vt[i, j] * v[j, k]
            t[i] /= s[i]
        coef[:] = 0.0
        for i in range(4):
            for j in range(m):
                coef[i] += vt[j, i] * t[j]
    a0, b0, c0, d0 = coef[0], coef[1], coef[2], coef[3]
    if abs(a0) < 1e-12 * max(abs(b0), abs(c0), 1e-300):  # A -> 0: a straight line
        return np.nan, np.nan, np.inf, np.inf
    cx = -b0 / (2 * a0) + mx
    cy = -c0 / (2 * a0) + my
    disc = b0 * b0 + c0 * c0 - 4 * a0 * d0
    radius = np.sqrt(max(disc, 0.0)) / (2 * abs(a0))
    return cx, cy, radius, _rms_distance(p, cx, cy, radius)


@numba.njit(cache=True, nogil=True)
def fit_circle_known_radius_nb(
    p: FloatArray, radius: float, cx: float, cy: float, iterations: int
) -> tuple[float, float, float]:
    """(a, b, rms residual): Gauss-Newton on sum_i (|p_i - c| - R)^2 over c from (cx, cy)."""
    n = p.shape[0]
    for _ in range(iterations):
        a = b = d = gx = gy = 0.0
        for i in range(n):
            dx, dy = p[i, 0] - cx, p[i, 1] - cy
            dist = max(np.hypot(dx, dy), 1e-12)
            nx, ny = dx / dist, dy / dist  # d residual / d c = -n
            a += nx * nx  # J^T J = [[a, b], [b, d]]
            b += nx * ny
            d += ny * ny
            res = dist - radius
            gx += nx * res
            gy += ny * res
        det = a * d - b * b
        if det <= 1e-12 * (a + d) ** 2:
            break  # all normals parallel: the centre is not observable
        sx, sy = (d * gx - b * gy) / det, (a * gy - b * gx) / det  # c <- c - (J^T J)^-1 J^T r
        cx += sx
        cy += sy
        if sx * sx + sy * sy < 1e-20:
            break
    return cx, cy, _rms_distance(p, cx, cy, radius)


@numba.njit(cache=True, nogil=True)
def center_covariance_nb(p: FloatArray, cx: float, cy: float, sigma_r: FloatArray, radius_fixed: bool) -> FloatArray:
    """2x2 covariance of the geometric-fit centre for independent range noise along each beam.

    Linearised fit: d_i = |p_i - c| - R, J = d d / d(c[, R]) = [-n_i^T (, -1)]. A range error dr_i
    moves p_i along the beam u_i and d_i by (n_i . u_i) dr_i, so
    Cov = (J^T J)^-1 J^T W J (J^T J)^-1 with W = diag(sigma_i^2 (n_i . u_i)^2).
    """
    m = 2 if radius_fixed else 3
    jtj = np.zeros((m, m))
    jtwj = np.zeros((m, m))
    row = np.empty(m)
    for i in range(p.shape[0]):
        dx, dy = p[i, 0] - cx, p[i, 1] - cy
        dn = max(np.sqrt(dx * dx + dy * dy), 1e-12)
        pn = max(np.sqrt(p[i, 0] * p[i, 0] + p[i, 1] * p[i, 1]), 1e-12)
        nx, ny = dx / dn, dy / dn
        wi = (sigma_r[i] * (nx * p[i, 0] / pn + ny * p[i, 1] / pn)) ** 2  # u_i = p_i / |p_i| (scan frame)
        row[0], row[1] = -nx, -ny
        if m == 3:
            row[2] = -1.0
        for j in range(m):
            for k in range(m):
                jtj[j, k] += row[j] * row[k]
                jtwj[j, k] += row[j] * wi * row[k]
    jtj_inv = np.linalg.pinv(jtj)
    cov = jtj_inv @ jtwj @ jtj_inv
    return cov[:2, :2].copy()


@numba.njit(cache=True, nogil=True)
def line_sse_nb(p: FloatArray) -> float:
    """Sum of squared orthogonal distances to the total-least-squares line (smallest singular value^2)."""
    n = p.shape[0]
    mx, my = _centroid_nb(p)
    q = np.empty((n, 2))
    for i in range(n):
        q[i, 0], q[i, 1] = p[i, 0] - mx, p[i, 1] - my
    s = np.linalg.svd(q, full_matrices=False)[1]
    return s[-1] ** 2


@numba.njit(cache=True, nogil=True)
def mean_inscribed_angle_nb(p: FloatArray) -> float:
    """Mean angle A-P-B over interior points P of an ordered cluster with endpoints A, B.

    On a circular arc every interior point sees the chord under the same angle (pi - arc/2):
    about 90-100 degrees for a pillar seen from outside, 180 for a straight wall.
    """
    n = p.shape[0]
    ax, ay, bx, by = p[0, 0], p[0, 1], p[n - 1, 0], p[n - 1, 1]
    acc = 0.0
    for i in range(1, n - 1):
        vax, vay = ax - p[i, 0], ay - p[i, 1]
        vbx, vby = bx - p[i, 0], by - p[i, 1]
        den = max(np.sqrt(vax * vax + vay * vay) * np.sqrt(vbx * vbx + vby * vby), 1e-300)
        acc += np.arccos(min(max((vax * vbx + vay * vby) / den, -1.0), 1.0))
    return acc / (n - 2)


@numba.njit(cache=True, nogil=True)
def accept_circles_nb(
    pts: FloatArray,
    ranges: FloatArray,
    order: NDArray[np.int64],
    starts: NDArray[np.int64],
    ends: NDArray[np.int64],
    chi2_q: FloatArray,
    expected_radius_m: float,
    radius_tolerance_m: float,
    max_residual_m: float,
    max_inscribed_angle_rad: float,
    sigma_pts: FloatArray,
    min_line_chi2: float,
    refine: bool,
    offset_x_m: float,
    offset_y_m: float,
    range_floor_m: float,
    bearing_floor_rad: float,
) -> FloatArray:
    """The fits and acceptance tests of :func:`navgym.slam.landmarks.extract_landmarks` after clustering.

    Cluster k is ``pts[order[starts[k]:ends[k]]]`` (scan frame, ``ranges`` their measured ranges,
    ``sigma_pts`` their 1-sigma range noise);
    ``chi2_q[dof]`` the chi-square quantile of the fit test. One row per accepted cluster:
    (rho, phi, R00, R01, R10, R11, free-fit radius, point count, free-fit residual) in the robot frame.
    """
    max_extent = 2.0 * (expected_radius_m + radius_tolerance_m) + max_residual_m
    out = np.empty((starts.size, 9))
    k_out = 0
    for k in range(starts.size):
        members = order[starts[k] : ends[k]]
        n = members.size
        cp = np.empty((n, 2))
        mean_range = 0.0
        for i in range(n):
            cp[i, 0], cp[i, 1] = pts[members[i], 0], pts[members[i], 1]
            mean_range += np.sqrt(cp[i, 0] * cp[i, 0] + cp[i, 1] * cp[i, 1])
        mean_range /= n
        mx, my = _centroid_nb(cp)
        extent = 0.0
        for i in range(n):
            extent = max(extent, np.sqrt((cp[i, 0] - mx) ** 2 + (cp[i, 1] - my) ** 2))
        if extent > max_extent:
            continue  # wider than any acceptable circle: a wall
        cx, cy, radius, residual = fit_circle_nb(cp)  # eq. 4.2
        if not np.isfinite(radius) or abs(radius - expected_radius_m) > radius_tolerance_m:
            continue
        if residual > max_residual_m:
            continue  # a corner: two lines fit a circle badly
        if np.sqrt(cx * cx + cy * cy) <= mean_range:
            continue  # arc bulges away from the sensor: a concave corner, not a pillar
        if mean_inscribed_angle_nb(cp) > max_inscribed_angle_rad:
            continue  # nearly straight
        sigma_r = np.empty(n)
        var_mean = 0.0
        for i in range(n):
            sigma_r[i] = sigma_pts[members[i]]  # sigma(r) of the sensor model
            var_mean += sigma_r[i] ** 2
        var_mean /= n
        kx, ky, k_res = fit_circle_known_radius_nb(cp, expected_radius_m, cx, cy, 20)
        sse_known = n * k_res**2
        if sse_known > chi2_q[n - 2] * var_mean:
            continue  # residuals too large for the range noise: not a circle of the expected radius
        if line_sse_nb(cp) - sse_known < min_line_chi2 * var_mean:
            continue  # a straight line explains the points as well as the pillar (distant wall piece)
        if refine:
            ex, ey = kx, ky
            cov_c = center_covariance_nb(cp, ex, ey, sigma_r, True)
        else:
            ex, ey = cx, cy
            cov_c = center_covariance_nb(cp, ex, ey, sigma_r, False)
        x, y = ex + offset_x_m, ey + offset_y_m  # scan frame -> robot frame (no rotation between them)
        rho = np.hypot(x, y)
        if not np.isfinite(rho) or rho <= 0:
            continue
        g = np.array([[x / rho, y / rho], [-y / rho**2, x / rho**2]])  # d(rho, phi) / d(x, y)
        gc = np.zeros((2, 2))
        cov_z = np.zeros((2, 2))  # R = G Sigma_c G^T + floors
        for i in range(2):
            for j in range(2):
                gc[i, j] = g[i, 0] * cov_c[0, j] + g[i, 1] * cov_c[1, j]
        for i in range(2):
            for j in range(2):
                cov_z[i, j] = gc[i, 0] * g[j, 0] + gc[i, 1] * g[j, 1]
        off = 0.5 * (cov_z[0, 1] + cov_z[1, 0])  # symmetrised
        row = out[k_out]
        row[0], row[1] = rho, np.arctan2(y, x)
        row[2], row[3] = cov_z[0, 0] + range_floor_m**2, off
        row[4], row[5] = off, cov_z[1, 1] + bearing_floor_rad**2
        row[6], row[7], row[8] = radius, n, residual
        k_out += 1
    return out[:k_out]


# ---------------------------------------------------------------------------------------- public API
def fit_circle(points: FloatArray) -> CircleFit:
    """Circle (x-a)^2 + (y-b)^2 = R^2 (eq. 4.2) by centroid-shifted algebraic least squares via SVD.

    The algebraic form A z + B x + C y + D = 0 with z = x^2 + y^2 is solved on centroid-shifted
    coordinates with the SVD of [z, x, y, 1]; the "hyper" constraint of Al-Sharadqah & Chernov
    (2009) removes the essential bias of the plain Kasa fit, so short noisy arcs are not shrunk.
    Three points give the circle through them.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"points must be (N >= 3, 2), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    cx, cy, radius, residual = fit_circle_nb(np.ascontiguousarray(p))
    return CircleFit(np.array([cx, cy]), float(radius), float(residual))


def fit_circle_known_radius(
    points: FloatArray, radius_m: float, center0: FloatArray | None = None, iterations: int = 20
) -> CircleFit:
    """Centre of a circle of known radius: Gauss-Newton on sum_i (|p_i - c| - R)^2 over c only.

    ``center0`` defaults to the centroid pushed back by R along the ray from the origin (the sensor),
    i.e. the arc is assumed to face the sensor. With R known the problem stays well conditioned on
    short arcs where the free fit (3 unknowns) cannot separate centre from radius.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"points must be finite (N >= 2, 2), got shape {p.shape}")
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"radius_m must be finite and > 0, got {radius_m}")
    if center0 is None:
        m = p.mean(axis=0)
        c = m + radius_m * m / max(float(np.linalg.norm(m)), 1e-12)
    else:
        c = np.asarray(center0, dtype=np.float64)
    cx, cy, residual = fit_circle_known_radius_nb(
        np.ascontiguousarray(p), float(radius_m), float(c[0]), float(c[1]), int(iterations)
    )
    return CircleFit(np.array([cx, cy]), float(radius_m), float(residual))
