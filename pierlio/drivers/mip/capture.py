"""Decoding a recorded MIP byte stream into a table: one row per good packet, blank where a field is absent.

Vectors are given in the project's frame (REP-103 body: x forward, y left, z up) and SI units; the Euler
angles stay as the device reports them (roll, pitch, yaw of the sensor relative to NED), as their names say.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pierlio.core.errors import RecordingError
from pierlio.drivers.mip.fields import (
    CompEulerAngles,
    CompQuaternion,
    DeltaTheta,
    DeltaVelocity,
    FilterEulerAngles,
    FilterQuaternion,
    FilterStatus,
    GpsTimestamp,
    MipRecord,
    ScaledAccel,
    ScaledGyro,
    ScaledMag,
    decode_packet,
    first_of,
)
from pierlio.drivers.mip.imu import (
    STANDARD_GRAVITY_M_S2,
    frd_to_flu,
    quat_ned_frd_to_enu_flu,
    record_stamp_ns,
)
from pierlio.drivers.mip.packet import RawField
from pierlio.drivers.mip.parser import ParserStats, parse_bytes


def _xyz(prefix: str, unit: str) -> list[str]:
    return [f"{prefix}_{axis}_{unit}" for axis in "xyz"]


COLUMNS: tuple[str, ...] = (
    "offset",
    "stamp_ns",
    "descriptor_set",
    *_xyz("accel", "m_s2"),
    *_xyz("gyro", "rad_s"),
    *_xyz("mag", "gauss"),
    *_xyz("delta_theta", "rad"),
    *_xyz("delta_velocity", "m_s"),
    "quat_enu_flu_w",
    "quat_enu_flu_x",
    "quat_enu_flu_y",
    "quat_enu_flu_z",
    "roll_ned_rad",
    "pitch_ned_rad",
    "yaw_ned_rad",
    "filter_state",
    "filter_status_flags",
    "gps_week",
    "gps_tow_s",
    "unknown_fields",
)


@dataclass(frozen=True, slots=True)
class CaptureDecode:
    """A decoded stream: every good packet's record and what the parser had to throw away."""

    records: tuple[MipRecord, ...]
    stats: ParserStats

    def rows(self) -> Iterator[dict[str, str]]:
        for record in self.records:
            yield record_row(record)


def decode_capture(data: bytes) -> CaptureDecode:
    packets, stats = parse_bytes(data)
    return CaptureDecode(tuple(decode_packet(p) for p in packets), stats)


def read_capture(path: Path) -> CaptureDecode:
    """Decode a file; unreadable files and files without a single good packet are RecordingErrors."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err
    result = decode_capture(data)
    if not result.records:
        raise RecordingError(
            f"{path}: no valid MIP packet in {len(data)} bytes "
            f"({result.stats.checksum_errors} checksum errors, {result.stats.stray_bytes} stray bytes)"
        )
    return result


def _put(row: dict[str, str], names: list[str] | tuple[str, ...], values: tuple[float, ...]) -> None:
    for name, value in zip(names, values, strict=True):
        row[name] = repr(value)


def record_row(record: MipRecord) -> dict[str, str]:
    """One CSV row; every column is present, empty when the packet lacks that field."""
    row = dict.fromkeys(COLUMNS, "")
    row["offset"] = str(record.offset)
    row["descriptor_set"] = f"0x{record.descriptor_set:02X}"
    stamp = record_stamp_ns(record)
    row["stamp_ns"] = "" if stamp is None else str(stamp)
    if (accel := first_of(record, ScaledAccel)) is not None:
        _put(row, _xyz("accel", "m_s2"), frd_to_flu(accel.xyz_g, STANDARD_GRAVITY_M_S2))
    if (gyro := first_of(record, ScaledGyro)) is not None:
        _put(row, _xyz("gyro", "rad_s"), frd_to_flu(gyro.xyz_rad_s))
    if (mag := first_of(record, ScaledMag)) is not None:
        _put(row, _xyz("mag", "gauss"), frd_to_flu(mag.xyz_gauss))
    if (dtheta := first_of(record, DeltaTheta)) is not None:
        _put(row, _xyz("delta_theta", "rad"), frd_to_flu(dtheta.xyz_rad))
    if (dvel := first_of(record, DeltaVelocity)) is not None:
        _put(row, _xyz("delta_velocity", "m_s"), frd_to_flu(dvel.xyz_g_s, STANDARD_GRAVITY_M_S2))
    if (quat := first_of(record, CompQuaternion) or first_of(record, FilterQuaternion)) is not None:
        names = ("quat_enu_flu_w", "quat_enu_flu_x", "quat_enu_flu_y", "quat_enu_flu_z")
        _put(row, names, quat_ned_frd_to_enu_flu(quat.quat_wxyz))
    if (euler := first_of(record, CompEulerAngles) or first_of(record, FilterEulerAngles)) is not None:
        _put(row, ("roll_ned_rad", "pitch_ned_rad", "yaw_ned_rad"), euler.roll_pitch_yaw_rad)
    if (status := first_of(record, FilterStatus)) is not None:
        row["filter_state"] = str(status.filter_state)
        row["filter_status_flags"] = f"0x{status.status_flags:04X}"
    if (gps := first_of(record, GpsTimestamp)) is not None:
        row["gps_week"] = str(gps.week)
        row["gps_tow_s"] = repr(gps.tow_s)
    unknown = [f"0x{f.descriptor:02X}" for f in record.fields if isinstance(f, RawField)]
    row["unknown_fields"] = " ".join(unknown)
    return row
