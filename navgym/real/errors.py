"""Typed failures of the real-robot drivers. Every message names the device, the port and what to do."""

from __future__ import annotations

import errno
import os


class RealRobotError(RuntimeError):
    """Base class of every real-robot failure."""


class DevicePortError(RealRobotError):
    """The serial port is missing or cannot be opened (permissions, busy)."""


class DeviceDisconnectedError(RealRobotError):
    """The device vanished while in use (USB unplugged, pty closed)."""


class OpenCRError(RealRobotError):
    """Base class of the OpenCR board's failures."""


class OpenCRNoResponseError(OpenCRError):
    """No status packet from the board's ID on an open port."""


class OpenCRModelError(OpenCRError):
    """The device answered with a model number other than the OpenCR's 0x5000."""


class OpenCRCommError(OpenCRError):
    """Communication kept failing (timeouts, corrupt status packets) after the bounded retries."""


class OpenCRStatusError(OpenCRError):
    """The board rejected an instruction (access, range, length ... error in its status packet)."""


class OpenCRDataError(OpenCRError):
    """A well-formed status packet carried values outside their physical range."""


class WheelStallError(OpenCRError):
    """Motion was commanded but a wheel encoder did not move (jammed wheel, servo torque lost)."""


class BatteryLowError(OpenCRError):
    """The battery is below the cut-off voltage: the robot refuses to drive."""


class LidarError(RealRobotError):
    """Base class of the LDS-01's failures."""


class StaleScanError(LidarError):
    """No complete revolution arrived within the allowed age."""


class LidarSpeedError(LidarError):
    """The motor speed reported by the LDS-01 is far from its nominal 300 rpm (or 0: not spinning)."""


class FrozenScanError(LidarError):
    """The lidar keeps sending one identical revolution while the robot moves (hung sensor firmware)."""


# ---------------------------------------------------------------- port checks shared by both drivers
def check_port(port: str, device: str) -> None:
    if not os.path.exists(port):
        raise DevicePortError(f"{device}: port {port} does not exist (is the device plugged in? check `ls /dev/tty*`)")
    if not os.access(port, os.R_OK | os.W_OK):
        raise DevicePortError(
            f"{device}: permission denied on {port} (add your user to the 'dialout' group or install the udev rule)"
        )


def port_error(port: str, device: str, e: BaseException) -> DevicePortError:
    code = getattr(e, "errno", None)
    if code == errno.EACCES:
        return DevicePortError(f"{device}: permission denied on {port} (add your user to the 'dialout' group)")
    if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO):
        return DevicePortError(f"{device}: port {port} does not exist or vanished: {e}")
    if code == errno.EBUSY:
        return DevicePortError(f"{device}: port {port} is busy (another program has it open)")
    return DevicePortError(f"{device}: could not open {port}: {e}")
