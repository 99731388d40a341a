"""What the two simulated backends (:mod:`navgym.sim.backend` on PyBullet, :mod:`navgym.sim.kinematic`)
share besides the reset options (:mod:`navgym.sim.reset_options`): the lidar and odometry configs and the
:class:`~navgym.robot.sensing_models.SimulatedSensors` built from the constructor's arguments, the episode
state every frame reads (rng, encoder ticks, IMU rate, stamp), and the ground-truth switch. Pure numpy."""

from __future__ import annotations

import numpy as np

from navgym.robot.sensing import SensingProfile, SensingTruth
from navgym.robot.sensing_models import SimulatedSensors
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig

__all__ = ["SimulatedSensing"]


class SimulatedSensing:
    """Mixin of the simulated backends: call :meth:`_init_sensing` from ``__init__`` (after the backend's
    own argument checks, so a bad period is reported before a bad profile)."""

    has_ground_truth: bool = True
    odometry: OdometryNoiseConfig
    sensors: SimulatedSensors

    def _init_sensing(
        self, lidar: LidarConfig | None, odometry: OdometryNoiseConfig | None, sensing: str | SensingProfile
    ) -> LidarConfig:
        """Set ``odometry`` (default OdometryNoiseConfig()), ``sensors`` for the ``sensing`` profile and the
        state before the first reset; returns the lidar config (default LidarConfig()), which each backend
        keeps under its own public name."""
        lidar_config = lidar or LidarConfig()
        self.odometry = odometry or OdometryNoiseConfig()
        self.sensors = SimulatedSensors(sensing, lidar_config, self.odometry)
        self._rng = np.random.default_rng()
        self._gt_enabled = True
        self._ticks = np.zeros(2, dtype=np.int64)
        self._imu = 0.0
        self._stamp_s = 0.0
        self._ready = False
        return lidar_config

    def set_ground_truth_enabled(self, flag: bool) -> None:
        """With False, frames carry ``pose_true=None`` (to prove nothing downstream needs it)."""
        self._gt_enabled = bool(flag)

    @property
    def sensing_truth(self) -> SensingTruth:
        """This episode's drawn sensor errors and pillar radii. GROUND TRUTH: for evaluation only."""
        return self.sensors.truth
