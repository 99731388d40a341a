"""Dynamixel Protocol 2.0 framing, written from the fact sheet (section 3.2), independent of dynamixel-sdk.

Packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | params... | CRC_L CRC_H`` with LEN = len(params) + 3
(instruction + 2 CRC bytes). A status packet is INST 0x55 followed by ERR and data. Wherever
``FF FF FD`` appears in the instruction + parameter area the sender inserts an extra ``FD`` (byte
stuffing); LEN and the CRC are computed over the stuffed bytes, and the receiver removes the stuffing.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_STATUS = 0x55
_MAX_LEN = 1024


def _crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        table.append(c & 0xFFFF)
    return tuple(table)


_TABLE = _crc_table()


def crc16(data: bytes | bytearray) -> int:
    """CRC-16, polynomial 0x8005, init 0, MSB first, no reflection (Protocol 2.0)."""
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in ``body`` (instruction + parameters)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the ``FD`` that follows every ``FF FF FD`` (the inverse of :func:`stuff`)."""
    out = bytearray()
    i = 0
    while i < len(body):
        b = body[i]
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF and i + 1 < len(body):
            if body[i + 1] == 0xFD:
                i += 1  # skip the stuffing byte
        i += 1
    return bytes(out)


def encode(device_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete packet (instruction or, with ``INST_STATUS`` and params = ERR + data, status)."""
    if not 0 <= device_id <= 0xFE:
        raise ValueError(f"device_id must be in [0, 254], got {device_id}")
    body = stuff(bytes([instruction]) + bytes(params))
    length = len(body) + 2
    head = HEADER + bytes([device_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def encode_status(device_id: int, error: int, data: bytes = b"") -> bytes:
    return encode(device_id, INST_STATUS, bytes([error & 0xFF]) + bytes(data))


@dataclass(frozen=True, slots=True)
class Packet:
    device_id: int
    instruction: int
    params: bytes  # unstuffed; for a status packet params[0] is ERR


@dataclass(slots=True)
class ParserStats:
    packets: int = 0
    crc_errors: int = 0
    garbage_bytes: int = 0
    oversize: int = 0


class PacketParser:
    """Streaming receiver: ``feed(bytes)`` returns the complete packets; resynchronises on the header.

    Bytes before a header are counted as garbage; a packet whose CRC does not match is counted and
    reported as ``(None, id)`` in :attr:`crc_failed_ids` so a slave can answer with a CRC error.
    A truncated packet simply waits for more bytes (the caller drops stale partial data with
    :meth:`reset` when its receive window times out).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = ParserStats()
        self.crc_failed_ids: list[int] = []

    def reset(self) -> int:
        """Drop buffered partial data; returns how many bytes were dropped."""
        n = len(self._buf)
        self.stats.garbage_bytes += n
        self._buf.clear()
        return n

    @property
    def pending(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        out: list[Packet] = []
        while True:
            i = self._buf.find(HEADER[:3])
            if i < 0:
                keep = 2 if self._buf.endswith(b"\xff\xff") else 1 if self._buf.endswith(b"\xff") else 0
                self.stats.garbage_bytes += len(self._buf) - keep
                del self._buf[: len(self._buf) - keep]
                return out
            if i > 0:
                self.stats.garbage_bytes += i
                del self._buf[:i]
            if len(self._buf) < 7:
                return out
            if self._buf[3] != 0x00:  # reserved byte (FF FF FD FD is a stuffed sequence, not a header)
                self.stats.garbage_bytes += 1
                del self._buf[0]
                continue
            length = self._buf[5] | (self._buf[6] << 8)
            if length < 3 or length > _MAX_LEN:
                self.stats.oversize += 1
                self.stats.garbage_bytes += 1
                del self._buf[0]
                continue
            total = 7 + length
            if len(self._buf) < total:
                return out
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            if crc16(raw[:-2]) != crc:
                self.stats.crc_errors += 1
                self.crc_failed_ids.append(raw[4])
                continue
            body = unstuff(raw[7:-2])
            self.stats.packets += 1
            out.append(Packet(raw[4], body[0], body[1:]))
