"""A whole emulated TurtleBot3: OpenCR + LDS-01 emulators on two ptys, one clock, one plant.

``EmulatedTurtleBot3(world="turtlebot3_world")`` drives a :class:`KinematicPlant` through the world
(its lidar feeds the LDS-01 stream); ``EmulatedTurtleBot3(world=None)`` uses a :class:`FixedScanPlant`.
:meth:`backend_config` gives a :class:`TurtleBot3BackendConfig` pointing at the two ptys.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from navgym.real.backend import TurtleBot3Backend
from navgym.real.clock import Clock, ScaledClock
from navgym.real.emulators.lds_emulator import LDS01Emulator
from navgym.real.emulators.opencr_emulator import OpenCREmulator, OpenCREmulatorConfig
from navgym.real.emulators.plant import FixedScanPlant, KinematicPlant, Plant


class EmulatedTurtleBot3:
    def __init__(
        self,
        world: Any = "turtlebot3_world",
        *,
        start: tuple[float, float, float] | None = None,
        clock: Clock | None = None,
        lidar: Any = None,
        seed: int = 0,
        opencr_config: OpenCREmulatorConfig | None = None,
        plant: Plant | None = None,
        **lds_kwargs: Any,
    ) -> None:
        self.clock = clock or ScaledClock(1.0)
        if plant is None:
            if world is None:
                plant = FixedScanPlant(start=start or (0.0, 0.0, 0.0))
            else:
                if isinstance(world, str):
                    from navgym.sim.worlds import make_world

                    world = make_world(world, seed=seed)
                plant = KinematicPlant(world, start=start, lidar=lidar, seed=seed)
        self.plant = plant
        self.world = world
        self.opencr = OpenCREmulator(opencr_config, clock=self.clock, plant=plant, seed=seed)
        self.lds = LDS01Emulator(self.opencr.world_scan, clock=self.clock, **lds_kwargs)

    def start(self) -> EmulatedTurtleBot3:
        self.opencr.start()
        self.lds.start()
        return self

    def stop(self) -> None:
        self.lds.stop()
        self.opencr.stop()

    def __enter__(self) -> EmulatedTurtleBot3:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def backend_config(self, **overrides: Any) -> Any:
        """TurtleBot3BackendConfig on the emulator ptys (``opencr_*``/``lidar_*`` keys go to the sub-configs)."""
        from navgym.real.backend import TurtleBot3BackendConfig
        from navgym.real.lds01 import LDS01Config
        from navgym.real.opencr import OpenCRConfig

        oc = {k[7:]: overrides.pop(k) for k in list(overrides) if k.startswith("opencr_")}
        lc = {k[6:]: overrides.pop(k) for k in list(overrides) if k.startswith("lidar_")}
        return TurtleBot3BackendConfig(
            opencr=dataclasses.replace(
                OpenCRConfig(port=self.opencr.port, rx_timeout_ms=150.0, max_retries=5, command_timeout_s=1.0), **oc
            ),
            lidar=dataclasses.replace(LDS01Config(port=self.lds.port), **lc),
            **overrides,
        )


class EmulatedTurtleBot3Backend(TurtleBot3Backend):
    """A :class:`TurtleBot3Backend` on an :class:`EmulatedTurtleBot3` it owns: ``close()`` also stops
    the emulators. Build with :func:`make_emulated_backend`."""

    def __init__(self, rig: EmulatedTurtleBot3, **config_overrides: Any) -> None:
        self.rig = rig
        super().__init__(rig.backend_config(**config_overrides), clock=rig.clock)

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.rig.stop()


def make_emulated_backend(
    world: Any = "turtlebot3_world",
    *,
    lidar: Any = None,
    start: tuple[float, float, float] | None = None,
    clock: Clock | None = None,
    seed: int = 0,
    **config_overrides: Any,
) -> EmulatedTurtleBot3Backend:
    """The real backend against a fresh emulated robot in ``world`` (a World, a name, or None for a
    fixed-scan plant), e.g. for the RobotBackend contract test."""
    rig = EmulatedTurtleBot3(world, start=start, clock=clock, lidar=lidar, seed=seed).start()
    return EmulatedTurtleBot3Backend(rig, **config_overrides)
