"""Fixtures: emulated devices on ptys. The real dynamixel-sdk and pyserial code runs against them."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from navgym.real.clock import ScaledClock
from navgym.real.emulators.lds_emulator import LDS01Emulator
from navgym.real.emulators.opencr_emulator import OpenCREmulator
from navgym.real.emulators.plant import FixedScanPlant
from navgym.real.opencr import OpenCR, OpenCRConfig

FAST = 2.0  # emulated seconds per wall second in the tests that wait on the clock


@pytest.fixture
def clock() -> ScaledClock:
    return ScaledClock(FAST)


@pytest.fixture
def opencr_emu(clock: ScaledClock) -> Iterator[OpenCREmulator]:
    emu = OpenCREmulator(clock=clock, plant=FixedScanPlant()).start()
    yield emu
    emu.stop()


@pytest.fixture
def board(opencr_emu: OpenCREmulator, clock: ScaledClock) -> Iterator[OpenCR]:
    d = OpenCR(OpenCRConfig(port=opencr_emu.port, rx_timeout_ms=100.0), clock=clock)
    d.connect()
    yield d
    d.close()


@pytest.fixture
def lds_emu(clock: ScaledClock) -> Iterator[LDS01Emulator]:
    plant = FixedScanPlant()
    emu = LDS01Emulator(plant.scan, clock=clock).start()
    yield emu
    emu.stop()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Every real-robot test talks to emulators on a scaled wall clock (heartbeat watchdog, lidar spin):
    mark them ``serial`` so ``make test`` runs them alone, after the parallel suite, on an unloaded CPU."""
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.serial)
