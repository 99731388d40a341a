"""Helpers shared by the env tests: which backends to parametrize over, the warning filters they need and a
real-robot-like backend."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

import pytest

from navgym.robot.backend import SensorFrame, Twist
from navgym.robot.sensor_models import OdometryNoiseConfig
from navgym.sim.kinematic import KinematicBackend
from navgym.worlds import World


def pybullet_skip_reason() -> str | None:
    """None when the PyBullet backend imports, else why not (the reason a pybullet test is skipped)."""
    try:
        importlib.import_module("navgym.sim.backend")
    except ImportError as exc:
        return f"navgym.sim.backend not importable: {exc}"
    return None


requires_pybullet = pytest.mark.skipif(pybullet_skip_reason() is not None, reason=str(pybullet_skip_reason()))

BACKENDS = ["kinematic", pytest.param("pybullet", marks=requires_pybullet)]

# Gymnasium recommends a normalised action Box; ours is the robot's (v, omega) limits by design.
NOT_NORMALISED = "ignore:.*symmetric and normalized.*:UserWarning"


class NoWorldBackend:
    """A backend without a world or ground truth, as the real TurtleBot3: the kinematic model of ``world``
    underneath (odometry noise off), placed at ``start`` on every reset ("where it stands") whatever the
    options, which are recorded in :attr:`reset_options`."""

    has_ground_truth = False
    world = None

    def __init__(self, world: World, start: tuple[float, float, float]) -> None:
        self.inner = KinematicBackend(world, odometry=OdometryNoiseConfig(enabled=False), sensing="ideal")
        self.inner.set_ground_truth_enabled(False)
        self.start = start
        self.reset_options: list[Mapping[str, Any] | None] = []

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> SensorFrame:
        self.reset_options.append(options)
        return self.inner.reset(seed=seed, options={"start": self.start})

    def step(self, cmd: Twist, duration_s: float) -> SensorFrame:
        return self.inner.step(cmd, duration_s)

    def stop(self) -> None:
        self.inner.stop()

    def close(self) -> None:
        self.inner.close()
