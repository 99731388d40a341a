"""Scan de-skew against analytic scans: a robot moving past a wall and turning off-centre in a round room.

Each beam is ray-cast in closed form from the exact pose at its own acquisition time; after de-skew every
point must lie on the true surface as seen from the reference pose (to interpolation round-off), while the
raw scan read at the reference pose misses it by centimetres (so the checks can fail).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import LIDAR_SCAN_PERIOD_S, SCAN_OFFSET_X_M
from navgym.slam.deskew import (
    PoseHistory,
    beam_times,
    default_beam_angles,
    deskew_points,
    deskew_scan,
    interpolate_poses,
    period_from_rpm,
)

OFF = np.array([SCAN_OFFSET_X_M, 0.0])


def arc_pose(p0: np.ndarray, v: float, w: float, t: np.ndarray) -> np.ndarray:
    """Exact constant-twist motion from p0 over times t (eq. 3.20/3.21)."""
    th = p0[2] + w * t
    if abs(w) < 1e-12:
        x, y = p0[0] + v * t * math.cos(p0[2]), p0[1] + v * t * math.sin(p0[2])
    else:
        x = p0[0] + v / w * (np.sin(th) - math.sin(p0[2]))
        y = p0[1] - v / w * (np.cos(th) - math.cos(p0[2]))
    return np.stack([x, y, th], axis=1)


def sensor_rays(poses: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sensor origin (N, 2) and unit beam direction (N, 2) in the world for beam i at poses[i]."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    origin = poses[:, :2] + np.stack([c * OFF[0], s * OFF[0]], axis=1)
    phi = poses[:, 2] + angles
    return origin, np.stack([np.cos(phi), np.sin(phi)], axis=1)


def wall_scan(poses: np.ndarray, angles: np.ndarray, wall_x: float) -> tuple[np.ndarray, np.ndarray]:
    """Ranges to the line x = wall_x (valid where the beam points at it within 3.5 m)."""
    o, u = sensor_rays(poses, angles)
    with np.errstate(divide="ignore"):
        r = (wall_x - o[:, 0]) / u[:, 0]
    valid = (u[:, 0] > 1e-6) & (r <= 3.5) & (r >= 0.12)
    return np.where(valid, r, 0.0), valid


def circle_scan(poses: np.ndarray, angles: np.ndarray, radius: float) -> np.ndarray:
    """Ranges from inside a circular room of ``radius`` centred at the origin."""
    o, u = sensor_rays(poses, angles)
    b = np.einsum("ij,ij->i", o, u)
    return -b + np.sqrt(b * b - np.einsum("ij,ij->i", o, o) + radius * radius)


def to_world(ref: np.ndarray, pts: np.ndarray) -> np.ndarray:
    c, s = math.cos(ref[2]), math.sin(ref[2])
    return np.stack([ref[0] + c * pts[:, 0] - s * pts[:, 1], ref[1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def history(p0: np.ndarray, v: float, w: float, t0: float, t1: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    stamps = np.arange(t0, t1 + 0.5 * dt, dt)
    return stamps, arc_pose(p0, v, w, stamps)


def test_lds01_timing_convention() -> None:
    t = beam_times(10.0)  # LDS-01 defaults: 360 beams, 0.2 s, clockwise, stamped at the end
    T = LIDAR_SCAN_PERIOD_S
    assert t[359] == pytest.approx(10.0 - T + 0.5 * T / 360)  # device sample 0 is beam 359
    assert t[0] == pytest.approx(10.0 - 0.5 * T / 360)  # the last sample of the revolution
    assert np.allclose(np.diff(t), -T / 360)
    ccw = beam_times(10.0, 4, 0.4, clockwise=False, sweep_fraction=0.5)
    assert np.allclose(ccw, 10.0 - 0.2 + (np.arange(4) + 0.5) * 0.05)
    assert period_from_rpm(300.0) == pytest.approx(0.2) and period_from_rpm(0.0) == LIDAR_SCAN_PERIOD_S


def test_translation_past_a_wall_lands_every_point_on_the_wall() -> None:
    p0, v = np.array([0.0, 0.0, 0.0]), 0.22  # full speed along x toward a wall at x = 2
    stamp = 1.0
    t = beam_times(stamp)
    angles = default_beam_angles()
    ranges, valid = wall_scan(arc_pose(p0, v, 0.0, t), angles, 2.0)
    stamps, poses = history(p0, v, 0.0, 0.0, 1.2, 0.1)  # linear motion: interpolation is exact
    pts, ok = deskew_points(ranges, valid, t, stamps, poses, stamp)
    ref = arc_pose(p0, v, 0.0, np.array([stamp]))[0]
    assert np.array_equal(ok, valid) and ok.sum() > 100
    assert np.allclose(to_world(ref, pts[ok])[:, 0], 2.0, atol=1e-9)
    # the raw scan read at the reference pose misses the wall by up to v T
    raw = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], 1) + OFF
    assert np.abs(to_world(ref, raw[valid])[:, 0] - 2.0).max() > 0.5 * v * LIDAR_SCAN_PERIOD_S


def test_turning_off_centre_in_a_round_room_lands_every_point_on_the_circle() -> None:
    p0, w, radius = np.array([0.6, -0.3, 0.4]), 2.84, 2.0  # the Burger's top turn rate
    stamp = 0.7
    t = beam_times(stamp)
    ranges = circle_scan(arc_pose(p0, 0.0, w, t), default_beam_angles(), radius)
    valid = np.ones(360, dtype=bool)
    stamps, poses = history(p0, 0.0, w, 0.0, 1.0, 0.1)  # turning in place: heading is linear in time
    for t_ref in (stamp, stamp - 0.1, 0.3):  # any reference time inside the history
        ref = arc_pose(p0, 0.0, w, np.array([t_ref]))[0]
        pts, _ = deskew_points(ranges, valid, t, stamps, poses, t_ref)
        assert np.allclose(np.hypot(*to_world(ref, pts).T), radius, atol=1e-9)
    a = default_beam_angles()
    raw = np.stack([ranges * np.cos(a), ranges * np.sin(a)], 1) + OFF
    assert np.abs(np.hypot(*to_world(ref, raw).T) - radius).max() > 0.05


def test_generic_lidar_on_an_arc_binned_scan_stays_on_the_wall() -> None:
    """720 beams over 270 degrees, counterclockwise, 0.1 s sweeps, robot driving an arc."""
    n, fov = 720, math.radians(270.0)
    inc = fov / (n - 1)
    angles = -0.5 * fov + inc * np.arange(n)
    p0, v, w = np.array([0.0, 0.2, 0.3]), 0.2, 1.5
    stamp = 0.5
    t = beam_times(stamp, n, 0.1 / 0.75, clockwise=False, sweep_fraction=0.75)
    ranges, valid = wall_scan(arc_pose(p0, v, w, t), angles, 1.5)
    dt = 0.002
    stamps, poses = history(p0, v, w, 0.0, 0.6, dt)
    ref = arc_pose(p0, v, w, np.array([stamp]))[0]
    pts, ok = deskew_points(ranges, valid, t, stamps, poses, stamp, angles_rad=angles)
    chord_err = v * w * dt * dt / 8.0 + 1e-12  # linear interpolation of the arc between samples
    assert np.abs(to_world(ref, pts[ok])[:, 0] - 1.5).max() <= 2 * chord_err
    out = deskew_scan(ranges, valid, t, stamps, poses, stamp, angles_rad=angles, bin_angle_min_rad=angles[0],
                      bin_increment_rad=inc, n_bins=n)  # fmt: skip
    assert out.moved and out.valid.sum() > 0.9 * valid.sum()
    r = out.ranges_m[out.valid]
    a = angles[out.valid]
    world = to_world(ref, np.stack([r * np.cos(a), r * np.sin(a)], 1) + OFF)
    # a point is binned to the nearest bin angle: at most half an increment of arc off the surface
    assert np.all(np.abs(world[:, 0] - 1.5) <= r * 0.5 * inc + 2 * chord_err)
    src = out.source_index[out.valid]  # each bin holds the moved point of its source beam
    assert np.allclose(r, np.hypot(*(pts[src] - OFF).T))


def test_nearest_return_wins_a_shared_bin_and_emptied_bins_read_no_return() -> None:
    n = 8
    t = beam_times(0.2, n)
    stamps = np.array([0.0, 0.2])
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2 * math.pi / n]])  # one bin of turn over the revolution
    ranges = np.full(n, 1.0)
    ranges[3] = 0.5
    valid = np.ones(n, dtype=bool)
    valid[5] = False
    out = deskew_scan(ranges, valid, t, stamps, poses, 0.2, sensor_offset_xy=(0.0, 0.0))
    # beam i measured at the start of the turn by beam (n-1-i)'s slot: its bin shifts by a fraction of a bin
    pts, ok = deskew_points(ranges, valid, t, stamps, poses, 0.2, sensor_offset_xy=(0.0, 0.0))
    k = np.rint(np.mod(np.arctan2(pts[ok, 1], pts[ok, 0]), 2 * math.pi) / (2 * math.pi / n)).astype(int) % n
    for b in range(n):
        src = np.flatnonzero(ok)[k == b]
        if src.size == 0:
            assert not out.valid[b] and out.ranges_m[b] == 0.0 and out.source_index[b] == -1
        else:
            assert out.valid[b] and out.ranges_m[b] == pytest.approx(ranges[src].min())
    assert out.source_index[out.valid].size == np.unique(out.source_index[out.valid]).size
    far = deskew_scan(ranges, valid, t, stamps, poses, 0.2, sensor_offset_xy=(0.0, 0.0), max_range_m=0.9)
    assert far.valid.sum() == 1 and far.ranges_m[far.valid][0] == pytest.approx(0.5)


def test_no_motion_returns_the_scan_unchanged() -> None:
    ranges = np.linspace(0.2, 3.0, 360)
    valid = np.arange(360) % 7 != 0
    still = np.tile([1.0, 2.0, 0.5], (3, 1))
    out = deskew_scan(ranges, valid, beam_times(1.0), np.array([0.0, 0.5, 1.0]), still, 1.0)
    assert not out.moved and np.array_equal(out.valid, valid)
    assert np.array_equal(out.ranges_m[valid], ranges[valid]) and np.all(out.ranges_m[~valid] == 0.0)


def test_interpolation_takes_the_shortest_arc_and_holds_outside() -> None:
    stamps = np.array([0.0, 1.0])
    poses = np.array([[0.0, 0.0, math.pi - 0.1], [1.0, 2.0, -math.pi + 0.1]])
    p = interpolate_poses(stamps, poses, np.array([-1.0, 0.25, 0.5, 2.0]))
    assert np.allclose(p[0], poses[0]) and np.allclose(p[3], poses[1])
    assert p[1, 2] == pytest.approx(math.pi - 0.05) and abs(abs(p[2, 2]) - math.pi) < 1e-12
    assert np.allclose(p[1, :2], [0.25, 0.5])
    h = PoseHistory(maxlen=2)
    for s, q in ((0.0, (0, 0, 0)), (1.0, (1, 0, 0)), (2.0, (3, 0, 0))):
        h.append(s, q)
    assert len(h) == 2 and h.at(1.5)[0, 0] == pytest.approx(2.0) and h.at(0.0)[0, 0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="earlier"):
        h.append(1.5, (0, 0, 0))


def test_bad_input_is_rejected() -> None:
    t, stamps, poses = beam_times(1.0), np.array([0.0, 1.0]), np.zeros((2, 3))
    r, v = np.ones(360), np.ones(360, dtype=bool)
    with pytest.raises(ValueError, match="bool"):
        deskew_scan(r, v.astype(int), t, stamps, poses, 1.0)
    with pytest.raises(ValueError, match="one entry per beam"):
        deskew_scan(r, v, t[:10], stamps, poses, 1.0)
    with pytest.raises(ValueError, match="non-decreasing"):
        deskew_scan(r, v, t, stamps[::-1], poses, 1.0)
    with pytest.raises(ValueError, match="stamps"):
        deskew_scan(r, v, t, np.zeros(0), np.zeros((0, 3)), 1.0)
    with pytest.raises(ValueError, match="finite"):
        deskew_points(r, v, t, stamps, poses, float("nan"))
    with pytest.raises(ValueError, match="min_range_m"):
        deskew_scan(r, v, t, stamps, poses, 1.0, min_range_m=2.0, max_range_m=1.0)
    with pytest.raises(ValueError, match="sweep_fraction"):
        beam_times(1.0, sweep_fraction=0.0)
