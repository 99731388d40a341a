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

Faults noticed (detectors in :mod:`navgym.real.faults`, counts in :attr:`TurtleBot3Backend.fault_stats`
and every frame's ``extras``): an OpenCR reboot (uptime backwards, or a tick jump the wheels cannot make)
re-zeroes the tick baseline without integrating the jump and sets ``extras["opencr_reboot"]``; a wheel
commanded to turn whose encoder stays still for more than ``stall_timeout_s`` raises WheelStallError;
the battery (median of recent reads) warns below ``battery_low_v`` and refuses to drive below
``battery_cutoff_v`` (BatteryLowError); a revolution far from 300 rpm raises LidarSpeedError; the same
revolution ``frozen_scan_steps`` times in a row while odometry moves raises FrozenScanError. Each error
stops the robot (the backend closes).
"""

from __future__ import annotations

import atexit
import logging
import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_SCAN_PERIOD_S, ROBOT_RADIUS_M
from navgym.geometry import wrap_angle
from navgym.real import control_table as ct
from navgym.real.backend_config import TurtleBot3BackendConfig
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.errors import (
    BatteryLowError,
    FrozenScanError,
    RealRobotError,
    StaleScanError,
    WheelStallError,
)
from navgym.real.faults import BatteryMonitor, FaultStats, FrozenScanMonitor, StallMonitor, TickGuard
from navgym.real.lds01 import LDS01, LidarScan
from navgym.real.opencr import OpenCR, OpenCRState
from navgym.real.scan_geometry import deskew_scan, scan_collision
from navgym.robot.backend import SensorFrame, Twist
from navgym.slam.motion import dead_reckon
from navgym.slam.pose_update import yaw_from_quaternion_wxyz

log = logging.getLogger(__name__)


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
        self._imu_prev: tuple[float, float] | None = None  # (stamp, IMU yaw) of the previous frame
        c = self.config
        self._tick_guard = TickGuard(c.plausible_wheel_radps)
        self._stall = StallMonitor(c.stall_timeout_s)
        self._battery = BatteryMonitor(c.battery_low_v, c.battery_cutoff_v)
        self._frozen = FrozenScanMonitor(c.frozen_scan_steps) if c.frozen_scan_steps is not None else None
        self.fault_stats = FaultStats()
        self._reboot_in_frame = False
        self._moving_since = math.inf  # clock time the current wheel-turning command was first sent
        self._last_read_t = 0.0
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
            scan = self._first_scan()
            state = self._read()
            self._check_battery(driving=True)  # an episode is about to drive
            scan = self._deskewed(scan, state)
            self._t_reset = state.stamp_s
            self._imu_prev = None  # the first frame of an episode has no gyro interval
            self._ticks = np.zeros(2, dtype=np.int64)  # odometry re-zeroed at the current pose
            self._stall.clear()
            if self._frozen is not None:
                self._frozen.clear()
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
        self._tick_guard.reset(state.stamp_s, state.millis, state.ticks, state.request_s)
        self._last_read_t = state.stamp_s
        self._battery.update(state.battery_v)
        self._connected = True

    def _send(self, v: float, w: float) -> None:
        c = self.config
        v = float(np.clip(v, -c.max_linear_mps, c.max_linear_mps))
        w = float(np.clip(w, -c.max_angular_radps, c.max_angular_radps))
        was_moving = bool(np.any(self._commanded_wheels()))
        if v != 0.0 or w != 0.0:
            self._check_battery(driving=True)
        self.opencr.set_velocity(v, w)
        self.last_command = Twist(v, w)
        if not was_moving and np.any(self._commanded_wheels()):
            self._moving_since = self.clock.now()

    def _commanded_wheels(self) -> NDArray[np.bool_]:
        """Which wheels the latched command makes turn noticeably (>= 4 velocity units = 62 ticks/s)."""
        raw = self.opencr.last_velocity_raw
        if raw is None or raw == (0, 0):
            return np.zeros(2, dtype=bool)
        units = ct.wheel_goal_units(*ct.latched_command(*raw))
        return np.abs(np.asarray(units)) >= 4

    def _check_battery(self, *, driving: bool) -> None:
        b, st = self._battery, self.fault_stats
        if b.low and not st.battery_low:
            log.warning(
                "OpenCR battery %.2f V is below the low-battery level %.1f V: charge it soon", b.voltage_v, b.low_v
            )
        st.battery_low = b.low
        if b.below_cutoff and driving:
            raise BatteryLowError(
                f"OpenCR on {self.config.opencr.port}: battery {b.voltage_v:.2f} V is below the "
                f"{b.cutoff_v:.1f} V cut-off (the firmware cuts servo power there); refusing to drive - "
                "charge or replace the 11.1 V LiPo"
            )

    def _read(self) -> OpenCRState:
        state = self.opencr.read_state()
        d, reboot = self._tick_guard.update(state.stamp_s, state.millis, state.ticks, state.request_s)
        t_start, self._last_read_t = self._last_read_t, state.stamp_s
        self._battery.update(state.battery_v)
        if reboot is not None:
            self.fault_stats.reboots += 1
            self.fault_stats.note(f"reboot: {reboot}")
            self._reboot_in_frame = True
            self._stall.clear()
            log.warning("OpenCR rebooted (%s): tick baseline re-zeroed, nothing integrated", reboot)
        else:
            moving = self._commanded_wheels()
            stall = self._stall.update(max(t_start, self._moving_since), state.stamp_s, moving, d)
            if stall is not None:
                self.fault_stats.stalls += 1
                self.fault_stats.note(f"stall: {stall}")
                raw = self.opencr.last_velocity_raw
                raise WheelStallError(
                    f"OpenCR on {self.config.opencr.port}: {stall} under the command {raw[0] if raw else 0} x 0.01 "
                    f"m/s, {raw[1] if raw else 0} x 0.01 rad/s (jammed wheel, servo torque lost or unpowered?); "
                    "robot stopped"
                )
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
        self.config.lidar.check_rpm(scan)
        return scan

    def _first_scan(self) -> LidarScan:
        """A new revolution at the nominal speed (the motor may still be spinning up); LidarSpeedError naming
        the last rpm if none comes within ``first_scan_timeout_s``."""
        lid = self.config.lidar
        deadline = self.clock.now() + self.config.first_scan_timeout_s
        newest = self.lidar.latest()
        scan = self.lidar.wait_scan(-1 if newest is None else newest.seq, self.config.first_scan_timeout_s)
        while not lid.rpm_ok(scan.rpm):
            left = deadline - self.clock.now()
            if left <= 0:
                lid.check_rpm(scan)
            try:
                scan = self.lidar.wait_scan(scan.seq, max(left, 0.0))
            except StaleScanError:
                lid.check_rpm(scan)
                raise
        return scan

    def _check_frozen(self, scan: LidarScan) -> None:
        if self._frozen is None or not self._frozen.update(scan.seq, scan.ranges_m, scan.valid, self._session_pose):
            return
        self.fault_stats.frozen_scans += 1
        raise FrozenScanError(
            f"LDS-01 on {self.config.lidar.port}: the identical revolution came {self._frozen.count + 1} times in a "
            f"row while odometry moved (hung lidar firmware?); robot stopped. Lidar stats: {self.lidar.stats}"
        )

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
        self._check_battery(driving=bool(np.any(self._commanded_wheels())))
        raw_scan = self._fresh_scan()
        self._check_frozen(raw_scan)
        scan = self._deskewed(raw_scan, state)
        collision = scan_collision(scan, ROBOT_RADIUS_M + c.collision_margin_m, c.collision_min_beams)
        if collision and c.stop_on_collision:
            self._send(0.0, 0.0)
            log.warning("obstacle inside %.3f m in the scan: robot stopped", ROBOT_RADIUS_M + c.collision_margin_m)
        return self._frame(state, scan, collision=collision)

    def _yaw_rate(self, state: OpenCRState, reboot: bool) -> float | None:
        """Mean yaw rate since the previous frame from the OpenCR's fused IMU orientation (it integrates the
        gyro at its own rate; the instantaneous ``gyro_radps`` is one sample): the wrapped yaw difference
        over the time between the reads. None for the first frame, after a reboot, or for an unreadable
        quaternion (never a made-up rate)."""
        try:
            yaw: float | None = yaw_from_quaternion_wxyz(state.orientation_wxyz)
        except ValueError:
            yaw = None
        prev, self._imu_prev = self._imu_prev, None if yaw is None else (float(state.stamp_s), yaw)
        if yaw is None or prev is None or reboot or not state.stamp_s > prev[0]:
            return None
        return math.remainder(yaw - prev[1], 2.0 * math.pi) / (float(state.stamp_s) - prev[0])

    def _frame(self, state: OpenCRState, scan: LidarScan, *, collision: bool) -> SensorFrame:
        self.last_scan = scan
        reboot, self._reboot_in_frame = self._reboot_in_frame, False
        return SensorFrame(
            imu_yaw_rate_radps=self._yaw_rate(state, reboot),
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
                "scan_period_s": 60.0 / scan.rpm if scan.rpm > 0 else LIDAR_SCAN_PERIOD_S,
                "scan_deskewed": self.config.deskew_scan,  # already moved into the frame pose: not again
                "battery_v": state.battery_v,
                "gyro_radps": state.gyro_radps.copy(),
                "imu_orientation_wxyz": state.orientation_wxyz.copy(),
                "wheel_speed_mps": state.wheel_speed_mps,
                "command_sent": self.last_command,
                "lidar_dropped_packets": self.lidar.stats.packets_dropped,
                "opencr_retries": self.opencr.stats.retries,
                "opencr_data_glitches": self.opencr.stats.data_glitches,
                "opencr_reboot": reboot,  # the board rebooted since the previous frame (odometry re-zeroed)
                "opencr_reboots": self.fault_stats.reboots,
                "battery_low": self.fault_stats.battery_low,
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
