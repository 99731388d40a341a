"""Pose-block EKF corrections: finite-difference Jacobians, the dense textbook update as an oracle (Joseph
form on the full, and for the gyro the augmented, state), NIS/NEES chi-square consistency, gating."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from navgym.geometry import wrap_angle
from navgym.slam.motion import motion_jacobian, motion_jacobian_control, motion_model
from navgym.slam.pose_update import (
    gyro_heading_increment,
    gyro_increment_variance,
    heading_anchor,
    pose_update_inplace,
    relative_heading_update_inplace,
    yaw_from_quaternion_wxyz,
)
from navgym.slam.stats import chi2_band


def random_state(rng: np.random.Generator, n_lm: int) -> tuple[np.ndarray, np.ndarray]:
    n = 3 + 2 * n_lm
    x = rng.normal(0.0, 1.0, n)
    x[2] = wrap_angle(x[2])
    a = rng.normal(0.0, 0.05, (n, n))
    return x, a @ a.T + 1e-4 * np.eye(n)


def spd(rng: np.random.Generator, scales: tuple[float, ...]) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(len(scales), len(scales))))
    return q @ np.diag(np.square(scales)) @ q.T


def dense_joseph(x: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray, nu: np.ndarray) -> tuple:
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    ikh = np.eye(len(x)) - K @ H
    xn = x + K @ nu
    xn[2] = wrap_angle(xn[2])
    return xn, ikh @ P @ ikh.T + K @ R @ K.T


def fd_jacobian(f, x: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    cols = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = eps
        d = np.atleast_1d(f(x + e) - f(x - e))
        d[-1] = wrap_angle(d[-1])  # the heading component is an angle difference
        cols.append(d / (2 * eps))
    return np.stack(cols, axis=1)


def test_measurement_jacobians_match_finite_differences() -> None:
    x = np.array([0.3, -0.2, math.pi - 1e-3, 1.0, 2.0])  # heading next to the wrap
    h_pose = fd_jacobian(lambda s: np.array([s[0], s[1], wrap_angle(s[2])]), x)
    assert np.allclose(h_pose, np.hstack([np.eye(3), np.zeros((3, 2))]), atol=1e-6)  # H = [I_3, 0]
    aug = np.append(x, -math.pi + 2e-3)  # [xi, theta_a]
    h_rel = fd_jacobian(lambda s: np.array([wrap_angle(s[2] - s[-1])]), aug)
    expect = np.zeros((1, 6))
    expect[0, 2], expect[0, 5] = 1.0, -1.0  # H = [e_theta, -1]
    assert np.allclose(h_rel, expect, atol=1e-6)


def test_pose_update_equals_the_dense_joseph_update_and_stays_psd() -> None:
    rng = np.random.default_rng(0)
    for n_lm in (0, 1, 40):  # 40 landmarks: more than one row block
        x, P = random_state(rng, n_lm)
        R = spd(rng, (0.02, 0.01, 0.005))
        z = x[:3] + rng.normal(0.0, 0.05, 3)
        z[2] = wrap_angle(x[2] + 3.0)  # a heading innovation that needs wrapping
        nu = z - x[:3]
        nu[2] = wrap_angle(nu[2])
        H = np.hstack([np.eye(3), np.zeros((3, len(x) - 3))])
        x_ref, p_ref = dense_joseph(x, P, H, R, nu)
        nis_ref = float(nu @ np.linalg.solve(H @ P @ H.T + R, nu))
        res = pose_update_inplace(x, P, z, R, np.empty_like(P))
        assert res.accepted and res.dof == 3 and res.nis == pytest.approx(nis_ref, rel=1e-10)
        assert np.allclose(x, x_ref, atol=1e-12) and np.allclose(P, p_ref, atol=1e-12)
        assert np.array_equal(P, P.T) and np.linalg.eigvalsh(P)[0] > -1e-12


def _predict(x: np.ndarray, P: np.ndarray, u: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction of the pose block (eq. 3.8), landmark blocks untouched; P may carry extra rows (clone)."""
    A = np.eye(len(x))
    A[:3, :3] = motion_jacobian(x[:3], u)
    W = np.zeros((len(x), 2))
    W[:3] = motion_jacobian_control(x[:3], u)
    xn = x.copy()
    xn[:3] = motion_model(x[:3], u)
    return xn, A @ P @ A.T + W @ q @ W.T


def test_relative_heading_update_equals_the_augmented_state_update() -> None:
    """Stochastic cloning written out densely: augment [xi, theta_a], predict twice, Joseph, marginalise."""
    rng = np.random.default_rng(1)
    for n_lm in (0, 3, 40):
        x, P = random_state(rng, n_lm)
        n = len(x)
        anchor = heading_anchor(x, P)
        xa = np.append(x, x[2])
        pa = np.zeros((n + 1, n + 1))
        pa[:n, :n], pa[:n, n], pa[n, :n], pa[n, n] = P, P[:, 2], P[2, :], P[2, 2]
        q = np.diag([1e-4, 4e-4])
        for u in (np.array([0.08, 0.02]), np.array([-0.05, 0.03])):  # (dtheta, dx) of two control steps
            x, P = _predict(x, P, u, q)
            xa, pa = _predict(xa, pa, u, q)
        assert np.allclose(pa[:n, :n], P, atol=1e-14)
        z, var = 0.02, 1e-4
        h = np.zeros((1, n + 1))
        h[0, 2], h[0, n] = 1.0, -1.0
        nu = np.array([wrap_angle(z - (xa[2] - xa[n]))])
        xa_ref, pa_ref = dense_joseph(xa, pa, h, np.array([[var]]), nu)
        res = relative_heading_update_inplace(x, P, anchor, z, var)
        s = (h @ pa @ h.T)[0, 0] + var
        assert res.accepted and res.nis == pytest.approx(nu[0] ** 2 / s, rel=1e-10)
        assert np.allclose(x, xa_ref[:n], atol=1e-12) and np.allclose(P, pa_ref[:n, :n], atol=1e-12)
        assert np.array_equal(P, P.T) and np.linalg.eigvalsh(P)[0] > -1e-12


def test_nis_and_nees_are_chi_square_over_seeded_trials() -> None:
    """Truth drawn from the prior, z from the measurement model: mean NIS (3 dof) and the posterior NEES of
    the whole state (n dof) fall in their 99 % bands."""
    rng = np.random.default_rng(42)
    m, n_lm = 400, 2
    nis, nees = np.empty(m), np.empty(m)
    for k in range(m):
        x, P = random_state(rng, n_lm)
        R = spd(rng, (0.03, 0.02, 0.01))
        truth = rng.multivariate_normal(x, P)
        z = truth[:3] + rng.multivariate_normal(np.zeros(3), R)
        res = pose_update_inplace(x, P, z, R)
        err = truth - x
        err[2] = wrap_angle(err[2])
        nis[k], nees[k] = res.nis, err @ np.linalg.solve(P, err)
    lo, hi = chi2_band(3, m, 0.99)
    assert lo <= nis.mean() <= hi
    lo, hi = chi2_band(3 + 2 * n_lm, m, 0.99)
    assert lo <= nees.mean() <= hi


def test_relative_heading_nis_is_chi_square() -> None:
    rng = np.random.default_rng(9)
    m = 400
    nis = np.empty(m)
    for k in range(m):
        x, P = random_state(rng, 1)
        n = len(x)
        anchor = heading_anchor(x, P)
        pa = np.zeros((n + 1, n + 1))
        pa[:n, :n], pa[:n, n], pa[n, :n], pa[n, n] = P, P[:, 2], P[2, :], P[2, 2]
        xa = np.append(x, x[2])
        xa, pa = _predict(xa, pa, np.array([0.1, 0.05]), np.diag([1e-4, 1e-4]))
        x, P = xa[:n].copy(), pa[:n, :n].copy()
        truth = rng.multivariate_normal(xa, pa)
        var = 2e-4
        z = truth[2] - truth[n] + rng.normal(0.0, math.sqrt(var))
        nis[k] = relative_heading_update_inplace(x, P, anchor, z, var).nis
    lo, hi = chi2_band(1, m, 0.99)
    assert lo <= nis.mean() <= hi


def test_gating_rejects_a_ten_sigma_outlier_and_changes_nothing() -> None:
    rng = np.random.default_rng(3)
    x, P = random_state(rng, 2)
    R = spd(rng, (0.02, 0.02, 0.01))
    S = P[:3, :3] + R
    ev, vec = np.linalg.eigh(S)
    gate = float(chi2.ppf(0.99, 3))
    x0, p0 = x.copy(), P.copy()
    res = pose_update_inplace(x, P, x[:3] + 10.0 * math.sqrt(ev[0]) * vec[:, 0], R, gate_d2=gate)
    assert not res.accepted and res.nis == pytest.approx(100.0) and np.array_equal(x, x0) and np.array_equal(P, p0)
    res = pose_update_inplace(x, P, x[:3] + 1.0 * math.sqrt(ev[0]) * vec[:, 0], R, gate_d2=gate)
    assert res.accepted and res.nis == pytest.approx(1.0)
    x1, p1 = x.copy(), P.copy()
    anchor = heading_anchor(x, P)  # no motion since the anchor: S = R, so 10 sigma of the gyro is NIS 100
    res = relative_heading_update_inplace(x, P, anchor, 10.0 * math.sqrt(1e-4), 1e-4, gate_d2=float(chi2.ppf(0.99, 1)))
    assert not res.accepted and res.nis == pytest.approx(100.0) and np.array_equal(x, x1) and np.array_equal(P, p1)


def test_gyro_helpers_and_bad_input() -> None:
    assert gyro_heading_increment([0.1, 0.2, -0.1], 0.05) == pytest.approx(0.01)
    assert gyro_increment_variance(0.1, 0.01, 0.02) == pytest.approx(0.01**2 * 0.1 + (0.02 * 0.1) ** 2)
    with pytest.raises(ValueError, match="both 0"):
        gyro_increment_variance(0.1, 0.0, 0.0)
    x, P = random_state(np.random.default_rng(0), 1)
    with pytest.raises(ValueError, match="positive definite"):
        pose_update_inplace(x, P, x[:3], np.diag([1.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="symmetric"):
        pose_update_inplace(x, P, x[:3], np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="z must be"):
        pose_update_inplace(x, P, [0.0, np.inf, 0.0], np.eye(3))
    anchor = heading_anchor(x, P)
    x2, P2 = random_state(np.random.default_rng(1), 2)
    with pytest.raises(ValueError, match="anchor was taken"):
        relative_heading_update_inplace(x2, P2, anchor, 0.0, 1e-4)
    with pytest.raises(ValueError, match="var_rad2"):
        relative_heading_update_inplace(x, P, anchor, 0.0, 0.0)


def test_yaw_from_quaternion_matches_scipy_rotations() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(4)
    for _ in range(20):
        yaw, pitch, roll = rng.uniform(-math.pi, math.pi), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()  # scipy is scalar-last
        assert yaw_from_quaternion_wxyz([w, x, y, z]) == pytest.approx(yaw, abs=1e-12)
    with pytest.raises(ValueError, match="unit quaternion"):
        yaw_from_quaternion_wxyz([1.0, 1.0, 0.0, 0.0])
