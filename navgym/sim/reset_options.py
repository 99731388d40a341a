"""Checks the simulated backends share (PyBullet and the kinematic fake): the world argument, the reset
options (``start``, ``world``, ``pedestrians``) and the start pose's clearance. Pure numpy: no physics
engine here.

``pedestrians`` (a sequence of :class:`~navgym.worlds.pedestrians.Pedestrian`, e.g. a crowd episode's
``extras["pedestrians"]``) replaces the walkers; ``()`` removes them. Without the key a backend keeps its
current walkers, unless ``world`` changes the world (walkers of another world are dropped). Every reset
restarts them from their t = 0 positions."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from navgym.constants import ROBOT_RADIUS_M
from navgym.worlds import World
from navgym.worlds.pedestrians import PedestrianTable

__all__ = [
    "RESET_OPTIONS",
    "ResetOptions",
    "check_pedestrians_clear",
    "check_world",
    "parse_reset_options",
    "start_pose",
]

FloatArray = NDArray[np.float64]

RESET_OPTIONS = ("start", "world", "pedestrians")  # the reset options a simulated backend accepts


class ResetOptions(NamedTuple):
    """A simulated backend's reset options, checked: each None when not given."""

    world: World | None
    start: Any
    pedestrians: PedestrianTable | None


def check_world(world: object, name: str = "world") -> World:
    """``world`` itself when it is a :class:`World`, else ValueError naming ``name`` and the type given."""
    if not isinstance(world, World):
        raise ValueError(f"{name} must be a navgym.worlds.World, got {type(world).__name__}")
    return world


def parse_reset_options(options: Mapping[str, Any] | None) -> ResetOptions:
    """(``options["world"]`` checked, or None; ``options["start"]`` as given, or None;
    ``options["pedestrians"]`` packed into a :class:`PedestrianTable`, or None). ValueError on another key,
    on a ``world`` that is not a World, or on ``pedestrians`` that is not a sequence of Pedestrian."""
    opts = dict(options or {})
    unknown = set(opts) - set(RESET_OPTIONS)
    if unknown:
        raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: {', '.join(map(repr, RESET_OPTIONS))}")
    world = opts.get("world")
    peds = opts.get("pedestrians")
    table = None
    if peds is not None:
        if isinstance(peds, str | bytes | Mapping) or not isinstance(peds, Sequence):
            raise ValueError(
                f"options['pedestrians'] must be a sequence of navgym Pedestrian (or ()), got {type(peds).__name__}"
            )
        table = PedestrianTable.of(peds)
    return ResetOptions(None if world is None else check_world(world, "options['world']"), opts.get("start"), table)


def check_pedestrians_clear(pose: FloatArray, table: PedestrianTable, world: World) -> None:
    """ValueError when a pedestrian at t = 0 is closer than ROBOT_RADIUS_M (+ its radius) to the start
    ``pose``, or stands inside a static obstacle of ``world`` (fail closed: no episode starts in contact)."""
    if not len(table):
        return
    xy = table.at(0.0)
    gap = np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1]) - table.radii_m - ROBOT_RADIUS_M
    if np.any(gap < 0):
        i = int(np.argmin(gap))
        raise ValueError(
            f"pedestrian {i} starts at {tuple(float(v) for v in xy[i])}, {gap[i] + ROBOT_RADIUS_M:.3f} m from the "
            f"start {tuple(float(v) for v in pose[:2])}; need >= ROBOT_RADIUS_M = {ROBOT_RADIUS_M}"
        )
    inside = world.contains(xy)
    if np.any(inside):
        i = int(np.argmax(inside))
        raise ValueError(f"pedestrian {i} starts inside an obstacle of {world.name!r} at {tuple(xy[i])}")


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
