"""LDS-01 decoder and driver (real pyserial over a pty) against hand-built packets and the emulator."""

from __future__ import annotations

import struct
import termios
import threading
import time

import numpy as np
import pytest
import serial

from navgym.real.clock import ScaledClock
from navgym.real.emulators.lds_emulator import LDS01Emulator, encode_revolution
from navgym.real.errors import DeviceDisconnectedError, LidarError
from navgym.real.lds01 import LDS01, LDS01Config, LDSDecoder, packet_checksum

REV = 2520


def _hand_packet(p: int, readings: list[tuple[int, int]], speed: int = 3000) -> bytes:
    """A packet from the fact-sheet layout, without the emulator's encoder."""
    body = bytes([0xFA, 0xA0 + p]) + struct.pack("<H", speed)
    for intensity, mm in readings:
        body += struct.pack("<HHH", intensity, mm, 0)
    return body + struct.pack("<H", packet_checksum(body))


def _scan(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    r = np.round(rng.uniform(0.05, 4.0, 360), 3)
    r[rng.random(360) < 0.1] = 0.0
    valid = (r >= 0.12) & (r <= 3.5)
    return np.where(valid, r, 0.0).astype(np.float32), valid


def test_sample_n_lands_on_beam_359_minus_n_in_metres() -> None:
    packets = [_hand_packet(p, [(100, 0)] * 6, speed=2950) for p in range(60)]
    packets[0] = _hand_packet(0, [(500, 1234), (7, 0), (0, 0), (0, 0), (0, 0), (0, 2000)])  # n = 0 and n = 5
    packets[59] = _hand_packet(59, [(0, 0)] * 5 + [(9, 3400)])  # n = 359
    (scan,) = LDSDecoder().feed(b"".join(packets) + b"\xfa")
    assert scan.ranges_m[359] == pytest.approx(1.234) and scan.intensities[359] == 500
    assert scan.ranges_m[354] == pytest.approx(2.0) and scan.ranges_m[0] == pytest.approx(3.4)
    assert scan.valid.sum() == 3 and np.all(scan.ranges_m[~scan.valid] == 0.0)
    assert scan.rpm == pytest.approx((58 * 2950 + 2 * 3000) / 60 / 10)  # packets 0 and 59 at 3000


def test_out_of_limits_ranges_are_no_returns() -> None:
    packets = [_hand_packet(p, [(1, 100), (1, 120), (1, 3500), (1, 3501), (1, 0), (1, 999)]) for p in range(60)]
    (scan,) = LDSDecoder().feed(b"".join(packets) + b"\xfa")
    k = 359 - np.arange(6)
    assert scan.valid[k].tolist() == [False, True, True, False, False, True]


def test_round_trip_and_only_complete_revolutions() -> None:
    rng = np.random.default_rng(1)
    scans = [_scan(rng) for _ in range(4)]
    stream = b"".join(encode_revolution(s, v) for s, v in scans)
    dec = LDSDecoder(LDS01Config(checksum="off"))
    # starting mid-revolution and ending mid-revolution: only the complete middle ones come out
    out = dec.feed(stream[REV // 2 : 3 * REV + REV // 3])
    assert len(out) == 2
    for got, (s, v) in zip(out, scans[1:3], strict=True):
        np.testing.assert_array_equal(got.valid, v)
        np.testing.assert_allclose(got.ranges_m, s, atol=5e-4)
    assert dec.stats.packets_dropped == 30  # the half revolution at the start
    assert dec.stats.revolutions == 2


def test_out_of_order_and_truncated_packets_drop_the_revolution() -> None:
    rng = np.random.default_rng(2)
    revs = [bytearray(encode_revolution(*_scan(rng))) for _ in range(3)]
    p10, p11 = revs[0][420:462], revs[0][462:504]
    revs[0][420:504] = p11 + p10  # swapped packets
    del revs[1][1000:1020]  # a truncated packet
    dec = LDSDecoder(LDS01Config(checksum="off"))
    out = dec.feed(b"".join(revs) + b"\xfa")
    assert [s.seq for s in out] == [0] and dec.stats.revolutions == 1
    assert dec.stats.out_of_order >= 2 and dec.stats.packets_dropped > 60
    assert dec.stats.packets_rejected >= 1


@pytest.mark.parametrize("checksum", ["auto", "off"])
def test_random_byte_noise_still_yields_the_clean_revolutions(checksum: str) -> None:
    rng = np.random.default_rng(3)
    scans = [_scan(rng) for _ in range(12)]
    noisy = {2, 5, 6, 9}
    stream = b""
    for i, (s, v) in enumerate(scans):
        rev = bytearray(encode_revolution(s, v))
        if i in noisy:
            for _ in range(6):  # garbage bursts inserted inside the revolution ...
                at = int(rng.integers(43, REV - 1))
                rev[at:at] = rng.integers(0, 256, int(rng.integers(1, 30))).astype(np.uint8).tobytes()
            if checksum == "auto":  # ... and overwritten bytes, which only the checksum can catch
                for at in rng.integers(4, len(rev), 8):
                    rev[at] ^= 0x5A
        stream += bytes(rev)
    dec = LDSDecoder(LDS01Config(checksum=checksum))  # type: ignore[arg-type]
    out = []
    for i in range(0, len(stream), 97):
        out += dec.feed(stream[i : i + 97])
    out += dec.feed(b"\xfa")
    clean = [i for i in range(12) if i not in noisy]
    assert len(out) == len(clean)
    for got, i in zip(out, clean, strict=True):
        np.testing.assert_array_equal(got.valid, scans[i][1])
        np.testing.assert_allclose(got.ranges_m, scans[i][0], atol=5e-4)
    assert dec.stats.garbage_bytes > 0 and dec.stats.packets_dropped > 0
    assert dec.checksum_enforced == (checksum == "auto")


def test_driver_over_pty_with_noise_returns_only_clean_scans(clock: ScaledClock) -> None:
    rng = np.random.default_rng(4)
    scans = [_scan(rng) for _ in range(50)]
    count = iter(range(10**6))

    def source() -> tuple[np.ndarray, np.ndarray]:
        return scans[next(count) % len(scans)]

    def corrupt(rev: int, data: bytes) -> bytes:
        if rev % 3 != 2:
            return data
        b = bytearray(data)
        b[500:500] = rng.integers(0, 256, 17).astype(np.uint8).tobytes()
        b[1500] ^= 0x33
        return bytes(b)

    emu = LDS01Emulator(source, clock=clock, corrupt=corrupt).start()
    drv = LDS01(LDS01Config(port=emu.port), clock=clock)
    try:
        drv.start()
        got = []
        seq = -1
        while len(got) < 8:
            s = drv.wait_scan(seq, timeout_s=2.0)
            seq = s.seq
            got.append(s)
        sent = {i: (scan, valid, touched) for i, scan, valid, touched in emu.sent}
        clean = [sent[i] for i in sorted(sent) if not sent[i][2]]
        for s in got:  # every scan returned is one of the clean revolutions, exactly (to the mm)
            assert any(np.array_equal(s.valid, v) and np.allclose(s.ranges_m, r, atol=5e-4) for r, v, _ in clean)
        assert drv.stats.packets_dropped > 0 and got[-1].rpm == pytest.approx(300.0)
    finally:
        drv.close()
        emu.stop()
    assert emu.commands[0] == b"b" and emu.commands[-1] == b"e" and not emu.spinning


def test_unplugged_lidar_raises_a_clear_error(lds_emu: LDS01Emulator, clock: ScaledClock) -> None:
    drv = LDS01(LDS01Config(port=lds_emu.port), clock=clock)
    drv.start()
    try:
        drv.wait_scan(-1, timeout_s=2.0)
        lds_emu.unplug()
        deadline = time.monotonic() + 2.0
        with pytest.raises(DeviceDisconnectedError, match=r"LDS-01 on /dev/pts/\d+ disconnected"):
            while time.monotonic() < deadline:
                drv.wait_scan(10**9, timeout_s=0.1)
    finally:
        drv.close()


@pytest.mark.parametrize("failing", ["write", "reset_input_buffer"])
def test_failed_start_closes_the_port(
    failing: str, lds_emu: LDS01Emulator, clock: ScaledClock, monkeypatch: pytest.MonkeyPatch
) -> None:
    opened: list[serial.Serial] = []

    def fail(self: serial.Serial, *args: object) -> None:
        opened.append(self)
        if failing == "write":
            raise serial.SerialException("write failed: [Errno 5] Input/output error")
        raise termios.error(5, "Input/output error")  # tcflush fails with termios.error, not OSError

    def readers() -> int:
        return sum(t.name == "lds01-reader" for t in threading.enumerate())

    before = readers()
    monkeypatch.setattr(serial.Serial, failing, fail)
    drv = LDS01(LDS01Config(port=lds_emu.port), clock=clock)
    with pytest.raises(DeviceDisconnectedError, match=r"LDS-01 on /dev/pts/\d+: the port opened but starting"):
        drv.start()
    (ser,) = opened
    assert not ser.is_open and ser.fd is None  # pyserial's close() releases the file descriptor
    assert readers() == before  # no reader thread was left running
    with pytest.raises(LidarError, match="not started"):
        drv.latest()
    drv.close()  # still safe after the failed start
