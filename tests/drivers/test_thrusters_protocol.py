"""Thruster-link framing and messages: CRC check value, COBS and message round trips, junk and resync."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import ProtocolError
from pierlio.drivers.thrusters.framing import (
    MAX_FRAME_BYTES,
    CrcError,
    FrameSplitter,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    unwrap,
    wrap,
)
from pierlio.drivers.thrusters.protocol import (
    Command,
    Control,
    FrameType,
    LinkState,
    Message,
    MessageDecoder,
    Telemetry,
    TelemetryFlag,
    decode,
    encode,
    seq_newer,
)


def crc_bitwise(data: bytes) -> int:
    """The textbook shift-register form, as a firmware author would write it."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFF_FFFF)
commands = st.builds(Command, u16, st.tuples(u16, u16, u16, u16))
controls = st.builds(
    Control,
    u16,
    st.sampled_from([FrameType.ARM, FrameType.DISARM, FrameType.ESTOP, FrameType.CLEAR_ESTOP, FrameType.HEARTBEAT]),
)
telemetries = st.builds(
    Telemetry,
    seq=u16,
    state=st.sampled_from(list(LinkState)),
    flags=st.sampled_from([TelemetryFlag(v) for v in range(4)]),
    ack_seq=u16,
    pwm_out_us=st.tuples(u16, u16, u16, u16),
    clamped_count=u32,
    bad_frame_count=u32,
    stale_count=u32,
    supply_mv=u16,
    uptime_ms=u32,
)
messages: st.SearchStrategy[Message] = st.one_of(commands, controls, telemetries)


def test_crc_matches_published_check_value() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc_bitwise(b"123456789") == 0x29B1
    assert crc16_ccitt_false(b"") == 0xFFFF


@settings(max_examples=100)
@given(st.binary(max_size=300))
def test_crc_agrees_with_bitwise_reference(data: bytes) -> None:
    assert crc16_ccitt_false(data) == crc_bitwise(data)


def test_cobs_known_vectors() -> None:
    # Vectors from the COBS paper's examples (Cheshire & Baker): facts, re-typed by hand.
    assert cobs_encode(b"\x00") == b"\x01\x01"
    assert cobs_encode(b"\x00\x00") == b"\x01\x01\x01"
    assert cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert cobs_encode(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255)) + b"\x01"


@settings(max_examples=150)
@given(st.binary(max_size=600))
def test_cobs_round_trip_has_no_zero(data: bytes) -> None:
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(enc) == data


@settings(max_examples=150)
@given(messages)
def test_message_round_trip(msg: Message) -> None:
    wire = encode(msg)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    assert decode(wire) == msg
    assert MessageDecoder().feed(wire) == [msg]


def test_wire_sizes() -> None:
    # The sizes the spec promises: 16 bytes per COMMAND, 8 per control frame, 38 per TELEMETRY.
    assert len(encode(Command(7, (1500, 1500, 1500, 1500)))) == 16
    assert len(encode(Control(7, FrameType.ARM))) == 8
    tel = Telemetry(1, LinkState.ARMED, TelemetryFlag.SEQ_VALID, 7, (1500,) * 4, 0, 0, 0, 16000, 10)
    assert len(encode(tel)) == 38


def test_spec_examples_byte_for_byte() -> None:
    # The two worked examples in docs/thruster-link.md section 6.
    cmd = bytes.fromhex("0F 01 01 34 12 4C 04 40 06 6C 07 DC 05 59 D8 00")
    assert encode(Command(0x1234, (1100, 1600, 1900, 1500))) == cmd
    assert encode(Control(0x0100, FrameType.ARM)) == bytes.fromhex("03 01 02 04 01 35 8C 00")


def test_every_single_bit_flip_is_caught() -> None:
    wire = encode(Command(0x1234, (1100, 1600, 1900, 1500)))
    for i in range(len(wire) - 1):
        for bit in range(8):
            bad = bytearray(wire)
            bad[i] ^= 1 << bit
            dec = MessageDecoder()
            assert dec.feed(bytes(bad) + b"\x00") == [], (i, bit)
            assert dec.bad_frames >= 1, (i, bit)


def test_crc_error_is_its_own_error() -> None:
    enc = cobs_encode(b"\x01\x02\x03\x04\x00\x00")
    with pytest.raises(CrcError):
        unwrap(enc)
    with pytest.raises(ProtocolError, match="too short"):
        unwrap(cobs_encode(b"\x01\x02"))
    with pytest.raises(ProtocolError, match="exceeds"):
        wrap(bytes(MAX_FRAME_BYTES))


def test_bad_layouts_are_refused() -> None:
    with pytest.raises(ProtocolError, match="version"):
        decode(wrap(b"\x02\x01\x00\x00" + bytes(8)))
    with pytest.raises(ProtocolError, match="unknown frame type"):
        decode(wrap(b"\x01\x7f\x00\x00"))
    with pytest.raises(ProtocolError, match="payload bytes"):
        decode(wrap(b"\x01\x01\x00\x00" + bytes(6)))
    with pytest.raises(ProtocolError, match="16-bit"):
        encode(Command(0, (1500, 1500, 70000, 1500)))


@settings(max_examples=120)
@given(st.lists(st.tuples(st.binary(max_size=90), messages), max_size=6), st.integers(1, 17))
def test_good_frames_survive_any_junk_between(pairs: list[tuple[bytes, Message]], chunk: int) -> None:
    # Junk ends with a delimiter so it cannot merge with the frame after it: that is the framing's promise.
    stream = b"".join(junk + b"\x00" + encode(msg) for junk, msg in pairs)
    dec = MessageDecoder()
    got: list[Message] = []
    for i in range(0, len(stream), chunk):  # arbitrary read boundaries
        got += dec.feed(stream[i : i + chunk])
    want = [msg for _, msg in pairs]
    # Junk can only ever add frames (if it happens to hold a valid one), never remove a good one.
    it = iter(got)
    assert all(any(g == w for g in it) for w in want)


@settings(max_examples=80)
@given(st.binary(max_size=2000))
def test_garbage_never_raises_and_memory_stays_bounded(data: bytes) -> None:
    splitter = FrameSplitter()
    splitter.feed(data)
    assert len(splitter._pending) <= MAX_FRAME_BYTES + 2
    after = encode(Control(3, FrameType.HEARTBEAT))
    assert MessageDecoder(splitter).feed(b"\x00" + after) == [Control(3, FrameType.HEARTBEAT)]


def test_truncated_frame_then_good_frame() -> None:
    good = encode(Command(9, (1500, 1510, 1520, 1530)))
    dec = MessageDecoder()
    assert dec.feed(good[:7] + b"\x00" + good) == [Command(9, (1500, 1510, 1520, 1530))]
    assert dec.bad_frames == 1
    assert dec.splitter.stats.bytes_discarded == 7


def test_oversize_run_is_dropped_and_counted() -> None:
    dec = MessageDecoder()
    assert dec.feed(b"\x05" * 500) == []
    assert dec.feed(b"\x00" + encode(Control(1, FrameType.ESTOP))) == [Control(1, FrameType.ESTOP)]
    assert dec.splitter.stats.oversize == 1
    assert dec.bad_frames == 1


def test_sequence_order_wraps() -> None:
    assert seq_newer(1, 0)
    assert seq_newer(0, 0xFFFF)
    assert not seq_newer(5, 5)
    assert not seq_newer(4, 5)
    assert seq_newer(5 + 32767, 5)
    assert not seq_newer(5 + 32768, 5)
