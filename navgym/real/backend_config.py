"""``TurtleBot3BackendConfig``: the one frozen settings object of :class:`~navgym.real.backend.TurtleBot3Backend`
(the OpenCR and LDS-01 driver configs, command limits, safety and fault-detector thresholds)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from navgym.constants import FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_LINEAR_MPS, MAX_WHEEL_RADPS
from navgym.real.lds01 import LDS01Config
from navgym.real.opencr import OpenCRConfig

__all__ = ["TurtleBot3BackendConfig"]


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
    # a tick increment beyond this wheel speed over the elapsed time is a board reboot, not motion (2x the
    # XL430's speed at its Velocity Limit: a push by hand or wheel slip still fits)
    plausible_wheel_radps: float = 2.0 * MAX_WHEEL_RADPS
    stall_timeout_s: float = 1.0  # a wheel commanded to turn whose encoder stays still this long has stalled
    # ROBOTIS OpenCR turtlebot3_ros2 firmware, turtlebot3_diagnosis.cpp: the low-battery LED lights below
    # 11.1 V; a 1 s average below 11.0 V for ~5 s cuts the Dynamixel power and sounds the alarm (the cut-off)
    battery_low_v: float = 11.1
    battery_cutoff_v: float = 11.0
    frozen_scan_steps: int | None = 3  # identical revolutions in a row while moving (None: no check)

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
        for name in ("plausible_wheel_radps", "stall_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v}")
        if not 0 < self.battery_cutoff_v < self.battery_low_v < 12.6:  # a full 3S LiPo is 12.6 V
            raise ValueError(
                f"need 0 < battery_cutoff_v < battery_low_v < 12.6, got {self.battery_cutoff_v}, {self.battery_low_v}"
            )
        if self.frozen_scan_steps is not None and not 2 <= self.frozen_scan_steps <= 100:
            raise ValueError(f"frozen_scan_steps must be None or in [2, 100], got {self.frozen_scan_steps}")
