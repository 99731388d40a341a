"""The de-skew's motion model inside a control period against both simulators' wheel controllers: the
poses it gives each beam (from the encoder increments, the ramp at the wheels' acceleration limit and the
period's end poses) match the poses the simulator measured each beam from, far better than constant
rates over the period."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.constants import HALF_TRACK_M, MAX_WHEEL_ACCEL_RADPS2, WHEEL_RADIUS_M
from navgym.robot.backend import Twist
from navgym.slam.deskew import beam_times, interpolate_poses
from navgym.slam.motion import ticks_to_wheel_increments
from navgym.slam.wheel_ramp import intra_step_poses
from navgym.worlds import make_world


@pytest.mark.parametrize("backend", ["kinematic", "pybullet"])
def test_ramped_intra_period_poses_match_the_simulated_beam_poses(backend: str) -> None:
    if backend == "kinematic":
        from navgym.sim.kinematic import KinematicBackend as B
    else:
        from navgym.sim.backend import PyBulletBackend as B
    b = B(make_world("turtlebot3_world-nopillars"), sensing="datasheet")
    try:
        f = b.reset(seed=1, options={"start": (-2.0, -0.5, 0.0)})
        prev_pose, prev_ticks, w0 = np.asarray(f.pose_true), np.asarray(f.ticks), np.zeros(2)
        worst = {"ramp": 0.0, "constant": 0.0}
        for k in range(12):
            f = b.step(Twist(0.12, 1.2 if k % 2 == 0 else -1.2), 0.2)  # the turn reverses every period
            now, ticks = np.asarray(f.pose_true), np.asarray(f.ticks)
            dphi = ticks_to_wheel_increments(ticks - prev_ticks)
            stamp = float(f.extras["scan_stamp_s"])
            truth = b.sensors.beam_poses(stamp)
            t_beam = beam_times(stamp, truth.shape[0], 0.2)
            for name, accel in (("ramp", MAX_WHEEL_ACCEL_RADPS2), ("constant", 0.0)):
                ts, poses, w1 = intra_step_poses(prev_pose, now, dphi, w0, 0.2, accel, WHEEL_RADIUS_M, HALF_TRACK_M)
                if name == "ramp":
                    w_next = w1
                got = interpolate_poses(stamp - 0.2 + ts, poses, t_beam)
                dth = np.abs(np.remainder(got[:, 2] - truth[:, 2] + math.pi, 2 * math.pi) - math.pi)
                if k >= 2:  # after the start from rest
                    worst[name] = max(worst[name], float(dth.max()))
            prev_pose, prev_ticks, w0 = now, ticks, w_next
    finally:
        b.close()
    assert worst["constant"] > 0.02, worst  # reversing a 1.2 rad/s turn takes ~80 ms of the 200 ms period
    assert worst["ramp"] < 0.2 * worst["constant"], worst
