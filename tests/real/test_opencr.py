"""The OpenCR driver (real dynamixel-sdk over a pty) against the OpenCR emulator."""

from __future__ import annotations

import errno
import itertools
import struct
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import serial

from navgym.constants import FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_LINEAR_MPS, HALF_TRACK_M
from navgym.real import control_table as ct
from navgym.real.clock import ScaledClock
from navgym.real.emulators import protocol2 as p2
from navgym.real.emulators.opencr_emulator import OpenCREmulator, OpenCREmulatorConfig
from navgym.real.emulators.plant import FixedScanPlant
from navgym.real.emulators.pty_link import PtyLink
from navgym.real.errors import (
    DeviceDisconnectedError,
    DevicePortError,
    OpenCRCommError,
    OpenCRModelError,
    OpenCRNoResponseError,
    OpenCRStatusError,
    port_error,
)
from navgym.real.opencr import OpenCR, OpenCRConfig, wrap_tick_delta


def _units(v: float) -> int:
    """Firmware wheel command: x 1263.63, truncated, clamped to +-337, then the XL430 limit 265."""
    return int(np.clip(int(np.clip(v * ct.MPS_TO_WHEEL_UNITS, -337, 337)), -265, 265))


def test_connect_reads_model_and_firmware(board: OpenCR) -> None:
    fw = board.firmware
    assert fw is not None and (fw.model_number, fw.model_information, fw.firmware_version) == (0x5000, 1, 5)
    assert board.read_firmware() == fw


@pytest.mark.parametrize(("v", "w"), [(0.1, 0.5), (0.129, -0.129), (-0.05, 1.999), (0.0, 0.0)])
def test_velocity_is_one_block_in_hundredths_truncated_toward_zero(
    board: OpenCR, opencr_emu: OpenCREmulator, v: float, w: float
) -> None:
    n_before = len(opencr_emu.command_log)
    raw = board.set_velocity(v, w)
    assert raw == (int(v * 100), int(w * 100))  # C++ cast semantics
    time.sleep(0.05)
    assert len(opencr_emu.command_log) == n_before + 1  # linear and angular in one write
    last = opencr_emu.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == raw


def test_wheel_speeds_follow_the_firmware_mixing_and_clamps(board: OpenCR, clock: ScaledClock) -> None:
    for v, w in [(0.1, 0.5), (0.22, 0.0), (0.0, 2.84), (-0.2, -1.0)]:
        board.set_velocity(v, w)
        clock.sleep(0.1)
        vc = float(np.clip(int(v * 100) * 0.01, -FIRMWARE_MAX_LINEAR_MPS, FIRMWARE_MAX_LINEAR_MPS))
        wc = float(np.clip(int(w * 100) * 0.01, -FIRMWARE_MAX_ANGULAR_RADPS, FIRMWARE_MAX_ANGULAR_RADPS))
        expected = [_units(vc - wc * HALF_TRACK_M), _units(vc + wc * HALF_TRACK_M)]
        assert board.read_state().wheel_velocity_units.tolist() == expected


def test_ticks_integrate_the_wheel_speeds_over_the_board_clock(board: OpenCR, clock: ScaledClock) -> None:
    board.set_velocity(0.15, 0.6)
    clock.sleep(0.1)
    a = board.read_state()
    clock.sleep(0.6)
    b = board.read_state()
    assert np.array_equal(a.wheel_velocity_units, b.wheel_velocity_units)
    dt = (b.millis - a.millis) / 1000.0  # the firmware's own clock: ticks and millis advance together
    expected = a.wheel_velocity_units * ct.TICKS_PER_WHEEL_UNIT_S * dt
    assert np.all(np.abs(wrap_tick_delta(b.ticks, a.ticks) - expected) <= 1.0 + 1e-9)
    # the IMU sees the same turn: gyro z equals the twist of the wheel speeds
    wl, wr = b.wheel_velocity_units * ct.WHEEL_UNIT_RADPS
    assert b.gyro_radps[2] == pytest.approx(0.033 * (wr - wl) / (2 * HALF_TRACK_M), rel=1e-6)
    assert np.linalg.norm(b.orientation_wxyz) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("ticks", [(-33554688, 5), (-65023, 253), (-3, 253), (-33554688, -33554688)])
def test_byte_stuffed_status_packets_decode(board: OpenCR, opencr_emu: OpenCREmulator, ticks: tuple[int, int]) -> None:
    # these values put FF FF FD into the status packet's parameter area: the board must stuff it
    raw = struct.pack("<2i", *ticks)
    assert b"\xff\xff\xfd" in raw
    opencr_emu.set_ticks(*ticks)
    board.set_velocity(0.0, 0.0)
    got = board.read_state().ticks.tolist()
    assert got == list(ticks)


def test_heartbeat_keeps_the_latched_command_alive(
    board: OpenCR, opencr_emu: OpenCREmulator, clock: ScaledClock
) -> None:
    board.set_velocity(0.1, 0.0)
    clock.sleep(1.5)  # three watchdog periods without any other traffic
    assert not opencr_emu.watchdog_trips
    assert np.all(opencr_emu.wheel_units > 0)
    values = [v for _, v in opencr_emu.heartbeat_log]
    assert len(values) >= 10 and all(a != b for a, b in itertools.pairwise(values))


def test_corrupt_truncated_garbage_and_lost_replies_are_retried_and_counted(
    board: OpenCR, opencr_emu: OpenCREmulator
) -> None:
    for kind in ("crc", "truncate", "garbage", "drop", "noise_prefix"):
        opencr_emu.inject_reply_fault(kind)  # on the next read's reply (the heartbeat is a write)
        before = (board.stats.corrupt, board.stats.timeouts, board.stats.retries)
        st = board.read_state()
        assert st.battery_v == pytest.approx(12.0)
        after = (board.stats.corrupt, board.stats.timeouts, board.stats.retries)
        if kind == "noise_prefix":  # garbage before a good packet: the SDK's header search skips it
            assert after == before
        else:
            assert after[2] == before[2] + 1 and (after[0] + after[1]) == before[0] + before[1] + 1
    assert opencr_emu.faults_applied == 5


def test_persistent_comm_errors_raise_after_bounded_retries_then_recover(
    board: OpenCR, opencr_emu: OpenCREmulator
) -> None:
    n = board.config.max_retries + 1
    opencr_emu.inject_reply_fault("crc", n)
    with pytest.raises(OpenCRCommError, match=f"failed {n} times"):
        board.read_state()
    assert board.read_state().battery_v == pytest.approx(12.0)  # the driver survives


def test_emulator_rejects_bad_crc_and_read_only_writes() -> None:
    emu = OpenCREmulator(plant=FixedScanPlant()).start()
    try:
        ser = serial.Serial(emu.port, 1_000_000, timeout=0.5)
        parser = p2.PacketParser()

        def transact(pkt: bytes) -> p2.Packet:
            ser.write(pkt)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                got = parser.feed(ser.read(ser.in_waiting or 1))
                if got:
                    return got[0]
            raise AssertionError("no status packet")

        bad = bytearray(p2.encode(200, p2.INST_READ, struct.pack("<HH", 0, 2)))
        bad[-2] ^= 0x01
        assert transact(bytes(bad)).params[0] == ct.ERR_CRC and emu.crc_errors == 1
        assert transact(p2.encode(200, p2.INST_WRITE, struct.pack("<HH", 0, 0x1234))).params[0] == ct.ERR_ACCESS
        st = transact(p2.encode(200, p2.INST_READ, struct.pack("<HH", 0, 2)))
        assert st.params == bytes([0]) + struct.pack("<H", 0x5000)  # model number unchanged
        ser.close()
    finally:
        emu.stop()


def test_refused_instruction_raises_status_error_without_retry(board: OpenCR) -> None:
    retries = board.stats.retries
    with pytest.raises(OpenCRStatusError, match="error 7"):
        board._write(ct.ADDR_MODEL_NUMBER, b"\x00\x00", what="model number")
    assert board.stats.retries == retries


@pytest.mark.parametrize(("v", "w"), [(0.3, 0.0), (0.0, -3.0), (float("nan"), 0.0), (0.0, float("inf"))])
def test_out_of_range_commands_raise(board: OpenCR, v: float, w: float) -> None:
    with pytest.raises(ValueError, match="must be finite and within"):
        board.set_velocity(v, w)


def test_missing_port_silent_device_and_wrong_model(tmp_path: object) -> None:
    with pytest.raises(DevicePortError, match="does not exist"):
        OpenCR(OpenCRConfig(port="/dev/ttyNAVGYM_missing")).connect()
    link = PtyLink()  # a port nobody answers on
    try:
        with pytest.raises(OpenCRNoResponseError, match="no answer from ID 200"):
            OpenCR(OpenCRConfig(port=link.port, max_retries=1, rx_timeout_ms=20.0)).connect()
    finally:
        link.close()
    emu = OpenCREmulator(OpenCREmulatorConfig(model_number=1060), plant=FixedScanPlant()).start()
    try:
        with pytest.raises(OpenCRModelError, match="0x0424"):
            OpenCR(OpenCRConfig(port=emu.port)).connect()
    finally:
        emu.stop()


def test_permission_errors_name_the_fix() -> None:
    e = port_error("/dev/ttyACM0", "OpenCR", serial.SerialException(errno.EACCES, "Permission denied"))
    assert "permission denied" in str(e) and "dialout" in str(e)


_HOST = textwrap.dedent(
    """
    import sys, time
    from navgym.real.opencr import OpenCR, OpenCRConfig
    d = OpenCR(OpenCRConfig(port=sys.argv[1], rx_timeout_ms=100.0))
    d.connect()
    d.set_torque(True)
    d.set_velocity(0.1, 0.0)
    print("driving", flush=True)
    time.sleep(60)
    """
)


def test_killed_host_stops_the_wheels_by_watchdog() -> None:
    emu = OpenCREmulator(plant=FixedScanPlant()).start()  # real time: the host runs on the wall clock
    proc = subprocess.Popen([sys.executable, "-c", _HOST, emu.port], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "driving"
        time.sleep(1.0)  # two watchdog periods alive: the heartbeat thread holds the command
        assert opencr_moving(emu) and not emu.watchdog_trips
        proc.kill()  # SIGKILL: no close(), no zero command
        proc.wait(timeout=5)
        t_kill = emu.clock.now()
        time.sleep(0.8)
        assert not opencr_moving(emu)
        # heartbeats end with the host: at most one written before the kill may still be drained from the pty
        # after t_kill (a live host would have sent ~8 in these 0.8 s)
        late = [entry[0] for entry in emu.heartbeat_log if entry[0] > t_kill]
        assert len(late) <= 1, late
        last_hb = emu.heartbeat_log[-1][0]
        (trip,) = emu.watchdog_trips
        assert emu.wheel_stop_times[-1] == trip
        assert trip - last_hb <= 0.6  # stopped within 0.6 s of the last sign of life (watchdog 0.5 s + a tick)
        assert trip - t_kill <= 0.6  # ... and within 0.6 s of the host's death (the check)
        assert emu.last_command is not None and emu.last_command.linear_raw == 10  # no zero was ever sent
    finally:
        proc.kill()
        proc.wait(timeout=5)
        if proc.stdout is not None:
            proc.stdout.close()
        emu.stop()


def opencr_moving(emu: OpenCREmulator) -> bool:
    return bool(np.any(emu.wheel_units != 0))


def test_close_sends_zero_then_torque_off_and_is_idempotent(opencr_emu: OpenCREmulator, clock: ScaledClock) -> None:
    d = OpenCR(OpenCRConfig(port=opencr_emu.port, rx_timeout_ms=100.0), clock=clock)
    d.connect()
    d.set_torque(True)
    d.set_velocity(0.1, 0.3)
    d.close()
    d.close()
    last = opencr_emu.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
    assert opencr_emu.torque_log[-1][1] is False and last.t_s <= opencr_emu.torque_log[-1][0]
    assert not d.is_connected


def test_close_still_stops_the_robot_after_a_transient_fault(board: OpenCR, opencr_emu: OpenCREmulator) -> None:
    board.set_torque(True)
    board.set_velocity(0.1, 0.5)
    # a transient transport error latched a fault: normal transactions are refused from now on ...
    board._fault = DeviceDisconnectedError("simulated transient USB error")
    with pytest.raises(DeviceDisconnectedError):
        board.set_velocity(0.1, 0.5)
    # ... but close() still sends zero velocity and torque off while the port is open
    board.close()
    last = opencr_emu.last_command
    assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
    assert not opencr_emu.torque_enabled


def test_host_side_command_timeout_zeroes_a_stale_command(opencr_emu: OpenCREmulator, clock: ScaledClock) -> None:
    d = OpenCR(OpenCRConfig(port=opencr_emu.port, rx_timeout_ms=100.0, command_timeout_s=1.0), clock=clock)
    d.connect()
    try:
        d.set_torque(True)
        for _ in range(8):  # refreshed every 0.2 s (5x inside the timeout, robust to oversleeping): held
            d.set_velocity(0.1, 0.0)
            clock.sleep(0.2)
        assert d.stats.command_timeouts == 0 and opencr_emu.last_command.linear_raw == 10
        clock.sleep(2.0)  # the host stops commanding: zeroed after 1 s by the heartbeat thread
        assert d.stats.command_timeouts == 1
        last = opencr_emu.last_command
        assert last is not None and (last.linear_raw, last.angular_raw) == (0, 0)
        assert opencr_emu.torque_enabled and not opencr_emu.watchdog_trips  # the heartbeat kept running
    finally:
        d.close()
    with pytest.raises(ValueError, match="command_timeout_s"):
        OpenCRConfig(command_timeout_s=0.1)


@pytest.mark.parametrize("fault", ["drop", "truncate"])
def test_failing_transactions_do_not_starve_the_heartbeat(fault: str) -> None:
    # wall-clock rate 1: a dropped reply costs rx_timeout_ms of real time, as on the robot
    clock = ScaledClock(1.0)
    emu = OpenCREmulator(clock=clock, plant=FixedScanPlant()).start()
    d = OpenCR(OpenCRConfig(port=emu.port, rx_timeout_ms=50.0, max_retries=8), clock=clock)
    try:
        d.connect()
        clock.sleep(0.3)
        emu.inject_reply_fault(fault, d.config.max_retries + 1)  # ~0.7 s of failing read attempts
        t0 = clock.now()
        with pytest.raises(OpenCRCommError, match="failed 9 times"):
            d.read_state()
        t1 = clock.now()
        clock.sleep(0.2)
        beats = [t for t, _ in emu.heartbeat_log if t0 - 0.2 <= t <= t1 + 0.2]
        gaps = np.diff(beats)
        assert t1 - t0 > 0.5 and len(beats) >= 3
        # the heartbeat runs between the attempts (period 0.1 s; one attempt holds the port <= 50 ms):
        # a gap of 0.4 s is 2x the worst case and still inside the firmware's 0.5 s watchdog
        assert float(gaps.max()) < 0.4, gaps
        assert not emu.watchdog_trips
    finally:
        d.close()
        emu.stop()


@pytest.mark.parametrize(
    ("before", "now", "delta"),
    [
        (2**31 - 10, -(2**31) + 5, 15),  # forward across +2^31 - 1
        (-(2**31) + 5, 2**31 - 10, -15),  # backward across -2^31
        (100, -50, -150),
        (-(2**31), 2**31 - 1, -1),
        (0, 2**30 + 5, 2**30 + 5),  # any int32 difference below 2^31 is kept (not a wrap at 2^30)
    ],
)
def test_tick_delta_wraps_at_int32(before: int, now: int, delta: int) -> None:
    got = wrap_tick_delta(np.array([now, before]), np.array([before, now]))
    assert got.tolist() == [delta, -delta]


def test_backend_odometry_crosses_the_int32_tick_wrap(clock: ScaledClock) -> None:
    from navgym.real.backend import TurtleBot3Backend
    from navgym.real.emulators.rig import EmulatedTurtleBot3
    from navgym.robot.backend import Twist

    with EmulatedTurtleBot3(clock=clock) as rig:
        rig.opencr.set_ticks(2**31 - 300, 2**31 - 300)  # 300 ticks below the counter's top
        b = TurtleBot3Backend(rig.backend_config(frozen_scan_steps=None), clock=clock)  # fixed-scan plant
        try:
            b.reset()
            for _ in range(4):
                f = b.step(Twist(0.1, 0.0), 0.2)
            for _ in range(3):  # stand still, so the frame's ticks and the plant's pose describe the same place
                f = b.step(Twist(0.0, 0.0), 0.2)
            raw = rig.opencr.ticks
            assert np.all(((raw + 2**31) % 2**32) - 2**31 < 0)  # the board's int32 counters wrapped negative
            # every tick across the wrap is counted: the ticks are the distance the plant drove (not ~-2^32),
            # whatever the host's timing (a loaded host drives longer than the nominal 0.08 m)
            from navgym.constants import TICKS_PER_REV, WHEEL_RADIUS_M

            driven_m = float(np.hypot(*rig.plant.pose[:2]))
            assert driven_m > 0.04 and np.all(f.ticks > 300)
            np.testing.assert_allclose(f.ticks, driven_m / (2 * np.pi * WHEEL_RADIUS_M) * TICKS_PER_REV, rtol=0.02)
        finally:
            b.close()
