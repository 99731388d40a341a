"""LDS-01 (HLS-LFCD2) lidar driver over pyserial, 230400 baud (fact sheet 4.2).

The sensor streams 42-byte packets: ``FA``, index ``A0 + p`` (p = 0..59, 6 degrees each), speed
(uint16 LE, 0.1 rpm), six readings of (intensity uint16, range uint16 mm, 2 reserved bytes), and two
checksum bytes. 60 packets make one revolution. :class:`LDSDecoder` is the pure byte-stream decoder;
:class:`LDS01` runs it on a reader thread and keeps the newest complete revolution.

Robustness rules: a packet is accepted only if it is framed (``FA`` + valid index, followed directly
by the next packet's ``FA``) or, once the XV-11-style checksum has been seen to match on a whole
revolution, if its checksum matches (ROBOTIS never checks it, so in ``"auto"`` it is enforced from the
first complete revolution whose 60 checksums all match; revolutions with mismatches before that, such as
a corrupted packet at start, only postpone the decision, and a unit that never matches is decoded by
framing alone). A revolution is published only when packets 0..59 arrived consecutively; any
gap, repeat or out-of-order index discards the partial revolution and counts the lost packets.
Sample n = 6p + k goes to beam 359 - n (counter-clockwise, as the ROBOTIS driver), range 0 = no return.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_BEAMS, LIDAR_MAX_RANGE_M, LIDAR_MIN_RANGE_M
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.errors import (
    DeviceDisconnectedError,
    LidarError,
    LidarSpeedError,
    StaleScanError,
    check_port,
    port_error,
)

log = logging.getLogger(__name__)

SYNC = 0xFA
INDEX_FIRST = 0xA0
PACKETS_PER_REV = 60
PACKET_LEN = 42
READINGS_PER_PACKET = 6
CMD_START = b"b"
CMD_STOP = b"e"


def packet_checksum(packet: bytes | bytearray) -> int:
    """XV-11-style fold over the 20 LE words of bytes 0..39 (third-party; unconfirmed by ROBOTIS)."""
    chk = 0
    for i in range(0, 40, 2):
        chk = (chk << 1) + (packet[i] | (packet[i + 1] << 8))
    return ((chk & 0x7FFF) + (chk >> 15)) & 0x7FFF


@dataclass(frozen=True, slots=True)
class LDS01Config:
    port: str = "/dev/ttyUSB0"
    baudrate: int = 230400
    min_range_m: float = LIDAR_MIN_RANGE_M
    max_range_m: float = LIDAR_MAX_RANGE_M
    checksum: Literal["auto", "on", "off"] = "auto"
    read_timeout_s: float = 0.02
    send_start: bool = True  # write 'b' on start (units since Oct 2017 spin on power-up anyway)
    nominal_rpm: float = 300.0  # e-manual: 300 +- 10 rpm
    rpm_tolerance: float = 30.0  # |rpm - nominal| beyond this is a fault (3x the spec's spread)

    def __post_init__(self) -> None:
        if self.baudrate <= 0:
            raise ValueError(f"baudrate must be > 0, got {self.baudrate}")
        if not 0 < self.min_range_m < self.max_range_m:
            raise ValueError(f"need 0 < min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}")
        if self.checksum not in ("auto", "on", "off"):
            raise ValueError(f"checksum must be 'auto', 'on' or 'off', got {self.checksum!r}")
        if not 0 < self.read_timeout_s <= 1.0:
            raise ValueError(f"read_timeout_s must be in (0, 1], got {self.read_timeout_s}")
        if not (60.0 <= self.nominal_rpm <= 600.0 and 0.0 < self.rpm_tolerance < self.nominal_rpm):
            raise ValueError(
                f"need 60 <= nominal_rpm <= 600 and 0 < rpm_tolerance < nominal_rpm, got "
                f"{self.nominal_rpm}, {self.rpm_tolerance}"
            )

    def rpm_ok(self, rpm: float) -> bool:
        return abs(rpm - self.nominal_rpm) <= self.rpm_tolerance

    def check_rpm(self, scan: LidarScan) -> None:
        """LidarSpeedError naming the rpm if the revolution's motor speed is off nominal."""
        if not self.rpm_ok(scan.rpm):
            raise LidarSpeedError(
                f"LDS-01 on {self.port}: motor at {scan.rpm:.1f} rpm (expected {self.nominal_rpm:.0f} +- "
                f"{self.rpm_tolerance:.0f} rpm){' - not spinning' if scan.rpm == 0 else ''}; robot stopped "
                "(check the lidar's motor and its 5 V supply)"
            )


@dataclass(frozen=True, slots=True)
class LidarScan:
    """One revolution in the sim's convention: beam i at i degrees CCW, metres, 0.0 = no return."""

    ranges_m: NDArray[np.float32]  # (360,)
    valid: NDArray[np.bool_]  # (360,)
    intensities: NDArray[np.uint16]  # (360,)
    rpm: float
    stamp_s: float  # clock time the last packet of the revolution arrived
    seq: int  # 0, 1, 2, ... complete revolutions since start


@dataclass(slots=True)
class LDSStats:
    bytes_in: int = 0
    garbage_bytes: int = 0
    packets_ok: int = 0
    packets_rejected: int = 0  # framing or checksum failures
    packets_dropped: int = 0  # good packets lost with an incomplete revolution, or outside one
    out_of_order: int = 0
    revolutions: int = 0
    partial_revolutions: int = 0

    def copy(self) -> LDSStats:
        return LDSStats(*(getattr(self, f) for f in self.__slots__))  # type: ignore[attr-defined]


class LDSDecoder:
    """Bytes in, complete revolutions out. Never returns a partial revolution."""

    def __init__(self, config: LDS01Config | None = None) -> None:
        self.config = config or LDS01Config()
        self.stats = LDSStats()
        self._buf = bytearray()
        self._rev: list[bytes] = []
        self._seq = 0
        self._checksum_on = self.config.checksum == "on"
        self._rev_matches = 0  # packets of the current revolution whose checksum matched ("auto")

    @property
    def checksum_enforced(self) -> bool:
        return self._checksum_on

    def feed(self, data: bytes, stamp_s: float = 0.0) -> list[LidarScan]:
        self.stats.bytes_in += len(data)
        self._buf += data
        out: list[LidarScan] = []
        buf = self._buf
        while True:
            i = buf.find(SYNC)
            if i < 0:
                self.stats.garbage_bytes += len(buf)
                buf.clear()
                break
            if i:
                self.stats.garbage_bytes += i
                del buf[:i]
            if len(buf) < 2:
                break
            if not INDEX_FIRST <= buf[1] < INDEX_FIRST + PACKETS_PER_REV:
                self.stats.garbage_bytes += 1
                del buf[0]
                continue
            need = PACKET_LEN if self._checksum_on else PACKET_LEN + 1
            if len(buf) < need:
                break
            pkt = bytes(buf[:PACKET_LEN])
            chk_ok = packet_checksum(pkt) == (pkt[40] | (pkt[41] << 8))
            framed = self._checksum_on or buf[PACKET_LEN] == SYNC
            if not framed or (self._checksum_on and not chk_ok):
                self.stats.packets_rejected += 1
                self.stats.garbage_bytes += 1
                del buf[0]  # resynchronise on the next FA
                continue
            del buf[:PACKET_LEN]
            self.stats.packets_ok += 1
            scan = self._packet(pkt, chk_ok, stamp_s)
            if scan is not None:
                out.append(scan)
        return out

    def _drop_partial(self, extra: int = 0) -> None:
        if self._rev:
            self.stats.partial_revolutions += 1
        self.stats.packets_dropped += len(self._rev) + extra
        self._rev = []

    def _packet(self, pkt: bytes, chk_ok: bool, stamp_s: float) -> LidarScan | None:
        p = pkt[1] - INDEX_FIRST
        if p == 0:
            self._drop_partial()
            self._rev_matches = 0
        elif p != len(self._rev):
            if self._rev:
                self.stats.out_of_order += 1
            self._drop_partial(extra=1)  # a packet outside a revolution is dropped as well
            return None
        self._rev.append(pkt)
        self._rev_matches += chk_ok
        if len(self._rev) < PACKETS_PER_REV:
            return None
        rev, self._rev = self._rev, []
        # one complete revolution of 60 matching checksums (chance: 2^-900 for a unit without them) switches
        # enforcement on; a revolution with mismatches decides nothing, so a bad packet cannot disable it
        if self.config.checksum == "auto" and not self._checksum_on and self._rev_matches == PACKETS_PER_REV:
            self._checksum_on = True
            log.info("LDS-01 checksums match on a full revolution: enforcing them from now on")
        return self._assemble(rev, stamp_s)

    def _assemble(self, rev: list[bytes], stamp_s: float) -> LidarScan:
        c = self.config
        raw = np.frombuffer(b"".join(p[4:40] for p in rev), dtype="<u2").reshape(LIDAR_BEAMS, 3)
        speed = np.frombuffer(b"".join(p[2:4] for p in rev), dtype="<u2")
        # device sample n = 6p + k -> beam 359 - n (counter-clockwise angles, as the ROBOTIS driver)
        intensity = raw[::-1, 0].astype(np.uint16)
        mm = raw[::-1, 1].astype(np.float64)
        r = mm / 1000.0
        valid = (mm > 0) & (r >= c.min_range_m) & (r <= c.max_range_m)
        self.stats.revolutions += 1
        scan = LidarScan(
            ranges_m=np.where(valid, r, 0.0).astype(np.float32),
            valid=valid,
            intensities=intensity,
            rpm=float(speed.mean()) / 10.0,
            stamp_s=stamp_s,
            seq=self._seq,
        )
        self._seq += 1
        return scan


class LDS01:
    """``start()`` opens the port, sends 'b' and starts the reader (if anything fails after the port opened,
    the port is closed and DeviceDisconnectedError raised); ``latest()`` / ``wait_scan()``; ``close()`` sends
    'e' and closes (idempotent)."""

    def __init__(self, config: LDS01Config | None = None, *, clock: Clock | None = None) -> None:
        self.config = config or LDS01Config()
        self.clock = clock or MonotonicClock()
        self.decoder = LDSDecoder(self.config)
        self._ser: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._latest: LidarScan | None = None
        self._fault: LidarError | DeviceDisconnectedError | None = None
        self._closed = False

    @property
    def stats(self) -> LDSStats:
        with self._cond:
            return self.decoder.stats.copy()

    def start(self) -> None:
        import serial

        c = self.config
        check_port(c.port, "LDS-01")
        try:
            ser = serial.Serial(c.port, c.baudrate, timeout=c.read_timeout_s)
        except serial.SerialException as e:
            raise port_error(c.port, "LDS-01", e) from e
        try:
            ser.reset_input_buffer()
            if c.send_start:
                ser.write(CMD_START)
            self._ser = ser
            self._thread = threading.Thread(target=self._read_loop, name="lds01-reader", daemon=True)
            self._thread.start()
        except BaseException as e:
            self._ser, self._thread = None, None  # a failed start leaves nothing open: the port is released
            try:
                ser.close()
            except Exception as close_error:
                log.debug("LDS-01 close after a failed start: %s", close_error)
            if not isinstance(e, Exception):  # KeyboardInterrupt, SystemExit: as they are
                raise
            raise DeviceDisconnectedError(
                f"LDS-01 on {c.port}: the port opened but starting the lidar failed ({type(e).__name__}: {e}); "
                "the port was closed (is the lidar unplugged or the USB link faulty?)"
            ) from e

    def _read_loop(self) -> None:
        ser = self._ser
        while not self._stop.is_set():
            try:
                data = ser.read(max(1, min(ser.in_waiting, 4096)))
            except Exception as e:  # SerialException / OSError: unplugged
                if not self._stop.is_set():
                    with self._cond:
                        self._fault = DeviceDisconnectedError(f"LDS-01 on {self.config.port} disconnected: {e}")
                        self._cond.notify_all()
                return
            if not data:
                continue
            now = self.clock.now()
            with self._cond:
                scans = self.decoder.feed(data, now)
                if scans:
                    self._latest = scans[-1]
                    self._cond.notify_all()

    def _check(self) -> None:
        if self._fault is not None:
            raise self._fault
        if self._ser is None or self._closed:
            raise LidarError(f"LDS-01 on {self.config.port} is not started")

    def latest(self) -> LidarScan | None:
        with self._cond:
            self._check()
            return self._latest

    def wait_scan(self, after_seq: int = -1, timeout_s: float = 1.0) -> LidarScan:
        """The newest revolution with ``seq > after_seq``; StaleScanError after ``timeout_s`` (clock time)."""
        deadline = self.clock.now() + timeout_s
        with self._cond:
            while True:
                self._check()
                if self._latest is not None and self._latest.seq > after_seq:
                    return self._latest
                left = deadline - self.clock.now()
                if left <= 0:
                    raise StaleScanError(
                        f"LDS-01 on {self.config.port}: no complete revolution within {timeout_s:.2f} s "
                        f"(stats: {self.decoder.stats})"
                    )
                self._cond.wait(min(left, 0.05) / getattr(self.clock, "rate", 1.0))

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._ser is not None:
            try:
                self._ser.write(CMD_STOP)
            except Exception as e:
                log.debug("LDS-01 stop command failed: %s", e)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._ser is not None:
            try:
                self._ser.close()
            except Exception as e:
                log.debug("LDS-01 close: %s", e)
