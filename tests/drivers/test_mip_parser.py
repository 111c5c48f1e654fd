"""The streaming parser on the real capture, on corrupted copies of it, and on pure garbage."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pierlio.drivers.mip.fields import decode_packet
from pierlio.drivers.mip.imu import STANDARD_GRAVITY_M_S2, to_imu_sample
from pierlio.drivers.mip.packet import SYNC, MipPacket, build_packet, fletcher16
from pierlio.drivers.mip.parser import MipParser, parse_bytes


@pytest.fixture(scope="module")
def capture(shared_data: Path) -> bytes:
    return (shared_data / "mip" / "mip_sdk_capture.bin").read_bytes()


@pytest.fixture(scope="module")
def capture_packets(capture: bytes) -> list[bytes]:
    """The capture cut into its packets' bytes (first 600: enough variety, fast under hypothesis)."""
    packets, _ = parse_bytes(capture)
    return [p.to_bytes() for p in packets[:600]]


def _checksum_ok(packet: MipPacket) -> bool:
    wire = packet.to_bytes()
    return fletcher16(wire[:-2]) == int.from_bytes(wire[-2:], "big")


def test_real_capture_parses_completely(capture: bytes) -> None:
    packets, stats = parse_bytes(capture)
    assert stats.packets == len(packets) == 8384
    assert (stats.checksum_errors, stats.malformed_packets, stats.stray_bytes) == (0, 0, 0)
    assert not stats.ended_mid_packet
    assert Counter(p.descriptor_set for p in packets) == {0x80: 7157, 0x82: 714, 0xA0: 512, 0x01: 1}
    # Re-framing every packet reproduces the file byte for byte.
    assert b"".join(p.to_bytes() for p in packets) == capture


def test_real_capture_values_are_physical(capture: bytes) -> None:
    records = [decode_packet(p) for p in parse_bytes(capture)[0]]
    samples = [s for s in map(to_imu_sample, records) if s is not None]
    assert len(samples) == 4473
    accel = np.array([s.linear_acceleration_m_s2 for s in samples])
    gyro = np.array([s.angular_velocity_rad_s for s in samples])
    stamps = np.array([s.stamp_ns for s in samples], dtype=np.int64)
    mean_g = float(np.linalg.norm(accel, axis=1).mean()) / STANDARD_GRAVITY_M_S2
    assert mean_g == pytest.approx(0.987, abs=0.002)
    assert float(np.median(accel[:, 2])) > 9.0  # REP-103: gravity reads +g on z when roughly level
    rate = np.linalg.norm(gyro, axis=1)
    assert float(np.median(rate)) < 0.05  # mostly still ...
    assert 0.5 < float(rate.max()) < 10.0  # ... but moved by hand, well inside a +-300 deg/s gyro
    steps = np.diff(stamps)
    assert np.all(steps > 0)
    assert float(np.median(steps)) == 8_000_000  # 125 Hz
    assert (stamps[-1] - stamps[0]) / 1e9 == pytest.approx(35.8, abs=0.1)
    unknown = [fld for r in records for fld in r.fields if type(fld).__name__ == "RawField"]
    assert unknown == []  # every field in the capture has a decoder


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_every_untouched_packet_survives_garbage_and_corruption(
    capture_packets: list[bytes], data: st.DataObject
) -> None:
    stream = bytearray()
    expected: list[bytes] = []
    for wire in capture_packets:
        action = data.draw(st.sampled_from(["keep"] * 8 + ["garbage", "false_sync", "corrupt"]))
        if action == "garbage":
            stream += data.draw(st.binary(min_size=1, max_size=30))
        elif action == "false_sync":
            # A sync and a length that claims bytes of the good packets that follow.
            stream += SYNC + bytes((data.draw(st.integers(0x80, 0xFF)), data.draw(st.integers(0, 255))))
        if action == "corrupt":
            index = data.draw(st.integers(0, len(wire) - 1))
            bad = bytearray(wire)
            bad[index] ^= data.draw(st.integers(1, 255))
            stream += bad
        else:
            stream += wire
            expected.append(wire)
    packets, stats = parse_bytes(bytes(stream))
    got = [p.to_bytes() for p in packets]
    assert all(_checksum_ok(p) for p in packets)
    it = iter(got)
    missing = [w for w in expected if not any(g == w for g in it)]  # ordered-subsequence check
    assert missing == []
    assert stats.packets == len(got)


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=3000), st.lists(st.integers(1, 300), max_size=30))
def test_garbage_never_crashes_or_yields_a_bad_packet(junk: bytes, cuts: list[int]) -> None:
    parser = MipParser()
    packets: list[MipPacket] = []
    pos = 0
    for cut in cuts:
        packets += parser.feed(junk[pos : pos + cut])
        pos += cut
    packets += parser.feed(junk[pos:])
    packets += parser.finish()
    assert all(_checksum_ok(p) for p in packets)
    good_bytes = sum(len(p.to_bytes()) for p in packets)
    assert good_bytes + parser.stats.stray_bytes == len(junk)  # every byte is accounted for


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.integers(1, 97), min_size=1, max_size=200))
def test_chunking_does_not_change_the_result(capture_packets: list[bytes], sizes: list[int]) -> None:
    stream = b"".join(capture_packets[:120])
    parser = MipParser()
    out: list[MipPacket] = []
    pos = 0
    while pos < len(stream):
        size = sizes[(pos // 7) % len(sizes)]
        out += parser.feed(stream[pos : pos + size])
        pos += size
    out += parser.finish()
    assert [p.to_bytes() for p in out] == capture_packets[:120]
    assert [p.offset for p in out] == [p.offset for p in parse_bytes(stream)[0]]


def test_a_packet_inside_a_false_packet_is_found() -> None:
    good = build_packet(0x80, [(0x04, b"\x00" * 12)])
    false_head = SYNC + bytes((0x80, 40))  # claims 40 payload bytes, which include `good`
    packets, stats = parse_bytes(false_head + good + b"\x00" * 30)
    assert [p.to_bytes() for p in packets] == [good]
    assert stats.checksum_errors == 1


def test_stream_ending_mid_packet_keeps_everything_before() -> None:
    first = build_packet(0x80, [(0x05, b"\x01" * 12)])
    second = build_packet(0x80, [(0x06, b"\x02" * 12)])
    packets, stats = parse_bytes(first + second[:-5])
    assert [p.to_bytes() for p in packets] == [first]
    assert stats.ended_mid_packet
    assert stats.stray_bytes == len(second) - 5


def test_split_sync_across_chunks() -> None:
    wire = build_packet(0x82, [(0x10, b"\x00\x02\x00\x01\x00\x00")])
    parser = MipParser()
    assert parser.feed(b"\x00" + wire[:1]) == []
    assert [p.to_bytes() for p in parser.feed(wire[1:])] == [wire]
    assert parser.stats.stray_bytes == 1
