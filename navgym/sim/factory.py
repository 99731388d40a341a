"""Build a RobotBackend by name; the PyBullet one is imported only when asked for."""

from __future__ import annotations

from typing import Any

from navgym.robot.backend import RobotBackend
from navgym.robot.sensing import SensingProfile
from navgym.robot.sensor_models import LidarConfig, OdometryNoiseConfig
from navgym.worlds import World

BACKEND_NAMES = ("pybullet", "kinematic")


def make_backend(
    name: str,
    world: World,
    *,
    lidar: LidarConfig | None = None,
    odometry: OdometryNoiseConfig | None = None,
    sensing: str | SensingProfile = "datasheet",
    control_period_s: float = 0.2,
    render: bool = False,
    **kw: Any,
) -> RobotBackend:
    """``"pybullet"``: :class:`navgym.sim.backend.PyBulletBackend` (``render`` opens the GUI, extra
    keywords such as ``physics_hz`` go to it); ``"kinematic"``: :class:`KinematicBackend` (extra
    keywords such as ``substep_s`` go to it; ``render`` is not supported). ``sensing``: the error profile
    of both (:mod:`navgym.robot.sensing`): "datasheet" (default), "ideal" (the models ``lidar`` and
    ``odometry`` describe, scan at one instant), "harsh", or a SensingProfile."""
    if name == "pybullet":
        from navgym.sim.backend import PyBulletBackend  # pybullet is imported here, not on import navgym

        return PyBulletBackend(  # type: ignore[no-any-return]
            world,
            lidar=lidar,
            odometry=odometry,
            sensing=sensing,
            control_period_s=control_period_s,
            gui=render,
            **kw,
        )
    if name == "kinematic":
        if render:
            raise ValueError("the kinematic backend has no GUI; use backend='pybullet' for render_mode='human'")
        from navgym.sim.kinematic import KinematicBackend

        return KinematicBackend(
            world, lidar=lidar, odometry=odometry, sensing=sensing, control_period_s=control_period_s, **kw
        )
    raise ValueError(f"unknown backend {name!r}; choose one of {BACKEND_NAMES}")
