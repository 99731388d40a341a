"""The OpenCR driver's data: its configuration, one decoded state block, link statistics, the plausibility
rules of a state block and the int32 tick difference (pure: no serial port, no dynamixel-sdk)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from navgym.real import control_table as ct

_INT32 = 2**31


@dataclass(frozen=True, slots=True)
class OpenCRConfig:
    """``rx_timeout_ms``: how long one status packet may take (the SDK's default is ~34 ms at 1 Mbps;
    the emulator on a loaded machine may need more). ``max_retries``: extra attempts per transaction."""

    port: str = "/dev/ttyACM0"
    baudrate: int = ct.BAUDRATE
    device_id: int = ct.DEVICE_ID
    expected_model: int = ct.MODEL_NUMBER
    heartbeat_period_s: float = 0.1
    max_retries: int = 3
    max_data_retries: int = 2  # extra state reads after an out-of-range value (isolated glitches)
    rx_timeout_ms: float = 50.0
    calibrate_imu: bool = False  # the ROS node writes addr 59 and waits 5 s at start-up
    max_linear_mps: float = 0.22  # |command| accepted by set_velocity (the firmware clamps lower)
    max_angular_radps: float = 2.84
    # host-side command timeout: a non-zero command older than this is replaced by zero from the
    # heartbeat thread (the firmware holds cmd_vel forever while the heartbeat runs). None = off.
    command_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.device_id < 0xFD:
            raise ValueError(f"device_id must be in [0, 252], got {self.device_id}")
        if self.baudrate not in (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000):
            raise ValueError(f"baudrate {self.baudrate} is not one the OpenCR supports (1000000 is the default)")
        if not 0.01 <= self.heartbeat_period_s <= 0.4:
            raise ValueError(
                f"heartbeat_period_s must be in [0.01, 0.4] (watchdog is 0.5 s), got {self.heartbeat_period_s}"
            )
        if not 0 <= self.max_retries <= 20:
            raise ValueError(f"max_retries must be in [0, 20], got {self.max_retries}")
        if not 0 <= self.max_data_retries <= 20:
            raise ValueError(f"max_data_retries must be in [0, 20], got {self.max_data_retries}")
        if not 1.0 <= self.rx_timeout_ms <= 2000.0:
            raise ValueError(f"rx_timeout_ms must be in [1, 2000], got {self.rx_timeout_ms}")
        if not (self.max_linear_mps > 0 and self.max_angular_radps > 0):
            raise ValueError(f"velocity limits must be > 0, got {self.max_linear_mps}, {self.max_angular_radps}")
        if self.command_timeout_s is not None and not (
            math.isfinite(self.command_timeout_s) and self.command_timeout_s >= 2 * self.heartbeat_period_s
        ):
            raise ValueError(
                f"command_timeout_s must be None or >= 2 heartbeat periods ({2 * self.heartbeat_period_s} s), "
                f"got {self.command_timeout_s}"
            )


@dataclass(frozen=True, slots=True)
class OpenCRState:
    """One block read. ``ticks`` raw cumulative int32 (left, right), 4096/rev, both + forward."""

    stamp_s: float  # host clock when the reply arrived
    millis: int  # board uptime [ms]
    device_status: int  # 0 running, -1 wheel motors not connected
    battery_v: float
    battery_pct: float
    gyro_radps: NDArray[np.float64]  # (3,)
    orientation_wxyz: NDArray[np.float64]  # (4,)
    wheel_velocity_units: NDArray[np.int64]  # (2,) 0.229 rpm
    ticks: NDArray[np.int64]  # (2,)
    request_s: float = math.nan  # host clock just before the (first attempt of the) read went out

    @property
    def wheel_speed_mps(self) -> NDArray[np.float64]:
        return np.asarray(self.wheel_velocity_units * ct.WHEEL_UNIT_MPS, dtype=np.float64)

    @property
    def yaw_rad(self) -> float:
        w, x, y, z = self.orientation_wxyz
        return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True, slots=True)
class FirmwareInfo:
    model_number: int
    model_information: int  # 1 Burger, 2 Waffle, 3 Waffle + OpenMANIPULATOR
    firmware_version: int


@dataclass(slots=True)
class CommStats:
    transactions: int = 0
    retries: int = 0
    timeouts: int = 0
    corrupt: int = 0  # bad CRC / truncated status packets (COMM_RX_CORRUPT)
    other_failures: int = 0
    status_errors: int = 0
    stale_replies: int = 0  # status packets that answered an earlier instruction
    heartbeats: int = 0
    heartbeat_failures: int = 0
    command_timeouts: int = 0  # non-zero commands zeroed by the host-side command timeout
    data_glitches: int = 0  # state blocks with an out-of-range value, read again
    log: list[str] = field(default_factory=list)


def validate_state(st: OpenCRState) -> str | None:
    """What is physically impossible in a state block (None if nothing)."""
    q = st.orientation_wxyz
    if not (np.all(np.isfinite(st.gyro_radps)) and np.all(np.isfinite(q))):
        return f"non-finite IMU values gyro={st.gyro_radps.tolist()} q={q.tolist()}"
    if not 0.9 <= float(np.linalg.norm(q)) <= 1.1:
        return f"IMU orientation {q.tolist()} is not a unit quaternion"
    if np.any(np.abs(st.gyro_radps) > 40.0):  # +-2000 deg/s full scale = 34.9 rad/s
        return f"gyro {st.gyro_radps.tolist()} rad/s beyond the sensor's range +-40"
    if not 0.0 <= st.battery_v <= 20.0:  # a 3S LiPo is 12.6 V full
        return f"battery voltage {st.battery_v:.2f} V out of range [0, 20]"
    if np.any(np.abs(st.wheel_velocity_units) > 1023):  # the XL430's Present Velocity range
        return f"wheel velocity {st.wheel_velocity_units.tolist()} units beyond the servo's range +-1023"
    return None


def wrap_tick_delta(now: NDArray[np.int64], before: NDArray[np.int64]) -> NDArray[np.int64]:
    """int32 tick difference across a counter wrap."""
    return ((np.asarray(now, dtype=np.int64) - before + _INT32) % (2 * _INT32)) - _INT32
