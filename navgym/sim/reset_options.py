"""Checks the simulated backends share (PyBullet and the kinematic fake): the world argument, the reset
options (``start``, ``world``) and the start pose's clearance. Pure numpy: no physics engine here."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navgym.constants import ROBOT_RADIUS_M
from navgym.worlds import World

__all__ = ["RESET_OPTIONS", "check_world", "parse_reset_options", "start_pose"]

FloatArray = NDArray[np.float64]

RESET_OPTIONS = ("start", "world")  # the reset options a simulated backend accepts


def check_world(world: object, name: str = "world") -> World:
    """``world`` itself when it is a :class:`World`, else ValueError naming ``name`` and the type given."""
    if not isinstance(world, World):
        raise ValueError(f"{name} must be a navgym.worlds.World, got {type(world).__name__}")
    return world


def parse_reset_options(options: Mapping[str, Any] | None) -> tuple[World | None, Any]:
    """(``options["world"]`` checked, or None; ``options["start"]`` as given, or None). ValueError on a key
    other than ``start`` and ``world`` or on a ``world`` that is not a World."""
    opts = dict(options or {})
    unknown = set(opts) - set(RESET_OPTIONS)
    if unknown:
        raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: 'start', 'world'")
    world = opts.get("world")
    return (None if world is None else check_world(world, "options['world']")), opts.get("start")


def start_pose(world: World, start: Any, clearance_m: Callable[[FloatArray], float] | None = None) -> FloatArray:
    """The start pose (x, y, theta) as a float64 (3,) array: ``start``, or ``world.default_start`` when None.

    ValueError unless it is finite and its centre is at least ROBOT_RADIUS_M from every obstacle;
    ``clearance_m(xy)`` measures that distance (default: :meth:`World.clearance`)."""
    pose = np.asarray(world.default_start if start is None else start, dtype=np.float64).reshape(-1)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"start must be a finite (x, y, theta), got {start!r}")
    clear = float(world.clearance(pose[None, :2])[0]) if clearance_m is None else float(clearance_m(pose[:2]))
    if clear < ROBOT_RADIUS_M:
        raise ValueError(
            f"start {tuple(pose)} is {clear:.3f} m from an obstacle in {world.name!r}; "
            f"need >= ROBOT_RADIUS_M = {ROBOT_RADIUS_M}"
        )
    return pose
