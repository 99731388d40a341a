"""LDS-01 faults (issue 13): a motor far from 300 rpm, a frozen unit replaying one revolution, checksum
auto-detection surviving a bad first packet, and a checksum vector derived by hand from the published fold."""

from __future__ import annotations

import re
import struct
from collections.abc import Iterator

import numpy as np
import pytest

from navgym.constants import SCAN_OFFSET_X_M
from navgym.real.backend import TurtleBot3Backend
from navgym.real.clock import ScaledClock
from navgym.real.emulators.lds_emulator import encode_revolution
from navgym.real.emulators.plant import FixedScanPlant
from navgym.real.emulators.rig import EmulatedTurtleBot3
from navgym.real.errors import FrozenScanError, LidarSpeedError
from navgym.real.lds01 import LDS01Config, LDSDecoder, packet_checksum
from navgym.robot.backend import Twist


def _stopped(rig: EmulatedTurtleBot3) -> bool:
    last = rig.opencr.last_command
    return last is not None and (last.linear_raw, last.angular_raw) == (0, 0)


# ---------------------------------------------------------------- motor speed
@pytest.mark.parametrize("rpm", [0.0, 240.0, 345.0])
def test_a_lidar_far_from_300_rpm_mid_episode_is_an_error_naming_the_rpm(clock: ScaledClock, rpm: float) -> None:
    with EmulatedTurtleBot3(clock=clock) as rig:
        b = TurtleBot3Backend(rig.backend_config(), clock=clock)
        try:
            b.reset()
            b.step(Twist(0.05, 0.0), 0.2)
            rig.lds.reported_rpm = rpm
            with pytest.raises(LidarSpeedError, match=r"LDS-01 on /dev/pts/\d+: motor at \d+\.\d rpm") as info:
                for _ in range(10):
                    b.step(Twist(0.05, 0.0), 0.2)
            # the first off-speed revolution raises: it may straddle the change (a mean of both speeds)
            named = float(re.search(r"motor at (\d+\.\d) rpm", str(info.value)).group(1))  # type: ignore[union-attr]
            assert abs(named - 300.0) > 30.0 and min(rpm, 300.0) <= named <= max(rpm, 300.0)
            assert _stopped(rig) and b.closed
        finally:
            b.close()


@pytest.mark.parametrize(("true_rpm", "reported", "named"), [(240.0, None, "240.0 rpm"), (300.0, 0.0, "0.0 rpm")])
def test_reset_waits_for_the_nominal_speed_then_names_the_rpm(
    clock: ScaledClock, true_rpm: float, reported: float | None, named: str
) -> None:
    with EmulatedTurtleBot3(clock=clock, rpm=true_rpm) as rig:
        rig.lds.reported_rpm = reported
        b = TurtleBot3Backend(rig.backend_config(first_scan_timeout_s=1.0), clock=clock)
        with pytest.raises(LidarSpeedError, match=rf"motor at {named} \(expected 300 \+- 30 rpm\)"):
            b.reset()
        assert b.closed and _stopped(rig)


def test_rpm_within_tolerance_is_accepted(clock: ScaledClock) -> None:
    with EmulatedTurtleBot3(clock=clock, rpm=310.0) as rig:  # the e-manual's 300 +- 10 rpm
        b = TurtleBot3Backend(rig.backend_config(), clock=clock)
        try:
            f = b.reset()
            assert f.extras["lidar_rpm"] == pytest.approx(310.0)
        finally:
            b.close()


# ---------------------------------------------------------------- frozen lidar
class _BoxRoomPlant(FixedScanPlant):
    """The lidar sees the walls of a 4 m x 4 m room from the dead-reckoned pose (so motion changes the scan)."""

    def scan(self) -> tuple[np.ndarray, np.ndarray]:
        x, y, th = self.pose
        ox, oy = x + SCAN_OFFSET_X_M * np.cos(th), y + SCAN_OFFSET_X_M * np.sin(th)
        a = th + np.deg2rad(np.arange(360.0))
        c, s = np.cos(a), np.sin(a)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (2.0 - ox) / c, np.where(c < 0, (-2.0 - ox) / c, np.inf))
            ty = np.where(s > 0, (2.0 - oy) / s, np.where(s < 0, (-2.0 - oy) / s, np.inf))
        r = np.minimum(tx, ty)
        r = np.where(r <= 3.5, np.round(r, 3), 0.0).astype(np.float32)
        return r, r > 0


@pytest.fixture
def world_rig(clock: ScaledClock) -> Iterator[EmulatedTurtleBot3]:
    r = EmulatedTurtleBot3(_BoxRoomPlant(start=(-1.0, 0.0, 0.0)), clock=clock).start()
    yield r
    r.stop()


def test_a_frozen_lidar_replaying_one_revolution_while_the_robot_moves_is_detected(
    world_rig: EmulatedTurtleBot3,
) -> None:
    b = TurtleBot3Backend(world_rig.backend_config(), clock=world_rig.clock)
    try:
        b.reset()
        for _ in range(3):
            b.step(Twist(0.15, 0.0), 0.2)
        world_rig.lds.freeze()
        steps = 0
        with pytest.raises(FrozenScanError, match=r"identical revolution .* while odometry moved"):
            for steps in range(1, 30):  # noqa: B007
                b.step(Twist(0.15, 0.0), 0.2)
        steps_default = b.config.frozen_scan_steps
        assert steps_default is not None and steps >= steps_default  # several steps, not the first repeat
        assert _stopped(world_rig) and b.closed
    finally:
        b.close()


def test_a_frozen_lidar_on_a_standing_robot_is_not_an_error(world_rig: EmulatedTurtleBot3) -> None:
    b = TurtleBot3Backend(world_rig.backend_config(), clock=world_rig.clock)
    try:
        b.reset()
        world_rig.lds.freeze()
        for _ in range(8):  # a standing robot sees the same revolution anyway
            f = b.step(Twist(0.0, 0.0), 0.2)
        assert not b.closed and f.valid.sum() > 100
    finally:
        b.close()


# ---------------------------------------------------------------- checksum auto mode
def _revs(n: int, seed: int = 0) -> list[bytearray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        r = np.round(rng.uniform(0.2, 3.0, 360), 3).astype(np.float32)
        out.append(bytearray(encode_revolution(r, np.ones(360, bool))))
    return out


def test_one_bad_packet_at_start_does_not_disable_checksum_enforcement() -> None:
    revs = _revs(4)
    revs[0][42 * 7 + 10] ^= 0x40  # a corrupted range byte in the very first revolution: framing cannot see it
    dec = LDSDecoder(LDS01Config(checksum="auto"))
    out = dec.feed(bytes(revs[0] + revs[1] + revs[2]) + b"\xfa")
    assert len(out) == 3 and dec.checksum_enforced  # a clean revolution later switched it on
    bad = bytearray(revs[3])
    bad[42 * 20 + 12] ^= 0x01
    assert dec.feed(bytes(bad) + b"\xfa") == []  # ... so a later corrupted packet is rejected
    assert dec.stats.packets_rejected >= 1


def test_a_unit_without_the_checksum_is_decoded_by_framing_and_never_enforced() -> None:
    revs = _revs(5, seed=1)
    for rev in revs:  # bytes 40-41 carry something else on this unit
        for p in range(60):
            rev[42 * p + 40 : 42 * p + 42] = b"\x00\x00"
    dec = LDSDecoder(LDS01Config(checksum="auto"))
    out = dec.feed(b"".join(bytes(r) for r in revs) + b"\xfa")
    assert len(out) == 5 and not dec.checksum_enforced


# ---------------------------------------------------------------- known-good checksum vectors
# The fold (fact sheet 4.2; kaiaai LDS_HLS_LFCD2.cpp calcChecksum): chk = sum of the 20 LE words w_i of bytes
# 0..39 times 2^(19 - i) (shift-left-then-add), checksum = ((chk & 0x7FFF) + (chk >> 15)) & 0x7FFF.
# Packet A: FA A0, speed 3000 (B8 0B), readings 0..4 zero, reading 5 = intensity 100, range 1000 mm.
#   w0 = 0xA0FA = 41210, w1 = 0x0BB8 = 3000, w17 = 100 (bytes 34-35), w18 = 1000 (bytes 36-37), others 0.
#   chk = 41210 * 2^19 + 3000 * 2^18 + 100 * 2^2 + 1000 * 2^1
#   chk & 0x7FFF = 400 + 2000 = 2400 (the first two terms have no bits below 2^18)
#   chk >> 15 = 41210 * 16 + 3000 * 8 = 659360 + 24000 = 683360
#   (2400 + 683360) & 0x7FFF = 685760 - 20 * 32768 = 30400 = 0x76C0 -> bytes C0 76
# Packet B: the same readings in packet 59 (index 0xDB): w0 = 0xDBFA = 56314.
#   chk >> 15 = 56314 * 16 + 24000 = 925024; (2400 + 925024) - 28 * 32768 = 9920 = 0x26C0 -> bytes C0 26
# Packet C: packet 1 (index 0xA1): w0 = 0xA1FA = 41466; chk >> 15 = 41466 * 16 + 24000 = 687456;
#   (2400 + 687456) - 21 * 32768 = 1728 = 0x06C0 (a 16-bit mask would leave 34496: bit 15 must be folded away)
_BODY = struct.pack("<H", 3000) + bytes(30) + struct.pack("<HHH", 100, 1000, 0)
VECTORS = [
    (bytes([0xFA, 0xA0]) + _BODY, 30400),
    (bytes([0xFA, 0xDB]) + _BODY, 9920),
    (bytes([0xFA, 0xA1]) + _BODY, 1728),
]


@pytest.mark.parametrize(("body", "expected"), VECTORS)
def test_checksum_matches_the_hand_derived_vectors(body: bytes, expected: int) -> None:
    assert len(body) == 40
    assert packet_checksum(body + b"\x00\x00") == expected


def test_enforced_checksum_accepts_the_vector_and_rejects_one_flipped_bit() -> None:
    body, expected = VECTORS[0]
    good = body + struct.pack("<H", expected)
    assert good[40:42] == bytes([0xC0, 0x76])
    dec = LDSDecoder(LDS01Config(checksum="on"))
    dec.feed(good)
    assert dec.stats.packets_ok == 1 and dec.stats.packets_rejected == 0
    bad = bytearray(good)
    bad[36] ^= 0x01  # 1000 mm -> 1001 mm
    dec.feed(bytes(bad))
    assert dec.stats.packets_ok == 1 and dec.stats.packets_rejected == 1
