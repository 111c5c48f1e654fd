"""MIP framing, field codecs and the frame/unit conversion to ImuSample."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import ProtocolError
from pierlio.drivers.mip import fields as f
from pierlio.drivers.mip.imu import quat_ned_frd_to_enu_flu, to_imu_sample
from pierlio.drivers.mip.packet import RawField, build_packet, fletcher16, split_fields
from pierlio.drivers.mip.parser import parse_bytes

# The first packet of the real capture: an ACK of Resume (0x01/0x06), checksum 0xDA74.
ACK_PACKET = bytes.fromhex("7565010404f10600da74")

f32 = st.floats(width=32, allow_nan=False)
u16 = st.integers(0, 0xFFFF)
v3 = st.tuples(f32, f32, f32)
v4 = st.tuples(f32, f32, f32, f32)

SENSOR_VALUES = st.one_of(
    v3.map(f.ScaledAccel),
    v3.map(f.ScaledGyro),
    v3.map(f.ScaledMag),
    v3.map(f.DeltaTheta),
    v3.map(f.DeltaVelocity),
    v4.map(f.CompQuaternion),
    v3.map(f.CompEulerAngles),
    st.integers(0, 2**32 - 1).map(f.InternalTimestamp),
    st.builds(f.GpsTimestamp, st.floats(0, 604_800), u16, u16),
    st.integers(0, 2**64 - 1).map(f.ReferenceTime),
    st.integers(0, 2**64 - 1).map(f.ReferenceTimeDelta),
)
FILTER_VALUES = st.one_of(
    st.builds(f.FilterQuaternion, v4, u16),
    st.builds(f.FilterEulerAngles, v3, u16),
    st.builds(f.FilterStatus, u16, u16, u16),
    st.integers(0, 2**64 - 1).map(f.ReferenceTime),
)


def test_fletcher_matches_a_real_packet() -> None:
    assert fletcher16(ACK_PACKET[:-2]) == 0xDA74
    packets, stats = parse_bytes(ACK_PACKET)
    assert stats.packets == 1 and stats.stray_bytes == 0
    assert f.decode_packet(packets[0]).fields == (f.Ack(command=0x06, error_code=0),)


def test_build_packet_reproduces_the_real_bytes() -> None:
    assert build_packet(0x01, [(0xF1, b"\x06\x00")]) == ACK_PACKET


def test_split_fields_refuses_lengths_that_do_not_tile() -> None:
    with pytest.raises(ProtocolError, match="claims length"):
        split_fields(0x80, bytes((0x0E, 0x04, 1, 2, 3)))
    with pytest.raises(ProtocolError, match="claims length 1"):
        split_fields(0x80, bytes((0x01, 0x04)))


@settings(max_examples=150, deadline=None)
@given(st.lists(SENSOR_VALUES, min_size=1, max_size=8))
def test_sensor_fields_round_trip(values: list[f.DecodedField]) -> None:
    wire = build_packet(f.SENSOR_SET, [f.encode_field_data(v) for v in values])
    packets, stats = parse_bytes(wire)
    assert stats.packets == 1 and stats.checksum_errors == 0
    assert f.decode_packet(packets[0]).fields == tuple(values)


@settings(max_examples=100, deadline=None)
@given(st.lists(FILTER_VALUES, min_size=1, max_size=6))
def test_filter_fields_round_trip(values: list[f.DecodedField]) -> None:
    wire = build_packet(f.FILTER_SET, [f.encode_field_data(v) for v in values])
    packets, _ = parse_bytes(wire)
    assert f.decode_packet(packets[0]).fields == tuple(values)


@settings(max_examples=100, deadline=None)
@given(st.integers(0x80, 0xFF), st.integers(0x20, 0x7F), st.binary(max_size=40))
def test_unknown_fields_are_kept_raw(descriptor_set: int, descriptor: int, data: bytes) -> None:
    # 0x20..0x7F is unused in the sets this driver knows, so every field here is unknown.
    wire = build_packet(descriptor_set, [(descriptor, data)])
    record = f.decode_packet(parse_bytes(wire)[0][0])
    assert record.fields == (RawField(descriptor_set, descriptor, data),)


def test_known_descriptor_of_wrong_size_is_kept_raw() -> None:
    record = f.decode_packet(parse_bytes(build_packet(0x80, [(0x04, b"\x00" * 8)]))[0][0])
    assert record.fields == (RawField(0x80, 0x04, b"\x00" * 8),)


def test_level_still_sensor_gives_plus_g_up_in_rep103() -> None:
    record = f.MipRecord(0x80, (f.ReferenceTime(5), f.ScaledAccel((0.0, 0.0, -1.0)), f.ScaledGyro((0.1, 0.2, 0.3))))
    sample = to_imu_sample(record)
    assert sample is not None
    assert sample.stamp_ns == 5
    assert sample.linear_acceleration_m_s2 == pytest.approx((0.0, 0.0, 9.80665))
    # FRD -> FLU: roll rate keeps its sign, pitch and yaw rates flip.
    assert sample.angular_velocity_rad_s == pytest.approx((0.1, -0.2, -0.3))


def test_sample_needs_accel_gyro_and_a_time() -> None:
    accel, gyro = f.ScaledAccel((0.0, 0.0, -1.0)), f.ScaledGyro((0.0, 0.0, 0.0))
    assert to_imu_sample(f.MipRecord(0x80, (accel, gyro))) is None
    assert to_imu_sample(f.MipRecord(0x80, (accel, gyro)), fallback_stamp_ns=7) is not None
    assert to_imu_sample(f.MipRecord(0x80, (f.ReferenceTime(1), accel))) is None


def test_attitude_is_re_expressed_in_enu_flu() -> None:
    # Level and facing north in NED/FRD is, in ENU/FLU, a yaw of +90 degrees (x points along ENU y).
    half = math.sqrt(0.5)
    assert quat_ned_frd_to_enu_flu((1.0, 0.0, 0.0, 0.0)) == pytest.approx((half, 0.0, 0.0, half))
    # Facing east (NED yaw +90) is ENU yaw 0.
    assert quat_ned_frd_to_enu_flu((half, 0.0, 0.0, half)) == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)
