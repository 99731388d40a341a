"""Readers for recorded 2D-laser robot logs, into one typed :class:`RobotLog`.

A log is a sequence of laser scans, each with the robot's odometry pose at the scan (the odometry frame,
not ground truth: these logs have none). Formats:

- CARMEN (``ODOM``, ``FLASER`` / ``RLASER``, ``ROBOTLASER1`` lines; plain or ``.gz``), the format of the
  classic 2D-SLAM benchmark logs;
- the Mines ParisTech ``.dat`` logs distributed with BreezySLAM (wheel encoder ticks + a 240-degree Hokuyo
  URG-04LX), whose odometry is integrated here from the ticks with the robot's own wheel geometry through
  the one arc odometry (:func:`navgym.slam.motion.arc_pose`, eq. 3.19-3.21);
- the CMU Wean Hall course logs (``O`` / ``L`` lines in centimetres, odometry as poses, a 180-degree laser).

Every reader fails closed: a malformed line raises ``ValueError`` naming the file, the line number and
what was expected; no-return readings become ``0.0`` (the LDS-01 driver convention used across navgym)
with ``valid`` False.
"""

from __future__ import annotations

import gzip
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from navgym.robot.description import LidarGeometry
from navgym.slam.motion import arc_pose, wrap_scalar

__all__ = ["LogScan", "RobotLog", "read_carmen", "read_cmu_wean", "read_log", "read_mines"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LogScan:
    """One scan: ``ranges_m`` (0.0 where ``valid`` is False) and the odometry pose (x, y, theta) of the
    robot's reference point at ``stamp_s``; where the log has them, the cumulative wheel angles (left,
    right) [rad] and the gyro's yaw rate [rad/s] at the scan."""

    stamp_s: float
    ranges_m: NDArray[np.float32]
    valid: NDArray[np.bool_]
    odom_pose: FloatArray
    wheel_rad: FloatArray | None = None
    imu_yaw_rate_radps: float | None = None


@dataclass(frozen=True, slots=True)
class RobotLog:
    """A recorded run: the laser's geometry, where it sits (``laser_x_m`` ahead of the odometry reference
    point on the robot's axis), the scans, and how the odometry was recorded."""

    name: str
    laser: LidarGeometry
    laser_x_m: float
    scans: tuple[LogScan, ...]
    odometry: str  # "ticks" (integrated here from encoders) or "poses" (the log records poses)

    def __post_init__(self) -> None:
        if not self.scans:
            raise ValueError(f"log {self.name!r} holds no scans")
        stamps = np.array([s.stamp_s for s in self.scans])
        back = np.flatnonzero(np.diff(stamps) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise ValueError(
                f"log {self.name!r}: scan {i} at {stamps[i]} s is earlier than scan {i - 1} at {stamps[i - 1]} s"
            )
        for i, s in enumerate(self.scans):
            if s.ranges_m.shape != (self.laser.beams,):
                raise ValueError(
                    f"log {self.name!r}: scan {i} has {s.ranges_m.shape[0]} ranges, laser has {self.laser.beams}"
                )

    @property
    def duration_s(self) -> float:
        return self.scans[-1].stamp_s - self.scans[0].stamp_s

    @property
    def odom_poses(self) -> FloatArray:
        return np.array([s.odom_pose for s in self.scans])

    @property
    def odom_distance_m(self) -> float:
        p = self.odom_poses
        return float(np.sum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))))


def _scan(stamp: float, ranges_m: FloatArray, laser: LidarGeometry, pose: FloatArray) -> LogScan:
    ok = np.isfinite(ranges_m) & (ranges_m >= laser.range_min_m) & (ranges_m < laser.range_max_m)
    r = np.where(ok, ranges_m, 0.0).astype(np.float32)
    return LogScan(float(stamp), r, ok, np.asarray(pose, dtype=np.float64))


def _lines(path: Path) -> Iterator[tuple[int, list[str]]]:
    if not path.is_file():
        raise ValueError(f"log file {str(path)!r} does not exist or is not a regular file")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="ascii", errors="strict") as f:  # type: ignore[operator]
        for n, line in enumerate(f, 1):
            fields = line.split()
            if fields and not fields[0].startswith("#"):
                yield n, fields


def _floats(path: Path, n: int, fields: list[str], what: str) -> FloatArray:
    try:
        v = np.array([float(x) for x in fields], dtype=np.float64)
    except ValueError as e:
        raise ValueError(f"{path}:{n}: {what}: {e}") from None
    return v


# ----------------------------------------------------------------------------- Mines ParisTech (BreezySLAM)
# Robot and laser figures from the data's README (CoreSLAM / BreezySLAM): wheel radius 0.077 m, half axle
# 0.165 m, 2000 ticks per wheel revolution, laser 0.145 m ahead of the axle; Hokuyo URG-04LX, 683 values
# 360/1024 deg apart from -120 deg, ranges in mm, values below 20 mm are error codes. 5.6 m is the
# URG-04LX's stated maximum range.
MINES_WHEEL_RADIUS_M = 0.077
MINES_HALF_AXLE_M = 0.165
MINES_TICKS_PER_REV = 2000
MINES_LASER = LidarGeometry(
    beams=683,
    angle_min_rad=math.radians(-120.0),
    angle_increment_rad=math.radians(360.0 / 1024.0),
    range_min_m=0.020,
    range_max_m=5.6,
    scan_period_s=0.1,  # URG-04LX: 10 Hz
)
MINES_LASER_X_M = 0.145


def read_mines(path: str | Path) -> RobotLog:
    """A Mines ``.dat`` log: field 0 = time [us], fields 2/3 = left/right cumulative ticks, 24-706 = ranges [mm]."""
    p = Path(path)
    scans = []
    pose = np.zeros(3)
    prev: FloatArray | None = None
    rad_per_tick = 2.0 * math.pi / MINES_TICKS_PER_REV
    for n, f in _lines(p):
        if len(f) != 24 + MINES_LASER.beams:
            raise ValueError(
                f"{p}:{n}: expected {24 + MINES_LASER.beams} fields (24 telemetry + 683 ranges), got {len(f)}"
            )
        v = _floats(p, n, f, "fields must be numbers")
        ticks = v[2:4]
        if prev is not None:
            dl, dr = (ticks - prev) * rad_per_tick
            x, y, th = arc_pose(pose[0], pose[1], pose[2], dl, dr, MINES_WHEEL_RADIUS_M, MINES_HALF_AXLE_M)
            pose = np.array([x, y, wrap_scalar(th)])
        prev = ticks
        scans.append(_scan(v[0] * 1e-6, v[24:] * 1e-3, MINES_LASER, pose.copy()))
    return RobotLog(p.stem, MINES_LASER, MINES_LASER_X_M, tuple(scans), "ticks")


# ----------------------------------------------------------------------------- CMU Wean Hall (16-831 lab 1)
# Units cm / rad / s; `L x y th xl yl thl r1..r180 ts`: 180 ranges 1 deg apart from -90 deg CCW, >= 8000 cm
# is no return; the laser is 25 cm ahead of the robot centre.
CMU_LASER = LidarGeometry(
    beams=180,
    angle_min_rad=math.radians(-90.0),
    angle_increment_rad=math.radians(1.0),
    range_min_m=0.01,
    range_max_m=80.0,
)
CMU_LASER_X_M = 0.25


def read_cmu_wean(path: str | Path) -> RobotLog:
    """A Wean Hall log: ``L`` lines become scans with the robot's odometry pose; ``O`` lines are skipped
    (the pose at each scan is on its ``L`` line)."""
    p = Path(path)
    scans = []
    for n, f in _lines(p):
        if f[0] == "O":
            if len(f) != 5:
                raise ValueError(f"{p}:{n}: an O line has 5 fields (O x y theta ts), got {len(f)}")
            continue
        if f[0] != "L":
            raise ValueError(f"{p}:{n}: unknown record {f[0]!r}; expected 'O' or 'L'")
        if len(f) != 8 + CMU_LASER.beams:
            raise ValueError(f"{p}:{n}: an L line has {8 + CMU_LASER.beams} fields, got {len(f)}")
        v = _floats(p, n, f[1:], "fields must be numbers")
        pose = np.array([v[0] * 0.01, v[1] * 0.01, wrap_scalar(float(v[2]))])
        scans.append(_scan(v[-1], v[6:-1] * 0.01, CMU_LASER, pose))
    return RobotLog(p.stem, CMU_LASER, CMU_LASER_X_M, tuple(scans), "poses")


# ----------------------------------------------------------------------------- CARMEN
def _carmen_front_laser(n_beams: int) -> LidarGeometry:
    # Old-style FLASER/RLASER lines carry no geometry: a 180-degree field from -90 degrees. With an odd
    # count (181, 361) the end beams sit on +-90 degrees; with an even count (180, 360) they are 180/n apart.
    inc = math.pi / (n_beams - 1) if n_beams % 2 == 1 else math.pi / n_beams
    return LidarGeometry(n_beams, -math.pi / 2, inc, 0.0, 81.9)


def read_carmen(path: str | Path, laser: str = "FLASER") -> RobotLog:
    """A CARMEN log's scans from ``FLASER``, ``RLASER`` or ``ROBOTLASER1`` lines (``laser``), each with its
    odometry pose. ``ROBOTLASER1`` carries its own geometry (start angle, field of view, resolution, max
    range) and laser offset; the old ``FLASER`` lines are read as a 180-degree front laser."""
    allowed = ("FLASER", "RLASER", "ROBOTLASER1")
    if laser not in allowed:
        raise ValueError(f"laser must be one of {allowed}, got {laser!r}")
    p = Path(path)
    scans: list[LogScan] = []
    geom: LidarGeometry | None = None
    offset = 0.0
    for n, f in _lines(p):
        if f[0] != laser:
            continue
        try:
            if laser == "ROBOTLASER1":
                start, fov, res, max_r = (float(x) for x in f[2:6])
                k = int(f[8])
                ranges = _floats(p, n, f[9 : 9 + k], "ranges")
                n_rem = int(f[9 + k])
                rest = _floats(p, n, f[10 + k + n_rem : 10 + k + n_rem + 6], "poses")
                laser_xy, robot = rest[:3], rest[3:6]
                off = float(np.hypot(laser_xy[0] - robot[0], laser_xy[1] - robot[1]))
                g = LidarGeometry(k, start, res, 0.0, max_r)
                if not math.isclose(res * (k - 1), fov, rel_tol=0.02) and not math.isclose(res * k, fov, rel_tol=0.02):
                    raise ValueError(f"{p}:{n}: {k} beams at {res} rad do not span the field of view {fov} rad")
                stamp = float(f[10 + k + n_rem + 11])
            else:
                k = int(f[1])
                ranges = _floats(p, n, f[2 : 2 + k], "ranges")
                tail = _floats(p, n, f[2 + k : 2 + k + 7], "poses and timestamp")
                robot, stamp = tail[3:6], float(tail[6])
                g, off = _carmen_front_laser(k), 0.0
        except (IndexError, ValueError) as e:
            raise ValueError(f"{p}:{n}: malformed {laser} line ({e})") from None
        if geom is None:
            geom, offset = g, off
        elif g.beams != geom.beams:
            raise ValueError(f"{p}:{n}: {g.beams} beams where earlier {laser} lines had {geom.beams}")
        scans.append(_scan(stamp, ranges, geom, np.array([robot[0], robot[1], wrap_scalar(float(robot[2]))])))
    if geom is None:
        found = sorted({f[0] for _n, f in _lines(p)})
        raise ValueError(f"{p}: no {laser} lines; record types found: {found}")
    return RobotLog(p.name.split(".")[0], geom, offset, tuple(scans), "poses")


def read_log(path: str | Path) -> RobotLog:
    """Pick the reader: a rosbag2 folder, ``.mcap``, ``.db3`` or ROS 1 ``.bag`` (:func:`read_rosbag` with its
    defaults), else by content: Mines ``.dat``, CMU Wean ``O``/``L`` logs, or CARMEN (FLASER, else ROBOTLASER1)."""
    p = Path(path)
    if p.is_dir() or p.suffix in (".bag", ".mcap", ".db3"):
        from navgym.replay.rosbag import read_rosbag

        return read_rosbag(p)
    for _n, f in _lines(p):
        head = f[0]
        break
    else:
        raise ValueError(f"{p}: empty log")
    if head in ("O", "L"):
        return read_cmu_wean(p)
    if head.isdigit() and p.suffix == ".dat":
        return read_mines(p)
    kinds = {f[0] for _n, f in _lines(p)}
    for k in ("FLASER", "ROBOTLASER1", "RLASER"):
        if k in kinds:
            return read_carmen(p, k)
    raise ValueError(f"{p}: not a Mines .dat, CMU Wean or CARMEN log (first record {head!r})")
