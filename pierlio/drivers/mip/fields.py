"""Decoders and encoders for the MIP data fields this project uses (big-endian, as on the wire).

Descriptor numbers follow MicroStrain's published definitions (mip_sdk ``data_sensor``, ``data_filter``,
``data_shared``). Units are the device's own (g, rad/s, gauss); conversion to SI happens once, in ``imu.py``.
A field that is unknown, or known but of the wrong size, is kept as a :class:`RawField`, never dropped.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from pierlio.drivers.mip.packet import MipPacket, RawField

SENSOR_SET = 0x80
FILTER_SET = 0x82
FIRST_DATA_SET = 0x80  # descriptor sets below this are command sets
FIRST_SHARED_DESCRIPTOR = 0xD0  # 0xD0..0xFF mean the same thing in every data set

_F3 = struct.Struct(">3f")
_F4 = struct.Struct(">4f")
_F3H = struct.Struct(">3fH")
_F4H = struct.Struct(">4fH")
_DHH = struct.Struct(">dHH")
_HHH = struct.Struct(">3H")
_Q = struct.Struct(">Q")
_I = struct.Struct(">I")
_BB = struct.Struct(">BB")

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


def _v3(values: tuple[Any, ...]) -> Vec3:
    return (float(values[0]), float(values[1]), float(values[2]))


def _v4(values: tuple[Any, ...]) -> Vec4:
    return (float(values[0]), float(values[1]), float(values[2]), float(values[3]))


@dataclass(frozen=True, slots=True)
class ScaledAccel:
    """0x80/0x04: specific force in the sensor frame, in g."""

    xyz_g: Vec3

    def to_data(self) -> bytes:
        return _F3.pack(*self.xyz_g)


@dataclass(frozen=True, slots=True)
class ScaledGyro:
    """0x80/0x05: angular rate in the sensor frame, rad/s."""

    xyz_rad_s: Vec3

    def to_data(self) -> bytes:
        return _F3.pack(*self.xyz_rad_s)


@dataclass(frozen=True, slots=True)
class ScaledMag:
    """0x80/0x06: magnetic field in the sensor frame, gauss."""

    xyz_gauss: Vec3

    def to_data(self) -> bytes:
        return _F3.pack(*self.xyz_gauss)


@dataclass(frozen=True, slots=True)
class DeltaTheta:
    """0x80/0x07: coning-compensated angle increment since the last output, rad."""

    xyz_rad: Vec3

    def to_data(self) -> bytes:
        return _F3.pack(*self.xyz_rad)


@dataclass(frozen=True, slots=True)
class DeltaVelocity:
    """0x80/0x08: sculling-compensated velocity increment since the last output, g*s."""

    xyz_g_s: Vec3

    def to_data(self) -> bytes:
        return _F3.pack(*self.xyz_g_s)


@dataclass(frozen=True, slots=True)
class CompQuaternion:
    """0x80/0x0A: complementary-filter attitude of the sensor frame in NED, scalar first."""

    quat_wxyz: Vec4

    def to_data(self) -> bytes:
        return _F4.pack(*self.quat_wxyz)


@dataclass(frozen=True, slots=True)
class CompEulerAngles:
    """0x80/0x0C: complementary-filter roll, pitch, yaw (rad), sensor frame relative to NED."""

    roll_pitch_yaw_rad: Vec3

    def to_data(self) -> bytes:
        return _F3.pack(*self.roll_pitch_yaw_rad)


@dataclass(frozen=True, slots=True)
class InternalTimestamp:
    """0x80/0x0E: the device's free-running tick counter."""

    ticks: int

    def to_data(self) -> bytes:
        return _I.pack(self.ticks)


@dataclass(frozen=True, slots=True)
class GpsTimestamp:
    """0x80/0x12: GPS time of week (s), week number, valid flags."""

    tow_s: float
    week: int
    valid_flags: int

    def to_data(self) -> bytes:
        return _DHH.pack(self.tow_s, self.week, self.valid_flags)


@dataclass(frozen=True, slots=True)
class FilterQuaternion:
    """0x82/0x03: estimation-filter attitude (sensor in NED, scalar first) and its valid flag."""

    quat_wxyz: Vec4
    valid_flags: int

    def to_data(self) -> bytes:
        return _F4H.pack(*self.quat_wxyz, self.valid_flags)


@dataclass(frozen=True, slots=True)
class FilterEulerAngles:
    """0x82/0x05: estimation-filter roll, pitch, yaw (rad) and valid flag."""

    roll_pitch_yaw_rad: Vec3
    valid_flags: int

    def to_data(self) -> bytes:
        return _F3H.pack(*self.roll_pitch_yaw_rad, self.valid_flags)


@dataclass(frozen=True, slots=True)
class FilterStatus:
    """0x82/0x10: filter state, dynamics mode and status flags (device-specific bit meanings)."""

    filter_state: int
    dynamics_mode: int
    status_flags: int

    def to_data(self) -> bytes:
        return _HHH.pack(self.filter_state, self.dynamics_mode, self.status_flags)


@dataclass(frozen=True, slots=True)
class ReferenceTime:
    """Shared 0xD5: the device's reference clock at the sample, ns since its power-up."""

    stamp_ns: int

    def to_data(self) -> bytes:
        return _Q.pack(self.stamp_ns)


@dataclass(frozen=True, slots=True)
class ReferenceTimeDelta:
    """Shared 0xD6: reference-clock time since the previous packet of this descriptor set, ns."""

    dt_ns: int

    def to_data(self) -> bytes:
        return _Q.pack(self.dt_ns)


@dataclass(frozen=True, slots=True)
class Ack:
    """0xF1 in a command set's reply: the command descriptor it answers and the device's error code."""

    command: int
    error_code: int

    def to_data(self) -> bytes:
        return _BB.pack(self.command, self.error_code)


DecodedField = (
    ScaledAccel
    | ScaledGyro
    | ScaledMag
    | DeltaTheta
    | DeltaVelocity
    | CompQuaternion
    | CompEulerAngles
    | InternalTimestamp
    | GpsTimestamp
    | FilterQuaternion
    | FilterEulerAngles
    | FilterStatus
    | ReferenceTime
    | ReferenceTimeDelta
    | Ack
    | RawField
)

# (descriptor set or None for "any data set", descriptor) -> (data length, decoder)
_Decoder = Callable[[bytes], DecodedField]
_SHARED = None
_TABLE: dict[tuple[int | None, int], tuple[int, _Decoder]] = {
    (SENSOR_SET, 0x04): (12, lambda d: ScaledAccel(_v3(_F3.unpack(d)))),
    (SENSOR_SET, 0x05): (12, lambda d: ScaledGyro(_v3(_F3.unpack(d)))),
    (SENSOR_SET, 0x06): (12, lambda d: ScaledMag(_v3(_F3.unpack(d)))),
    (SENSOR_SET, 0x07): (12, lambda d: DeltaTheta(_v3(_F3.unpack(d)))),
    (SENSOR_SET, 0x08): (12, lambda d: DeltaVelocity(_v3(_F3.unpack(d)))),
    (SENSOR_SET, 0x0A): (16, lambda d: CompQuaternion(_v4(_F4.unpack(d)))),
    (SENSOR_SET, 0x0C): (12, lambda d: CompEulerAngles(_v3(_F3.unpack(d)))),
    (SENSOR_SET, 0x0E): (4, lambda d: InternalTimestamp(_I.unpack(d)[0])),
    (SENSOR_SET, 0x12): (12, lambda d: GpsTimestamp(*_DHH.unpack(d))),
    (FILTER_SET, 0x03): (18, lambda d: FilterQuaternion(_v4(_F4H.unpack(d)[:4]), _F4H.unpack(d)[4])),
    (FILTER_SET, 0x05): (14, lambda d: FilterEulerAngles(_v3(_F3H.unpack(d)[:3]), _F3H.unpack(d)[3])),
    (FILTER_SET, 0x10): (6, lambda d: FilterStatus(*_HHH.unpack(d))),
    (_SHARED, 0xD5): (8, lambda d: ReferenceTime(_Q.unpack(d)[0])),
    (_SHARED, 0xD6): (8, lambda d: ReferenceTimeDelta(_Q.unpack(d)[0])),
}
ACK_DESCRIPTOR = 0xF1

# The inverse, for encoders: which descriptor each decoded type is sent under.
DESCRIPTOR_OF: dict[type[Any], int] = {
    ScaledAccel: 0x04,
    ScaledGyro: 0x05,
    ScaledMag: 0x06,
    DeltaTheta: 0x07,
    DeltaVelocity: 0x08,
    CompQuaternion: 0x0A,
    CompEulerAngles: 0x0C,
    InternalTimestamp: 0x0E,
    GpsTimestamp: 0x12,
    FilterQuaternion: 0x03,
    FilterEulerAngles: 0x05,
    FilterStatus: 0x10,
    ReferenceTime: 0xD5,
    ReferenceTimeDelta: 0xD6,
    Ack: ACK_DESCRIPTOR,
}


def decode_field(raw: RawField) -> DecodedField:
    """The typed value of one field, or the raw field itself when it is unknown or of the wrong size."""
    if raw.descriptor_set < FIRST_DATA_SET:
        if raw.descriptor == ACK_DESCRIPTOR and len(raw.data) == _BB.size:
            return Ack(*_BB.unpack(raw.data))
        return raw
    key_set = _SHARED if raw.descriptor >= FIRST_SHARED_DESCRIPTOR else raw.descriptor_set
    entry = _TABLE.get((key_set, raw.descriptor))
    if entry is None or entry[0] != len(raw.data):
        return raw
    return entry[1](raw.data)


def encode_field_data(value: DecodedField) -> tuple[int, bytes]:
    """(descriptor, data) of a decoded value, ready for :func:`pierlio.drivers.mip.packet.build_packet`."""
    if isinstance(value, RawField):
        return value.descriptor, value.data
    return DESCRIPTOR_OF[type(value)], value.to_data()


@dataclass(frozen=True, slots=True)
class MipRecord:
    """A packet with its fields decoded, in wire order."""

    descriptor_set: int
    fields: tuple[DecodedField, ...]
    offset: int = 0


def decode_packet(packet: MipPacket) -> MipRecord:
    return MipRecord(packet.descriptor_set, tuple(decode_field(f) for f in packet.fields), packet.offset)


T = TypeVar("T")


def first_of(record: MipRecord, kind: type[T]) -> T | None:
    """The first field of a given type in a record, if any."""
    for value in record.fields:
        if isinstance(value, kind):
            return value
    return None
