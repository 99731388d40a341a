"""The real-backend rows of the soak benchmark (``bench_soak``): TurtleBot3Real-v0 on the OpenCR and LDS-01
emulators, which run in a child process (:class:`navgym.real.emulators.child.EmulatorProcess`) so the bench's
process holds only the product (backend, drivers, NavEnv)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks._soak import status_kb

# emulated seconds per wall second on the emulators, as in tests/real (at 4x the LDS-01 stream misses
# the backend's 0.6 s stale-scan limit on a loaded machine)
REAL_CLOCK_SCALE = 2.0

Make = Callable[[], tuple[gym.Env, Callable[[], None]]]


def emulators() -> Any:
    """A started :class:`EmulatorProcess`: an emulated TurtleBot3 on the fixed-scan plant, in a child process.

    Not in a world: driven at random through turtlebot3_world the robot ends against a wall, where the
    plant's wheels stop and the backend rightly raises WheelStallError; the fixed scan (1.5 m all round) has
    no walls, so the run measures memory, not how long random driving survives."""
    from navgym.real.emulators.child import EmulatorProcess
    from navgym.real.emulators.rig import EmulatedTurtleBot3

    return EmulatorProcess(functools.partial(EmulatedTurtleBot3), rate=REAL_CLOCK_SCALE).start()


def real_config(emu: Any) -> Any:
    """The backend's config on ``emu``'s ptys, with two fault detectors relaxed: the soak measures memory, and a
    loaded machine (load average 15-18 on 2 cores while this was measured) made the rig, not the product, fail.
    The fixed scan repeats while the robot moves, which the frozen-scan detector reports: off. A revolution came
    0.72-1.15 s late and a heartbeat late enough for the firmware's 500 ms watchdog to stop the wheels, which the
    stall detector (1 s) reported: the stale-scan and stall limits are 3 s. No allocation depends on them."""
    return emu.backend_config(frozen_scan_steps=None, stale_scan_s=3.0, stall_timeout_s=3.0)


def error_row(name: str, e: Exception) -> bool:
    msg = " ".join(str(e).split())
    print(f"| {name:30s} | ERROR {type(e).__name__}: {msg[:150]} |")
    return False


@contextmanager
def on_emulators(name: str, units: Callable[[], float], per: str) -> Iterator[Any]:
    """The emulators for one real-backend row: yields the started :class:`EmulatorProcess` (``None`` if it
    could not start: the error row is printed), then prints the child's RSS growth over the row (the test
    rig, not the product: information only) per ``units()`` and stops it."""
    try:
        emu = emulators()
    except Exception as e:
        error_row(name, e)
        yield None
        return
    try:
        mb0 = status_kb("VmRSS", emu.pid) / 1024.0
        yield emu
        mb1 = status_kb("VmRSS", emu.pid) / 1024.0
        label = "  emulators (test rig)"
        print(
            f"| {label:30s} | child pid {emu.pid}: RSS {mb0:.1f} -> {mb1:.1f} MB, "
            f"{(mb1 - mb0) / units():+.4f} MB {per} | info |"
        )
    finally:
        emu.stop()


def real_cycle(emu: Any) -> Callable[[], None]:
    """TurtleBot3Real-v0 connecting to the emulators in ``emu``'s child process; close() disconnects (the
    emulated robot keeps running, as a real one stays powered between sessions)."""

    def cycle() -> None:
        env = gym.make("TurtleBot3Real-v0", backend_config=real_config(emu), clock=emu.clock, goal=(1.0, 0.0))
        env.reset(seed=0)
        env.step(np.array([0.1, 0.0], dtype=np.float32))
        env.close()

    return cycle


def real_env(emu: Any) -> Make:
    """TurtleBot3Real-v0 on the emulators in ``emu``'s child process."""

    def make() -> tuple[gym.Env, Callable[[], None]]:
        env: gym.Env = gym.make(
            "TurtleBot3Real-v0",
            backend_config=real_config(emu),
            clock=emu.clock,
            goal=(1.0, 0.0),
            max_episode_steps=100,
        )
        return env, env.close

    return make
