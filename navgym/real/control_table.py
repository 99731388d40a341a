"""The OpenCR ``turtlebot3_ros2`` control table and unit conversions (fact sheet section 3).

Shared by the driver (:mod:`navgym.real.opencr`) and the emulator, so both read one set of numbers.
All multi-byte items are little-endian.
"""

from __future__ import annotations

import math

from navgym.constants import (
    FIRMWARE_MAX_ANGULAR_RADPS,
    FIRMWARE_MAX_LINEAR_MPS,
    HALF_TRACK_M,
    TICKS_PER_REV,
    WHEEL_RADIUS_M,
    XL430_VELOCITY_LIMIT_UNITS,
    XL430_VELOCITY_UNIT_RPM,
)

DEVICE_ID = 200
MODEL_NUMBER = 0x5000
BAUDRATE = 1_000_000
TABLE_SIZE = 256

# --- addresses (fact sheet 3.3) --------------------------------------------------------------
ADDR_MODEL_NUMBER = 0  # uint16, R
ADDR_MODEL_INFORMATION = 2  # uint32, R (1 = Burger)
ADDR_FIRMWARE_VERSION = 6  # uint8, R
ADDR_ID = 7  # uint8, R
ADDR_BAUD_RATE = 8  # uint8, R
ADDR_MILLIS = 10  # uint32 ms, R
ADDR_DEBUG_MODE = 14  # uint8, RW (current firmware)
ADDR_DEVICE_STATUS = 18  # int8, R: 0 running, -1 motors not connected
ADDR_HEARTBEAT = 19  # uint8, RW
ADDR_BATTERY_VOLTAGE = 42  # uint32, V x 100, R
ADDR_BATTERY_PERCENTAGE = 46  # uint32, % x 100, R
ADDR_SOUND = 50  # uint8, RW
ADDR_IMU_RECALIBRATION = 59  # uint8, RW
ADDR_IMU_GYRO = 60  # 3 x float32 rad/s (x, y, z), R
ADDR_IMU_ACCEL = 72  # 3 x float32 m/s^2, R
ADDR_IMU_ORIENTATION = 96  # 4 x float32 quaternion (w, x, y, z), R
ADDR_PRESENT_VELOCITY = 128  # 2 x int32, 0.229 rpm (left, right), R
ADDR_PRESENT_POSITION = 136  # 2 x int32 ticks (left, right), R
ADDR_TORQUE_ENABLE = 149  # uint8, RW
ADDR_CMD_LINEAR_X = 150  # int32, 0.01 m/s, RW
ADDR_CMD_ANGULAR_Z = 170  # int32, 0.01 rad/s, RW
ADDR_PROFILE_ACCELERATION = 174  # 2 x uint32, RW
CMD_BLOCK_LEN = 24  # 150..173: linear x, y, z, angular x, y, z

# The block the driver reads once per control cycle: millis (10) .. present_position_right (140..143).
STATE_BLOCK_ADDR = ADDR_MILLIS
STATE_BLOCK_LEN = ADDR_PRESENT_POSITION + 8 - ADDR_MILLIS  # 134 bytes

# Byte ranges the firmware lets the host write; everything else is read-only (access error 7).
WRITABLE_RANGES: tuple[tuple[int, int], ...] = (
    (ADDR_DEBUG_MODE, ADDR_DEBUG_MODE + 1),
    (ADDR_HEARTBEAT, ADDR_HEARTBEAT + 1),
    (20, 24),  # external LEDs 1-4
    (ADDR_SOUND, ADDR_SOUND + 1),
    (ADDR_IMU_RECALIBRATION, ADDR_IMU_RECALIBRATION + 1),
    (ADDR_TORQUE_ENABLE, ADDR_TORQUE_ENABLE + 1),
    (ADDR_CMD_LINEAR_X, ADDR_CMD_LINEAR_X + CMD_BLOCK_LEN),
    (ADDR_PROFILE_ACCELERATION, ADDR_PROFILE_ACCELERATION + 8),
)

# --- scaling ----------------------------------------------------------------------------------
CMD_LINEAR_UNIT_MPS = 0.01
CMD_ANGULAR_UNIT_RADPS = 0.01
BATTERY_UNIT_V = 0.01
BATTERY_PCT_UNIT = 0.01
WHEEL_UNIT_RADPS = XL430_VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0  # one Goal/Present Velocity LSB
WHEEL_UNIT_MPS = WHEEL_UNIT_RADPS * WHEEL_RADIUS_M  # 7.9137e-4 m/s (node RPM_TO_MS)
MPS_TO_WHEEL_UNITS = 1.0 / (WHEEL_RADIUS_M * XL430_VELOCITY_UNIT_RPM * 0.10472)  # firmware 1263.63
FIRMWARE_WHEEL_CLAMP_UNITS = 337  # firmware clamp on each wheel command
TICKS_PER_WHEEL_UNIT_S = XL430_VELOCITY_UNIT_RPM / 60.0 * TICKS_PER_REV  # ticks/s per velocity LSB
HEARTBEAT_TIMEOUT_S = 0.5  # firmware HEARTBEAT_TIMEOUT_MS
FIRMWARE_CONTROL_PERIOD_S = 0.02  # firmware loop: commands + sensor refresh every 20 ms


def latched_command(linear_raw: int, angular_raw: int) -> tuple[float, float]:
    """The firmware's goal (m/s, rad/s) after a cmd_vel write of raw hundredths: scaled and clamped."""
    v = min(max(linear_raw * CMD_LINEAR_UNIT_MPS, -FIRMWARE_MAX_LINEAR_MPS), FIRMWARE_MAX_LINEAR_MPS)
    w = min(max(angular_raw * CMD_ANGULAR_UNIT_RADPS, -FIRMWARE_MAX_ANGULAR_RADPS), FIRMWARE_MAX_ANGULAR_RADPS)
    return v, w


def wheel_goal_units(v_mps: float, omega_radps: float) -> tuple[int, int]:
    """(left, right) Goal Velocity units the firmware sends for a goal twist: v -+ omega * 0.080, x 1263.63,
    truncated, clamped to +-337, then by the XL430's Velocity Limit (fact sheet 3.5)."""
    out = []
    for vw in (v_mps - omega_radps * HALF_TRACK_M, v_mps + omega_radps * HALF_TRACK_M):
        u = int(min(max(vw * MPS_TO_WHEEL_UNITS, -FIRMWARE_WHEEL_CLAMP_UNITS), FIRMWARE_WHEEL_CLAMP_UNITS))
        out.append(min(max(u, -XL430_VELOCITY_LIMIT_UNITS), XL430_VELOCITY_LIMIT_UNITS))
    return out[0], out[1]


# Status-packet error numbers (Protocol 2.0, low 7 bits of ERR); bit 7 is the hardware alert.
ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7
ERR_ALERT_BIT = 0x80
