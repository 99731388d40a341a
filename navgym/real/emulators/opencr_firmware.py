"""The OpenCR board's ``turtlebot3_ros2`` firmware as a model: what the emulator on the pty answers from.

It models what the driver relies on (fact sheet 3.3-3.6): the control table with its read-only /
read-write rules, the firmware's cmd_vel clamps (0.2108 m/s, 2.635 rad/s), the wheel mixing v -+ omega * 0.080
into Goal Velocity units (x 1263.63, clamped to +-337 and to the XL430 Velocity Limit 265), the 500 ms
heartbeat watchdog that zeroes the latched command, and present positions integrated from the wheel speeds.
The firmware loop runs on 20 ms ticks of the emulator's clock and is caught up tick by tick from the clock,
so a late-scheduled thread still stops the wheels at the tick the firmware would. Faults for tests:
:meth:`OpenCRFirmware.reboot` restarts the firmware (uptime and encoders from 0), :meth:`~OpenCRFirmware.jam`
stalls wheels, :meth:`~OpenCRFirmware.lose_torque` drops servo torque behind the host's back,
:meth:`~OpenCRFirmware.set_battery` changes the battery voltage. The wire (Protocol 2.0 on a pty, reply
faults) is :class:`navgym.real.emulators.opencr_emulator.OpenCREmulator`.
"""

from __future__ import annotations

import math
import struct
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    HALF_TRACK_M,
    WHEEL_RADIUS_M,
    XL430_VELOCITY_LIMIT_UNITS,
)
from navgym.real import control_table as ct
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.emulators.plant import Plant
from navgym.robot.backend import Twist

__all__ = ["LOG_KEPT", "CommandRecord", "OpenCREmulatorConfig", "OpenCRFirmware"]

# heartbeat / command / torque / watchdog / wheel-stop / reboot records the emulator remembers for tests (bounded:
# a long run stays flat once they are full, after ~2000 steps of 0.2 s)
LOG_KEPT = 2048


@dataclass(frozen=True, slots=True)
class CommandRecord:
    t_s: float
    linear_raw: int  # 0.01 m/s
    angular_raw: int  # 0.01 rad/s


@dataclass(frozen=True, slots=True)
class OpenCREmulatorConfig:
    model_number: int = ct.MODEL_NUMBER
    firmware_version: int = 5
    battery_v: float = 12.0
    heartbeat_timeout_s: float = ct.HEARTBEAT_TIMEOUT_S
    tick_s: float = ct.FIRMWARE_CONTROL_PERIOD_S
    plant_flush_s: float = 0.1  # longest constant-speed segment handed to the plant in one step
    rx_timeout_s: float = 0.05  # a partial instruction older than this is dropped

    def __post_init__(self) -> None:
        if not 0 <= self.model_number <= 0xFFFF:
            raise ValueError(f"model_number must be a uint16, got {self.model_number}")
        if not (self.tick_s > 0 and self.heartbeat_timeout_s > self.tick_s and self.plant_flush_s >= self.tick_s):
            raise ValueError(
                f"need heartbeat_timeout_s > tick_s > 0 and plant_flush_s >= tick_s, got "
                f"{self.heartbeat_timeout_s}, {self.tick_s}, {self.plant_flush_s}"
            )


def _writable_mask() -> NDArray[np.bool_]:
    m = np.zeros(ct.TABLE_SIZE, dtype=bool)
    for a, b in ct.WRITABLE_RANGES:
        m[a:b] = True
    return m


class OpenCRFirmware:
    """The board's state and its 20 ms loop; thread-safe through :attr:`_lock` (the wire shares it)."""

    def __init__(
        self,
        config: OpenCREmulatorConfig | None = None,
        *,
        clock: Clock | None = None,
        plant: Plant | None = None,
    ) -> None:
        self.config = config or OpenCREmulatorConfig()
        self.clock = clock or MonotonicClock()
        self.plant = plant
        self._writable = _writable_mask()
        self._table = bytearray(ct.TABLE_SIZE)
        self._lock = threading.RLock()
        # firmware state
        self._t_fw = self.clock.now()
        self._boot_t = 0.0  # firmware time of the last boot: millis counts from here
        self._battery_v = self.config.battery_v
        self._jammed = np.zeros(2, dtype=bool)  # wheels held mechanically (they do not turn)
        self._connected = False
        self._hb_change_t = self._t_fw
        self._goal = (0.0, 0.0)  # latched cmd_vel (m/s, rad/s) after the firmware clamps
        self._torque = True  # the firmware enables torque at boot when both servos answer
        self._units = np.zeros(2, dtype=np.int64)  # present velocity, 0.229 rpm
        self._ticks_f = np.zeros(2)
        self._tick_offset = np.zeros(2, dtype=np.int64)
        self._yaw = 0.0
        self._omega = 0.0
        self._pending_cmd: Twist | None = None
        self._pending_s = 0.0
        # records for tests
        self.command_log: deque[CommandRecord] = deque(maxlen=LOG_KEPT)
        self.torque_log: deque[tuple[float, bool]] = deque(maxlen=LOG_KEPT)
        self.watchdog_trips: deque[float] = deque(maxlen=LOG_KEPT)
        self.heartbeat_log: deque[tuple[float, int]] = deque(maxlen=LOG_KEPT)
        self.wheel_stop_times: deque[float] = deque(maxlen=LOG_KEPT)  # one per stop: ~1 per 20 steps in a soak
        self.reboots: deque[float] = deque(maxlen=LOG_KEPT)
        if plant is not None:
            # the first plant step may compile kernels (numba: ~1 s): never inside the first status reply,
            # where a driver with a 50 ms reply timeout would see a dead board
            plant.advance(Twist(0.0, 0.0), self.config.tick_s)
            plant.scan()
        self._init_table()

    # ------------------------------------------------------------------ test hooks
    def reboot(self) -> None:
        """A board reset (brown-out, USB power glitch): uptime and wheel encoders restart at 0, the host link
        is disconnected (latched command zeroed) and torque is enabled again, as at boot."""
        with self._lock:
            self._advance(self.clock.now())
            self._flush_plant()
            self._boot_t = self._t_fw
            self._tick_offset = -self._source_ticks()
            self._connected = False
            self._goal = (0.0, 0.0)
            self._units = np.zeros(2, dtype=np.int64)
            self._torque = True
            self._table[ct.ADDR_HEARTBEAT] = 0
            self.reboots.append(self._t_fw)

    def jam(self, left: bool = True, right: bool = True) -> None:
        """Hold the wheels: a jammed wheel reads zero velocity and its encoder stops (``jam(False, False)``
        frees them)."""
        with self._lock:
            self._advance(self.clock.now())
            self._jammed = np.array([left, right], dtype=bool)

    def lose_torque(self) -> None:
        """The servos drop torque (overload shutdown) without the host writing addr 149."""
        with self._lock:
            self._advance(self.clock.now())
            self._torque = False

    def set_battery(self, volts: float) -> None:
        with self._lock:
            self._battery_v = float(volts)

    def set_ticks(self, left: int, right: int) -> None:
        """Make the present positions read (left, right) now (they keep integrating from there)."""
        with self._lock:
            self._advance(self.clock.now())
            self._flush_plant()
            self._tick_offset += np.array([left, right], dtype=np.int64) - self._source_ticks()

    @property
    def last_command(self) -> CommandRecord | None:
        with self._lock:
            return self.command_log[-1] if self.command_log else None

    @property
    def wheel_units(self) -> NDArray[np.int64]:
        with self._lock:
            self._advance(self.clock.now())
            return self._units.copy()

    @property
    def ticks(self) -> NDArray[np.int64]:
        with self._lock:
            self._advance(self.clock.now())
            self._flush_plant()
            return self._source_ticks() + self._tick_offset

    def _source_ticks(self) -> NDArray[np.int64]:
        """Wheel encoder counts: the plant's wheels if it models them (acceleration, contact), else the
        commanded wheel speeds integrated here."""
        plant_ticks = getattr(self.plant, "ticks", None)
        if plant_ticks is not None:
            return np.asarray(plant_ticks, dtype=np.int64)
        return np.floor(self._ticks_f).astype(np.int64)

    @property
    def torque_enabled(self) -> bool:
        return self._torque

    @property
    def connected(self) -> bool:
        return self._connected

    def pose(self) -> NDArray[np.float64] | None:
        with self._lock:
            self._advance(self.clock.now())
            self._flush_plant()
            return None if self.plant is None else self.plant.pose

    def world_scan(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """The plant's lidar view at the current time (the LDS emulator's scan source)."""
        if self.plant is None:
            raise RuntimeError("no plant attached: the emulator has no world to scan")
        with self._lock:
            self._advance(self.clock.now())
            self._flush_plant()
            return self.plant.scan()

    # ------------------------------------------------------------------ firmware
    def _init_table(self) -> None:
        t = self._table
        struct.pack_into(
            "<HIBBB",
            t,
            ct.ADDR_MODEL_NUMBER,
            self.config.model_number,
            1,
            self.config.firmware_version,
            ct.DEVICE_ID,
            3,
        )
        t[ct.ADDR_TORQUE_ENABLE] = 1
        self._refresh_table()

    def _refresh_table(self) -> None:
        self._flush_plant()
        t = self._table
        struct.pack_into("<I", t, ct.ADDR_MILLIS, round((self._t_fw - self._boot_t) * 1000.0) & 0xFFFFFFFF)
        struct.pack_into("<b", t, ct.ADDR_DEVICE_STATUS, 0)
        volts = self._battery_v
        pct = (volts - 10.5) / (12.3 - 10.5) * 100.0
        struct.pack_into("<II", t, ct.ADDR_BATTERY_VOLTAGE, max(0, round(volts * 100)), max(0, round(pct * 100)))
        struct.pack_into("<3f", t, ct.ADDR_IMU_GYRO, 0.0, 0.0, self._omega)
        struct.pack_into("<3f", t, ct.ADDR_IMU_ACCEL, 0.0, 0.0, 9.80665)
        yaw = self._yaw if self.plant is None else float(self.plant.pose[2])
        struct.pack_into("<4f", t, ct.ADDR_IMU_ORIENTATION, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        struct.pack_into("<2i", t, ct.ADDR_PRESENT_VELOCITY, *(int(u) for u in self._units))
        ticks = [((int(v) + 2**31) % 2**32) - 2**31 for v in self._source_ticks() + self._tick_offset]
        struct.pack_into("<2i", t, ct.ADDR_PRESENT_POSITION, *ticks)
        t[ct.ADDR_TORQUE_ENABLE] = int(self._torque)

    def _advance(self, now: float) -> None:
        """Run the firmware's 20 ms loop up to ``now`` (fact sheet 3.5)."""
        c = self.config
        while self._t_fw + c.tick_s <= now:
            self._t_fw += c.tick_s
            t = self._t_fw
            if self._connected and t - self._hb_change_t >= c.heartbeat_timeout_s:
                self._connected = False
                self._hb_change_t = t  # a state change only restarts the timer
                self.watchdog_trips.append(t)
            if not self._connected:
                self._goal = (0.0, 0.0)
            v, w = self._goal
            units = np.zeros(2, dtype=np.int64)
            if self._torque:
                for i, vw in enumerate((v - w * HALF_TRACK_M, v + w * HALF_TRACK_M)):
                    u = int(
                        np.clip(
                            vw * ct.MPS_TO_WHEEL_UNITS, -ct.FIRMWARE_WHEEL_CLAMP_UNITS, ct.FIRMWARE_WHEEL_CLAMP_UNITS
                        )
                    )
                    units[i] = int(np.clip(u, -XL430_VELOCITY_LIMIT_UNITS, XL430_VELOCITY_LIMIT_UNITS))
            units[self._jammed] = 0  # a held wheel does not turn, whatever the servo is told
            if np.any(self._units != 0) and not np.any(units != 0):
                self.wheel_stop_times.append(t)
            self._units = units
            self._ticks_f += units * ct.TICKS_PER_WHEEL_UNIT_S * c.tick_s
            wl, wr = units * ct.WHEEL_UNIT_RADPS
            body = Twist(WHEEL_RADIUS_M * (wr + wl) / 2.0, WHEEL_RADIUS_M * (wr - wl) / (2.0 * HALF_TRACK_M))
            self._omega = body.omega_radps
            self._yaw += body.omega_radps * c.tick_s
            if self.plant is not None:
                if self._pending_cmd is not None and (body != self._pending_cmd or self._pending_s >= c.plant_flush_s):
                    self._flush_plant()
                self._pending_cmd = body
                self._pending_s += c.tick_s

    def _flush_plant(self) -> None:
        if self.plant is not None and self._pending_cmd is not None and self._pending_s > 0:
            self.plant.advance(self._pending_cmd, self._pending_s)
        self._pending_cmd, self._pending_s = None, 0.0

    def _on_write(self, a: int, b: int, now: float, old_heartbeat: int) -> None:
        def touched(addr: int, n: int) -> bool:
            return a < addr + n and addr < b

        t = self._table
        if touched(ct.ADDR_HEARTBEAT, 1):
            self.heartbeat_log.append((now, t[ct.ADDR_HEARTBEAT]))
            if t[ct.ADDR_HEARTBEAT] != old_heartbeat:  # the firmware watches for a *changing* byte
                self._connected = True
                self._hb_change_t = now
        if touched(ct.ADDR_TORQUE_ENABLE, 1):
            self._torque = bool(t[ct.ADDR_TORQUE_ENABLE])
            self.torque_log.append((now, self._torque))
        if touched(ct.ADDR_CMD_LINEAR_X, ct.CMD_BLOCK_LEN):
            lin, ang = (
                struct.unpack_from("<i", t, ct.ADDR_CMD_LINEAR_X)[0],
                struct.unpack_from("<i", t, ct.ADDR_CMD_ANGULAR_Z)[0],
            )
            self.command_log.append(CommandRecord(now, lin, ang))
            self._goal = (
                float(np.clip(lin * ct.CMD_LINEAR_UNIT_MPS, -FIRMWARE_MAX_LINEAR_MPS, FIRMWARE_MAX_LINEAR_MPS)),
                float(
                    np.clip(ang * ct.CMD_ANGULAR_UNIT_RADPS, -FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_ANGULAR_RADPS)
                ),
            )
        if touched(ct.ADDR_IMU_RECALIBRATION, 1):
            t[ct.ADDR_IMU_RECALIBRATION] = 0  # calibration is instantaneous here
