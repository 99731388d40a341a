"""Scan geometry of the real backend: the collision rule on a revolution and the deskew of the LDS-01's
0.2 s sweep into one pose (see :mod:`navgym.real.backend`)."""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np
from numpy.typing import NDArray

from navgym.constants import SCAN_OFFSET_X_M
from navgym.real.lds01 import LidarScan
from navgym.robot.backend import SensorFrame
from navgym.slam.deskew import beam_times, period_from_rpm
from navgym.slam.deskew import deskew_scan as deskew_beams

__all__ = ["deskew_scan", "scan_collision"]

_BEAM_ANGLES = np.deg2rad(np.arange(360.0))


def scan_collision(scan: LidarScan | SensorFrame, radius_m: float, min_beams: int) -> bool:
    """True if >= ``min_beams`` returns lie within ``radius_m`` of base_footprint (scan offset applied)."""
    r = np.asarray(scan.ranges_m if isinstance(scan, LidarScan) else scan.scan, dtype=np.float64)
    valid = np.asarray(scan.valid, dtype=bool)
    x = r * np.cos(_BEAM_ANGLES) + SCAN_OFFSET_X_M  # base_scan -> base_footprint
    y = r * np.sin(_BEAM_ANGLES)
    return int(np.count_nonzero(valid & (np.hypot(x, y) < radius_m))) >= min_beams


def deskew_scan(
    scan: LidarScan,
    history: deque[tuple[float, NDArray[np.float64]]],
    t_frame: float,
    min_range_m: float,
    max_range_m: float,
) -> LidarScan:
    """The revolution as seen from the odometry pose at ``t_frame`` (:func:`navgym.slam.deskew.deskew_scan`
    with the LDS-01 timing: device sample n = 359 - i is beam i, measured at stamp - T + (n + 0.5) T / 360,
    T = 60 / rpm); binned to the nearest degree, the nearer return wins a shared bin, emptied bins read no
    return, intensities follow their beams."""
    t_beam = beam_times(scan.stamp_s, 360, period_from_rpm(scan.rpm))
    stamps, poses = np.array([h[0] for h in history]), np.array([h[1] for h in history])
    out = deskew_beams(
        np.asarray(scan.ranges_m, dtype=np.float64),
        scan.valid,
        t_beam,
        stamps,
        poses,
        t_frame,
        min_range_m=min_range_m,
        max_range_m=max_range_m,
    )
    if not out.moved:  # no motion since the revolution began: nothing to move
        return scan
    intensity = np.where(out.valid, scan.intensities[np.maximum(out.source_index, 0)], 0).astype(np.uint16)
    return dataclasses.replace(scan, ranges_m=out.ranges_m.astype(np.float32), valid=out.valid, intensities=intensity)
