"""Bring-up on a physical TurtleBot3 Burger. Skipped unless NAVGYM_HARDWARE=1 and both ports exist.

Steps (what this test does, in order, and what to do first):
1. Flash the OpenCR with the ``turtlebot3_ros2`` Burger firmware (Arduino IDE or ``opencr_update``);
   power the robot from the battery and connect the OpenCR's USB (``/dev/ttyACM0``) and the USB2LDS
   adapter (``/dev/ttyUSB0``) to this computer. Add yourself to ``dialout`` (log out and in again).
2. Put the robot on blocks (wheels off the ground) for the first run.
3. ``NAVGYM_HARDWARE=1 NAVGYM_OPENCR_PORT=/dev/ttyACM0 NAVGYM_LIDAR_PORT=/dev/ttyUSB0 \\
   .venv/bin/pytest tests/real/test_hardware.py -m hardware -s`` -- equivalently ``navgym real check``.
4. It pings ID 200 and checks model 0x5000, reads the battery (> 10.5 V) and IMU (unit quaternion),
   spins the LDS-01 for 3 revolutions (~300 rpm, > 100 returns), then drives both wheels forward at
   0.05 m/s for 1 s and checks both tick counters increased, and closes (zero velocity, torque off).
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest

from navgym.robot.backend import Twist

OPENCR = os.environ.get("NAVGYM_OPENCR_PORT", "/dev/ttyACM0")
LIDAR = os.environ.get("NAVGYM_LIDAR_PORT", "/dev/ttyUSB0")

pytestmark = [
    pytest.mark.hardware,
    pytest.mark.skipif(
        os.environ.get("NAVGYM_HARDWARE") != "1" or not (os.path.exists(OPENCR) and os.path.exists(LIDAR)),
        reason="needs a TurtleBot3: NAVGYM_HARDWARE=1 and both serial ports present",
    ),
]


def test_bring_up() -> None:
    from navgym.real import check
    from navgym.real.backend import TurtleBot3Backend, TurtleBot3BackendConfig
    from navgym.real.lds01 import LDS01Config
    from navgym.real.opencr import OpenCRConfig

    assert check.run(argparse.Namespace(opencr_port=OPENCR, lidar_port=LIDAR, scans=3)) == 0
    b = TurtleBot3Backend(
        TurtleBot3BackendConfig(opencr=OpenCRConfig(port=OPENCR, command_timeout_s=1.0), lidar=LDS01Config(port=LIDAR))
    )
    try:
        f0 = b.reset()
        assert b.last_state is not None and b.last_state.battery_v > 10.5
        assert np.linalg.norm(b.last_state.orientation_wxyz) == pytest.approx(1.0, abs=0.05)
        assert f0.valid.sum() > 100 and f0.extras["lidar_rpm"] == pytest.approx(300.0, abs=15.0)
        f = f0
        for _ in range(5):
            f = b.step(Twist(0.05, 0.0), 0.2)
        assert np.all(f.ticks > f0.ticks)
    finally:
        b.close()
