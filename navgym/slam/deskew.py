"""Scan de-skew for a rotating 2D lidar: every beam moved from the pose it was measured at into one pose.

A rotating lidar measures its beams one after another over a revolution, so a scan taken while the robot
moves is skewed: beam i was measured from the robot pose at its own time t_i. With the odometry poses over
the revolution (a short history of (stamp, pose), interpolated linearly, heading on the shortest arc) each
beam end point is taken from the sensor frame at t_i to the world (eq. 4.7 with the pose at t_i) and back
into the sensor frame of the pose at a chosen reference time, then (optionally) re-binned to beam angles:

    p_world = R(theta_i) (R_s r_i u(alpha_i) + o_s) + t_i            (eq. 4.7, sensor offset o_s)
    p_ref   = R(theta_ref)^T (p_world - t_ref) - o_s                 (the inverse of eq. 4.7 at t_ref)

The default timing is the LDS-01's (what ``navgym.real.backend`` used before this module existed): beam i
(i degrees CCW) is device sample n = N - 1 - i (the head turns clockwise), measured at
``stamp - T + (n + 0.5) T / N`` with T = 60 / rpm (0.2 s at 300 rpm), the scan stamped at the end of its
revolution. Any beam count, field of view and direction are parameters of :func:`beam_times`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_BEAMS, LIDAR_MAX_RANGE_M, LIDAR_MIN_RANGE_M, LIDAR_SCAN_PERIOD_S, SCAN_OFFSET_X_M
from navgym.geometry import FloatArray, wrap_angle

__all__ = [
    "DeskewedScan",
    "PoseHistory",
    "beam_times",
    "bin_points",
    "default_beam_angles",
    "deskew_points",
    "deskew_scan",
    "interpolate_poses",
    "period_from_rpm",
    "points_polar",
]

BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


def default_beam_angles(n_beams: int = LIDAR_BEAMS) -> FloatArray:
    """The sim's convention: beam i at i * 2 pi / n_beams rad CCW (i degrees for the LDS-01's 360)."""
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    return np.arange(n_beams, dtype=np.float64) * (2.0 * math.pi / n_beams)


def period_from_rpm(rpm: float, fallback_s: float = LIDAR_SCAN_PERIOD_S) -> float:
    """Revolution period 60 / rpm [s] for a plausible rpm (60..600, the LDS-01 reports its speed in each
    packet); ``fallback_s`` for a missing or implausible reading (0 while spinning up, a corrupt field)."""
    return 60.0 / rpm if (math.isfinite(rpm) and 60.0 <= rpm <= 600.0) else float(fallback_s)


def beam_times(
    stamp_s: float,
    n_beams: int = LIDAR_BEAMS,
    period_s: float = LIDAR_SCAN_PERIOD_S,
    *,
    clockwise: bool = True,
    sweep_fraction: float = 1.0,
) -> FloatArray:
    """Acquisition time of each beam (n_beams,) of a scan stamped at the end of its sweep [s].

    The beams cover ``sweep_fraction`` of a revolution of ``period_s``, equally spaced in time, each at the
    middle of its slot. ``clockwise`` (the LDS-01): beam i is the (N - 1 - i)-th measured, so the last beam
    in index order is measured first; otherwise beam i is the i-th measured.
    """
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ValueError(f"period_s must be finite and > 0, got {period_s}")
    if not (math.isfinite(sweep_fraction) and 0.0 < sweep_fraction <= 1.0):
        raise ValueError(f"sweep_fraction must be in (0, 1], got {sweep_fraction}")
    if not math.isfinite(stamp_s):
        raise ValueError(f"stamp_s must be finite, got {stamp_s}")
    i = np.arange(n_beams)
    n = (n_beams - 1 - i) if clockwise else i  # order of measurement
    sweep = period_s * sweep_fraction
    return np.asarray(stamp_s - sweep + (n + 0.5) * (sweep / n_beams), dtype=np.float64)


def interpolate_poses(stamps_s: FloatArray, poses: FloatArray, t_s: FloatArray) -> FloatArray:
    """(len(t), 3) poses at times ``t_s``: linear between the samples (stamps (K,), poses (K, 3)), held
    constant outside them, heading interpolated on the shortest arc between consecutive samples and
    wrapped to (-pi, pi]. Stamps must be finite and non-decreasing (a repeated stamp keeps its last pose)."""
    st = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    ps = np.asarray(poses, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    if st.size == 0 or ps.shape != (st.size, 3):
        raise ValueError(f"need K >= 1 stamps and (K, 3) poses, got stamps {st.shape} and poses {ps.shape}")
    if not (np.all(np.isfinite(st)) and np.all(np.isfinite(ps)) and np.all(np.isfinite(t))):
        raise ValueError("stamps, poses and query times must be finite")
    if np.any(np.diff(st) < 0.0):
        raise ValueError(f"stamps must be non-decreasing, got {st.tolist()}")
    th = ps[0, 2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(ps[:, 2])))])  # unwrapped heading
    out = np.stack([np.interp(t, st, ps[:, 0]), np.interp(t, st, ps[:, 1]), np.interp(t, st, th)], axis=1)
    out[:, 2] = wrap_angle(out[:, 2])
    return out


class PoseHistory:
    """A short history of odometry poses (stamp [s], (x, y, theta)) for de-skewing; oldest dropped first.

    Keep at least one revolution plus one control period of samples (the default 32 covers 3 s at 10 Hz).
    """

    def __init__(self, maxlen: int = 32) -> None:
        if maxlen < 1:
            raise ValueError(f"maxlen must be >= 1, got {maxlen}")
        self._items: deque[tuple[float, FloatArray]] = deque(maxlen=maxlen)

    def __len__(self) -> int:
        return len(self._items)

    def append(self, stamp_s: float, pose: Iterable[float] | FloatArray) -> None:
        """Add a sample; a stamp earlier than the newest one raises ValueError."""
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)) or not math.isfinite(stamp_s):
            raise ValueError(f"need a finite stamp and (x, y, theta), got {stamp_s!r}, {pose!r}")
        if self._items and stamp_s < self._items[-1][0]:
            raise ValueError(f"stamp {stamp_s} is earlier than the newest sample {self._items[-1][0]}")
        self._items.append((float(stamp_s), p.copy()))

    def clear(self) -> None:
        self._items.clear()

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        """(stamps (K,), poses (K, 3)) copies."""
        if not self._items:
            raise ValueError("the pose history is empty")
        return np.array([s for s, _ in self._items]), np.array([p for _, p in self._items])

    def at(self, t_s: float | FloatArray) -> FloatArray:
        """Poses (len(t), 3) at times ``t_s`` (see :func:`interpolate_poses`)."""
        stamps, poses = self.arrays()
        return interpolate_poses(stamps, poses, np.atleast_1d(np.asarray(t_s, dtype=np.float64)))


@dataclass(frozen=True, slots=True)
class DeskewedScan:
    """A scan re-binned in the sensor frame of the reference pose.

    ``ranges_m`` (B,) [m], 0.0 where ``valid`` is False; ``source_index`` (B,) the input beam that fills
    each bin (-1 for an empty bin), to carry per-beam data such as intensities; ``moved`` False when the
    robot did not move over the revolution and the input came back unchanged.
    """

    ranges_m: FloatArray
    valid: BoolArray
    source_index: IntArray
    moved: bool


def _check_scan(
    ranges_m: object, valid: object, angles_rad: object, t_beam_s: object
) -> tuple[FloatArray, BoolArray, FloatArray, FloatArray]:
    r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
    v = np.asarray(valid)
    if r.size == 0 or v.shape != r.shape:
        raise ValueError(f"need a non-empty scan with one valid flag per range, got {r.shape} and {v.shape}")
    if v.dtype != np.bool_:
        raise ValueError(f"valid must be a bool array, got dtype {v.dtype}")
    a = default_beam_angles(r.size) if angles_rad is None else np.asarray(angles_rad, dtype=np.float64).reshape(-1)
    t = np.asarray(t_beam_s, dtype=np.float64).reshape(-1)
    if a.shape != r.shape or t.shape != r.shape:
        raise ValueError(f"angles_rad and t_beam_s need one entry per beam ({r.size}), got {a.shape} and {t.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(t))):
        raise ValueError("angles_rad and t_beam_s must be finite")
    ok: BoolArray = v & np.isfinite(r) & (r > 0.0)  # invalid or corrupt beams never move a point
    return r, ok, a, t


def deskew_points(
    ranges_m: FloatArray,
    valid: BoolArray,
    t_beam_s: FloatArray,
    stamps_s: FloatArray,
    poses: FloatArray,
    t_ref_s: float,
    *,
    angles_rad: FloatArray | None = None,
    sensor_offset_xy: tuple[float, float] = (SCAN_OFFSET_X_M, 0.0),
) -> tuple[FloatArray, BoolArray]:
    """Beam end points (N, 2) in the base_footprint frame of the pose at ``t_ref_s`` and their mask (N,).

    Beam i (range ``ranges_m[i]`` at ``angles_rad[i]`` in the sensor frame, default i * 2 pi / N) was
    measured at ``t_beam_s[i]``; poses come from the odometry samples (``stamps_s``, ``poses``) by
    :func:`interpolate_poses`. Beams that are not valid, not finite or not > 0 are masked out (their
    points are NaN). The points are what a scan matcher wants (robot frame, sensor offset applied).
    """
    r, ok, a, t = _check_scan(ranges_m, valid, angles_rad, t_beam_s)
    off = np.asarray(sensor_offset_xy, dtype=np.float64)
    if off.shape != (2,) or not np.all(np.isfinite(off)) or not math.isfinite(t_ref_s):
        raise ValueError(f"need a finite t_ref_s and sensor_offset_xy (x, y), got {t_ref_s!r}, {sensor_offset_xy!r}")
    both = interpolate_poses(stamps_s, poses, np.append(t, t_ref_s))
    return _move(r, ok, a, both[:-1], both[-1], off), ok


def _move(
    r: FloatArray, ok: BoolArray, a: FloatArray, beam_pose: FloatArray, ref: FloatArray, off: FloatArray
) -> FloatArray:
    """Beam end points from the sensor at their own poses into base_footprint at ``ref`` (NaN where not ok)."""
    rr = np.where(ok, r, np.nan)
    bx, by = rr * np.cos(a) + off[0], rr * np.sin(a) + off[1]  # base_footprint at the beam's own pose
    c, s = np.cos(beam_pose[:, 2]), np.sin(beam_pose[:, 2])
    wx = beam_pose[:, 0] + c * bx - s * by - ref[0]  # eq. 4.7 at t_i, minus the reference position
    wy = beam_pose[:, 1] + s * bx + c * by - ref[1]
    cf, sf = math.cos(ref[2]), math.sin(ref[2])
    return np.stack([cf * wx + sf * wy, -sf * wx + cf * wy], axis=1)  # R(theta_ref)^T (p - t_ref)


def deskew_scan(
    ranges_m: FloatArray,
    valid: BoolArray,
    t_beam_s: FloatArray,
    stamps_s: FloatArray,
    poses: FloatArray,
    t_ref_s: float,
    *,
    angles_rad: FloatArray | None = None,
    sensor_offset_xy: tuple[float, float] = (SCAN_OFFSET_X_M, 0.0),
    min_range_m: float = LIDAR_MIN_RANGE_M,
    max_range_m: float = LIDAR_MAX_RANGE_M,
    n_bins: int | None = None,
    bin_angle_min_rad: float = 0.0,
    bin_increment_rad: float | None = None,
) -> DeskewedScan:
    """The scan as seen from the sensor frame of the pose at ``t_ref_s``, re-binned to beam angles.

    Bins are ``bin_angle_min_rad + k * bin_increment_rad`` for k < ``n_bins`` (default: N bins at
    2 pi / N, the input's own convention). A moved point goes to its nearest bin; if the bins close the
    full circle the index wraps, otherwise points outside the field of view are dropped. Points whose new
    range is outside [min_range_m, max_range_m] are dropped, the nearer return wins a shared bin, and an
    emptied bin reads no return (0.0, valid False). If the odometry has the same pose at every beam time
    and at ``t_ref_s`` the input comes back unchanged (``moved`` False).
    """
    r, ok, a, t = _check_scan(ranges_m, valid, angles_rad, t_beam_s)
    nb = r.size if n_bins is None else int(n_bins)
    inc = 2.0 * math.pi / nb if bin_increment_rad is None else float(bin_increment_rad)
    if nb < 1 or not (math.isfinite(inc) and inc > 0.0) or not math.isfinite(bin_angle_min_rad):
        raise ValueError(f"need n_bins >= 1 and a finite bin_increment_rad > 0, got {n_bins}, {bin_increment_rad}")
    if not (0.0 <= min_range_m < max_range_m):
        raise ValueError(f"need 0 <= min_range_m < max_range_m, got {min_range_m}, {max_range_m}")
    if not math.isfinite(t_ref_s):
        raise ValueError(f"t_ref_s must be finite, got {t_ref_s!r}")
    both = interpolate_poses(stamps_s, poses, np.append(t, t_ref_s))
    if not np.any(both[:-1] != both[-1]):  # no motion over the revolution: nothing to move
        if nb != r.size:
            raise ValueError(f"an unmoved scan of {r.size} beams cannot fill {nb} bins; pass n_bins=None")
        v = np.asarray(valid, dtype=bool)
        return DeskewedScan(np.where(v, r, 0.0), v.copy(), np.where(v, np.arange(r.size), -1), False)
    off = np.asarray(sensor_offset_xy, dtype=np.float64)
    if off.shape != (2,) or not np.all(np.isfinite(off)):
        raise ValueError(f"sensor_offset_xy must be a finite (x, y), got {sensor_offset_xy!r}")
    pts = _move(r, ok, a, both[:-1], both[-1], off)
    return bin_points(pts, ok, off, nb, inc, bin_angle_min_rad, min_range_m, max_range_m)


def bin_points(
    pts: FloatArray,
    ok: BoolArray,
    off: FloatArray,
    n_bins: int,
    increment_rad: float,
    angle_min_rad: float,
    min_range_m: float,
    max_range_m: float,
) -> DeskewedScan:
    """Moved beam end points (base_footprint frame, NaN where not ``ok``) re-binned as a scan of the sensor
    at offset ``off``: bins ``angle_min_rad + k * increment_rad``, k < ``n_bins`` (see :func:`deskew_scan`)."""
    nb, inc = int(n_bins), float(increment_rad)
    fx, fy = pts[:, 0] - off[0], pts[:, 1] - off[1]  # base_footprint -> the reference sensor frame
    rng = np.hypot(fx, fy)
    with np.errstate(invalid="ignore"):
        keep = np.flatnonzero(ok & (rng >= min_range_m) & (rng <= max_range_m))
    # angle from the first bin, in [-inc/2, 2 pi - inc/2), so a point half a bin before it still lands in it
    d = np.mod(np.arctan2(fy[keep], fx[keep]) - angle_min_rad + 0.5 * inc, 2.0 * math.pi) - 0.5 * inc
    k = np.rint(d / inc).astype(np.int64)
    if abs(nb * inc - 2.0 * math.pi) <= 1e-9:
        k %= nb  # the bins close the circle
    else:
        inside = k < nb  # outside the field of view
        keep, k = keep[inside], k[inside]
    order = np.argsort(rng[keep], kind="stable")  # near to far: np.unique keeps each bin's nearest return
    bins, first = np.unique(k[order], return_index=True)
    src = keep[order][first]
    ranges = np.zeros(nb)
    out_valid = np.zeros(nb, dtype=bool)
    index = np.full(nb, -1, dtype=np.int64)
    ranges[bins], out_valid[bins], index[bins] = rng[src], True, src
    return DeskewedScan(ranges, out_valid, index, True)


def points_polar(
    pts: FloatArray, ok: BoolArray, off: FloatArray, nominal_angles_rad: FloatArray, full_circle: bool
) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Moved beam end points as an un-binned scan of the sensor at offset ``off``: (ranges, valid, angles),
    every beam at its own exact angle (binning to the nominal angles would move each point by up to half a
    beam spacing, an error shared by the neighbouring beams of one object: 0.5 deg is 13 mm at 1.5 m).
    Sorted by angle so neighbours in the array are neighbours in space: over [0, 2 pi) for a
    ``full_circle`` scanner (beams moved across the seam join the beams they now sit beside), else by the
    angle unwrapped about each beam's nominal one. Beams not ``ok`` keep their nominal angle, range 0."""
    fx, fy = pts[:, 0] - off[0], pts[:, 1] - off[1]
    nominal = np.asarray(nominal_angles_rad, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        r = np.where(ok, np.hypot(fx, fy), 0.0)
        a = np.where(ok, np.arctan2(fy, fx), nominal)
    a = nominal + wrap_angle(a - nominal)
    if full_circle:
        a = np.mod(a, 2.0 * math.pi)
    order = np.argsort(a, kind="stable")
    return r[order], np.asarray(ok, dtype=bool)[order], a[order]
