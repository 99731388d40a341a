"""The motion inside a control period: a wheel ramping at a bounded acceleration, recovered from its start
rate and its increment over the period, against a fine numerical integration of that ramp."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import HALF_TRACK_M, WHEEL_RADIUS_M
from navgym.slam.deskew import bin_points, points_polar
from navgym.slam.motion import body_twist, motion_model
from navgym.slam.wheel_ramp import intra_step_poses, ramp_wheel_angles

T = 0.2
A = 75.0


def _integrate(w0: float, target: float, accel: float, times: np.ndarray) -> tuple[np.ndarray, float]:
    """Wheel angle at ``times`` for a rate moving from w0 toward target at accel, by 2e4 trapezoid steps."""
    n = 20_000
    dt = T / n
    w, phi, out, k = w0, 0.0, [], 0
    grid = np.sort(times)
    for i in range(n + 1):
        while k < grid.size and grid[k] <= i * dt + 1e-15:
            out.append(phi)
            k += 1
        step = float(np.clip(target - w, -accel * dt, accel * dt))
        w_next = w + step
        phi += 0.5 * (w + w_next) * dt
        w = w_next
    return np.array(out), w


@pytest.mark.parametrize(("w0", "target"), [(0.0, 5.0), (4.0, -4.0), (3.0, 3.2), (-2.0, 6.0), (1.0, 1.0)])
def test_ramp_recovers_the_end_rate_and_the_angles_inside_the_period(w0: float, target: float) -> None:
    times = np.linspace(0.0, T, 9)
    truth, w_end = _integrate(w0, target, A, times)
    dphi = truth[-1]
    phis, w1 = ramp_wheel_angles(np.array([w0, w0]), np.array([dphi, dphi]), T, A, times)
    assert w1[0] == pytest.approx(w_end, abs=1e-6)
    np.testing.assert_allclose(phis[:, 0], truth, atol=1e-7)
    np.testing.assert_allclose(phis[:, 1], truth, atol=1e-7)


def test_linear_rates_without_an_acceleration_limit_and_a_ramp_longer_than_the_period() -> None:
    times = np.linspace(0.0, T, 5)
    phis, w1 = ramp_wheel_angles(np.array([0.0, 2.0]), np.array([0.4, 0.4]), T, 0.0, times)
    np.testing.assert_allclose(phis, np.outer(times / T, [0.4, 0.4]), atol=1e-12)
    np.testing.assert_allclose(w1, [2.0, 2.0])
    # a start rate the increment cannot reach at A within the period: constant acceleration, same increment
    phis, w1 = ramp_wheel_angles(np.array([0.0, 0.0]), np.array([2.0, -2.0]), T, A, times)
    np.testing.assert_allclose(phis[-1], [2.0, -2.0], atol=1e-12)
    np.testing.assert_allclose(w1, [20.0, -20.0])
    with pytest.raises(ValueError, match="accel_radps2"):
        ramp_wheel_angles(np.zeros(2), np.zeros(2), T, -1.0, times)


def test_intra_step_poses_run_from_start_to_end_along_the_ramped_arc() -> None:
    start = np.array([0.3, -0.2, 0.4])
    w0 = np.array([2.0, 6.0])  # turning left, then reversing the turn
    targets = np.array([6.0, 2.0])
    times = np.linspace(0.0, T, 9)
    left, _ = _integrate(w0[0], targets[0], A, times)
    right, _ = _integrate(w0[1], targets[1], A, times)
    dphi = np.array([left[-1], right[-1]])
    end = motion_model(start, body_twist(dphi, WHEEL_RADIUS_M, HALF_TRACK_M))
    ts, poses, w1 = intra_step_poses(start, end, dphi, w0, T, A, WHEEL_RADIUS_M, HALF_TRACK_M, n_samples=8)
    np.testing.assert_allclose(ts, times)
    np.testing.assert_allclose(w1, targets, atol=1e-6)
    np.testing.assert_allclose(poses[0], start, atol=1e-12)
    np.testing.assert_allclose(poses[-1], end, atol=1e-12)
    want = np.array([motion_model(start, body_twist(np.array([a, b]), WHEEL_RADIUS_M, HALF_TRACK_M))
                     for a, b in zip(left, right, strict=True)])  # fmt: skip
    np.testing.assert_allclose(poses, want, atol=1e-7)
    # the constant-rate interpolation misses the mid-period heading by far more
    lin = start[2] + (times / T) * (end[2] - start[2])
    assert np.abs(lin - want[:, 2]).max() > 100 * np.abs(poses[:, 2] - want[:, 2]).max()


def test_points_polar_keeps_every_point_at_its_own_angle_and_sorts_across_the_seam() -> None:
    rng = np.random.default_rng(0)
    n = 360
    nominal = np.arange(n) * (2 * math.pi / n)
    off = np.array([-0.032, 0.0])
    shift = np.where(np.arange(n) > 350, 0.12, 0.0) + rng.uniform(-0.004, 0.004, n)  # the last beams moved past 0
    r = rng.uniform(0.5, 3.0, n)
    ok = rng.random(n) > 0.1
    pts = np.stack([r * np.cos(nominal + shift) + off[0], r * np.sin(nominal + shift) + off[1]], axis=1)
    pts[~ok] = np.nan
    rr, vv, aa = points_polar(pts, ok, off, nominal, full_circle=True)
    assert np.all(np.diff(aa) >= 0.0) and aa[0] >= 0.0 and aa[-1] < 2 * math.pi
    back = np.stack([rr[vv] * np.cos(aa[vv]) + off[0], rr[vv] * np.sin(aa[vv]) + off[1]], axis=1)
    want = pts[ok]
    key = lambda p: np.lexsort((p[:, 1], p[:, 0]))  # noqa: E731
    np.testing.assert_allclose(back[key(back)], want[key(want)], atol=1e-12)
    assert vv.sum() == ok.sum()
    # binning the same points moves each to its bin's angle: up to half a beam spacing off
    binned = bin_points(pts, ok, off, n, 2 * math.pi / n, 0.0, 0.01, 10.0)
    ang_err = np.abs(
        np.angle(np.exp(1j * (nominal[binned.valid] - (nominal + shift)[binned.source_index[binned.valid]])))
    )
    assert ang_err.max() > 0.003
