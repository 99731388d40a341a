"""Compiled inner loops of the correlative scan matcher (:mod:`navgym.slam.scan_match`).

Fields are (H, W) arrays over the occupancy grid's cells, cell (r, c) centred at
(ox + (c + 0.5) res, oy + (r + 0.5) res). Two lookups:

- ``coarse_scores_nb``: nearest-cell lookups of a per-cell log-likelihood over a lattice of poses whose
  translations are whole cells, so each rotation's cell indices are computed once and shifted (Olson 2009);
- ``fine_eval_nb``: the per-point log-likelihood s(d^2) = log((1 - w) exp(-d^2 / (2 sigma^2)) + w) of the
  squared distance to the nearest occupied cell, d^2 read by Catmull-Rom (Keys, a = -1/2) cubic
  convolution, which reproduces quadratics exactly: next to a straight row of occupied cells d^2 is the
  squared normal distance, so s is smooth and its peak sits on the row, not on a cell boundary. Returns
  the summed score with its gradient and Hessian with respect to the pose (x, y, theta).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from navgym.geometry import FloatArray

__all__ = ["coarse_scores_nb", "fine_eval_nb", "refine_nb"]


@numba.njit(cache=True, nogil=True)
def coarse_scores_nb(
    field: FloatArray,
    outside: float,
    ox: float,
    oy: float,
    res: float,
    pts: FloatArray,
    prior: FloatArray,
    shifts: np.ndarray,
    dths: FloatArray,
) -> FloatArray:
    """Score sum_i field[cell(T(pose) p_i)] for pose = prior + (k res, l res, dth) over k, l in ``shifts``
    and dth in ``dths``: (len(dths), len(shifts), len(shifts)); cells outside the grid score ``outside``."""
    h, w = field.shape
    n = pts.shape[0]
    ns = shifts.shape[0]
    out = np.zeros((dths.shape[0], ns, ns))
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    for a in range(dths.shape[0]):
        th = prior[2] + dths[a]
        c, s = math.cos(th), math.sin(th)
        for i in range(n):
            x = prior[0] + c * pts[i, 0] - s * pts[i, 1]
            y = prior[1] + s * pts[i, 0] + c * pts[i, 1]
            cols[i] = math.floor((x - ox) / res)
            rows[i] = math.floor((y - oy) / res)
        for kx in range(ns):
            for ky in range(ns):
                tot = 0.0
                for i in range(n):
                    r = rows[i] + shifts[ky]
                    cc = cols[i] + shifts[kx]
                    if 0 <= r < h and 0 <= cc < w:
                        tot += field[r, cc]
                    else:
                        tot += outside
                out[a, kx, ky] = tot
    return out


@numba.njit(cache=True, inline="always")
def _weights(t: float, wv: FloatArray, wd: FloatArray, wdd: FloatArray) -> None:
    """Catmull-Rom weights for samples -1, 0, 1, 2 at fraction t, with first and second derivatives."""
    t2 = t * t
    t3 = t2 * t
    wv[0] = 0.5 * (-t3 + 2.0 * t2 - t)
    wv[1] = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    wv[2] = 0.5 * (-3.0 * t3 + 4.0 * t2 + t)
    wv[3] = 0.5 * (t3 - t2)
    wd[0] = 0.5 * (-3.0 * t2 + 4.0 * t - 1.0)
    wd[1] = 0.5 * (9.0 * t2 - 10.0 * t)
    wd[2] = 0.5 * (-9.0 * t2 + 8.0 * t + 1.0)
    wd[3] = 0.5 * (3.0 * t2 - 2.0 * t)
    wdd[0] = -3.0 * t + 2.0
    wdd[1] = 9.0 * t - 5.0
    wdd[2] = -9.0 * t + 4.0
    wdd[3] = 3.0 * t - 1.0


@numba.njit(cache=True, nogil=True)
def fine_eval_nb(
    d2: FloatArray,
    known: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    pts: FloatArray,
    pose: FloatArray,
    inv_two_sigma2: float,
    w_out: float,
    log_unknown: float,
    inlier_d2: float,
    out_s: FloatArray,
) -> tuple[float, FloatArray, FloatArray, int, int]:
    """Score S = sum_i s_i at ``pose``, dS/dpose (3,), d2S/dpose2 (3, 3), inliers (d^2 < inlier_d2 on
    any cell), points on known cells. ``out_s`` (N,) receives each s_i. On an unknown cell (or outside the
    grid) s_i = max(s(d^2), log_unknown): no evidence there is weaker than the free-space floor log(w)."""
    h, w = d2.shape
    c, s = math.cos(pose[2]), math.sin(pose[2])
    grad = np.zeros(3)
    hess = np.zeros((3, 3))
    wxv, wxd, wxdd = np.empty(4), np.empty(4), np.empty(4)
    wyv, wyd, wydd = np.empty(4), np.empty(4), np.empty(4)
    total = 0.0
    n_in = 0
    n_known = 0
    one_m_w = 1.0 - w_out
    for i in range(pts.shape[0]):
        rx = c * pts[i, 0] - s * pts[i, 1]  # R(theta) p_i
        ry = s * pts[i, 0] + c * pts[i, 1]
        x = pose[0] + rx
        y = pose[1] + ry
        u = (x - ox) / res - 0.5  # cell-centre coordinates
        v = (y - oy) / res - 0.5
        c0 = math.floor(u)
        r0 = math.floor(v)
        cell_c = math.floor(u + 0.5)
        cell_r = math.floor(v + 0.5)
        inside = 0 <= cell_r < h and 0 <= cell_c < w
        is_known = inside and known[cell_r, cell_c]
        if is_known:
            n_known += 1
        if not inside:
            out_s[i] = log_unknown
            total += log_unknown
            continue
        _weights(u - c0, wxv, wxd, wxdd)
        _weights(v - r0, wyv, wyd, wydd)
        f = 0.0
        fx = 0.0
        fy = 0.0
        fxx = 0.0
        fxy = 0.0
        fyy = 0.0
        for a in range(4):
            rr = min(max(r0 - 1 + a, 0), h - 1)
            for b in range(4):
                cc = min(max(c0 - 1 + b, 0), w - 1)
                val = d2[rr, cc]
                f += wyv[a] * wxv[b] * val
                fx += wyv[a] * wxd[b] * val
                fy += wyd[a] * wxv[b] * val
                fxx += wyv[a] * wxdd[b] * val
                fxy += wyd[a] * wxd[b] * val
                fyy += wydd[a] * wxv[b] * val
        fx /= res
        fy /= res
        fxx /= res * res
        fxy /= res * res
        fyy /= res * res
        dd = f  # may dip a little below 0 at a corner (cubic undershoot): kept, so s stays smooth
        if dd < inlier_d2:
            n_in += 1
        e = one_m_w * math.exp(-inv_two_sigma2 * dd)
        q = e + w_out
        si = math.log(q)
        if not is_known and si < log_unknown:
            out_s[i] = log_unknown
            total += log_unknown
            continue
        out_s[i] = si
        total += si
        ds = -inv_two_sigma2 * e / q  # ds/d(d^2)
        dds = inv_two_sigma2 * inv_two_sigma2 * e * w_out / (q * q)  # d2s/d(d^2)^2
        gx = ds * fx  # ds/dp
        gy = ds * fy
        hxx = dds * fx * fx + ds * fxx  # d2s/dp2
        hxy = dds * fx * fy + ds * fxy
        hyy = dds * fy * fy + ds * fyy
        # p = R(theta) p_i + t: dp/dtheta = (-ry, rx), d2p/dtheta2 = -(rx, ry)
        jx, jy = -ry, rx
        grad[0] += gx
        grad[1] += gy
        grad[2] += gx * jx + gy * jy
        hess[0, 0] += hxx
        hess[0, 1] += hxy
        hess[1, 1] += hyy
        hess[0, 2] += hxx * jx + hxy * jy
        hess[1, 2] += hxy * jx + hyy * jy
        hess[2, 2] += jx * (hxx * jx + hxy * jy) + jy * (hxy * jx + hyy * jy) - (gx * rx + gy * ry)
    hess[1, 0] = hess[0, 1]
    hess[2, 0] = hess[0, 2]
    hess[2, 1] = hess[1, 2]
    return total, grad, hess, n_in, n_known


@numba.njit(cache=True, nogil=True)
def refine_nb(
    d2: FloatArray,
    known: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    pts: FloatArray,
    x0: FloatArray,
    inv_two_sigma2: float,
    w_out: float,
    log_unknown: float,
    inlier_d2: float,
    max_iterations: int,
    tol_m: float,
    tol_rad: float,
    max_step_m: float,
    max_step_rad: float,
) -> tuple[FloatArray, float, FloatArray, int, int, int]:
    """Levenberg-Marquardt ascent of S from x0: solve (-H + lam diag|H|) step = grad, shrink the step into
    the trust box (max_step_m, max_step_m, max_step_rad) (far from the peak S is not concave and a Newton
    step can jump to another alignment), keep it only if S does not drop, stop when a step is below
    (tol_m, tol_m, tol_rad). Returns (pose, S, Hessian of S, inliers, known points, iterations) at the last
    accepted pose."""
    s_buf = np.empty(pts.shape[0])
    x = x0.copy()
    total, grad, hess, n_in, n_known = fine_eval_nb(
        d2, known, ox, oy, res, pts, x, inv_two_sigma2, w_out, log_unknown, inlier_d2, s_buf
    )
    lam = 1e-3
    it = 0
    a = np.empty((3, 3))
    while it < max_iterations:
        it += 1
        for r in range(3):
            for c in range(3):
                a[r, c] = -hess[r, c]
            a[r, r] += lam * max(abs(hess[r, r]), 1e-9)
        step = np.linalg.solve(a, grad)
        if not (np.isfinite(step[0]) and np.isfinite(step[1]) and np.isfinite(step[2])):
            lam *= 10.0
            continue
        shrink = max(abs(step[0]) / max_step_m, abs(step[1]) / max_step_m, abs(step[2]) / max_step_rad, 1.0)
        step = step / shrink
        cand = x + step
        t_c, g_c, h_c, i_c, k_c = fine_eval_nb(
            d2, known, ox, oy, res, pts, cand, inv_two_sigma2, w_out, log_unknown, inlier_d2, s_buf
        )
        if t_c >= total:
            x, total, grad, hess, n_in, n_known = cand, t_c, g_c, h_c, i_c, k_c
            lam = max(lam / 3.0, 1e-9)
        else:
            lam *= 4.0
        if abs(step[0]) < tol_m and abs(step[1]) < tol_m and abs(step[2]) < tol_rad:
            break
    return x, total, hess, n_in, n_known, it
