"""``TurtleBot3Backend``: the physical robot behind the :class:`~navgym.robot.backend.RobotBackend` API.

``step(cmd, duration_s)`` clamps the command to the Burger's firmware limits, writes it to the OpenCR,
waits ``duration_s`` on the backend's clock, reads the board's state block and takes the newest lidar
revolution, and returns the same :class:`SensorFrame` as the simulators: cumulative wheel ticks since
``reset`` (wrap-safe), the scan in the sim's convention (beam i at i degrees CCW, metres, 0.0 = no
return) with its validity mask, and a timestamp since reset. The LDS-01 measures beam after beam over a
0.2 s revolution that ends up to one revolution before the step does, while the sim scans at the frame's
pose; with ``deskew_scan`` (default) each beam is moved from the odometry pose at its measurement time
into the frame's pose (as a ROS scan consumer does with TF at the beam stamps). There is no ground truth
(``pose_true=None``); ``collision`` is judged from the scan: at least ``collision_min_beams`` returns
inside ROBOT_RADIUS_M + ``collision_margin_m`` of base_footprint, which also stops the robot.

Safety: any exception inside ``step``/``reset`` (a stale scan, a communication failure, a pulled
cable, KeyboardInterrupt) closes the backend before it propagates; ``close()`` is idempotent and also
registered with ``atexit``: zero velocity first, then torque off, then the heartbeat stops (if this
process dies without closing, the firmware's 500 ms watchdog stops the wheels). ``reset()`` never
teleports: it stops, optionally drives back to the session origin by odometry, and re-zeroes the ticks
at the current pose.
"""

from __future__ import annotations

import atexit
import dataclasses
import logging
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    LIDAR_SCAN_PERIOD_S,
    ROBOT_RADIUS_M,
    SCAN_OFFSET_X_M,
)
from navgym.geometry import wrap_angle
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.errors import RealRobotError, StaleScanError
from navgym.real.lds01 import LDS01, LDS01Config, LidarScan
from navgym.real.opencr import OpenCR, OpenCRConfig, OpenCRState, wrap_tick_delta
from navgym.robot.backend import SensorFrame, Twist
from navgym.slam.motion import dead_reckon

log = logging.getLogger(__name__)
_BEAM_ANGLES = np.deg2rad(np.arange(360.0))


@dataclass(frozen=True, slots=True)
class TurtleBot3BackendConfig:
    # the backend steps every control period, so a command older than 1 s (the ROS fake node's cmd_vel
    # timeout) means the host stopped stepping (episode truncated, agent stalled): the robot stops
    opencr: OpenCRConfig = field(default_factory=lambda: OpenCRConfig(command_timeout_s=1.0))
    lidar: LDS01Config = field(default_factory=LDS01Config)
    max_linear_mps: float = FIRMWARE_MAX_LINEAR_MPS  # commands are clamped to these (Burger limits)
    max_angular_radps: float = FIRMWARE_MAX_ANGULAR_RADPS
    stale_scan_s: float = 0.6  # the newest revolution may be this old at the end of a step
    first_scan_timeout_s: float = 3.0  # reset waits this long for the lidar (spin-up)
    collision_margin_m: float = 0.02
    collision_min_beams: int = 2
    stop_on_collision: bool = True
    drive_home_on_reset: bool = False
    home_tolerance_m: float = 0.05
    home_timeout_s: float = 60.0
    deskew_scan: bool = True  # move each beam from the pose it was measured at into the frame's pose

    def __post_init__(self) -> None:
        if not 0 < self.max_linear_mps <= FIRMWARE_MAX_LINEAR_MPS + 1e-9:
            raise ValueError(f"max_linear_mps must be in (0, {FIRMWARE_MAX_LINEAR_MPS:.4f}], got {self.max_linear_mps}")
        if not 0 < self.max_angular_radps <= FIRMWARE_MAX_ANGULAR_RADPS + 1e-9:
            raise ValueError(
                f"max_angular_radps must be in (0, {FIRMWARE_MAX_ANGULAR_RADPS:.4f}], got {self.max_angular_radps}"
            )
        for name in ("stale_scan_s", "first_scan_timeout_s", "home_tolerance_m", "home_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v}")
        if not 0 <= self.collision_margin_m < 0.5:
            raise ValueError(f"collision_margin_m must be in [0, 0.5), got {self.collision_margin_m}")
        if not 1 <= self.collision_min_beams <= 360:
            raise ValueError(f"collision_min_beams must be in [1, 360], got {self.collision_min_beams}")


def scan_collision(scan: LidarScan | SensorFrame, radius_m: float, min_beams: int) -> bool:
    """True if >= ``min_beams`` returns lie within ``radius_m`` of base_footprint (scan offset applied)."""
    r = np.asarray(scan.ranges_m if isinstance(scan, LidarScan) else scan.scan, dtype=np.float64)
    valid = np.asarray(scan.valid, dtype=bool)
    x = r * np.cos(_BEAM_ANGLES) + SCAN_OFFSET_X_M  # base_scan -> base_footprint
    y = r * np.sin(_BEAM_ANGLES)
    return int(np.count_nonzero(valid & (np.hypot(x, y) < radius_m))) >= min_beams


def _pose_at(history: deque[tuple[float, NDArray[np.float64]]], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """(len(t), 3) odometry poses at clock times ``t``, linear between the reads in ``history`` (stamp,
    pose) and held constant outside them (theta interpolated on the shortest arc)."""
    stamps = np.array([h[0] for h in history])
    poses = np.array([h[1] for h in history])
    th = poses[0, 2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(poses[:, 2])))])  # unwrapped
    return np.stack([np.interp(t, stamps, poses[:, 0]), np.interp(t, stamps, poses[:, 1]), np.interp(t, stamps, th)], 1)


def deskew_scan(
    scan: LidarScan,
    history: deque[tuple[float, NDArray[np.float64]]],
    t_frame: float,
    min_range_m: float,
    max_range_m: float,
) -> LidarScan:
    """The revolution as seen from the odometry pose at ``t_frame``: device sample n = 359 - i (beam i)
    is measured at stamp - T + (n + 0.5) T / 360 (T = 60 / rpm), moved into the frame's base_scan and
    binned to the nearest degree (the nearer return wins a shared bin; emptied bins read no return)."""
    period = 60.0 / scan.rpm if 60.0 <= scan.rpm <= 600.0 else LIDAR_SCAN_PERIOD_S
    n = 359 - np.arange(360)
    t_beam = np.asarray(scan.stamp_s - period + (n + 0.5) * period / 360.0, dtype=np.float64)
    poses = _pose_at(history, t_beam)
    (frame,) = _pose_at(history, np.array([t_frame]))
    if not np.any(poses != frame):  # no motion since the revolution began: nothing to move
        return scan
    r = np.asarray(scan.ranges_m, dtype=np.float64)
    # beam end in base_footprint at its own pose -> odometry frame -> the frame pose's base_scan
    bx, by = r * np.cos(_BEAM_ANGLES) + SCAN_OFFSET_X_M, r * np.sin(_BEAM_ANGLES)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    wx, wy = poses[:, 0] + c * bx - s * by - frame[0], poses[:, 1] + s * bx + c * by - frame[1]
    cf, sf = math.cos(frame[2]), math.sin(frame[2])
    fx, fy = cf * wx + sf * wy - SCAN_OFFSET_X_M, -sf * wx + cf * wy
    rng = np.hypot(fx, fy)
    ok = np.flatnonzero(scan.valid & (rng >= min_range_m) & (rng <= max_range_m))
    ok = ok[np.argsort(rng[ok], kind="stable")]  # near to far: np.unique keeps a bin's nearest return
    bins, first = np.unique(np.rint(np.rad2deg(np.arctan2(fy[ok], fx[ok]))).astype(np.int64) % 360, return_index=True)
    ok = ok[first]
    ranges = np.zeros(360, dtype=np.float32)
    intensity = np.zeros(360, dtype=np.uint16)
    valid = np.zeros(360, dtype=bool)
    ranges[bins], intensity[bins], valid[bins] = rng[ok], scan.intensities[ok], True
    return dataclasses.replace(scan, ranges_m=ranges, valid=valid, intensities=intensity)


def _arc(pose: NDArray[np.float64], dticks: NDArray[np.int64]) -> NDArray[np.float64]:
    """Dead reckoning over one tick increment (eq. 3.19 then the exact arc, eq. 3.21)."""
    return dead_reckon(pose, dticks)


class TurtleBot3Backend:
    """RobotBackend over an OpenCR (dynamixel-sdk) and an LDS-01 (pyserial). Connects on first reset."""

    has_ground_truth: bool = False
    world: None = None

    def __init__(self, config: TurtleBot3BackendConfig | None = None, *, clock: Clock | None = None) -> None:
        self.config = config or TurtleBot3BackendConfig()
        self.clock = clock or MonotonicClock()
        self.opencr = OpenCR(self.config.opencr, clock=self.clock)
        self.lidar = LDS01(self.config.lidar, clock=self.clock)
        self._connected = False
        self._closed = False
        self._t_reset = 0.0
        self._raw_prev = np.zeros(2, dtype=np.int64)
        self._ticks = np.zeros(2, dtype=np.int64)  # cumulative since reset
        self._session_pose = np.zeros(3)  # odometry since connect (for drive home)
        self._pose_history: deque[tuple[float, NDArray[np.float64]]] = deque(maxlen=32)  # (stamp, session pose)
        self.last_command = Twist(0.0, 0.0)
        self.last_state: OpenCRState | None = None
        self.last_scan: LidarScan | None = None

    # ------------------------------------------------------------------ protocol
    def set_ground_truth_enabled(self, flag: bool) -> None:
        """No-op: the real robot never has ground truth."""

    @property
    def closed(self) -> bool:
        return self._closed

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame:
        opts = dict(options or {})
        unknown = set(opts) - {"start", "world", "drive_home"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: 'start', 'world', 'drive_home'")
        if opts.get("world") is not None:
            raise ValueError("the real robot has no simulated world: options['world'] must be None")
        self._require_open()
        try:
            if not self._connected:
                self._connect()
            self._send(0.0, 0.0)
            if opts.get("drive_home", self.config.drive_home_on_reset):
                self.drive_home()
            newest = self.lidar.latest()
            scan = self.lidar.wait_scan(-1 if newest is None else newest.seq, self.config.first_scan_timeout_s)
            state = self._read()
            scan = self._deskewed(scan, state)
            self._t_reset = state.stamp_s
            self._ticks = np.zeros(2, dtype=np.int64)  # odometry re-zeroed at the current pose
            return self._frame(state, scan, collision=False)
        except BaseException:
            self.close()
            raise

    def step(self, cmd: Twist, duration_s: float) -> SensorFrame:
        self._require_open()
        if not self._connected:
            raise RuntimeError("TurtleBot3Backend.step() called before reset()")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s must be a finite number > 0, got {duration_s}")
        if not (math.isfinite(cmd.v_mps) and math.isfinite(cmd.omega_radps)):
            raise ValueError(f"command must be finite, got {cmd}")
        try:
            return self._step(cmd, duration_s)
        except BaseException:
            self.close()
            raise

    def stop(self) -> None:
        """Command zero velocity now (episode ended); the robot stays connected and powered."""
        if self._closed or not self._connected:
            return
        try:
            self._send(0.0, 0.0)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Zero velocity, torque off, heartbeat off, lidar stopped. Idempotent, never raises."""
        if self._closed:
            return
        self._closed = True
        self.last_command = Twist(0.0, 0.0)
        for dev in (self.opencr, self.lidar):
            try:
                dev.close()
            except Exception as e:  # the devices log their own failures; close must not raise
                log.warning("closing %s failed: %s", type(dev).__name__, e)
        atexit.unregister(self.close)

    # ------------------------------------------------------------------ internals
    def _require_open(self) -> None:
        if self._closed:
            raise RealRobotError("TurtleBot3Backend is closed (after close() or a fault); build a new one")

    def _connect(self) -> None:
        atexit.register(self.close)
        fw = self.opencr.connect()
        if fw.model_information != 1:
            log.warning("OpenCR reports model information %d (1 = Burger)", fw.model_information)
        self.opencr.set_torque(True)
        self.lidar.start()
        state = self.opencr.read_state()
        if state.device_status == -1:
            log.warning("OpenCR device_status = -1: the wheel motors are not connected")
        self._raw_prev = state.ticks.copy()
        self._connected = True

    def _send(self, v: float, w: float) -> None:
        c = self.config
        v = float(np.clip(v, -c.max_linear_mps, c.max_linear_mps))
        w = float(np.clip(w, -c.max_angular_radps, c.max_angular_radps))
        self.opencr.set_velocity(v, w)
        self.last_command = Twist(v, w)

    def _read(self) -> OpenCRState:
        state = self.opencr.read_state()
        d = wrap_tick_delta(state.ticks, self._raw_prev)
        self._raw_prev = state.ticks.copy()
        self._ticks = self._ticks + d
        self._session_pose = _arc(self._session_pose, d)
        self._pose_history.append((state.stamp_s, self._session_pose.copy()))
        self.last_state = state
        return state

    def _fresh_scan(self) -> LidarScan:
        scan = self.lidar.latest()
        age = math.inf if scan is None else self.clock.now() - scan.stamp_s
        if scan is None or age > self.config.stale_scan_s:
            raise StaleScanError(
                f"LDS-01 on {self.config.lidar.port}: newest revolution is {age:.2f} s old "
                f"(limit {self.config.stale_scan_s} s); robot stopped. Lidar stats: {self.lidar.stats}"
            )
        return scan

    def _deskewed(self, scan: LidarScan, state: OpenCRState) -> LidarScan:
        if not self.config.deskew_scan:
            return scan
        lid = self.config.lidar
        return deskew_scan(scan, self._pose_history, state.stamp_s, lid.min_range_m, lid.max_range_m)

    def _step(self, cmd: Twist, duration_s: float) -> SensorFrame:
        t0 = self.clock.now()
        self._send(cmd.v_mps, cmd.omega_radps)
        c = self.config
        if c.deskew_scan:
            self._read()  # the pose where the command changes, for the scan deskew
        self.clock.sleep(t0 + duration_s - self.clock.now())
        state = self._read()
        scan = self._deskewed(self._fresh_scan(), state)
        collision = scan_collision(scan, ROBOT_RADIUS_M + c.collision_margin_m, c.collision_min_beams)
        if collision and c.stop_on_collision:
            self._send(0.0, 0.0)
            log.warning("obstacle inside %.3f m in the scan: robot stopped", ROBOT_RADIUS_M + c.collision_margin_m)
        return self._frame(state, scan, collision=collision)

    def _frame(self, state: OpenCRState, scan: LidarScan, *, collision: bool) -> SensorFrame:
        self.last_scan = scan
        return SensorFrame(
            ticks=self._ticks.copy(),
            scan=scan.ranges_m.copy(),
            valid=scan.valid.copy(),
            stamp_s=float(state.stamp_s - self._t_reset),
            collision=collision,
            pose_true=None,
            extras={
                "collision_source": "scan",
                "scan_stamp_s": float(scan.stamp_s - self._t_reset),
                "scan_seq": scan.seq,
                "lidar_rpm": scan.rpm,
                "battery_v": state.battery_v,
                "gyro_radps": state.gyro_radps.copy(),
                "imu_orientation_wxyz": state.orientation_wxyz.copy(),
                "wheel_speed_mps": state.wheel_speed_mps,
                "command_sent": self.last_command,
                "lidar_dropped_packets": self.lidar.stats.packets_dropped,
                "opencr_retries": self.opencr.stats.retries,
            },
        )

    def drive_home(self) -> None:
        """Drive back to the session origin (odometry since connect), then face theta = 0."""
        c = self.config
        period = 0.1
        t_end = self.clock.now() + c.home_timeout_s
        while self.clock.now() < t_end:
            self._read()
            x, y, th = self._session_pose
            dist = math.hypot(x, y)
            if dist > c.home_tolerance_m:
                bearing = float(wrap_angle(math.atan2(-y, -x) - th))
                v = min(c.max_linear_mps, 0.8 * dist) * max(0.0, math.cos(bearing)) ** 2
                w = float(np.clip(2.0 * bearing, -1.5, 1.5))
            elif abs(float(wrap_angle(th))) > 0.03:
                v, w = 0.0, float(np.clip(-2.0 * float(wrap_angle(th)), -1.5, 1.5))
            else:
                break
            if scan_collision(self._fresh_scan(), ROBOT_RADIUS_M + c.collision_margin_m, c.collision_min_beams):
                self._send(0.0, 0.0)
                raise RealRobotError("drive home: obstacle in the way; robot stopped")
            self._send(v, w)
            self.clock.sleep(period)
        self._send(0.0, 0.0)
        left = float(np.hypot(self._session_pose[0], self._session_pose[1]))
        if left > c.home_tolerance_m:
            log.warning("drive home timed out %.2f m from the origin", left)
