"""Regulated pure pursuit: geometry of the pursuit arc, the regulations, the limits, closed-loop tracking."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navgym.constants import FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_LINEAR_MPS
from navgym.control import (
    PurePursuit,
    PurePursuitConfig,
    lookahead_point,
    project_onto_path,
    pursuit_curvature,
    remaining_length,
)

VMAX = FIRMWARE_MAX_LINEAR_MPS
WMAX = FIRMWARE_MAX_ANGULAR_RADPS


def straight(length_m: float = 5.0, n: int = 101) -> np.ndarray:
    return np.stack([np.linspace(0.0, length_m, n), np.zeros(n)], axis=1)


def circle(radius_m: float, n: int = 4000, turns: float = 0.9) -> np.ndarray:
    """Counter-clockwise arc of a circle centred at (0, R), starting at the origin heading +x."""
    a = np.linspace(0.0, turns * 2 * np.pi, n)
    return np.stack([radius_m * np.sin(a), radius_m * (1 - np.cos(a))], axis=1)


def unicycle_step(pose: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """Exact integration of x' = v cos th, y' = v sin th, th' = w over dt at constant (v, w)."""
    x, y, th = pose
    if abs(w) < 1e-12:
        return np.array([x + v * dt * math.cos(th), y + v * dt * math.sin(th), th])
    th2 = th + w * dt
    return np.array([x + v / w * (math.sin(th2) - math.sin(th)), y - v / w * (math.cos(th2) - math.cos(th)), th2])


# ------------------------------------------------------------------------------- geometry
def test_straight_path_drives_straight_at_full_speed() -> None:
    cmd = PurePursuit().compute(np.array([0.5, 0.0, 0.0]), straight())
    assert cmd.mode == "track"
    assert cmd.omega_radps == pytest.approx(0.0, abs=1e-12)
    assert cmd.v_mps == pytest.approx(VMAX)
    assert cmd.cross_track_m == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("radius_m", [0.8, 1.5, 3.0])
def test_circle_path_curvature_is_inverse_radius(radius_m: float) -> None:
    pp = PurePursuit()
    path = circle(radius_m)
    cmd = pp.compute(np.array([0.0, 0.0, 0.0]), path)
    assert cmd.curvature_1pm == pytest.approx(1.0 / radius_m, rel=1e-4)
    assert cmd.v_mps == pytest.approx(VMAX)  # r >= regulated_min_radius_m: no curvature regulation
    assert cmd.omega_radps == pytest.approx(cmd.v_mps / radius_m, rel=1e-4)


def test_tight_circle_is_slowed_by_curvature_regulation() -> None:
    cfg = PurePursuitConfig()
    radius = 0.5 * cfg.regulated_min_radius_m
    cmd = PurePursuit(cfg).compute(np.array([0.0, 0.0, 0.0]), circle(radius))
    assert cmd.curvature_1pm == pytest.approx(1.0 / radius, rel=1e-4)
    assert cmd.v_mps == pytest.approx(VMAX * radius / cfg.regulated_min_radius_m, rel=1e-4)
    assert cmd.omega_radps == pytest.approx(cmd.v_mps / radius, rel=1e-4)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.05, 10.0),
    st.floats(-3.0, 3.0).filter(lambda a: abs(a) > 1e-3),
    st.floats(-math.pi, math.pi),
    st.booleans(),
)
def test_pursuit_curvature_of_any_point_on_the_tangent_circle(
    radius: float, arc: float, heading: float, left: bool
) -> None:
    """Every point of the circle tangent to the heading through the robot gives kappa = +-1/R."""
    sign = 1.0 if left else -1.0
    pose = np.array([0.3, -0.2, heading])
    centre = pose[:2] + sign * radius * np.array([-math.sin(heading), math.cos(heading)])
    phi = heading - sign * math.pi / 2 + sign * arc  # angle of the point as seen from the centre
    point = centre + radius * np.array([math.cos(phi), math.sin(phi)])
    if np.hypot(*(point - pose[:2])) < 1e-3 * radius:
        return
    assert pursuit_curvature(pose, point) == pytest.approx(sign / radius, rel=1e-6)


def test_lookahead_point_lies_on_the_circle_and_on_the_path() -> None:
    path = circle(1.0, n=500)
    xy = np.array([0.05, 0.02])
    seg, t, _ = project_onto_path(path, xy)
    for lookahead in (0.2, 0.4, 0.9):
        p = lookahead_point(path, xy, lookahead, seg, t)
        assert np.hypot(*(p - xy)) == pytest.approx(lookahead, abs=1e-9)
        _, _, d = project_onto_path(path, p)
        assert d < 1e-9
    np.testing.assert_allclose(lookahead_point(path, xy, 100.0, seg, t), path[-1])


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 10_000))
def test_projection_matches_dense_sampling(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(size=(6, 2)), axis=0)
    xy = rng.normal(size=2) * 2
    seg, t, d = project_onto_path(path, xy)
    s = np.linspace(0, 1, 2001)[:, None]
    dense = np.vstack([a + s * (b - a) for a, b in itertools.pairwise(path)])
    assert d == pytest.approx(np.min(np.linalg.norm(dense - xy, axis=1)), abs=2e-3)
    foot = path[seg] + t * (path[seg + 1] - path[seg])
    assert np.hypot(*(foot - xy)) == pytest.approx(d, abs=1e-12)
    total = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    done = float(np.linalg.norm(np.diff(path[: seg + 1], axis=0), axis=1).sum()) + t * np.hypot(
        *(path[seg + 1] - path[seg])
    )
    assert remaining_length(path, seg, t) == pytest.approx(total - done, abs=1e-9)


# ------------------------------------------------------------------------------- regulation
@pytest.mark.parametrize("heading", [math.pi / 2 + 0.2, math.pi - 0.1, -2.0])
def test_large_heading_error_rotates_in_place_toward_the_path(heading: float) -> None:
    cmd = PurePursuit().compute(np.array([0.0, 0.0, heading]), straight())
    assert cmd.mode == "rotate"
    assert cmd.v_mps == 0.0
    bearing = math.atan2(cmd.carrot_xy[1], cmd.carrot_xy[0]) - heading
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    assert np.sign(cmd.omega_radps) == np.sign(bearing)
    assert 0 < abs(cmd.omega_radps) <= WMAX


def test_small_heading_error_tracks() -> None:
    cmd = PurePursuit().compute(np.array([0.0, 0.0, 0.3]), straight())
    assert cmd.mode == "track"
    assert cmd.v_mps > 0 and cmd.omega_radps < 0  # turn right, back onto the x axis


def test_speed_decreases_near_the_goal() -> None:
    cfg = PurePursuitConfig()
    path = straight(3.0, 301)
    speeds = []
    for x in np.linspace(3.0 - 2 * cfg.approach_distance_m, 3.0 - 1.5 * cfg.goal_tolerance_m, 40):
        speeds.append(PurePursuit(cfg).compute(np.array([x, 0.0, 0.0]), path).v_mps)
    s = np.array(speeds)
    assert np.all(np.diff(s) <= 1e-12)  # non-increasing as the goal comes closer
    assert s[0] == pytest.approx(VMAX)
    assert s[-1] < 0.25 * VMAX
    assert s[-1] >= cfg.min_approach_linear_mps - 1e-12
    stop = PurePursuit(cfg).compute(np.array([3.0 - 0.5 * cfg.goal_tolerance_m, 0.0, 0.0]), path)
    assert stop.mode == "arrived" and stop.v_mps == 0.0 and stop.omega_radps == 0.0


def test_speed_decreases_near_obstacles() -> None:
    cfg = PurePursuitConfig()
    pose, path = np.array([0.5, 0.0, 0.0]), straight()
    clearances = np.linspace(0.0, 2 * cfg.obstacle_scaling_distance_m, 30)
    s = np.array([PurePursuit(cfg).compute(pose, path, clearance_m=c).v_mps for c in clearances])
    assert np.all(np.diff(s) >= -1e-12)  # more clearance, never slower
    assert s[0] == pytest.approx(cfg.regulated_min_linear_mps)
    assert s[-1] == pytest.approx(VMAX)
    mid = cfg.obstacle_scaling_distance_m / 2
    v_mid = PurePursuit(cfg).compute(pose, path, clearance_m=mid).v_mps
    assert v_mid == pytest.approx(VMAX * mid / cfg.obstacle_scaling_distance_m)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 100_000), st.floats(0.0, 1.0))
def test_output_always_within_limits(seed: int, clearance: float) -> None:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(scale=0.3, size=(rng.integers(1, 12), 2)), axis=0)
    pose = np.array([*rng.normal(scale=0.5, size=2), rng.uniform(-np.pi, np.pi)])
    pp = PurePursuit()
    for _ in range(3):  # also after the lookahead adapted to a speed
        cmd = pp.compute(pose, path, clearance_m=clearance)
        assert abs(cmd.v_mps) <= VMAX + 1e-12
        assert abs(cmd.omega_radps) <= WMAX + 1e-12
        assert math.isfinite(cmd.v_mps) and math.isfinite(cmd.omega_radps)
        if cmd.mode == "track" and cmd.v_mps > 0:
            assert cmd.omega_radps == pytest.approx(cmd.v_mps * cmd.curvature_1pm)  # curvature kept


def test_saturated_turn_keeps_the_curvature() -> None:
    cfg = PurePursuitConfig(max_angular_radps=0.5, regulated_min_radius_m=0.0, regulated_min_linear_mps=0.0)
    cmd = PurePursuit(cfg).compute(np.array([0.0, 0.0, 0.0]), circle(0.2))
    assert cmd.omega_radps == pytest.approx(0.5)
    assert cmd.omega_radps / cmd.v_mps == pytest.approx(cmd.curvature_1pm)


# ------------------------------------------------------------------------------- closed loop
def _simulate(path: np.ndarray, pose: np.ndarray, dt: float = 0.2, steps: int = 1500) -> tuple[list[float], np.ndarray]:
    pp = PurePursuit()
    cross = []
    for _ in range(steps):
        cmd = pp.compute(pose, path)
        if cmd.mode == "arrived":
            break
        cross.append(project_onto_path(path, pose[:2])[2])
        pose = unicycle_step(pose, cmd.v_mps, cmd.omega_radps, dt)
    return cross, pose


def test_closed_loop_tracks_a_smooth_path() -> None:
    s = np.linspace(0.0, 2 * np.pi, 800)
    path = np.stack([0.6 * s, 0.8 * np.sin(s)], axis=1)  # S-curve, radius 0.45 m at the crests
    cross, pose = _simulate(path, np.array([0.0, 0.0, math.atan2(0.8, 0.6)]))
    assert np.hypot(*(pose[:2] - path[-1])) <= PurePursuitConfig().goal_tolerance_m + 1e-9
    assert max(cross) < 0.05


def test_closed_loop_recovers_from_an_offset_and_follows_a_corner() -> None:
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    cross, pose = _simulate(path, np.array([0.0, 0.3, -0.4]))
    assert np.hypot(*(pose[:2] - path[-1])) <= PurePursuitConfig().goal_tolerance_m + 1e-9
    assert cross[0] == pytest.approx(0.3)
    late = np.array(cross[len(cross) // 5 :])
    assert late.max() < 0.2  # corner cutting is bounded by the lookahead
    assert np.median(late) < 0.03


# ------------------------------------------------------------------------------- validation, purity
@pytest.mark.parametrize(
    "kw",
    [
        {"max_linear_mps": 0.0},
        {"max_angular_radps": -1.0},
        {"min_lookahead_m": 0.5, "max_lookahead_m": 0.2},
        {"rotate_to_heading_threshold_rad": 4.0},
        {"regulated_min_linear_mps": 1.0},
        {"goal_tolerance_m": float("nan")},
    ],
)
def test_config_rejects_bad_values(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        PurePursuitConfig(**kw)


def test_bad_inputs_raise() -> None:
    pp = PurePursuit()
    with pytest.raises(ValueError):
        pp.compute(np.zeros(3))  # no path yet
    with pytest.raises(ValueError):
        pp.compute(np.zeros(2), straight())
    with pytest.raises(ValueError):
        pp.compute(np.zeros(3), np.zeros((3, 3)))


def test_control_does_not_import_pybullet() -> None:
    code = 'import sys; sys.modules["pybullet"] = None; import navgym.control; print("ok")'
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_progress_is_public_and_monotone_along_the_path() -> None:
    """``segment_index`` (what the planner agent reads) follows the robot's projection forward."""
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    pp = PurePursuit()
    assert pp.segment_index == 0 and pp.path is None
    seen = []
    for x, y in [(0.2, 0.05), (1.4, 0.02), (1.9, 0.3), (0.5, 0.0), (2.02, 0.8)]:
        pp.compute(np.array([x, y, 0.0]), path)
        seen.append(pp.segment_index)
    # 1.4 -> segment 1; (1.9, 0.3) projects onto the last segment; (0.5, 0) is a clearly closer earlier
    # segment (recovery), then forward again
    assert seen == [0, 1, 2, 0, 2]
    np.testing.assert_array_equal(pp.path, path)
    pp.set_path(path[::-1].copy())
    assert pp.segment_index == 0
