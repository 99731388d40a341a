"""The leave-one-out residual: zero for self-consistent poses, growing with drift, blind to time neighbours."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.eval.consistency import leave_one_out_residual, scan_points_world

ANGLES = np.deg2rad(np.arange(360.0))


def _room_ranges(pose: np.ndarray, half: float = 2.0) -> np.ndarray:
    """Ranges from ``pose`` to the walls of a square room [-half, half]^2 (exact ray/box intersection)."""
    a = pose[2] + ANGLES
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - pose[0]) / c, (-half - pose[0]) / c)
        ty = np.where(s > 0, (half - pose[1]) / s, (-half - pose[1]) / s)
    return np.minimum(np.abs(tx), np.abs(ty))


def _loop(n: int = 240) -> tuple[np.ndarray, np.ndarray]:
    """Two laps of a 0.8 m circle, one scan a second."""
    t = np.linspace(0, 4 * np.pi, n, endpoint=False)
    poses = np.column_stack([0.8 * np.cos(t), 0.8 * np.sin(t), t + np.pi / 2])
    return poses, np.arange(n) * 1.0


def _over_read(true: np.ndarray, frac: float) -> np.ndarray:
    """Dead reckoning of the loop with every turn over-read by ``frac`` (the Mines logs' ~10 %)."""
    turned = true[:, 2] - true[0, 2]
    th = true[:, 2] + frac * turned
    step = 0.8 * (4 * np.pi / len(true))
    xy = true[0, :2] + np.vstack([[0.0, 0.0], np.cumsum(step * np.column_stack([np.cos(th), np.sin(th)]), 0)[:-1]])
    return np.column_stack([xy, th])


def _points(true: np.ndarray, believed: np.ndarray) -> list[np.ndarray]:
    valid = np.ones(360, dtype=bool)
    return [scan_points_world(b, _room_ranges(p), valid, ANGLES, 0.0) for p, b in zip(true, believed, strict=True)]


def test_true_poses_are_consistent_and_drift_is_not() -> None:
    true, stamps = _loop()
    exact = leave_one_out_residual(_points(true, true), stamps, window_s=30.0)
    assert exact.mean_m < 0.05  # points on the walls, within a cell of the others' walls
    drifted = leave_one_out_residual(_points(true, _over_read(true, 0.10)), stamps, window_s=30.0)
    assert drifted.mean_m > 3 * exact.mean_m
    mild = leave_one_out_residual(_points(true, _over_read(true, 0.05)), stamps, window_s=30.0)
    assert exact.mean_m < mild.mean_m < drifted.mean_m  # monotone in the drift


def test_time_neighbours_cannot_vouch_for_each_other() -> None:
    true, stamps = _loop()
    drift = _over_read(true, 0.10)
    # leaving out only the scan itself, the drifted neighbours agree: the window is what exposes drift
    only_self = leave_one_out_residual(_points(true, drift), None)
    windowed = leave_one_out_residual(_points(true, drift), stamps, window_s=30.0)
    assert windowed.mean_m > 2 * only_self.mean_m


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="at least one scan"):
        leave_one_out_residual([])
    with pytest.raises(ValueError, match="non-decreasing"):
        leave_one_out_residual([np.zeros((1, 2)), np.zeros((1, 2))], np.array([1.0, 0.0]))


def test_map_entropy_is_lower_for_a_crisp_map() -> None:
    from navgym.eval.consistency import mean_map_entropy

    true, _stamps = _loop()
    crisp = mean_map_entropy(np.vstack(_points(true, true)[::4]), stride=8)  # a subsample: same contrast, fast
    smeared = mean_map_entropy(np.vstack(_points(true, _over_read(true, 0.10))[::4]), stride=8)
    assert crisp < smeared - 0.3  # nats: drift smears the walls
    with pytest.raises(ValueError, match="radius_m > 0"):
        mean_map_entropy(np.zeros((10, 2)), radius_m=0.0)
