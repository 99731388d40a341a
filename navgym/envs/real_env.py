"""``TurtleBot3Real-v0``: :class:`~navgym.envs.nav_env.NavEnv` over :class:`TurtleBot3Backend`.

Same observation and action spaces as the simulated ``TurtleBot3Nav-v0``. There is no world and no
ground truth: a goal must be given (``goal=(x, y)`` or ``options={"goal": ...}``) in the odometry frame
whose origin is the declared start pose (``start=``, default (0, 0, 0)); goal reached is judged on
odometry (``info["judge"] == "odometry"``, or the SLAM estimate under the EKF-SLAM wrapper) and a
collision from the scan (``SensorFrame.extras["collision_source"] == "scan"``)::

    env = gym.make("TurtleBot3Real-v0", opencr_port="/dev/ttyACM0", lidar_port="/dev/ttyUSB0", goal=(1.0, 0.0))
"""

from __future__ import annotations

import dataclasses
from typing import Any

from navgym.real.backend import TurtleBot3Backend, TurtleBot3BackendConfig
from navgym.real.clock import Clock


def make_real_env(
    *,
    opencr_port: str | None = None,
    lidar_port: str | None = None,
    backend_config: TurtleBot3BackendConfig | None = None,
    clock: Clock | None = None,
    render_mode: str | None = None,
    **nav_kwargs: Any,
) -> Any:
    """Build the env; the robot is contacted on the first ``reset()``. ``nav_kwargs`` go to NavEnv
    (``config=NavConfig(...)`` or NavConfig fields such as ``goal``, ``start``, ``control_period_s``)."""
    from navgym.envs.nav_env import NavEnv

    if render_mode is not None:
        raise ValueError(f"the real robot has no world to render: render_mode must be None, got {render_mode!r}")
    cfg = backend_config or TurtleBot3BackendConfig()
    if opencr_port is not None:
        cfg = dataclasses.replace(cfg, opencr=dataclasses.replace(cfg.opencr, port=opencr_port))
    if lidar_port is not None:
        cfg = dataclasses.replace(cfg, lidar=dataclasses.replace(cfg.lidar, port=lidar_port))
    return NavEnv(backend=TurtleBot3Backend(cfg, clock=clock), world=None, **nav_kwargs)
