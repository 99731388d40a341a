"""An emulated TurtleBot3 in a simulated world: the test rig for the real-robot stack.

The device emulators (``navgym.real.emulators``) know nothing of simulation; here a
:class:`~navgym.sim.plant.KinematicPlant` moving through a :class:`~navgym.worlds.World` is built and
injected, so ``TurtleBot3Backend`` talks Protocol 2.0 and the LDS-01 stream to a robot that drives
through the same worlds as the simulated envs.
"""

from __future__ import annotations

from typing import Any

from navgym.real.clock import Clock
from navgym.real.emulators.rig import EmulatedTurtleBot3, EmulatedTurtleBot3Backend
from navgym.sim.plant import KinematicPlant
from navgym.worlds import World, make_world

__all__ = ["emulated_robot", "make_emulated_backend"]


def emulated_robot(
    world: World | str | None = "turtlebot3_world",
    *,
    start: tuple[float, float, float] | None = None,
    clock: Clock | None = None,
    lidar: Any = None,
    seed: int = 0,
    **rig_kwargs: Any,
) -> EmulatedTurtleBot3:
    """An (unstarted) emulated robot driving through ``world`` (a World or a catalogue name) from ``start``;
    ``world=None`` gives the fixed-scan plant."""
    if world is None:
        return EmulatedTurtleBot3(start=start, clock=clock, seed=seed, **rig_kwargs)
    w = make_world(world, seed=seed) if isinstance(world, str) else world
    plant = KinematicPlant(w, start=start, lidar=lidar, seed=seed)
    return EmulatedTurtleBot3(plant, clock=clock, seed=seed, **rig_kwargs)


def make_emulated_backend(
    world: World | str | None = "turtlebot3_world",
    *,
    lidar: Any = None,
    start: tuple[float, float, float] | None = None,
    clock: Clock | None = None,
    seed: int = 0,
    **config_overrides: Any,
) -> EmulatedTurtleBot3Backend:
    """The real backend against a fresh emulated robot in ``world`` (a World, a name, or None for a
    fixed-scan plant), e.g. for the RobotBackend contract test; ``close()`` stops the emulators."""
    rig = emulated_robot(world, start=start, clock=clock, lidar=lidar, seed=seed).start()
    return EmulatedTurtleBot3Backend(rig, **config_overrides)
