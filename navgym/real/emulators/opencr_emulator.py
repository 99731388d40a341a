"""An OpenCR board (``turtlebot3_ros2`` firmware) as a Protocol 2.0 slave on a pseudo-terminal.

The firmware model (control table, 20 ms loop, heartbeat watchdog, wheel mixing, fault hooks ``reboot``,
``jam``, ``lose_torque``, ``set_battery``) is :class:`~navgym.real.emulators.opencr_firmware.OpenCRFirmware`;
this module adds the wire (fact sheet 3.3): instructions parsed from the pty with CRC-16 checking (a corrupt
instruction gets a CRC-error status) and byte stuffing, PING / READ / WRITE answered from the control table.
Faults for tests: :meth:`OpenCREmulator.inject_reply_fault` corrupts the next status packets,
:meth:`~OpenCREmulator.inject_value` makes the next state reads carry a wrong value (a glitch),
:meth:`~OpenCREmulator.unplug` closes the pty.
"""

from __future__ import annotations

import logging
import struct
from collections import deque
from typing import Literal

import numpy as np

from navgym.real import control_table as ct
from navgym.real.clock import Clock
from navgym.real.emulators import protocol2 as p2
from navgym.real.emulators.opencr_firmware import LOG_KEPT, CommandRecord, OpenCREmulatorConfig, OpenCRFirmware
from navgym.real.emulators.plant import Plant
from navgym.real.emulators.pty_link import PtyDevice

__all__ = ["LOG_KEPT", "CommandRecord", "OpenCREmulator", "OpenCREmulatorConfig", "ReplyFault"]

log = logging.getLogger(__name__)

ReplyFault = Literal["crc", "truncate", "garbage", "noise_prefix", "drop"]


class OpenCREmulator(OpenCRFirmware, PtyDevice):
    """Start with :meth:`start` (or as a context manager); the driver opens :attr:`port`."""

    thread_name = "opencr-emulator"

    def __init__(
        self,
        config: OpenCREmulatorConfig | None = None,
        *,
        clock: Clock | None = None,
        plant: Plant | None = None,
        seed: int = 0,
    ) -> None:
        OpenCRFirmware.__init__(self, config, clock=clock, plant=plant)
        PtyDevice.__init__(self)
        self._rng = np.random.default_rng(seed)
        self._parser = p2.PacketParser()
        self._faults: deque[tuple[ReplyFault, int | None]] = deque()
        self._value_glitches: deque[tuple[int, bytes]] = deque()  # (addr, bytes) for the next state reads
        self.faults_applied = 0
        self.crc_errors = 0

    # ------------------------------------------------------------------ lifecycle
    def unplug(self) -> None:
        """Close the pty as a pulled USB cable would; the firmware keeps running (watchdog included)."""
        with self._lock:
            self._link.close()

    # ------------------------------------------------------------------ test hooks
    def inject_reply_fault(self, kind: ReplyFault, count: int = 1, *, instruction: int | None = p2.INST_READ) -> None:
        """Corrupt the next ``count`` status packets answering ``instruction`` (default: reads; None:
        any): bad CRC, truncated, replaced by garbage, preceded by garbage (still decodable), or
        dropped. The instruction itself is executed."""
        if kind not in ("crc", "truncate", "garbage", "noise_prefix", "drop"):
            raise ValueError(f"unknown fault {kind!r}")
        with self._lock:
            self._faults.extend([(kind, instruction)] * count)

    def inject_value(self, addr: int, data: bytes, count: int = 1) -> None:
        """The next ``count`` reads that cover ``addr`` return ``data`` there (an out-of-range glitch)."""
        if not (0 <= addr and addr + len(data) <= ct.TABLE_SIZE and count >= 1):
            raise ValueError(f"bad glitch: addr {addr}, {len(data)} bytes, count {count}")
        with self._lock:
            self._value_glitches.extend([(addr, bytes(data))] * count)

    # ------------------------------------------------------------------ protocol
    def _run(self) -> None:
        last_rx = self.clock.now()
        while not self._stop.is_set():
            try:
                data = self._link.read(0.005)
            except OSError:
                if self._stop.is_set():
                    return
                # unplugged: the firmware keeps running its loop (the watchdog stops the wheels)
                self._stop.wait(0.005)
                with self._lock:
                    self._advance(self.clock.now())
                continue
            with self._lock:
                now = self.clock.now()
                self._advance(now)
                if data:
                    last_rx = now
                elif self._parser.pending and now - last_rx > self.config.rx_timeout_s:
                    self._parser.reset()
                for pkt in self._parser.feed(data):
                    if pkt.device_id == ct.DEVICE_ID:
                        self._reply(self._handle(pkt, now), pkt.instruction)
                for dev in self._parser.crc_failed_ids:
                    self.crc_errors += 1
                    if dev == ct.DEVICE_ID:
                        self._reply(p2.encode_status(ct.DEVICE_ID, ct.ERR_CRC), -1)
                self._parser.crc_failed_ids.clear()

    def _reply(self, packet: bytes, instruction: int) -> None:
        if self._faults and self._faults[0][1] in (None, instruction):
            kind = self._faults.popleft()[0]
            self.faults_applied += 1
            if kind == "drop":
                return
            if kind == "crc":
                packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
            elif kind == "truncate":
                packet = packet[: max(8, len(packet) // 2)]
            elif kind == "garbage":
                packet = self._garbage(len(packet))
            elif kind == "noise_prefix":
                packet = self._garbage(int(self._rng.integers(1, 16))) + packet
        try:
            self._link.write(packet)
        except OSError:
            log.debug("reply lost: pty closed")

    def _garbage(self, n: int) -> bytes:
        g = self._rng.integers(0, 256, size=n).astype(np.uint8)
        g[g == 0xFF] = 0x00  # never a header by accident
        return g.tobytes()

    def _handle(self, pkt: p2.Packet, now: float) -> bytes:
        dev, prm = ct.DEVICE_ID, pkt.params
        if pkt.instruction == p2.INST_PING:
            return p2.encode_status(dev, 0, struct.pack("<HB", self.config.model_number, self.config.firmware_version))
        if pkt.instruction == p2.INST_READ:
            if len(prm) != 4:
                return p2.encode_status(dev, ct.ERR_DATA_LENGTH)
            addr, n = struct.unpack("<HH", prm)
            if n == 0 or addr + n > ct.TABLE_SIZE:
                return p2.encode_status(dev, ct.ERR_ACCESS)
            self._refresh_table()
            out = bytearray(self._table[addr : addr + n])
            if self._value_glitches and addr <= self._value_glitches[0][0] < addr + n:
                g_addr, g_data = self._value_glitches.popleft()
                out[g_addr - addr : g_addr - addr + len(g_data)] = g_data
            return p2.encode_status(dev, 0, bytes(out))
        if pkt.instruction == p2.INST_WRITE:
            if len(prm) < 3:
                return p2.encode_status(dev, ct.ERR_DATA_LENGTH)
            addr = prm[0] | (prm[1] << 8)
            data = prm[2:]
            if addr + len(data) > ct.TABLE_SIZE or not self._writable[addr : addr + len(data)].all():
                return p2.encode_status(dev, ct.ERR_ACCESS)
            old_heartbeat = self._table[ct.ADDR_HEARTBEAT]
            self._table[addr : addr + len(data)] = data
            self._on_write(addr, addr + len(data), now, old_heartbeat)
            return p2.encode_status(dev, 0)
        return p2.encode_status(dev, ct.ERR_INSTRUCTION)
