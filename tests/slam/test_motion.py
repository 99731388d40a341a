"""Motion model eq. 3.19-3.22: kinematics, exact arc, smooth straight-line limit, Jacobians vs finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import HALF_TRACK_M, TICK_TO_RAD, TICKS_PER_REV, WHEEL_RADIUS_M
from navgym.geometry import wrap_angle
from navgym.slam.motion import (
    MotionNoiseConfig,
    body_twist,
    motion_jacobian,
    motion_jacobian_control,
    motion_jacobian_wheels,
    motion_model,
    ticks_to_wheel_increments,
    twist_jacobian,
    wheel_process_noise,
    wrap_scalar,
)
from tests.slam.synthetic import wheel_increments

THRESH = 1e-3  # the series/closed-form switch inside motion.py; tests straddle it


def _fd(f, x0: np.ndarray, h: float = 1e-6, wrap_rows: tuple[int, ...] = ()) -> np.ndarray:
    """Central finite differences of f at x0; rows in wrap_rows are angles (differences wrapped)."""
    cols = []
    for i in range(x0.size):
        e = np.zeros_like(x0)
        e[i] = h
        d = f(x0 + e) - f(x0 - e)
        for r in wrap_rows:
            d[r] = wrap_angle(d[r])
        cols.append(d / (2 * h))
    return np.stack(cols, axis=1)


def test_ticks_to_wheel_increments() -> None:
    np.testing.assert_allclose(
        ticks_to_wheel_increments(np.array([TICKS_PER_REV, -TICKS_PER_REV])), [2 * np.pi, -2 * np.pi]
    )
    np.testing.assert_allclose(ticks_to_wheel_increments(np.array([1, 0])), [TICK_TO_RAD, 0.0])
    for bad in ([np.nan, 0.0], [0.0, np.inf], [1, 2, 3]):
        with pytest.raises(ValueError, match="dticks"):
            ticks_to_wheel_increments(np.array(bad))


def test_body_twist_inverts_inverse_kinematics() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        v, w, dt = rng.uniform(-0.3, 0.3), rng.uniform(-3, 3), rng.uniform(0.01, 0.5)
        u = body_twist(wheel_increments(v, w, dt), WHEEL_RADIUS_M, HALF_TRACK_M)  # eq. 3.17-3.18 then 3.19
        np.testing.assert_allclose(u, [w * dt, v * dt], atol=1e-14)


def test_arc_matches_eq_3_21_and_straight_matches_eq_3_20() -> None:
    rng = np.random.default_rng(1)
    for _ in range(100):
        p = rng.uniform([-3, -3, -np.pi], [3, 3, np.pi])
        w, dx = rng.uniform(0.01, 2.0) * rng.choice([-1, 1]), rng.uniform(-0.5, 0.5)
        th = p[2]
        expect = [
            p[0] + dx / w * (math.sin(th + w) - math.sin(th)),
            p[1] + dx / w * (-math.cos(th + w) + math.cos(th)),
            wrap_angle(th + w),
        ]
        np.testing.assert_allclose(motion_model(p, [w, dx]), expect, atol=1e-12)
        straight = [p[0] + dx * math.cos(th), p[1] + dx * math.sin(th), th]
        np.testing.assert_allclose(motion_model(p, [0.0, dx]), straight, atol=1e-15)


def test_arc_halves_compose() -> None:
    """Constant curvature: two half arcs end where the whole arc ends (exact integration, any w)."""
    rng = np.random.default_rng(2)
    for w in (0.0, 1e-9, 0.9 * THRESH, THRESH, 1.1 * THRESH, 0.3, -2.5):
        p = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi])
        u = np.array([w, 0.37])
        half = motion_model(motion_model(p, u / 2), u / 2)
        np.testing.assert_allclose(half[:2], motion_model(p, u)[:2], atol=1e-13)
        assert abs(wrap_angle(half[2] - motion_model(p, u)[2])) < 1e-13


@pytest.mark.parametrize("theta", [0.3, np.pi - 1e-8, -np.pi + 1e-8, np.pi])
@pytest.mark.parametrize("w", [0.0, 1e-12, 1e-6, THRESH * (1 - 1e-9), THRESH * (1 + 1e-9), -THRESH, 0.2, -1.7])
def test_jacobians_match_finite_differences(theta: float, w: float) -> None:
    p = np.array([0.4, -1.2, theta])
    u = np.array([w, 0.05])
    g = lambda pp: motion_model(pp, u)  # noqa: E731
    np.testing.assert_allclose(motion_jacobian(p, u), _fd(g, p, wrap_rows=(2,)), atol=1e-8)
    gu = lambda uu: motion_model(p, uu)  # noqa: E731
    np.testing.assert_allclose(motion_jacobian_control(p, u), _fd(gu, u, wrap_rows=(2,)), atol=1e-8)
    dphi = np.linalg.solve(twist_jacobian(WHEEL_RADIUS_M, HALF_TRACK_M), u)
    gw = lambda dd: motion_model(p, body_twist(dd))  # noqa: E731
    np.testing.assert_allclose(motion_jacobian_wheels(p, dphi), _fd(gw, dphi, wrap_rows=(2,)), atol=1e-8)


def test_no_jump_across_straight_arc_switch() -> None:
    """g and its Jacobians are continuous where the series hands over to the closed form."""
    p = np.array([0.1, 0.2, 2.0])
    for sign in (1.0, -1.0):
        lo, hi = np.array([sign * THRESH * (1 - 1e-12), 0.2]), np.array([sign * THRESH * (1 + 1e-12), 0.2])
        np.testing.assert_allclose(motion_model(p, lo), motion_model(p, hi), atol=1e-14)
        np.testing.assert_allclose(motion_jacobian(p, lo), motion_jacobian(p, hi), atol=1e-14)
        np.testing.assert_allclose(motion_jacobian_control(p, lo), motion_jacobian_control(p, hi), atol=1e-12)
    # and the w -> 0 limit is the straight line of eq. 3.20, approached smoothly (O(w))
    for w in (1e-4, 1e-6, 1e-8):
        d = motion_model(p, [w, 0.2]) - motion_model(p, [0.0, 0.2])
        assert np.all(np.abs(d[:2]) <= 0.2 * w)


def test_wrap_scalar_matches_wrap_angle() -> None:
    for a in (-7.0, -np.pi, np.pi, 0.0, 3 * np.pi, -3 * np.pi, 1e6, -1e-300, 5.5):
        assert wrap_scalar(a) == pytest.approx(wrap_angle(a), abs=1e-9)
        assert -np.pi < wrap_scalar(a) <= np.pi


def test_wheel_process_noise() -> None:
    cfg = MotionNoiseConfig(wheel_noise_frac=0.1, wheel_noise_floor_rad=0.01, wheel_noise_var_per_rad=0.002)
    q = wheel_process_noise(np.array([2.0, -0.5]), cfg)
    np.testing.assert_allclose(q, np.diag([0.2**2 + 0.004 + 1e-4, 0.05**2 + 0.001 + 1e-4]))
    np.testing.assert_allclose(wheel_process_noise(np.zeros(2), cfg), np.diag([1e-4, 1e-4]))
    with pytest.raises(ValueError, match="wheel_noise_frac"):
        MotionNoiseConfig(wheel_noise_frac=-1.0)
    with pytest.raises(ValueError, match="wheel_noise_floor_rad"):
        MotionNoiseConfig(wheel_noise_floor_rad=float("nan"))
    with pytest.raises(ValueError, match="Q = 0"):
        MotionNoiseConfig(0.0, 0.0, 0.0)


def test_invalid_inputs_raise() -> None:
    with pytest.raises(ValueError, match="pose"):
        motion_model([0.0, np.nan, 0.0], [0.0, 0.1])
    with pytest.raises(ValueError, match="u must"):
        motion_jacobian([0.0, 0.0, 0.0], [np.inf, 0.1])
    with pytest.raises(ValueError, match="wheel_radius_m"):
        body_twist([0.1, 0.1], 0.0, 0.08)


@pytest.mark.parametrize("dphi", [(0.3, 0.3), (0.1, 0.4), (-0.2, 0.2), (1e-7, 2e-7), (0.5, -0.1)])
def test_the_scalar_arc_equals_the_filter_motion_model(dphi: tuple[float, float]) -> None:
    # one physical model: the arc every simulator and dead reckoning uses is the filter's g (eq. 3.21)
    from navgym.slam.motion import arc_pose, body_twist, dead_reckon, motion_model

    pose = np.array([0.4, -1.2, 2.9])
    x, y, th = arc_pose(*pose, *dphi)
    g = motion_model(pose, body_twist(np.array(dphi)))
    np.testing.assert_allclose([x, y], g[:2], atol=1e-12)
    assert abs(np.angle(np.exp(1j * (th - g[2])))) < 1e-12
    ticks = np.array([4096, 2048])
    np.testing.assert_allclose(
        dead_reckon(pose, ticks), motion_model(pose, body_twist(ticks * 2 * np.pi / 4096)), atol=1e-12
    )


def test_motion_model_many_equals_the_scalar_model_through_zero_rotation() -> None:
    from navgym.slam.motion import motion_model_many

    rng = np.random.default_rng(4)
    pose = np.array([0.3, -0.2, 3.1])
    u = np.c_[rng.normal(0.0, 0.6, 60), rng.normal(0.0, 0.2, 60)]
    u[:10, 0] = rng.normal(0.0, 3e-4, 10)  # the series branch
    u[10, 0] = 0.0
    want = np.array([motion_model(pose, ui) for ui in u])
    np.testing.assert_allclose(motion_model_many(pose, u), want, rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="finite"):
        motion_model_many(pose, np.array([[np.nan, 0.1]]))
