"""Real-robot faults the backend must notice (issue 13): an OpenCR reboot, stalled wheels, a flat battery and
isolated out-of-range readings, each on the emulated robot, plus the detectors' boundaries on synthetic input."""

from __future__ import annotations

import itertools
import logging
import struct
from collections.abc import Iterator

import numpy as np
import pytest

from navgym.constants import MAX_WHEEL_RADPS, TICK_TO_RAD
from navgym.real import control_table as ct
from navgym.real.backend import TurtleBot3Backend
from navgym.real.clock import ScaledClock
from navgym.real.emulators.opencr_emulator import OpenCREmulator, OpenCREmulatorConfig
from navgym.real.emulators.rig import EmulatedTurtleBot3
from navgym.real.errors import BatteryLowError, OpenCRDataError, WheelStallError
from navgym.real.faults import BatteryMonitor, StallMonitor, TickGuard
from navgym.real.opencr import OpenCR
from navgym.robot.backend import Twist
from navgym.slam.motion import dead_reckon


@pytest.fixture
def rig(clock: ScaledClock) -> Iterator[EmulatedTurtleBot3]:
    r = EmulatedTurtleBot3(clock=clock).start()
    yield r
    r.stop()


@pytest.fixture
def backend(rig: EmulatedTurtleBot3) -> Iterator[TurtleBot3Backend]:
    # the fixed-scan plant's lidar sees one scan wherever the robot goes: a frozen lidar by design
    b = TurtleBot3Backend(rig.backend_config(frozen_scan_steps=None), clock=rig.clock)
    yield b
    b.close()


def _stopped(rig: EmulatedTurtleBot3) -> bool:
    last = rig.opencr.last_command
    return last is not None and (last.linear_raw, last.angular_raw) == (0, 0)


# ---------------------------------------------------------------- OpenCR reboot
def test_reboot_mid_run_is_flagged_and_its_tick_jump_never_integrated(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    rig.opencr.set_ticks(8100, 8100)  # a long run before this episode: a reset to 0 is a 0.41 m jump
    f = backend.reset()
    pose, true0 = np.zeros(3), rig.opencr.pose()
    frames = [f]
    for i in range(8):
        if i == 3:
            rig.opencr.reboot()
        frames.append(backend.step(Twist(0.1, 0.0), 0.2))
    flags = [fr.extras["opencr_reboot"] for fr in frames]
    assert flags == [False] * 4 + [True] + [False] * 4  # the frame whose interval holds the reboot
    assert frames[-1].extras["opencr_reboots"] == 1 and backend.fault_stats.reboots == 1
    ticks = np.array([fr.ticks for fr in frames])
    assert np.all(np.diff(ticks, axis=0) >= 0)  # driving forward: no backwards phantom motion
    for a, b in itertools.pairwise(frames):
        pose = dead_reckon(pose, b.ticks - a.ticks)
    true = rig.opencr.pose()
    assert true0 is not None and true is not None
    travelled = float(np.hypot(*(true[:2] - true0[:2])))
    assert travelled > 0.1
    # odometry misses only the interval between the last read before the reboot and the first one after it,
    # which lies inside the reboot frame's step: at 0.1 m/s that is at most 0.1 x its duration
    lost_max = 0.1 * (frames[4].stamp_s - frames[3].stamp_s) + 0.002
    assert 0.0 <= travelled - float(pose[0]) <= lost_max, (travelled, float(pose[0]), lost_max)
    assert rig.opencr.reboots and not backend.closed


def test_uptime_going_backwards_is_a_reboot_even_when_the_ticks_look_plausible(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    backend.reset()
    backend.step(Twist(0.0, 0.0), 0.4)
    before = rig.opencr.ticks
    rig.opencr.reboot()
    rig.opencr.set_ticks(int(before[0]) + 5, int(before[1]) + 5)  # encoders happen to read near the old count
    f = backend.step(Twist(0.0, 0.0), 0.2)
    assert f.extras["opencr_reboot"] and backend.fault_stats.reboots == 1
    assert "uptime" in backend.fault_stats.log[-1]
    assert f.ticks.tolist() == [0, 0]  # the 5 ticks across the reboot were not integrated


def test_tick_guard_bounds_increments_by_the_wheel_speed_and_the_elapsed_time() -> None:
    guard = TickGuard(max_wheel_radps=MAX_WHEEL_RADPS, slack_ticks=0)
    limit = MAX_WHEEL_RADPS / TICK_TO_RAD * 0.5  # ticks the fastest wheel turns in 0.5 s
    guard.reset(stamp_s=10.0, millis=1000, ticks=np.array([0, 0]))
    ok = int(limit) - 1
    d, why = guard.update(stamp_s=10.5, millis=1500, ticks=np.array([ok, -ok]))
    assert why is None and d.tolist() == [ok, -ok]
    d, why = guard.update(stamp_s=11.0, millis=2000, ticks=np.array([ok + int(limit) + 2, -ok]))
    assert why is not None and "tick" in why and d.tolist() == [0, 0]
    # int32 wrap of the counter is motion, not a jump; uint32 wrap of the uptime is time, not a reboot
    guard.reset(stamp_s=0.0, millis=2**32 - 100, ticks=np.array([2**31 - 10, -(2**31) + 10]))
    d, why = guard.update(stamp_s=0.2, millis=100, ticks=np.array([-(2**31) + 10, 2**31 - 10]))
    assert why is None and d.tolist() == [20, -20]
    d, why = guard.update(stamp_s=0.4, millis=50, ticks=np.array([-(2**31) + 10, 2**31 - 10]))
    assert why is not None and "uptime" in why


# ---------------------------------------------------------------- stalled wheels
@pytest.mark.parametrize("fault", ["jam", "torque"])
def test_wheels_that_do_not_turn_under_a_motion_command_raise_and_stop(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3, fault: str
) -> None:
    backend.reset()
    backend.step(Twist(0.1, 0.0), 0.2)
    t_fault = rig.clock.now()
    rig.opencr.jam() if fault == "jam" else rig.opencr.lose_torque()
    with pytest.raises(WheelStallError, match=r"left and right wheels did not turn for 1\.\d+ s") as info:
        for _ in range(40):
            backend.step(Twist(0.1, 0.0), 0.2)
    assert rig.clock.now() - t_fault >= 1.0 and "10 x 0.01 m/s" in str(info.value)
    assert _stopped(rig) and rig.opencr.torque_log[-1][1] is False and backend.closed


def test_one_stalled_wheel_is_named_and_standing_still_is_no_stall(
    backend: TurtleBot3Backend, rig: EmulatedTurtleBot3
) -> None:
    backend.reset()
    rig.opencr.jam(left=True, right=False)
    for _ in range(8):  # 1.6 s of zero command with a jammed wheel: nothing is commanded, nothing is wrong
        backend.step(Twist(0.0, 0.0), 0.2)
    with pytest.raises(WheelStallError, match=r"left wheel did not turn"):
        for _ in range(40):
            backend.step(Twist(0.0, 1.0), 0.2)
    assert _stopped(rig)


def test_stall_monitor_threshold_is_strictly_more_than_the_timeout() -> None:
    mon = StallMonitor(timeout_s=1.0, max_ticks=2)
    moving = np.array([True, True])
    mon.update(t_start_s=0.0, t_s=0.5, commanded=moving, dticks=np.array([0, 1]))
    assert mon.update(t_start_s=0.5, t_s=1.0, commanded=moving, dticks=np.array([0, 1])) is None  # exactly 1 s
    why = mon.update(t_start_s=1.0, t_s=1.01, commanded=moving, dticks=np.array([0, 0]))
    assert why is not None and "left and right wheels" in why
    mon = StallMonitor(timeout_s=1.0, max_ticks=2)
    mon.update(t_start_s=0.0, t_s=0.9, commanded=moving, dticks=np.array([0, 0]))
    mon.update(t_start_s=0.9, t_s=1.0, commanded=moving, dticks=np.array([3, 3]))  # they turned: window restarts
    assert mon.update(t_start_s=1.0, t_s=1.9, commanded=moving, dticks=np.array([0, 0])) is None
    assert mon.update(t_start_s=1.9, t_s=2.0, commanded=np.array([False, False]), dticks=np.zeros(2)) is None


# ---------------------------------------------------------------- battery
def test_low_battery_warns_and_below_cutoff_the_robot_refuses_to_drive(
    clock: ScaledClock, caplog: pytest.LogCaptureFixture
) -> None:
    with EmulatedTurtleBot3(clock=clock, opencr_config=OpenCREmulatorConfig(battery_v=11.05)) as rig:
        b = TurtleBot3Backend(rig.backend_config(), clock=clock)
        try:
            with caplog.at_level(logging.WARNING, logger="navgym.real.backend"):
                f = b.reset()
                f = b.step(Twist(0.1, 0.0), 0.2)
            assert f.extras["battery_low"] and "11.05 V is below the low-battery level 11.1 V" in caplog.text
            assert caplog.text.count("low-battery level") == 1  # warned once, not every step
            rig.opencr.set_battery(10.9)
            with pytest.raises(BatteryLowError, match=r"10\.90 V is below the 11\.0 V cut-off"):
                for _ in range(5):
                    b.step(Twist(0.1, 0.0), 0.2)
            assert _stopped(rig) and b.closed
        finally:
            b.close()
    with EmulatedTurtleBot3(clock=clock, opencr_config=OpenCREmulatorConfig(battery_v=10.8)) as rig:
        b = TurtleBot3Backend(rig.backend_config(), clock=clock)
        with pytest.raises(BatteryLowError, match=r"10\.80 V"):
            b.reset()
        assert all(c.linear_raw == 0 and c.angular_raw == 0 for c in rig.opencr.command_log)  # never driven


def test_battery_monitor_uses_the_median_so_one_dip_or_spike_decides_nothing() -> None:
    mon = BatteryMonitor(low_v=11.1, cutoff_v=11.0, window=5)
    for v in (12.0, 12.0, 10.2):  # a dip under load
        mon.update(v)
        assert not mon.below_cutoff and not mon.low
    mon.update(12.0)
    for v in (10.9, 10.9, 10.9):
        mon.update(v)
    assert mon.below_cutoff and mon.low and mon.voltage_v == pytest.approx(10.9)
    with pytest.raises(ValueError, match="cutoff_v"):
        BatteryMonitor(low_v=11.0, cutoff_v=11.1)


# ---------------------------------------------------------------- isolated glitches
GLITCHES = [
    (ct.ADDR_PRESENT_VELOCITY, struct.pack("<2i", 1100, 0), "wheel velocity"),
    (ct.ADDR_BATTERY_VOLTAGE, struct.pack("<I", 2100), "battery voltage"),
]


@pytest.mark.parametrize(("addr", "data", "what"), GLITCHES)
def test_one_out_of_range_reading_is_retried_and_counted_a_persistent_one_raises(
    board: OpenCR, opencr_emu: OpenCREmulator, addr: int, data: bytes, what: str
) -> None:
    opencr_emu.inject_value(addr, data, 1)
    assert board.read_state().battery_v == pytest.approx(12.0)
    assert board.stats.data_glitches == 1
    opencr_emu.inject_value(addr, data, board.config.max_data_retries + 1)
    with pytest.raises(OpenCRDataError, match=rf"{what}.*on {board.config.max_data_retries + 1} reads in a row"):
        board.read_state()
    assert board.read_state().battery_v == pytest.approx(12.0)  # the driver survives


@pytest.mark.parametrize(("units", "ok"), [(1023, True), (-1023, True), (1024, False), (-1024, False)])
def test_wheel_velocity_validation_boundary(board: OpenCR, opencr_emu: OpenCREmulator, units: int, ok: bool) -> None:
    opencr_emu.inject_value(ct.ADDR_PRESENT_VELOCITY, struct.pack("<2i", 0, units), board.config.max_data_retries + 1)
    if ok:
        assert board.read_state().wheel_velocity_units.tolist() == [0, units]
    else:
        with pytest.raises(OpenCRDataError, match=rf"wheel velocity \[0, {units}\]"):
            board.read_state()


def test_a_glitch_mid_episode_does_not_close_the_backend(backend: TurtleBot3Backend, rig: EmulatedTurtleBot3) -> None:
    backend.reset()
    backend.step(Twist(0.1, 0.0), 0.2)
    rig.opencr.inject_value(ct.ADDR_BATTERY_VOLTAGE, struct.pack("<I", 2100), 1)
    f = backend.step(Twist(0.1, 0.0), 0.2)
    assert not backend.closed and f.extras["opencr_data_glitches"] == 1 and f.extras["battery_v"] == 12.0


@pytest.mark.parametrize(
    ("battery_v", "rpm", "code", "expect"),
    [
        (12.0, 300.0, 0, "battery 12.00 V (83 %) ok"),
        (11.05, 300.0, 0, "low (below 11.1 V): charge soon"),
        (10.8, 300.0, 1, "check failed: battery 10.80 V is below the 11.0 V cut-off"),
        (12.0, 240.0, 1, "check failed: LDS-01 motor at 240.0 rpm, expected 300 rpm"),
    ],
)
def test_real_check_fails_on_a_flat_battery_or_an_off_speed_lidar(
    clock: ScaledClock, capsys: pytest.CaptureFixture[str], battery_v: float, rpm: float, code: int, expect: str
) -> None:
    import argparse

    from navgym.real import check

    with EmulatedTurtleBot3(clock=clock, rpm=rpm, opencr_config=OpenCREmulatorConfig(battery_v=battery_v)) as rig:
        args = argparse.Namespace(opencr_port=rig.opencr.port, lidar_port=rig.lds.port, scans=2)
        assert check.run(args, clock=clock) == code
    assert expect in capsys.readouterr().out
