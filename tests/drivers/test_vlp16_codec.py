"""Encoder/decoder round trips, corrupt and foreign packets, and position packets."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import DriverError, ProtocolError
from pierlio.drivers.vlp16 import (
    Model,
    ReturnMode,
    decode_packets,
    decode_position,
    encode_packets,
    encode_position,
    stack_payloads,
    unpack_firings,
)
from pierlio.drivers.vlp16.position import PpsStatus

RMC = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"


def _firings(seed: int, n: int, mode: ReturnMode) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    units = rng.integers(0, 60_000, size=(n, 12, 32))
    units[rng.random(units.shape) < 0.2] = 0  # some lasers see nothing
    intensity = rng.integers(0, 256, size=(n, 12, 32))
    start = rng.integers(0, 36000)
    step = 20 if mode == ReturnMode.DUAL else 40
    block = np.arange(n * 12).reshape(n, 12)
    if mode == ReturnMode.DUAL:
        block = block // 2 * 2
        odd, same = units[:, 1::2], rng.random((n, 6, 32)) < 0.5
        odd[same] = units[:, 0::2][same]  # identical last and strongest returns
    azimuth = np.radians(((start + block * step) % 36000) / 100.0)
    toh = rng.integers(0, 3_600_000_000 - 10_000, size=n)
    return units * 0.002, intensity, azimuth, toh


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), mode=st.sampled_from(list(ReturnMode)))
def test_encode_decode_round_trip(seed: int, n: int, mode: ReturnMode) -> None:
    distance, intensity, azimuth, toh = _firings(seed, n, mode)
    raw = encode_packets(distance, intensity, azimuth, mode, toh)
    back = unpack_firings(raw)
    assert np.allclose(back.distance_m, distance, atol=1e-9)
    assert np.array_equal(back.intensity, intensity)
    wrapped = np.angle(np.exp(1j * (back.azimuth_rad - azimuth)))
    assert np.all(np.abs(wrapped) < np.radians(0.005) + 1e-12)
    assert np.array_equal(back.toh_us, toh) and np.all(back.return_mode == mode)
    points = decode_packets(raw)
    # every non-empty channel is a point, except a dual strongest return that repeats its last return
    expected = np.count_nonzero(distance)
    if mode == ReturnMode.DUAL:
        expected -= np.count_nonzero((distance[:, 1::2] == distance[:, 0::2]) & (distance[:, 1::2] > 0))
    assert len(points) == expected
    ranges = np.sort(np.linalg.norm(points.xyz_m, axis=1))
    kept = distance.copy()
    if mode == ReturnMode.DUAL:
        kept[:, 1::2][distance[:, 1::2] == distance[:, 0::2]] = 0
    assert np.allclose(ranges, np.sort(kept[kept > 0]), atol=1e-9)
    # time of each point from the packet stamp and the laser timing table
    assert np.all(points.time_ns >= toh.min() * 1000)
    assert np.all(points.time_ns <= toh.max() * 1000 + 24 * 55_296)


def test_time_table_and_azimuth_interpolation() -> None:
    distance = np.full((1, 12, 32), 10.0)
    azimuth = np.radians(np.arange(12) * 0.4)[None]  # 0.4 deg per block: 0.2 deg per firing sequence
    raw = encode_packets(distance, np.zeros((1, 12, 32)), azimuth, ReturnMode.STRONGEST, [1000])
    points = decode_packets(raw)
    assert points.time_ns[0] == 1_000_000 and points.time_ns[1] - points.time_ns[0] == 2_304
    assert points.time_ns[16] - points.time_ns[0] == 55_296
    assert np.isclose(np.degrees(points.azimuth_rad[16]), 0.2)  # second sequence of block 0
    assert points.ring[0] == 0 and points.ring[1] == 8  # laser 0 is -15 deg, laser 1 is +1 deg
    assert np.isclose(points.xyz_m[0, 0], 10 * np.cos(np.radians(15))) and points.xyz_m[0, 2] < 0


def test_reference_time_resolves_the_hour() -> None:
    hour = 3_600_000_000_000
    raw = encode_packets(
        np.ones((2, 12, 32)), np.zeros((2, 12, 32)), np.zeros((2, 12)), ReturnMode.LAST, [3_599_999_000, 500]
    )
    reference = np.array([7 * hour + 1_000_000, 7 * hour + 2_000_000])  # just after 7 o'clock
    points = decode_packets(raw, reference)
    assert points.time_ns[0] == 7 * hour - 1_000_000  # a stamp from the end of the previous hour
    assert points.time_ns[384] == 7 * hour + 500_000


def test_wrong_model_is_rejected_unless_forced() -> None:
    raw = encode_packets(np.ones((1, 12, 32)), np.zeros((1, 12, 32)), np.zeros((1, 12)), ReturnMode.STRONGEST, [0])
    raw[0, 1205] = 0x21
    with pytest.raises(ProtocolError, match="HDL-32E"):
        decode_packets(raw)
    raw[0, 1205] = 0x28
    with pytest.raises(ProtocolError, match="VLP-32C"):
        decode_packets(raw)
    assert len(decode_packets(raw, force_model=Model.VLP16)) == 384


def test_truncated_and_corrupt_packets_are_counted_and_skipped() -> None:
    raw = encode_packets(
        np.ones((3, 12, 32)), np.zeros((3, 12, 32)), np.zeros((3, 12)), ReturnMode.STRONGEST, [0, 1, 2]
    )
    corrupt = raw[1].copy()
    corrupt[100] = 0  # block 1's flag
    payloads = [raw[0].tobytes()[:700], corrupt.tobytes(), raw[2].tobytes()]
    batch, skipped = stack_payloads(payloads)
    assert skipped == {"wrong size": 1}
    points = decode_packets(batch)
    assert points.skipped == {"bad block flag": 1} and points.packets == 1 and len(points) == 384


@settings(max_examples=30, deadline=None)
@given(st.lists(st.binary(min_size=1206, max_size=1206), min_size=1, max_size=8))
def test_garbage_never_crashes_and_is_counted(payloads: list[bytes]) -> None:
    batch, _ = stack_payloads(payloads)
    points = decode_packets(batch)
    assert points.packets + sum(points.skipped.values()) == len(payloads)


def test_encoder_refuses_what_the_format_cannot_carry() -> None:
    ok = (np.ones((1, 12, 32)), np.zeros((1, 12, 32)), np.zeros((1, 12)))
    with pytest.raises(DriverError, match="distances"):
        encode_packets(ok[0] * 200, ok[1], ok[2], ReturnMode.STRONGEST, [0])
    with pytest.raises(DriverError, match="pair"):
        encode_packets(ok[0], ok[1], np.radians(np.arange(12.0)[None]), ReturnMode.DUAL, [0])
    with pytest.raises(DriverError, match="shaped"):
        encode_packets(ok[0][:, :6], ok[1], ok[2], ReturnMode.STRONGEST, [0])


def test_position_packet_round_trip_and_reference() -> None:
    payload = encode_position(1_234_567, PpsStatus.LOCKED, RMC)
    packet = decode_position(payload)
    assert packet.toh_us == 1_234_567 and packet.pps == PpsStatus.LOCKED and packet.nmea_checksum_ok
    rmc = packet.rmc
    assert rmc is not None and rmc.valid and rmc.date_ddmmyy == "230394"
    assert rmc.lat_deg is not None and abs(rmc.lat_deg - (48 + 7.038 / 60)) < 1e-9
    vd = pytest.importorskip("velodyne_decoder", reason="velodyne-decoder (a dev dependency) is not installed")
    theirs = vd.TelemetryPacket(payload)
    assert theirs.usec_since_toh == packet.toh_us and theirs.nmea_sentence.strip() == RMC
    with pytest.raises(ProtocolError):
        decode_position(payload[:300])
    bad = decode_position(encode_position(0, PpsStatus.ABSENT, RMC[:-2] + "00"))
    assert not bad.nmea_checksum_ok and bad.rmc is None
