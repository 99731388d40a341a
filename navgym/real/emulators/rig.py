"""A whole emulated TurtleBot3: OpenCR + LDS-01 emulators on two ptys, one clock, one plant.

The plant is injected (``EmulatedTurtleBot3(plant)``): ``navgym.envs.emulated`` builds one that drives
through a simulated world (its lidar feeds the LDS-01 stream); without one a :class:`FixedScanPlant` is used.
:meth:`backend_config` gives a :class:`TurtleBot3BackendConfig` pointing at the two ptys.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from navgym.real.backend import TurtleBot3Backend
from navgym.real.clock import Clock, ScaledClock
from navgym.real.emulators.lds_emulator import LDS01Emulator
from navgym.real.emulators.opencr_emulator import OpenCREmulator, OpenCREmulatorConfig
from navgym.real.emulators.plant import FixedScanPlant, Plant


class EmulatedTurtleBot3:
    def __init__(
        self,
        plant: Plant | None = None,
        *,
        start: tuple[float, float, float] | None = None,
        clock: Clock | None = None,
        seed: int = 0,
        opencr_config: OpenCREmulatorConfig | None = None,
        **lds_kwargs: Any,
    ) -> None:
        self.clock = clock or ScaledClock(1.0)
        if plant is None:
            plant = FixedScanPlant(start=start or (0.0, 0.0, 0.0))
        elif start is not None:
            raise ValueError("start places a FixedScanPlant; an injected plant carries its own start pose")
        self.plant = plant
        self.world = getattr(plant, "world", None)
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
        return emulator_backend_config(self.opencr.port, self.lds.port, **overrides)


def emulator_backend_config(opencr_port: str, lidar_port: str, **overrides: Any) -> Any:
    """TurtleBot3BackendConfig for emulators on ``opencr_port`` / ``lidar_port`` (``opencr_*``/``lidar_*``
    keys go to the sub-configs), with a 150 ms OpenCR reply timeout and 5 retries."""
    from navgym.real.backend import TurtleBot3BackendConfig
    from navgym.real.lds01 import LDS01Config
    from navgym.real.opencr import OpenCRConfig

    oc = {k[7:]: overrides.pop(k) for k in list(overrides) if k.startswith("opencr_")}
    lc = {k[6:]: overrides.pop(k) for k in list(overrides) if k.startswith("lidar_")}
    return TurtleBot3BackendConfig(
        opencr=dataclasses.replace(
            OpenCRConfig(port=opencr_port, rx_timeout_ms=150.0, max_retries=5, command_timeout_s=1.0), **oc
        ),
        lidar=dataclasses.replace(LDS01Config(port=lidar_port), **lc),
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
