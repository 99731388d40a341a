"""OpenCR driver: the TurtleBot3's wheel/IMU/battery board over dynamixel-sdk (Protocol 2.0, ID 200).

Uses ROBOTIS' own ``PortHandler`` / ``PacketHandler``. One :meth:`OpenCR.read_state` is one block read
(addr 10..143: uptime, battery, IMU gyro + orientation, wheel velocities and positions); one
:meth:`OpenCR.set_velocity` is one 24-byte write at addr 150 (linear x, 0.01 m/s ... angular z,
0.01 rad/s), as ``turtlebot3_node`` does. A background thread writes a changing heartbeat byte
(addr 19) every 100 ms: the firmware zeroes the command 500 ms after the byte stops changing, so the
robot stops if this process dies. Every transaction holds one lock (the SDK's port is not
thread-safe) and is retried a bounded number of times before :class:`OpenCRCommError`; between attempts
the driver waits for a late reply *without* the lock, so the heartbeat keeps its 100 ms period while a
transaction fails, and each transaction starts by discarding unsolicited bytes (Protocol 2.0 slaves only
answer). A state block with a value outside its physical range is read again (counted in
``stats.data_glitches``); only ``max_data_retries + 1`` bad reads in a row raise :class:`OpenCRDataError`.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from navgym.real import control_table as ct
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.errors import (
    DeviceDisconnectedError,
    DevicePortError,
    OpenCRCommError,
    OpenCRDataError,
    OpenCRModelError,
    OpenCRNoResponseError,
    OpenCRStatusError,
    RealRobotError,
    check_port,
    port_error,
)
from navgym.real.opencr_data import (
    CommStats,
    FirmwareInfo,
    OpenCRConfig,
    OpenCRState,
    validate_state,
    wrap_tick_delta,
)

log = logging.getLogger(__name__)
__all__ = ["CommStats", "FirmwareInfo", "OpenCR", "OpenCRConfig", "OpenCRState", "wrap_tick_delta"]
T = TypeVar("T")


def _timeout_port_handler(base: type, rx_timeout_ms: float) -> type:
    """The SDK's PortHandler with a configurable status-packet timeout (the rest unchanged)."""

    class PortHandler(base):  # type: ignore[misc, valid-type]
        def setPacketTimeout(self, packet_length: int) -> None:
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + rx_timeout_ms

    return PortHandler


class OpenCR:
    """``connect()`` -> ``set_torque(True)`` -> ``set_velocity`` / ``read_state`` ... -> ``close()``."""

    def __init__(self, config: OpenCRConfig | None = None, *, clock: Clock | None = None) -> None:
        import dynamixel_sdk as sdk

        self._sdk = sdk
        self.config = config or OpenCRConfig()
        self.clock = clock or MonotonicClock()
        self.stats = CommStats()
        self._lock = threading.Lock()
        self._port: Any = None
        self._ph = sdk.PacketHandler(2.0)
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None
        self._hb_counter = 0
        self._fault: RealRobotError | None = None
        self._closed = False
        self.last_velocity_raw: tuple[int, int] | None = None
        self._last_command_t = 0.0
        self.firmware: FirmwareInfo | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def is_connected(self) -> bool:
        return self._port is not None and not self._closed

    def connect(self) -> FirmwareInfo:
        """Open the port, check the model number, start the heartbeat. Raises DevicePortError,
        OpenCRNoResponseError, OpenCRModelError."""
        c = self.config
        check_port(c.port, "OpenCR")
        port = _timeout_port_handler(self._sdk.PortHandler, c.rx_timeout_ms)(c.port)
        try:
            ok = port.openPort() and port.setBaudRate(c.baudrate)
        except Exception as e:  # serial.SerialException / OSError from pyserial
            raise port_error(c.port, "OpenCR", e) from e
        if not ok:
            raise DevicePortError(f"OpenCR: could not open {c.port} at {c.baudrate} baud")
        self._port = port
        try:
            model = self._read_bytes(ct.ADDR_MODEL_NUMBER, 7, what="model number")
        except OpenCRCommError as e:
            self._close_port()
            if self.stats.timeouts >= self.stats.transactions:
                raise OpenCRNoResponseError(
                    f"OpenCR: no answer from ID {c.device_id} on {c.port} (is the TurtleBot3 firmware flashed "
                    f"and the board powered? is another program using the port?)"
                ) from e
            raise
        number, info, version = struct.unpack_from("<HIB", model, 0)
        if number != c.expected_model:
            self._close_port()
            raise OpenCRModelError(
                f"OpenCR: device {c.device_id} on {c.port} reports model number {number:#06x}, expected "
                f"{c.expected_model:#06x} (the OpenCR turtlebot3_ros2 firmware)"
            )
        self.firmware = FirmwareInfo(number, info, version)
        log.info("OpenCR on %s: model %#06x, model info %d, firmware %d", c.port, number, info, version)
        self._heartbeat_once()
        self._hb_thread = threading.Thread(target=self._heartbeat_loop, name="opencr-heartbeat", daemon=True)
        self._hb_thread.start()
        if c.calibrate_imu:
            self._write(ct.ADDR_IMU_RECALIBRATION, b"\x01", what="IMU calibration")
            self.clock.sleep(5.0)
        return self.firmware

    def close(self) -> None:
        """Zero velocity, then torque off, then stop the heartbeat and close the port. Idempotent;
        never raises (failures are logged: the firmware watchdog stops the wheels regardless)."""
        if self._closed:
            return
        if self._port is not None:
            # best effort even after a fault: one transient error must not leave the stop writes unsent
            fault, self._fault = self._fault, None
            for what, fn in (
                ("zero velocity", lambda: self.set_velocity(0.0, 0.0)),
                ("torque off", lambda: self.set_torque(False)),
            ):
                try:
                    fn()
                except Exception as e:
                    log.warning("OpenCR close: %s failed: %s", what, e)
            self._fault = self._fault or fault
        self._closed = True
        self._hb_stop.set()
        if self._hb_thread is not None and self._hb_thread is not threading.current_thread():
            self._hb_thread.join(timeout=2.0)
        self._close_port()

    def _close_port(self) -> None:
        with self._lock:
            if self._port is not None:
                try:
                    self._port.closePort()
                except Exception as e:
                    log.debug("closePort: %s", e)
                self._port = None

    # ------------------------------------------------------------------ commands
    def set_torque(self, enabled: bool) -> None:
        self._write(ct.ADDR_TORQUE_ENABLE, bytes([int(bool(enabled))]), what="torque enable")

    def set_velocity(self, v_mps: float, omega_radps: float) -> tuple[int, int]:
        """Write cmd_vel (one 24-byte block at 150). Returns the raw (0.01 m/s, 0.01 rad/s) values.
        Raises ValueError for non-finite or out-of-range values (callers clamp first)."""
        c = self.config
        for name, val, lim in (("v_mps", v_mps, c.max_linear_mps), ("omega_radps", omega_radps, c.max_angular_radps)):
            if not math.isfinite(val) or abs(val) > lim + 1e-9:
                raise ValueError(f"{name} must be finite and within +-{lim}, got {val}")
        lin = int(v_mps / ct.CMD_LINEAR_UNIT_MPS)  # truncation toward zero, as the node's C++ cast
        ang = int(omega_radps / ct.CMD_ANGULAR_UNIT_RADPS)
        self._write(ct.ADDR_CMD_LINEAR_X, struct.pack("<6i", lin, 0, 0, 0, 0, ang), what="velocity command")
        self.last_velocity_raw = (lin, ang)
        self._last_command_t = self.clock.now()
        return lin, ang

    def read_state(self) -> OpenCRState:
        """One state block. A block with an out-of-range value is read again (an isolated glitch on the
        link or in the firmware's refresh); OpenCRDataError only when ``max_data_retries + 1`` reads in a
        row are bad."""
        n = self.config.max_data_retries + 1
        problem: str | None = None
        for attempt in range(n):
            st = self._read_state_once()
            problem = validate_state(st)
            if problem is None:
                return st
            self.stats.data_glitches += 1
            self.stats.log.append(f"state block: {problem}")
            del self.stats.log[:-50]
            log.warning("OpenCR on %s: %s (read %d of %d)", self.config.port, problem, attempt + 1, n)
        raise OpenCRDataError(f"OpenCR on {self.config.port}: {problem} on {n} reads in a row (not an isolated glitch)")

    def _read_state_once(self) -> OpenCRState:
        request = self.clock.now()
        raw = self._read_bytes(ct.STATE_BLOCK_ADDR, ct.STATE_BLOCK_LEN, what="state block")
        stamp = self.clock.now()

        def at(addr: int, fmt: str) -> tuple[Any, ...]:
            return struct.unpack_from(fmt, raw, addr - ct.STATE_BLOCK_ADDR)

        gyro = np.array(at(ct.ADDR_IMU_GYRO, "<3f"), dtype=np.float64)
        quat = np.array(at(ct.ADDR_IMU_ORIENTATION, "<4f"), dtype=np.float64)
        volt, pct = at(ct.ADDR_BATTERY_VOLTAGE, "<II")
        st = OpenCRState(
            stamp_s=stamp,
            millis=at(ct.ADDR_MILLIS, "<I")[0],
            device_status=at(ct.ADDR_DEVICE_STATUS, "<b")[0],
            battery_v=volt * ct.BATTERY_UNIT_V,
            battery_pct=pct * ct.BATTERY_PCT_UNIT,
            gyro_radps=gyro,
            orientation_wxyz=quat,
            wheel_velocity_units=np.array(at(ct.ADDR_PRESENT_VELOCITY, "<2i"), dtype=np.int64),
            ticks=np.array(at(ct.ADDR_PRESENT_POSITION, "<2i"), dtype=np.int64),
            request_s=request,
        )
        return st

    def read_firmware(self) -> FirmwareInfo:
        number, info, version = struct.unpack("<HIB", self._read_bytes(0, 7, what="model number"))
        return FirmwareInfo(number, info, version)

    # ------------------------------------------------------------------ transport
    def _raise_fault(self) -> None:
        if self._fault is not None:
            raise self._fault
        if self._closed or self._port is None:
            raise OpenCRCommError(f"OpenCR on {self.config.port} is not connected")

    def _read_bytes(self, addr: int, n: int, *, what: str) -> bytes:
        def op() -> tuple[Any, int, int]:
            data, comm, err = self._ph.readTxRx(self._port, self.config.device_id, addr, n)
            if comm == self._sdk.COMM_SUCCESS and len(data) != n:
                # a late status packet of an earlier (timed-out) instruction: not our answer
                self.stats.stale_replies += 1
                return data, self._sdk.COMM_RX_CORRUPT, 0
            return data, comm, err

        return bytes(self._transact(op, what))

    def _write(self, addr: int, data: bytes, *, what: str) -> None:
        def op() -> tuple[None, int, int]:
            res, err = self._ph.writeTxRx(self._port, self.config.device_id, addr, len(data), list(data))
            return None, res, err

        self._transact(op, what)

    def _transact(self, op: Callable[[], tuple[T, int, int]], what: str) -> T:
        sdk, c = self._sdk, self.config
        self._raise_fault()
        last = ""
        for attempt in range(c.max_retries + 1):
            with self._lock:
                if self._port is None:
                    raise OpenCRCommError(f"OpenCR on {c.port} is not connected")
                self.stats.transactions += 1
                if attempt:
                    self.stats.retries += 1
                try:
                    # the board only answers: anything already waiting is a late reply to an earlier attempt
                    self._port.clearPort()
                    result, comm, err = op()
                except Exception as e:  # pyserial raises SerialException / OSError when the device vanishes
                    self._port.is_using = False
                    fault = DeviceDisconnectedError(
                        f"OpenCR on {c.port} disconnected during {what}: {e} (USB cable? board power?)"
                    )
                    self._fault = fault
                    raise fault from e
            if comm == sdk.COMM_SUCCESS:
                code = err & 0x7F
                if err & ct.ERR_ALERT_BIT:
                    log.warning("OpenCR hardware alert bit set in status of %s", what)
                if code == 0:
                    return result
                self.stats.status_errors += 1
                if code != ct.ERR_CRC:  # our instruction arrived intact but was refused: do not retry
                    raise OpenCRStatusError(f"OpenCR refused {what}: {self._ph.getRxPacketError(err)} (error {code})")
                last = "the board saw a CRC error in our instruction"
            else:
                if comm == sdk.COMM_RX_TIMEOUT:
                    self.stats.timeouts += 1
                elif comm == sdk.COMM_RX_CORRUPT:
                    self.stats.corrupt += 1
                else:
                    self.stats.other_failures += 1
                last = self._ph.getTxRxResult(comm)
            if comm == sdk.COMM_RX_TIMEOUT or comm == sdk.COMM_RX_CORRUPT:
                # let a late reply to this attempt arrive (the next transaction discards it); without the
                # lock, so the heartbeat thread is not held up by a failing transaction
                time.sleep(c.rx_timeout_ms / 2000.0)
            self.stats.log.append(f"{what}: {last}")
            del self.stats.log[:-50]
            log.debug("OpenCR %s attempt %d failed: %s", what, attempt + 1, last)
        raise OpenCRCommError(f"OpenCR: {what} failed {c.max_retries + 1} times on {c.port}: {last}")

    # ------------------------------------------------------------------ heartbeat
    def _heartbeat_once(self) -> None:
        self._hb_counter = self._hb_counter % 255 + 1  # 1..255: always a change from the last value
        self._write(ct.ADDR_HEARTBEAT, bytes([self._hb_counter]), what="heartbeat")
        self.stats.heartbeats += 1
        timeout = self.config.command_timeout_s
        if (
            timeout is not None
            and self.last_velocity_raw not in (None, (0, 0))
            and self.clock.now() - self._last_command_t > timeout
        ):
            log.warning("OpenCR: no velocity command for %.2f s: sending zero", self.clock.now() - self._last_command_t)
            self.stats.command_timeouts += 1
            self.set_velocity(0.0, 0.0)

    def _heartbeat_loop(self) -> None:
        period = self.config.heartbeat_period_s
        next_t = self.clock.now() + period
        while not self.clock.wait(self._hb_stop, next_t - self.clock.now()):
            next_t += period
            try:
                self._heartbeat_once()
            except (DeviceDisconnectedError, OpenCRStatusError) as e:
                log.error("OpenCR heartbeat stopped: %s", e)
                self._fault = self._fault or e
                return
            except OpenCRCommError as e:
                self.stats.heartbeat_failures += 1
                log.warning("OpenCR heartbeat failed: %s", e)
            next_t = max(next_t, self.clock.now())
