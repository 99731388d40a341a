"""The gyro in the pipeline: fused in every prediction when the frame has a yaw rate (``sources`` says so),
and far better than the encoders' heading under datasheet wheel errors; ``gyro="off"`` leaves it out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navgym.robot.backend import Twist
from navgym.slam.pipeline import SlamPipeline
from navgym.slam.settings import SlamSettings


def _frames(seed: int) -> list:
    from navgym.sim.kinematic import KinematicBackend
    from navgym.worlds import make_world

    b = KinematicBackend(make_world("turtlebot3_world-nopillars"), sensing="datasheet")
    frames = [b.reset(seed=seed, options={"start": (-2.0, -0.5, 0.0)})]
    for k in range(150):
        frames.append(b.step(Twist(0.15, 0.6 * math.sin(0.05 * k)), 0.2))
    b.close()
    return frames


def test_gyro_is_fused_and_bounds_the_heading_error() -> None:
    err, cov = {}, {}
    for seed in (3, 4):
        frames = _frames(seed)
        for mode in ("auto", "off"):
            pipe = SlamPipeline(SlamSettings(scan_match="off", gyro=mode))
            pipe.reset(frames[0], (-2.0, -0.5, 0.0), bounds=(-3.5, -3.0, 3.5, 3.0))
            e = []
            for f in frames[1:]:
                est = pipe.step(f)
                assert ("gyro" in est.sources) == (mode == "auto")
                e.append(math.remainder(est.pose[2] - f.pose_true[2], 2 * math.pi))
            err.setdefault(mode, []).append(float(np.sqrt(np.mean(np.square(e)))))
            cov.setdefault(mode, []).append(float(np.sqrt(pipe.pose_cov[2, 2])))
    assert max(err["auto"]) < 0.3 * min(err["off"]), err
    assert max(cov["auto"]) < min(cov["off"]), cov  # the filter knows it, too


def test_gyro_setting_is_checked() -> None:
    with pytest.raises(ValueError, match="gyro must be one of"):
        SlamSettings(gyro="on")
    with pytest.raises(ValueError, match="scan_match_hit_means must be a bool"):
        SlamSettings(scan_match_hit_means=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="deskew_wheel_accel_radps2"):
        SlamSettings(deskew_wheel_accel_radps2=-1.0)
