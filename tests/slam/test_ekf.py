"""EKF-SLAM math: h and h^-1 vs finite differences, O(N^2) update == textbook Joseph, association,
landmark initialisation, permutation invariance, covariance properties, input validation."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.geometry import wrap_angle
from navgym.slam.ekf import EKFSLAM, EKFConfig
from navgym.slam.ekf_update import (
    inverse_measurement,
    joseph_update_inplace,
    mahalanobis_all,
    measurement_jacobian,
    measurement_model,
)
from navgym.slam.motion import (
    MotionNoiseConfig,
    body_twist,
    motion_jacobian,
    motion_jacobian_wheels,
    motion_model,
    wheel_process_noise,
)
from navgym.slam.types import Detection

R0 = np.diag([0.02**2, 0.01**2])


def _fd(f, x0: np.ndarray, h: float = 1e-6, wrap_rows: tuple[int, ...] = ()) -> np.ndarray:
    cols = []
    for i in range(x0.size):
        e = np.zeros_like(x0)
        e[i] = h
        d = np.asarray(f(x0 + e)) - np.asarray(f(x0 - e))
        for r in wrap_rows:
            d[r] = wrap_angle(d[r])
        cols.append(d / (2 * h))
    return np.stack(cols, axis=1)


def _random_spd(rng: np.random.Generator, n: int, scale: float = 0.01) -> np.ndarray:
    a = rng.normal(size=(n, n)) * math.sqrt(scale)
    return a @ a.T + scale * 0.1 * np.eye(n)


def _full_h(n: int, j: int, h_s: np.ndarray) -> np.ndarray:
    H = np.zeros((2, n))
    H[:, :3] = h_s[:, :3]
    H[:, 3 + 2 * j : 5 + 2 * j] = h_s[:, 3:]
    return H


def _random_filter(rng: np.random.Generator, n_lm: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.concatenate(([0.2, -0.1, rng.uniform(-np.pi, np.pi)], rng.uniform(-2, 2, size=2 * n_lm)))
    return x, _random_spd(rng, 3 + 2 * n_lm)


# ---- measurement model ---------------------------------------------------------------------------
@pytest.mark.parametrize("theta", [0.0, 1.0, np.pi - 1e-9, -np.pi + 1e-9])
@pytest.mark.parametrize("lm", [(1.0, 0.5), (-1.5, 1e-9), (-1.5, -1e-9), (0.1, -2.0)])
def test_measurement_jacobian_matches_finite_differences(theta: float, lm: tuple[float, float]) -> None:
    """eq. 3.24 vs central differences, also at theta = +-pi and bearings across +-pi."""
    s = np.array([0.3, 0.2, theta, *lm])
    f = lambda v: measurement_model(v[:3], v[3:])  # noqa: E731
    np.testing.assert_allclose(measurement_jacobian(s[:3], s[3:]), _fd(f, s, wrap_rows=(1,)), atol=1e-7)


def test_inverse_measurement_round_trips_and_jacobians() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        pose = rng.uniform([-3, -3, -np.pi], [3, 3, np.pi])
        z = np.array([rng.uniform(0.05, 5.0), rng.uniform(-np.pi, np.pi)])
        m, g_x, g_z = inverse_measurement(pose, z)
        zz = measurement_model(pose, m)
        assert zz[0] == pytest.approx(z[0], abs=1e-12) and abs(wrap_angle(zz[1] - z[1])) < 1e-12
        np.testing.assert_allclose(measurement_model(pose, inverse_measurement(pose, zz)[0]), zz, atol=1e-12)
        np.testing.assert_allclose(g_x, _fd(lambda p: inverse_measurement(p, z)[0], pose), atol=1e-8)  # noqa: B023
        np.testing.assert_allclose(g_z, _fd(lambda q: inverse_measurement(pose, q)[0], z), atol=1e-8)  # noqa: B023


def test_mahalanobis_all_matches_full_jacobian() -> None:
    rng = np.random.default_rng(4)
    for n_lm in (1, 3, 7):
        x, P = _random_filter(rng, n_lm)
        n = x.size
        Z = np.column_stack([rng.uniform(0.5, 3, 4), rng.uniform(-np.pi, np.pi, 4)])
        Rs = np.array([_random_spd(rng, 2, 1e-3) for _ in range(4)])
        d2 = mahalanobis_all(x, P, n_lm, Z, Rs)
        assert d2.shape == (4, n_lm)
        for i in range(4):
            for j in range(n_lm):
                lm = x[3 + 2 * j : 5 + 2 * j]
                H = _full_h(n, j, measurement_jacobian(x[:3], lm))
                psi = H @ P @ H.T + Rs[i]  # eq. 4.3 with the full 2x(3+2N) H
                nu = Z[i] - measurement_model(x[:3], lm)
                nu[1] = wrap_angle(nu[1])
                assert d2[i, j] == pytest.approx(nu @ np.linalg.solve(psi, nu), rel=1e-9)
        np.testing.assert_allclose(mahalanobis_all(x, P, n_lm, Z[0], Rs[0]), d2[0])


# ---- update ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_lm", [1, 2, 5])
def test_expanded_joseph_equals_textbook_joseph(n_lm: int) -> None:
    rng = np.random.default_rng(5 + n_lm)
    for _ in range(20):
        x, P = _random_filter(rng, n_lm)
        n = x.size
        j = int(rng.integers(n_lm))
        lm = x[3 + 2 * j : 5 + 2 * j]
        z = measurement_model(x[:3], lm) + rng.normal(size=2) * 0.05
        R = _random_spd(rng, 2, 1e-3)
        H = _full_h(n, j, measurement_jacobian(x[:3], lm))
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        nu = z - measurement_model(x[:3], lm)
        nu[1] = wrap_angle(nu[1])
        I_KH = np.eye(n) - K @ H
        P_joseph = I_KH @ P @ I_KH.T + K @ R @ K.T  # textbook Joseph form
        x_expect = x + K @ nu
        x_expect[2] = wrap_angle(x_expect[2])

        x1, P1 = x.copy(), P.copy()
        nis = joseph_update_inplace(x1, P1, j, z, R, np.empty((n, n)))
        np.testing.assert_allclose(P1, P_joseph, atol=1e-13, rtol=1e-10)
        np.testing.assert_allclose(P1, P - K @ S @ K.T, atol=1e-13, rtol=1e-10)
        np.testing.assert_allclose(x1, x_expect, atol=1e-12)
        assert nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-9)
        assert np.array_equal(P1, P1.T)


def test_predict_matches_full_matrix_form() -> None:
    """Only the pose block and cross terms change, and they equal F P F^T + W Q W^T (eq. 3.8)."""
    rng = np.random.default_rng(6)
    slam = EKFSLAM((0.1, 0.2, 0.3), start_cov=np.diag([1e-3, 2e-3, 3e-3]))
    for _ in range(4):
        slam.predict_wheels([3.0, 3.5])
        slam.update([Detection(z=np.array([rng.uniform(0.5, 2), rng.uniform(-3, 3)]), R=R0)])
    assert slam.n_landmarks >= 3
    x0, P0 = slam.mean, slam.cov
    dphi = np.array([1.3, -0.4])
    slam.predict_wheels(dphi)
    n = x0.size
    u = body_twist(dphi)
    F = np.eye(n)
    F[:3, :3] = motion_jacobian(x0[:3], u)
    W = np.zeros((n, 2))
    W[:3] = motion_jacobian_wheels(x0[:3], dphi)
    expect = F @ P0 @ F.T + W @ wheel_process_noise(dphi, slam.config.motion_noise) @ W.T
    np.testing.assert_allclose(slam.cov, expect, atol=1e-15, rtol=1e-12)
    np.testing.assert_array_equal(slam.cov[3:, 3:], P0[3:, 3:])
    np.testing.assert_array_equal(slam.mean[3:], x0[3:])


def test_new_landmark_covariance_via_inverse_model_jacobians() -> None:
    slam = EKFSLAM((0.1, 0.2, 0.3), start_cov=np.diag([1e-3, 2e-3, 3e-3]))
    slam.update([Detection(z=np.array([1.0, 0.5]), R=R0)])
    x0, P0 = slam.mean, slam.cov
    z = np.array([1.7, -2.0])
    stats = slam.update([Detection(z=z, R=R0)])
    assert stats.new == 1 and slam.n_landmarks == 2
    m, g_x, g_z = inverse_measurement(x0[:3], z)
    G = np.zeros((2, x0.size))
    G[:, :3] = g_x
    np.testing.assert_allclose(slam.landmarks[1], m)
    np.testing.assert_allclose(slam.cov[5:7, :5], G @ P0)
    np.testing.assert_allclose(slam.cov[5:7, 5:7], G @ P0 @ G.T + g_z @ R0 @ g_z.T)
    np.testing.assert_array_equal(slam.cov[:5, :5], P0)
    assert np.all(np.isfinite(slam.cov)) and np.linalg.eigvalsh(slam.cov)[0] > 0


def test_association_gate_new_and_ambiguous() -> None:
    """D^2 < 9.21 -> associated; D^2 > chi2(0.9999) -> new landmark; in between -> dropped."""
    slam = EKFSLAM((0.0, 0.0, 0.0), start_cov=np.eye(3) * 1e-6)
    slam.update([Detection(z=np.array([1.0, 0.0]), R=R0)])
    cfg = slam.config
    assert cfg.gate_d2 == pytest.approx(9.2103, abs=1e-4) and cfg.new_landmark_d2 > cfg.gate_d2

    def det_at_d2(target: float) -> Detection:
        x, P = slam.mean, slam.cov
        d2_unit = mahalanobis_all(x, P, 1, np.array([1.0 + 0.01, 0.0]), R0)[0]
        return Detection(z=np.array([1.0 + 0.01 * math.sqrt(target / d2_unit), 0.0]), R=R0)

    for target, field in ((4.0, "associated"), (13.0, "rejected"), (30.0, "new")):
        probe = EKFSLAM((0.0, 0.0, 0.0), start_cov=np.eye(3) * 1e-6)
        probe.update([Detection(z=np.array([1.0, 0.0]), R=R0)])
        stats = probe.update([det_at_d2(target)])
        assert getattr(stats, field) == 1, (target, stats)
    # two detections of one landmark in a scan: the closer is used, the other dropped, none duplicated
    stats = slam.update([det_at_d2(6.0), det_at_d2(1.0)])
    assert (stats.associated, stats.new, stats.rejected) == (1, 0, 1) and stats.assignments == (-1, 0)
    assert slam.n_landmarks == 1
    assert slam.total_associated == 1 and slam.total_rejected == 1 and slam.total_new == 1


def test_permutation_of_landmark_order_gives_same_estimate() -> None:
    """Relabelling landmarks (known ids) or feeding the first scan in another order (so landmarks get
    other state indices) permutes the state and changes nothing else."""
    rng = np.random.default_rng(7)
    lms = rng.uniform(-2, 2, size=(6, 2))
    n = len(lms)
    perm = rng.permutation(n)
    label = {i: 100 + int(perm[i]) for i in range(n)}  # b's external id of landmark i
    true = np.zeros(3)
    scans = []
    for _ in range(8):
        dphi = np.array([2.0, 2.2]) + rng.normal(size=2) * 0.1
        true = motion_model(true, body_twist(dphi))
        dets = [Detection(z=measurement_model(true, lm) + rng.normal(size=2) * [0.02, 0.01], R=R0) for lm in lms]
        scans.append((dphi, dets))
    cfg = EKFConfig(motion_noise=MotionNoiseConfig(0.05))
    a, b, c, d = (EKFSLAM((0, 0, 0), cfg, np.eye(3) * 1e-4) for _ in range(4))
    for k, (dphi, dets) in enumerate(scans):
        for f in (a, b, c, d):
            f.predict_wheels(dphi)
        order = list(perm) if k == 0 else list(range(n))
        a.update_known(dets, list(range(n)))
        b.update_known([dets[i] for i in order], [label[i] for i in order])
        c.update(dets)
        d.update([dets[i] for i in (order[::-1] if k == 0 else order)])
    assert c.total_new == d.total_new == n and c.total_associated == d.total_associated == n * 7
    for f in (b, c, d):
        np.testing.assert_allclose(f.pose, a.pose, atol=1e-9)
        np.testing.assert_allclose(f.pose_cov, a.pose_cov, atol=1e-12)
    idx_b = [b.known_ids[label[i]] for i in range(n)]
    assert sorted(idx_b) != idx_b or not np.array_equal(perm, np.arange(n))
    np.testing.assert_allclose(b.landmarks[idx_b], a.landmarks, atol=1e-9)
    np.testing.assert_allclose(b.landmark_covs[idx_b], a.landmark_covs, atol=1e-12)
    for f in (c, d):
        match = [int(np.argmin(np.linalg.norm(f.landmarks - lm, axis=1))) for lm in a.landmarks]
        assert sorted(match) == list(range(n))
        np.testing.assert_allclose(f.landmarks[match], a.landmarks, atol=1e-9)
        np.testing.assert_allclose(f.landmark_covs[match], a.landmark_covs, atol=1e-12)
    assert d.landmarks[0] == pytest.approx(a.landmarks[perm[-1]], abs=1e-9)  # d really reordered


def test_capacity_growth_preserves_state() -> None:
    rng = np.random.default_rng(8)
    small = EKFSLAM((0, 0, 0), EKFConfig(initial_capacity=1), np.eye(3) * 1e-4)
    big = EKFSLAM((0, 0, 0), EKFConfig(initial_capacity=64), np.eye(3) * 1e-4)
    for k in range(40):
        dets = [Detection(z=np.array([rng.uniform(0.5, 3), rng.uniform(-3, 3)]), R=R0)]
        ids = [k]
        for f in (small, big):
            f.predict_wheels([1.0, 1.1])
            f.update_known(dets, ids)
            if k % 3 == 0:
                f.update_known([Detection(z=np.array([1.0, 0.2]), R=R0)], [0])
    assert small.n_landmarks == 40
    np.testing.assert_array_equal(small.mean, big.mean)
    np.testing.assert_allclose(small.cov, big.cov, atol=1e-15)


# ---- covariance properties over many random cycles -----------------------------------------------
def test_covariance_symmetric_pd_over_10000_cycles() -> None:
    """Symmetric PD throughout; predict only adds noise (P_new - F P F^T >= 0, det grows, and with a
    pure rotation F = I so P_new >= P_old); an update never adds uncertainty (P_old - P_new >= 0)."""
    rng = np.random.default_rng(9)
    slam = EKFSLAM((0, 0, 0), EKFConfig(motion_noise=MotionNoiseConfig(0.05)), np.eye(3) * 1e-4)
    lms = rng.uniform(-3, 3, size=(6, 2))
    true = np.zeros(3)
    for cycle in range(10_000):
        P_old = slam.cov
        if rng.random() < 0.1:
            dphi = np.array([-1.0, 1.0]) * rng.uniform(0, 2)  # rotation on the spot: A = I
        else:
            dphi = rng.uniform(-3, 5, size=2)
        u = body_twist(dphi)
        F = np.eye(P_old.shape[0])
        F[:3, :3] = motion_jacobian(slam.pose, u)
        slam.predict_wheels(dphi)
        true = motion_model(true, u)
        P_new = slam.cov
        tol = 1e-12 * max(1.0, float(np.abs(P_new).max()))
        assert np.linalg.eigvalsh(P_new - F @ P_old @ F.T)[0] >= -tol, cycle
        if dphi[0] == -dphi[1]:
            assert np.linalg.eigvalsh(P_new - P_old)[0] >= -tol, cycle
        assert np.linalg.slogdet(P_new)[1] >= np.linalg.slogdet(P_old)[1] - 1e-9
        P_old = P_new
        visible = rng.permutation(len(lms))[: rng.integers(0, 4)]
        dets = []
        for i in visible:
            r, b = measurement_model(true, lms[i]) + rng.normal(size=2) * [0.02, 0.01]
            dets.append(Detection(z=np.array([max(r, 0.05), b]), R=R0))
        slam.update_known(dets, [int(i) for i in visible])
        P_new = slam.cov
        assert np.array_equal(P_new, P_new.T)
        assert np.linalg.eigvalsh(P_new)[0] > 0.0, cycle
        if P_new.shape == P_old.shape:
            assert np.linalg.eigvalsh(P_old - P_new)[0] >= -1e-12 * max(1.0, float(np.abs(P_old).max())), cycle
    assert slam.n_landmarks == 6


# ---- validation ------------------------------------------------------------------------------------
def test_invalid_inputs_raise_value_error() -> None:
    slam = EKFSLAM()
    for bad in ([np.nan, 0.0], [0.0, np.inf], [1.0]):
        with pytest.raises(ValueError, match="dphi"):
            slam.predict_wheels(bad)
    with pytest.raises(ValueError, match="dticks"):
        slam.predict(np.array([np.nan, 1.0]))
    with pytest.raises(ValueError, match="max_wheel_increment_rad"):
        slam.predict_wheels([1e6, 0.0])
    for z in ([np.nan, 0.0], [1.0, np.inf]):
        with pytest.raises(ValueError, match="detection z"):
            slam.update([SimpleNamespace(z=np.array(z), R=R0)])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="detection R"):
        slam.update([SimpleNamespace(z=np.array([1.0, 0.0]), R=np.array([[np.nan, 0], [0, 1]]))])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="positive definite"):
        slam.update([Detection(z=np.array([1.0, 0.0]), R=np.diag([1e-4, -1e-4]))])
    with pytest.raises(ValueError, match="range"):
        slam.update([Detection(z=np.array([1e9, 0.0]), R=R0)])
    with pytest.raises(ValueError, match="one id per detection"):
        slam.update_known([Detection(z=np.array([1.0, 0.0]), R=R0)], [])
    with pytest.raises(ValueError, match="start_cov"):
        EKFSLAM(start_cov=-np.eye(3))
    with pytest.raises(ValueError, match="pose"):
        EKFSLAM(start_pose=(np.nan, 0, 0))
    with pytest.raises(ValueError, match="new_landmark_prob"):
        EKFConfig(gate_prob=0.99, new_landmark_prob=0.9)
    with pytest.raises(ValueError, match="gate_prob"):
        EKFConfig(gate_prob=1.0)
    with pytest.raises(ValueError, match="half_track_m"):
        EKFConfig(half_track_m=0.0)
    assert slam.n_landmarks == 0 and slam.total_new == 0  # nothing half-applied
    np.testing.assert_array_equal(slam.pose, [0.0, 0.0, 0.0])


def test_max_landmarks_drops_and_counts() -> None:
    slam = EKFSLAM(config=EKFConfig(max_landmarks=2))
    stats = slam.update([Detection(z=np.array([1.0, a]), R=R0) for a in (-2.0, 0.0, 2.0)])
    assert slam.n_landmarks == 2 and stats.new == 2 and stats.rejected == 1


# ---- fuzzing ---------------------------------------------------------------------------------------
_finite_det = st.builds(
    lambda r, b, s0, s1, c: SimpleNamespace(
        z=np.array([r, b]), R=np.array([[s0 * s0, c * s0 * s1], [c * s0 * s1, s1 * s1]])
    ),
    st.floats(1e-3, 1e4),
    st.floats(-1e3, 1e3),
    st.floats(1e-5, 1e2),
    st.floats(1e-5, 1e2),
    st.floats(-0.99, 0.99),
)
_step = st.tuples(
    st.lists(st.integers(-6_000_000, 6_000_000), min_size=2, max_size=2),
    st.lists(_finite_det, max_size=4),
    st.booleans(),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(_step, min_size=1, max_size=12), st.floats(0.0, 1e3))
def test_fuzz_extreme_finite_inputs_never_give_nan(steps: list, start_var: float) -> None:
    slam = EKFSLAM((0.0, 0.0, 0.0), start_cov=np.eye(3) * start_var)
    for k, (ticks, dets, known) in enumerate(steps):
        slam.predict(np.array(ticks))
        if known:
            stats = slam.update_known(dets, [(k + i) % 3 for i in range(len(dets))])
        else:
            stats = slam.update(dets)
        assert stats.associated + stats.new + stats.rejected == len(dets)
        assert np.all(np.isfinite(slam.mean)) and np.all(np.isfinite(slam.cov))
        assert np.array_equal(slam.cov, slam.cov.T)
        assert all(math.isfinite(v) and v >= 0 for v in stats.nis)
        assert -np.pi < slam.pose[2] <= np.pi


_bad = st.sampled_from([np.nan, np.inf, -np.inf])


@settings(max_examples=40, deadline=None)
@given(_bad, st.integers(0, 1), st.integers(0, 5))
def test_fuzz_nan_inf_inputs_raise(bad: float, pos: int, where: int) -> None:
    slam = EKFSLAM()
    slam.update([Detection(z=np.array([1.0, 0.3]), R=R0)])
    before = slam.mean, slam.cov
    with pytest.raises(ValueError):
        if where == 0:
            ticks = np.array([10.0, 10.0])
            ticks[pos] = bad
            slam.predict(ticks)
        elif where == 1:
            dphi = [0.1, 0.1]
            dphi[pos] = bad
            slam.predict_wheels(dphi)
        elif where in (2, 3):
            z = np.array([1.0, 0.3])
            z[pos] = bad
            dets = [Detection(z=np.array([1.0, 0.3]), R=R0), SimpleNamespace(z=z, R=R0)]
            slam.update(dets) if where == 2 else slam.update_known(dets, [0, 1])
        else:
            R = R0.copy()
            R[pos, 1 - pos if where == 4 else pos] = bad
            slam.update([SimpleNamespace(z=np.array([1.0, 0.3]), R=R)])
    np.testing.assert_array_equal(slam.mean, before[0])  # rejected before anything changed
    np.testing.assert_array_equal(slam.cov, before[1])


def test_two_new_detections_of_one_object_in_a_scan_start_one_landmark() -> None:
    # e.g. a pillar split into two clusters: before any landmark exists, and next to existing ones
    R = np.diag([0.02**2, 0.01**2])
    ekf = EKFSLAM((0.0, 0.0, 0.0))
    stats = ekf.update([Detection(np.array([2.0, 0.30]), R), Detection(np.array([2.01, 0.305]), R)])
    assert (ekf.n_landmarks, stats.new, stats.rejected) == (1, 1, 1)
    # a genuinely different new object in the same scan is still added
    stats = ekf.update(
        [
            Detection(np.array([2.0, 0.30]), R),
            Detection(np.array([1.5, -1.0]), R),
            Detection(np.array([1.505, -1.002]), R),
        ]
    )
    assert ekf.n_landmarks == 2 and stats.new == 1 and stats.associated == 1 and stats.rejected == 1


def test_pose_measurement_update_equals_the_textbook_joseph_form() -> None:
    """H = [I_3 0]: x + K nu and (I - K H) P (I - K H)^T + K R K^T with K = P H^T (H P H^T + R)^-1;
    the heading innovation is wrapped; above the gate nothing changes."""
    rng = np.random.default_rng(7)
    slam = EKFSLAM((0.2, -0.1, 3.1), EKFConfig(), np.diag([0.01, 0.02, 0.005]))
    pose = slam.pose
    dets = [
        Detection(np.array([np.hypot(*(m - pose[:2])), np.arctan2(*(m - pose[:2])[::-1]) - pose[2]]), np.eye(2) * 4e-4)
        for m in (np.array([1.0, 0.5]), np.array([-0.5, 1.2]))
    ]
    slam.update(dets)
    x, P = slam.mean, slam.cov
    z = np.array([0.25, -0.05, -3.12])  # across the +-pi seam from theta = 3.1
    a = rng.normal(size=(3, 3))
    R = a @ a.T * 1e-3 + np.eye(3) * 1e-4
    H = np.zeros((3, x.size))
    H[:, :3] = np.eye(3)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    nu = z - x[:3]
    nu[2] = (nu[2] + np.pi) % (2 * np.pi) - np.pi
    ikh = np.eye(x.size) - K @ H
    nis = slam.pose_measurement_update(z, R)
    assert np.isclose(nis, nu @ np.linalg.solve(S, nu))
    expect = x + K @ nu
    expect[2] = (expect[2] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(slam.mean, expect, atol=1e-12)
    np.testing.assert_allclose(slam.cov, ikh @ P @ ikh.T + K @ R @ K.T, atol=1e-14)
    before = slam.mean
    assert slam.pose_measurement_update(z + np.array([5.0, 0, 0]), R, gate_d2=16.0) > 16.0
    np.testing.assert_array_equal(slam.mean, before)  # gated: unchanged


def test_inflate_pose_cov_adds_to_the_pose_block_only() -> None:
    slam = EKFSLAM((0.0, 0.0, 0.0), EKFConfig(), np.eye(3) * 1e-4)
    slam.update([Detection(np.array([1.0, 0.0]), np.eye(2) * 1e-4)])
    P = slam.cov
    slam.inflate_pose_cov(np.diag([1.0, 2.0, 3.0]))
    diff = slam.cov - P
    np.testing.assert_allclose(diff[:3, :3], np.diag([1.0, 2.0, 3.0]))
    assert np.count_nonzero(diff[3:, :]) == 0 and np.count_nonzero(diff[:, 3:]) == 0
    with pytest.raises(ValueError, match="positive semi-definite"):
        slam.inflate_pose_cov(-np.eye(3))
