"""An LDS-01 on a pseudo-terminal: streams correctly framed 42-byte packets, 60 per revolution at
300 rpm of the emulator's clock, from scans of a world (fact sheet 4.2).

Device sample n = 6p + k is beam 359 - n (beam i at i degrees CCW, metres, 0 = no return), sent as
range in mm with the speed field in 0.1 rpm and the XV-11-style checksum. As on the device, a packet
is measured while the head sweeps its 6 degrees and sent when that is done: the revolution goes out in
chunks, each encoded from a ``scan_source`` snapshot taken at the end of its time slot, so a robot
that moves during a revolution yields a skewed scan, as the real LDS-01 does. It waits for 'b' before
spinning (unless ``spin_on_power``) and stops on 'e'. ``corrupt`` (tests) may rewrite a revolution's
bytes before they are sent; such a revolution is encoded from one snapshot taken at its start.
Faults for tests: ``reported_rpm`` overrides the speed field (a failing motor or encoder), :meth:`freeze`
makes the unit replay its last revolution forever (a hung firmware), :meth:`unplug` closes the pty.
"""

from __future__ import annotations

import struct
import threading
from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from navgym.constants import LIDAR_BEAMS
from navgym.real.clock import Clock, MonotonicClock
from navgym.real.emulators.pty_link import PtyDevice
from navgym.real.lds01 import INDEX_FIRST, PACKETS_PER_REV, READINGS_PER_PACKET, SYNC, packet_checksum

SENT_KEPT = 128  # revolutions the emulator remembers for tests (~0.3 MB; 25 s at 5 Hz)
COMMANDS_KEPT = 256  # command bytes remembered (two per connect/close of a driver)

ScanSource = Callable[[], tuple[NDArray[np.float32], NDArray[np.bool_]]]


def encode_packets(
    ranges_m: NDArray[np.floating], valid: NDArray[np.bool_], first: int, stop: int, rpm: float = 300.0
) -> bytes:
    """Packets ``first`` .. ``stop - 1`` (42 bytes each) of a revolution of beams in the sim's convention."""
    mm = np.where(valid, np.round(np.asarray(ranges_m, dtype=np.float64) * 1000.0), 0.0)
    mm = np.clip(mm, 0, 0xFFFF).astype(np.int64)
    out = bytearray()
    speed = round(rpm * 10.0) & 0xFFFF
    for p in range(first, stop):
        pkt = bytearray([SYNC, INDEX_FIRST + p]) + struct.pack("<H", speed)
        for k in range(READINGS_PER_PACKET):
            beam = 359 - (READINGS_PER_PACKET * p + k)  # device order is clockwise
            r = int(mm[beam])
            intensity = 0 if r == 0 else max(100, 3000 - r)  # weaker returns from farther away
            pkt += struct.pack("<HHH", intensity, r, 0)
        pkt += struct.pack("<H", packet_checksum(pkt))
        out += pkt
    return bytes(out)


def encode_revolution(ranges_m: NDArray[np.floating], valid: NDArray[np.bool_], rpm: float = 300.0) -> bytes:
    """60 packets (2520 bytes) for one revolution of beams in the sim's convention."""
    return encode_packets(ranges_m, valid, 0, PACKETS_PER_REV, rpm)


class LDS01Emulator(PtyDevice):
    thread_name = "lds01-emulator"

    def __init__(
        self,
        scan_source: ScanSource,
        *,
        clock: Clock | None = None,
        rpm: float = 300.0,
        spin_on_power: bool = False,
        corrupt: Callable[[int, bytes], bytes] | None = None,
    ) -> None:
        if not 60.0 <= rpm <= 600.0:
            raise ValueError(f"rpm must be in [60, 600], got {rpm}")
        self.scan_source = scan_source
        self.clock = clock or MonotonicClock()
        self.rpm = float(rpm)
        self.corrupt = corrupt
        super().__init__()
        self._spinning = threading.Event()
        if spin_on_power:
            self._spinning.set()
        self.commands: deque[bytes] = deque(maxlen=COMMANDS_KEPT)  # 'b' / 'e' bytes received, for tests
        # (rev, scan, valid, touched) of the latest revolutions, for tests; bounded so a long run stays flat
        self.sent: deque[tuple[int, NDArray[np.float32], NDArray[np.bool_], bool]] = deque(maxlen=SENT_KEPT)
        self.revolutions_sent = 0
        self.reported_rpm: float | None = None  # the speed field sent, if not the true rpm
        self._frozen: tuple[NDArray[np.float32], NDArray[np.bool_]] | None = None

    def freeze(self) -> None:
        """From the next revolution on, send the last complete revolution again and again."""
        if not self.sent:
            raise RuntimeError("no revolution sent yet: nothing to replay")
        _, ranges, valid, _ = self.sent[-1]
        self._frozen = (ranges.copy(), valid.copy())

    def _snapshot(self) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        frozen = self._frozen
        return (frozen[0].copy(), frozen[1].copy()) if frozen is not None else self.scan_source()

    @property
    def _speed_rpm(self) -> float:
        return self.rpm if self.reported_rpm is None else self.reported_rpm

    @property
    def spinning(self) -> bool:
        return self._spinning.is_set()

    def _poll_commands(self, timeout_s: float) -> bool:
        try:
            data = self._link.read(timeout_s)
        except OSError:
            return False
        for b in data:
            if b == ord("b"):
                self._spinning.set()
            elif b == ord("e"):
                self._spinning.clear()
            self.commands.append(bytes([b]))
        return True

    def _run(self) -> None:
        period = 60.0 / self.rpm
        rate = getattr(self.clock, "rate", 1.0)
        # a revolution is sent in chunks, one per ~5 ms of wall time
        n_chunks = max(1, min(PACKETS_PER_REV, int(period / rate / 0.005)))
        while not self._stop.is_set():
            # back to back revolutions while spinning (else wait for 'b'), as the device's 300 rpm
            if not self._poll_commands(0.0 if self._spinning.is_set() else 0.005):
                return
            if not self._spinning.is_set():
                continue
            if self.corrupt is not None:
                if not self._send_corruptible_revolution(period, rate, n_chunks):
                    return
            elif not self._send_revolution(period, rate, n_chunks):
                return

    def _wait_until(self, t: float, rate: float) -> None:
        wait = t - self.clock.now()
        if wait > 0:
            self._stop.wait(wait / rate)

    def _send_revolution(self, period: float, rate: float, n_chunks: int) -> bool:
        """One revolution, each chunk of packets measured over its slot and sent at the slot's end.
        False when the emulator should stop (stop requested, pty closed)."""
        t0 = self.clock.now()
        ranges = np.zeros(LIDAR_BEAMS, dtype=np.float32)
        valid = np.zeros(LIDAR_BEAMS, dtype=bool)
        bounds = np.linspace(0, PACKETS_PER_REV, n_chunks + 1).astype(int)
        for j in range(n_chunks):
            self._wait_until(t0 + period * (j + 1) / n_chunks, rate)
            if self._stop.is_set():
                return False
            scan, ok = self._snapshot()
            p0, p1 = int(bounds[j]), int(bounds[j + 1])
            beams = 359 - np.arange(READINGS_PER_PACKET * p0, READINGS_PER_PACKET * p1)
            ranges[beams], valid[beams] = np.asarray(scan, np.float32)[beams], np.asarray(ok, bool)[beams]
            try:
                self._link.write(encode_packets(scan, ok, p0, p1, self._speed_rpm))
            except OSError:
                return False
            if not self._poll_commands(0.0):
                return False
            if not self._spinning.is_set():
                break
        self.sent.append((self.revolutions_sent, ranges, valid, False))
        self.revolutions_sent += 1
        return True

    def _send_corruptible_revolution(self, period: float, rate: float, n_chunks: int) -> bool:
        """One revolution from one snapshot, rewritten by ``corrupt``, spread over its period."""
        t0 = self.clock.now()
        scan, valid = self._snapshot()
        data = encode_revolution(scan, valid, self._speed_rpm)
        new = self.corrupt(self.revolutions_sent, data) if self.corrupt is not None else data
        touched, data = new != data, new
        self.sent.append((self.revolutions_sent, np.asarray(scan, np.float32), np.asarray(valid, bool), touched))
        self.revolutions_sent += 1
        bounds = np.linspace(0, len(data), n_chunks + 1).astype(int)
        for j in range(n_chunks):
            if self._stop.is_set():
                return False
            try:
                self._link.write(data[bounds[j] : bounds[j + 1]])
            except OSError:
                return False
            self._wait_until(t0 + period * (j + 1) / n_chunks, rate)
            if not self._poll_commands(0.0):
                return False
            if not self._spinning.is_set():
                break
        return True
