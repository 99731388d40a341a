"""Soak bounds for the real backend (issue 16; not timed: the RSS figures are in benchmarks/bench_soak.py).

The emulators run in a child process (:class:`EmulatorProcess`), so this process holds only the product:
backend, OpenCR and LDS-01 drivers, their threads. In one process the emulators' test records filled over
the first ~2000 steps and were read as backend growth (+3.8 MB per 10k steps); the records are bounded
(``LOG_KEPT``, ``SENT_KEPT``, ``COMMANDS_KEPT``) and the last tests here hold them to it.
"""

from __future__ import annotations

import functools
import gc
import logging
import math
import os
import threading
import time
import tracemalloc
import types
import weakref
from collections import Counter
from collections.abc import Iterator
from typing import Any

import pytest

from navgym.real.backend import TurtleBot3Backend
from navgym.real.clock import ScaledClock
from navgym.real.emulators.child import EmulatorProcess
from navgym.real.emulators.lds_emulator import COMMANDS_KEPT, SENT_KEPT, LDS01Emulator
from navgym.real.emulators.opencr_emulator import LOG_KEPT, OpenCREmulator
from navgym.real.emulators.plant import FixedScanPlant
from navgym.real.emulators.rig import EmulatedTurtleBot3
from navgym.real.lds01 import LDS01, LDS01Config
from navgym.real.opencr import OpenCR, OpenCRConfig
from navgym.robot.backend import Twist

RATE = 2.0  # emulated seconds per wall second, as the other real-robot tests
WARMUP_STEPS = 100  # traced too: numpy keeps small buffers for reuse and refills that cache with traced ones
STEPS = 200
# Python heap the backend's process may gain over STEPS steps after the warm-up (measured: +4.4 kB and +2.1 kB
# over two such windows after one with tracing started at its beginning, +40 kB). A 32-pose history kept
# unbounded adds ~420 B a step (measured: +63 kB over 150 steps), one LidarScan kept per step ~3 kB
MAX_TRACED_GROWTH_B = 32_000
MAX_OBJECTS_GROWTH = 8  # per type, over the same steps (a per-step record would add >= STEPS)
DRIVER_THREADS = {"opencr-heartbeat", "lds01-reader"}


def _fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


@pytest.fixture
def emulators() -> Iterator[EmulatorProcess]:
    """The fixed-scan rig (1.5 m all round) in a child process: no wall to drive into, whatever the commands."""
    emu = EmulatorProcess(functools.partial(EmulatedTurtleBot3), rate=RATE).start()
    yield emu
    emu.stop()


def _config(emu: EmulatorProcess) -> Any:
    # the fixed scan repeats while the robot moves (the frozen-scan detector: off); a late stream or a late
    # heartbeat (the firmware watchdog stops the wheels) on a loaded machine is not what these tests are about:
    # the stale-scan and stall limits are 3 s instead of 0.6 s and 1 s
    return emu.backend_config(frozen_scan_steps=None, stale_scan_s=3.0, stall_timeout_s=3.0)


def _commands() -> Iterator[Twist]:
    while True:  # drive, turn both ways, stop
        yield from [Twist(0.15, 0.0)] * 3 + [Twist(0.05, 1.0)] * 3 + [Twist(0.0, 0.0)] + [Twist(0.05, -1.0)] * 3


def _type_cache_entry(o: object) -> bool:
    """A weak reference to a class (with its bound callback): what ``isinstance``/``issubclass`` put in an ABC's
    caches the first time they see a type. ``logging.LogRecord`` asks ``isinstance(args[0], Mapping)``: the
    first warning with a float argument adds float to ~25 Mapping subclasses' caches. Once per (ABC, type)."""
    if type(o) is types.BuiltinMethodType:
        o = getattr(o, "__self__", None)
    # type() only: isinstance() reads __class__, which some live objects turn into a deprecation warning
    # (torch.distributed's reduce_op, once torch is imported in the same test process)
    return issubclass(type(o), weakref.ref) and issubclass(type(o()), type)  # type: ignore[operator]


def _types() -> Counter[str]:
    """Live gc-tracked objects by type, ABC cache entries left out. Call it once before a baseline (``Counter``
    itself asks ``isinstance(arg, Mapping)``)."""
    gc.collect()
    return Counter(type(o).__qualname__ for o in gc.get_objects() if not _type_cache_entry(o))


def _grown(types0: Counter[str], ids0: set[int], what: str) -> str:
    """'' if no type grew by more than MAX_OBJECTS_GROWTH, else the counts and a few of the new objects."""
    types1 = _types()
    grown = {t: n - types0[t] for t, n in types1.items() if n - types0[t] > MAX_OBJECTS_GROWTH}
    if not grown:
        return ""
    new = [o for o in gc.get_objects() if type(o).__qualname__ in grown and id(o) not in ids0][:5]
    return f"object counts grew over {what}: {grown}; e.g. {[repr(o)[:120] for o in new]}"


def test_the_backends_process_holds_nothing_more_after_many_steps(emulators: EmulatorProcess) -> None:
    """Python objects and heap of the backend's process after STEPS steps with resets, against the same
    after the warm-up: a record kept per step or per reset by the backend or the drivers fails this."""
    fds0, threads0 = _fds(), threading.active_count()
    backend = TurtleBot3Backend(_config(emulators), clock=emulators.clock)
    cmds = _commands()
    try:
        backend.reset()
        # pytest keeps every LogRecord it captures (a loaded machine makes the heartbeat warn of late commands)
        logging.disable(logging.CRITICAL)
        tracemalloc.start()
        try:
            for _ in range(WARMUP_STEPS):
                backend.step(next(cmds), 0.2)
            backend.reset()
            _types()
            types0, ids0 = _types(), {id(o) for o in gc.get_objects()}
            heap0 = tracemalloc.get_traced_memory()[0]
            for k in range(STEPS):
                backend.step(next(cmds), 0.2)
                if k % 50 == 49:
                    backend.reset()
            grown = _grown(types0, ids0, f"{STEPS} steps")
            heap1 = tracemalloc.get_traced_memory()[0]
        finally:
            tracemalloc.stop()
            logging.disable(logging.NOTSET)
        assert backend.opencr.stats.transactions > 2 * STEPS  # it did talk to the board all along
    finally:
        backend.close()
    assert not grown, grown
    assert heap1 - heap0 <= MAX_TRACED_GROWTH_B, f"Python heap grew {heap1 - heap0} B over {STEPS} steps"
    # close() leaves no heartbeat or reader thread and no port open
    assert not DRIVER_THREADS & {t.name for t in threading.enumerate()}
    assert threading.active_count() == threads0
    assert _fds() == fds0


def test_connect_close_cycles_leave_no_thread_or_descriptor(emulators: EmulatorProcess) -> None:
    def cycle() -> None:
        b = TurtleBot3Backend(_config(emulators), clock=emulators.clock)
        try:
            b.reset()
            b.step(Twist(0.0, 0.5), 0.2)
        finally:
            b.close()

    cycle()  # pyserial / dynamixel-sdk imports and first-use caches
    _types()
    fds0, threads0 = _fds(), threading.active_count()
    types0, ids0 = _types(), {id(o) for o in gc.get_objects()}
    logging.disable(logging.CRITICAL)  # as above: no LogRecord kept by pytest
    try:
        for _ in range(5):
            cycle()
        grown = _grown(types0, ids0, "5 connect/close cycles")
    finally:
        logging.disable(logging.NOTSET)
    assert _fds() == fds0 and threading.active_count() == threads0
    assert not grown, grown


def test_emulator_process_stops_and_releases_its_pipes() -> None:
    fds0 = _fds()
    emu = EmulatorProcess(functools.partial(EmulatedTurtleBot3), rate=RATE).start()
    pid = emu.pid
    assert emu.opencr_port.startswith("/dev/") and emu.backend_config().opencr.port == emu.opencr_port
    emu.stop()
    emu.stop()  # idempotent
    assert not os.path.exists(f"/proc/{pid}") or _zombie_or_gone(pid)
    assert _fds() == fds0
    with pytest.raises(RuntimeError, match="not started"):
        emu.backend_config()


def test_emulator_process_rejects_a_factory_it_cannot_send() -> None:
    with pytest.raises(ValueError, match="picklable"):
        EmulatorProcess(lambda clock: None)  # type: ignore[arg-type, return-value]


def _zombie_or_gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().split()[2] == "Z"
    except FileNotFoundError:
        return True


def test_the_opencr_emulators_records_stay_bounded() -> None:
    clock = ScaledClock(RATE)
    with OpenCREmulator(clock=clock, plant=FixedScanPlant()) as emu:
        board = OpenCR(OpenCRConfig(port=emu.port, rx_timeout_ms=150.0, max_retries=5), clock=clock)
        board.connect()
        try:
            for k in range(LOG_KEPT + 100):
                board.set_velocity(0.01 * (k % 2), 0.0)  # every other command stops the wheels
        finally:
            board.close()
        assert len(emu.command_log) == LOG_KEPT  # the oldest went; the newest is the close()'s zero command
        assert emu.command_log[-1].linear_raw == 0 and emu.command_log[-1].angular_raw == 0
        for records in (emu.torque_log, emu.watchdog_trips, emu.heartbeat_log, emu.wheel_stop_times, emu.reboots):
            assert records.maxlen == LOG_KEPT  # the same bound on the records this run does not fill


def test_the_lds_emulators_records_stay_bounded() -> None:
    clock = ScaledClock(20.0)  # 300 rpm of this clock: 100 revolutions per wall second
    plant = FixedScanPlant()
    with LDS01Emulator(plant.scan, clock=clock) as emu:
        lidar = LDS01(LDS01Config(port=emu.port), clock=clock)
        for _ in range(COMMANDS_KEPT // 2 + 10):  # each start/close sends 'b' ... 'e'
            lidar.start()
            lidar.close()
            lidar = LDS01(LDS01Config(port=emu.port), clock=clock)
        lidar.start()
        try:
            lidar.wait_scan(SENT_KEPT + 20, timeout_s=300.0)  # clock seconds: 15 s wall
        finally:
            lidar.close()
        assert emu.revolutions_sent > SENT_KEPT + 20 and len(emu.sent) == SENT_KEPT
        assert emu.sent[-1][0] == emu.revolutions_sent - 1  # the newest kept
        assert len(emu.commands) == COMMANDS_KEPT


def test_emulator_process_reports_a_child_that_fails_to_start() -> None:
    fds0 = _fds()
    bad = functools.partial(EmulatedTurtleBot3, FixedScanPlant(), start=(0.0, 0.0, 0.0))  # ValueError in the child
    with pytest.raises(RuntimeError, match="did not start its emulators"):
        EmulatorProcess(bad, rate=RATE, start_timeout_s=60.0).start()
    assert _fds() == fds0


def test_clocks_built_on_one_epoch_read_the_same_time() -> None:
    a = ScaledClock(RATE)
    b = ScaledClock(RATE, epoch_s=a.epoch_s)
    t_a, t_b, t_a2 = a.now(), b.now(), a.now()
    assert t_a <= t_b <= t_a2
    with pytest.raises(ValueError, match="epoch_s"):
        ScaledClock(RATE, epoch_s=time.monotonic() + 10.0)  # a clock that would start in the future
    with pytest.raises(ValueError, match="epoch_s"):
        ScaledClock(RATE, epoch_s=math.nan)
