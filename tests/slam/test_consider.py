"""Biases held over a run as consider parameters (Schmidt-Kalman): the filter's covariance must match the
spread of its errors over runs whose biases are drawn from the stated tolerances (Monte Carlo), and the
update must equal the dense augmented-state form with the bias rows of the gain held at zero."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from navgym.constants import HALF_TRACK_M, WHEEL_RADIUS_M
from navgym.slam.ekf import EKFSLAM, EKFConfig
from navgym.slam.ekf_update import N_BIAS, bias_row, measurement_jacobian, measurement_model
from navgym.slam.motion import MotionNoiseConfig, motion_model, twist_jacobian
from navgym.slam.types import Detection

SIG = 0.002  # 1-sigma of every bias in these tests (small enough for the linearisation to hold over a drive)
SLIP = 0.002  # 1-sigma white slip per step and wheel
LEVER = 0.15


GYRO_N = 2e-4  # gyro white rate noise [rad/s/sqrt(Hz)]
GYRO_B = 5e-4  # gyro bias 1-sigma [rad/s] (ignoring it: ~10x the white heading error over the drive)
DT = 0.2


def _config(range_bias: bool = True, wheel_bias: bool = True, gyro_bias: bool = True) -> EKFConfig:
    return EKFConfig(
        motion_noise=MotionNoiseConfig(wheel_noise_frac=SLIP, wheel_noise_floor_rad=1e-7, wheel_noise_var_per_rad=0.0),
        range_bias_std=(SIG, 0.01) if range_bias else (0.0, 0.0),
        range_bias_lever_m=LEVER,
        wheel_bias_std=(SIG, SIG) if wheel_bias else (0.0, 0.0),
        gyro_noise_density=GYRO_N,
        gyro_bias_std=GYRO_B if gyro_bias else 0.0,
    )


def _drive(rng: np.random.Generator, steps: int) -> np.ndarray:
    """Wheel increments (steps, 2) [rad] of an S-shaped drive."""
    k = np.arange(steps)
    v, w = 0.15, 0.6 * np.sin(0.15 * k)
    jt_inv = np.linalg.inv(twist_jacobian(WHEEL_RADIUS_M, HALF_TRACK_M))
    return np.array([jt_inv @ np.array([wi * 0.2, v * 0.2]) for wi in w])


def _true_step(pose: np.ndarray, dphi: np.ndarray, beta: np.ndarray, slip: np.ndarray | None = None) -> np.ndarray:
    jt = twist_jacobian(WHEEL_RADIUS_M, HALF_TRACK_M * (1.0 + beta[4]))
    return motion_model(pose, jt @ (dphi * (1.0 + beta[2:4] + (0.0 if slip is None else slip))))


def test_wheel_biases_give_a_consistent_dead_reckoning_covariance() -> None:
    """No measurements: wheel radii and track drawn per run; the pose NEES over runs averages 3 (the
    consider covariance is the spread the biases cause); without the consider terms it is far above."""
    rng = np.random.default_rng(0)
    dphis = _drive(rng, 80)
    runs = 400
    nees = {True: [], False: []}
    for _ in range(runs):
        beta = np.zeros(N_BIAS)
        beta[2:5] = rng.normal(0.0, SIG, 3)
        truth = np.zeros(3)
        for dphi in dphis:
            truth = _true_step(truth, dphi, beta, rng.normal(0.0, SLIP, 2))
        for consider in (True, False):
            ekf = EKFSLAM((0.0, 0.0, 0.0), _config(wheel_bias=consider))
            for dphi in dphis:
                ekf.predict_wheels(dphi)
            e = truth - ekf.pose
            e[2] = math.remainder(e[2], 2 * math.pi)
            nees[consider].append(float(e @ np.linalg.solve(ekf.pose_cov + 1e-15 * np.eye(3), e)))
    lo, hi = chi2.ppf([0.001, 0.999], 3 * runs) / runs
    assert lo < np.mean(nees[True]) < hi, np.mean(nees[True])
    assert np.mean(nees[False]) > 10 * hi  # white slip alone: far over-confident


class _DenseSchmidt:
    """The reference: the augmented state y = [xi, beta] with dense matrices, the gain's beta rows held at
    zero (beta is considered, not estimated)."""

    def __init__(self, cfg: EKFConfig) -> None:
        wb = cfg.wheel_bias_std
        sb = np.array([*cfg.range_bias_std, wb[0], wb[0], wb[1], cfg.gyro_bias_std])
        self.x = np.zeros(3)
        self.Pyy = np.zeros((3 + N_BIAS, 3 + N_BIAS))
        self.Pyy[3:, 3:] = np.diag(sb**2)
        self.cfg = cfg

    @property
    def n(self) -> int:
        return self.x.size

    def predict(self, dphi: np.ndarray, gyro: tuple[float, float] | None = None) -> None:
        from navgym.slam.motion import motion_jacobian, motion_jacobian_control, wheel_process_noise

        jt = twist_jacobian(self.cfg.wheel_radius_m, self.cfg.half_track_m)
        if gyro is not None:
            self._predict_with_gyro(dphi, jt, gyro)
            return
        u = jt @ dphi
        pose = self.x[:3].copy()
        n = self.n
        F = np.eye(n + N_BIAS)
        F[:3, :3] = motion_jacobian(pose, u)
        mu = motion_jacobian_control(pose, u)
        F[:3, n + 2 : n + 4] = (mu @ jt) * dphi[None, :]
        F[:3, n + 4] = -mu[:, 0] * u[0]
        Q = np.zeros_like(F)
        W = mu @ jt
        Q[:3, :3] = W @ wheel_process_noise(dphi, self.cfg.motion_noise) @ W.T
        self.Pyy = F @ self.Pyy @ F.T + Q
        self.x[:3] = motion_model(pose, u)

    def _predict_with_gyro(self, dphi: np.ndarray, jt: np.ndarray, gyro: tuple[float, float]) -> None:
        """Errors (truth - estimate) of y_aug = [xi, beta, u], u = jt dphi with error G_u beta + e; the gyro
        z = dtheta_true + T b + n updates only the u rows (xi and beta rows of K held at zero); then
        xi+ = g(xi, u) with error A e_xi + dg/du e_u, and u is marginalised."""
        from navgym.slam.motion import motion_jacobian, motion_jacobian_control, wheel_process_noise

        n, nb = self.n, N_BIAS
        u = jt @ dphi
        gu = np.zeros((2, nb))
        gu[:, 2:4] = jt * dphi[None, :]
        gu[0, 4] = -u[0]
        qu = jt @ wheel_process_noise(dphi, self.cfg.motion_noise) @ jt.T
        T = np.zeros((n + nb + 2, n + nb))  # y -> y_aug (the beta part of u's error)
        T[: n + nb, : n + nb] = np.eye(n + nb)
        T[n + nb :, n : n + nb] = gu
        Pa = T @ self.Pyy @ T.T
        Pa[n + nb :, n + nb :] += qu
        z, dt = gyro
        H = np.zeros((1, n + nb + 2))
        H[0, n + 5] = dt
        H[0, n + nb] = 1.0
        r = self.cfg.gyro_noise_density**2 * dt
        S = H @ Pa @ H.T + r
        K = Pa @ H.T / S
        K[: n + nb] = 0.0
        u = u + K[n + nb :, 0] * (z - u[0])
        IKH = np.eye(n + nb + 2) - K @ H
        Pa = IKH @ Pa @ IKH.T + K @ K.T * r
        pose = self.x[:3].copy()
        F = np.zeros((n + nb, n + nb + 2))
        F[: n + nb, : n + nb] = np.eye(n + nb)
        F[:3, :3] = motion_jacobian(pose, u)
        F[:3, n + nb :] = motion_jacobian_control(pose, u)
        self.Pyy = F @ Pa @ F.T
        self.x[:3] = motion_model(pose, u)

    def _h_full(self, j: int, z: np.ndarray) -> np.ndarray:
        n = self.n
        k = 3 + 2 * j
        H = np.zeros((2, n + N_BIAS))
        hs = measurement_jacobian(self.x[:3], self.x[k : k + 2])
        H[:, :3], H[:, k : k + 2] = hs[:, :3], hs[:, 3:]
        H[0, n:] = bias_row(float(z[0]), self.cfg.range_bias_lever_m)
        return H

    def correct(self, j: int, z: np.ndarray, R: np.ndarray) -> None:
        n = self.n
        H = self._h_full(j, z)
        nu = z - measurement_model(self.x[:3], self.x[3 + 2 * j : 5 + 2 * j])
        nu[1] = math.remainder(nu[1], 2 * math.pi)
        S = H @ self.Pyy @ H.T + R
        K = self.Pyy @ H.T @ np.linalg.inv(S)
        K[n:] = 0.0  # beta is not estimated
        self.x = self.x + K[:n] @ nu
        IKH = np.eye(n + N_BIAS) - K @ H
        self.Pyy = IKH @ self.Pyy @ IKH.T + K @ R @ K.T

    def add(self, z: np.ndarray, R: np.ndarray) -> None:
        from navgym.slam.ekf_update import inverse_measurement

        n = self.n
        m, gx, gz = inverse_measurement(self.x[:3], z)
        J = np.zeros((2, n + N_BIAS))
        J[:, :3] = gx
        J[:, n:] = -gz[:, 0:1] * bias_row(float(z[0]), self.cfg.range_bias_lever_m)[None, :]
        cross = J @ self.Pyy
        pmm = J @ self.Pyy @ J.T + gz @ R @ gz.T
        P = np.zeros((n + 2 + N_BIAS, n + 2 + N_BIAS))
        old = np.r_[0:n, n + 2 : n + 2 + N_BIAS]
        P[np.ix_(old, old)] = self.Pyy
        P[n : n + 2, old] = cross
        P[old, n : n + 2] = cross.T
        P[n : n + 2, n : n + 2] = pmm
        self.Pyy = P
        self.x = np.r_[self.x, m]

    def pose_update(self, z: np.ndarray, R: np.ndarray) -> None:
        n = self.n
        H = np.zeros((3, n + N_BIAS))
        H[:, :3] = np.eye(3)
        nu = z - self.x[:3]
        S = H @ self.Pyy @ H.T + R
        K = self.Pyy @ H.T @ np.linalg.inv(S)
        K[n:] = 0.0
        self.x = self.x + K[:n] @ nu
        IKH = np.eye(n + N_BIAS) - K @ H
        self.Pyy = IKH @ self.Pyy @ IKH.T + K @ R @ K.T


def test_schmidt_update_equals_the_dense_augmented_form() -> None:
    """Prediction (with and without a gyro increment), landmark initialisation, corrections and a pose
    measurement, each with every bias: the filter's (xi, P, C) equal the dense augmented-state reference
    with the beta rows of K at zero."""
    cfg = _config()
    rng = np.random.default_rng(3)
    ekf, ref = EKFSLAM((0.0, 0.0, 0.0), cfg), _DenseSchmidt(cfg)
    lms = np.array([[1.5, 0.4], [0.8, -1.1], [2.0, 1.6]])
    dphis = _drive(rng, 12)
    R = np.diag([0.01**2, 0.005**2])
    for t, dphi in enumerate(dphis):
        gyro = None if t % 4 == 1 else (float((twist_jacobian(WHEEL_RADIUS_M, HALF_TRACK_M) @ dphi)[0]) + 0.01, DT)
        ekf.predict_wheels(dphi, gyro)
        ref.predict(dphi, gyro)
        ids = [0, 1, 2] if t % 3 == 0 else [t % 3]
        dets = []
        for i in ids:
            z = measurement_model(ekf.pose, lms[i]) + rng.normal(0.0, [0.01, 0.005])
            dets.append(Detection(z, R))
        before = len(ekf.known_ids)
        ekf.update_known(dets, ids)
        for d, i in zip(dets, ids, strict=True):  # known ids first in the given order, then new ones
            if i < before:
                ref.correct(i, d.z, R)
        for d, i in zip(dets, ids, strict=True):
            if i >= before:
                ref.add(d.z, R)
        if t == 7:
            zp, Rp = ekf.pose + np.array([0.01, -0.02, 0.01]), np.diag([0.02**2, 0.02**2, 0.01**2])
            ekf.pose_measurement_update(zp, Rp)
            ref.pose_update(zp, Rp)
    n = ekf.state_dim
    np.testing.assert_allclose(ekf.mean, ref.x, atol=1e-10)
    np.testing.assert_allclose(ekf.cov, ref.Pyy[:n, :n], atol=1e-12)
    np.testing.assert_allclose(ekf.bias_cross_cov, ref.Pyy[:n, n:], atol=1e-12)


@pytest.mark.parametrize("seed", [5, 6])
def test_range_bias_keeps_repeated_observations_consistent(seed: int) -> None:
    """A robot at a known start maps three pillars from 40 scans whose ranges share one scale and one
    offset per run (drawn from the tolerances): the landmarks' NEES over runs averages 2 per landmark;
    with the bias left out of the model (white R only) it is far over-confident."""
    rng = np.random.default_rng(seed)
    lms = np.array([[1.5, 0.4], [0.8, -1.1], [-1.0, 1.6]])
    R = np.diag([0.005**2, 0.003**2])
    runs = 300
    nees = {True: [], False: []}
    for _ in range(runs):
        s, b = rng.normal(0.0, SIG), rng.normal(0.0, 0.01)
        scans = []
        for _ in range(40):
            z = [measurement_model(np.zeros(3), m) for m in lms]
            scans.append(
                [np.array([zi[0] + s * (zi[0] - LEVER) + b, zi[1]]) + rng.normal(0.0, [0.005, 0.003]) for zi in z]
            )
        for consider in (True, False):
            ekf = EKFSLAM((0.0, 0.0, 0.0), _config(range_bias=consider, wheel_bias=False))
            for zs in scans:
                ekf.update_known([Detection(z, R) for z in zs], [0, 1, 2])
            e = (lms - ekf.landmarks).reshape(-1)
            P = ekf.cov[3:, 3:]
            nees[consider].append(float(e @ np.linalg.solve(P, e)))
    lo, hi = chi2.ppf([0.001, 0.999], 6 * runs) / runs
    assert lo < np.mean(nees[True]) < hi, np.mean(nees[True])
    assert np.mean(nees[False]) > 3 * hi, np.mean(nees[False])


def test_gyro_bias_keeps_the_fused_dead_reckoning_consistent() -> None:
    """No landmarks: wheel radii, track and the gyro bias drawn per run, the gyro's heading change fused each
    step. The pose NEES over runs averages 3 with the gyro bias as a consider parameter and is far above
    the band when the filter treats the gyro as white noise only; the fused heading is far better than
    the encoders' alone (the track bias turns the encoder heading)."""
    rng = np.random.default_rng(11)
    dphis = _drive(rng, 80)
    jt = twist_jacobian(WHEEL_RADIUS_M, HALF_TRACK_M)
    runs = 400
    nees: dict[bool, list[float]] = {True: [], False: []}
    head: dict[str, list[float]] = {"gyro": [], "encoders": []}
    for _ in range(runs):
        beta = np.zeros(N_BIAS)
        beta[2:5] = rng.normal(0.0, SIG, 3)
        beta[5] = rng.normal(0.0, GYRO_B)
        truth, gyros = np.zeros(3), []
        for dphi in dphis:
            nxt = _true_step(truth, dphi, beta, rng.normal(0.0, SLIP, 2))
            dth = math.remainder(nxt[2] - truth[2], 2 * math.pi)
            gyros.append((dth + beta[5] * DT + GYRO_N * math.sqrt(DT) * rng.standard_normal(), DT))
            truth = nxt
        for consider in (True, False):
            ekf = EKFSLAM((0.0, 0.0, 0.0), _config(gyro_bias=consider))
            for dphi, g in zip(dphis, gyros, strict=True):
                ekf.predict_wheels(dphi, g)
            e = truth - ekf.pose
            e[2] = math.remainder(e[2], 2 * math.pi)
            nees[consider].append(float(e @ np.linalg.solve(ekf.pose_cov, e)))
            if consider:
                head["gyro"].append(e[2])
        enc = np.zeros(3)
        for dphi in dphis:
            enc = motion_model(enc, jt @ dphi)
        head["encoders"].append(math.remainder(truth[2] - enc[2], 2 * math.pi))
    lo, hi = chi2.ppf([0.001, 0.999], 3 * runs) / runs
    assert lo < np.mean(nees[True]) < hi, np.mean(nees[True])
    assert np.mean(nees[False]) > 3 * hi, np.mean(nees[False])
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in head.items()}
    assert rms["gyro"] < 0.5 * rms["encoders"], rms
