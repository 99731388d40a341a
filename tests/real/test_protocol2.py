"""Protocol 2.0 codec of the emulator: CRC against the e-manual and the SDK, stuffing, resync."""

from __future__ import annotations

import numpy as np
from dynamixel_sdk import Protocol2PacketHandler
from hypothesis import given
from hypothesis import strategies as st

from navgym.real.emulators import protocol2 as p2


def test_crc_matches_the_e_manual_examples() -> None:
    # ping to ID 1 and read(132, 4) from ID 1 (fact sheet 3.2)
    assert p2.crc16(bytes.fromhex("FFFFFD0001030001")) == 0x4E19
    assert p2.crc16(bytes.fromhex("FFFFFD000107000284000400")) == 0x151D


@given(st.binary(min_size=0, max_size=300))
def test_crc_matches_dynamixel_sdk(data: bytes) -> None:
    assert p2.crc16(data) == Protocol2PacketHandler().updateCRC(0, list(data), len(data))


@given(st.binary(max_size=200))
def test_unstuff_inverts_stuff_and_stuffed_body_has_no_bare_header(body: bytes) -> None:
    s = p2.stuff(body)
    assert p2.unstuff(s) == body
    # after stuffing every FF FF FD is followed by FD, so no header can start inside the body
    for i in range(len(s) - 3):
        if s[i : i + 3] == b"\xff\xff\xfd":
            assert s[i + 3] == 0xFD


@given(st.integers(0, 252), st.integers(0, 255), st.binary(max_size=120))
def test_encoded_packets_parse_back_like_the_sdk_builds_them(dev: int, inst: int, params: bytes) -> None:
    raw = p2.encode(dev, inst, params)
    # the SDK's own stuffing + CRC over the same packet gives the same bytes
    sdk = Protocol2PacketHandler()
    tx = [0] * 7 + [inst, *params] + [0, 0]
    tx[4], tx[5], tx[6] = dev, (len(params) + 3) & 0xFF, (len(params) + 3) >> 8
    tx = sdk.addStuffing(tx)
    total = (tx[5] | tx[6] << 8) + 7
    tx[0:4] = [0xFF, 0xFF, 0xFD, 0x00]
    crc = sdk.updateCRC(0, tx, total - 2)
    assert raw == bytes(tx[: total - 2]) + bytes([crc & 0xFF, crc >> 8])
    (pkt,) = p2.PacketParser().feed(raw)
    assert (pkt.device_id, pkt.instruction, pkt.params) == (dev, inst, params)


def test_parser_resyncs_after_garbage_counts_crc_errors_and_waits_on_truncation() -> None:
    rng = np.random.default_rng(0)
    good = [p2.encode(200, p2.INST_READ, bytes([10, 0, 134, 0])), p2.encode(200, p2.INST_WRITE, b"\x13\x00\x05")]
    bad = bytearray(p2.encode(200, p2.INST_PING))
    bad[-1] ^= 0xFF
    garbage = rng.integers(0, 0xFF, size=37).astype(np.uint8).tobytes()
    stream = garbage + good[0] + bytes(bad) + garbage + good[1]
    parser = p2.PacketParser()
    got = []
    for i in range(0, len(stream), 5):  # byte-split arbitrarily
        got += parser.feed(stream[i : i + 5])
    assert [(g.instruction, g.params) for g in got] == [
        (p2.INST_READ, bytes([10, 0, 134, 0])),
        (p2.INST_WRITE, b"\x13\x00\x05"),
    ]
    assert parser.stats.crc_errors == 1 and parser.crc_failed_ids == [200]
    assert parser.stats.garbage_bytes == 2 * len(garbage)
    # a truncated packet is held, not returned
    assert parser.feed(good[0][:9]) == [] and parser.pending == 9
    assert parser.reset() == 9 and parser.pending == 0
