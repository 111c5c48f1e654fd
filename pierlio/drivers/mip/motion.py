"""The motion the emulator reports: a moored boat rolling and pitching in regular waves.

Roll and pitch are sinusoids (wave periods of a few seconds, amplitudes of a few degrees) and the heading
drifts slowly; body rates follow from the Euler-angle rates exactly, and the accelerometer sees gravity
rotated into the sensor frame plus the heave acceleration. All in the device's own frame (FRD, NED) and units.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from pierlio.drivers.mip.fields import (
    FILTER_SET,
    CompEulerAngles,
    CompQuaternion,
    DecodedField,
    DeltaTheta,
    DeltaVelocity,
    FilterEulerAngles,
    FilterQuaternion,
    FilterStatus,
    ReferenceTime,
    ReferenceTimeDelta,
    ScaledAccel,
    ScaledGyro,
    ScaledMag,
    Vec3,
    Vec4,
    encode_field_data,
)

G = 9.80665
_EARTH_FIELD_NED_GAUSS = (0.2, 0.0, 0.45)  # mid-latitude field: north and strongly down


@dataclass(frozen=True, slots=True)
class WaveMotion:
    roll_amp_rad: float = math.radians(4.0)
    roll_period_s: float = 2.0
    pitch_amp_rad: float = math.radians(2.0)
    pitch_period_s: float = 3.0
    heave_amp_m: float = 0.1
    heave_period_s: float = 2.5
    yaw_rate_rad_s: float = 0.02

    def euler(self, t: float) -> tuple[Vec3, Vec3]:
        """(roll, pitch, yaw) and their time derivatives at time ``t`` (s)."""
        wr = 2 * math.pi / self.roll_period_s
        wp = 2 * math.pi / self.pitch_period_s
        angles = (
            self.roll_amp_rad * math.sin(wr * t),
            self.pitch_amp_rad * math.sin(wp * t + 1.0),
            self.yaw_rate_rad_s * t,
        )
        rates = (
            self.roll_amp_rad * wr * math.cos(wr * t),
            self.pitch_amp_rad * wp * math.cos(wp * t + 1.0),
            self.yaw_rate_rad_s,
        )
        return angles, rates

    def body_rates_rad_s(self, t: float) -> Vec3:
        """Angular velocity in the sensor frame from the ZYX Euler rates."""
        (roll, pitch, _), (droll, dpitch, dyaw) = self.euler(t)
        return (
            droll - dyaw * math.sin(pitch),
            dpitch * math.cos(roll) + dyaw * math.cos(pitch) * math.sin(roll),
            -dpitch * math.sin(roll) + dyaw * math.cos(pitch) * math.cos(roll),
        )

    def specific_force_g(self, t: float) -> Vec3:
        """Accelerometer reading (g): minus gravity plus the heave acceleration, in the sensor frame."""
        (roll, pitch, _), _ = self.euler(t)
        wh = 2 * math.pi / self.heave_period_s
        heave_down_m_s2 = -self.heave_amp_m * wh * wh * math.sin(wh * t)
        f_ned = (0.0, 0.0, (heave_down_m_s2 - G) / G)
        return _ned_to_body(f_ned, roll, pitch, self.yaw_at(t))

    def yaw_at(self, t: float) -> float:
        return self.yaw_rate_rad_s * t

    def quat_wxyz(self, t: float) -> Vec4:
        """q_NED_FRD from the ZYX Euler angles (scalar first)."""
        (roll, pitch, yaw), _ = self.euler(t)
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        return (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        )


def _ned_to_body(v: Vec3, roll: float, pitch: float, yaw: float) -> Vec3:
    """R_NED_FRD^T v for the ZYX angles: a NED vector expressed in the sensor frame."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    x = cp * cy * v[0] + cp * sy * v[1] - sp * v[2]
    y = (sr * sp * cy - cr * sy) * v[0] + (sr * sp * sy + cr * cy) * v[1] + sr * cp * v[2]
    z = (cr * sp * cy + sr * sy) * v[0] + (cr * sp * sy - sr * cy) * v[1] + cr * cp * v[2]
    return (x, y, z)


def _value(motion: WaveMotion, data_set: int, descriptor: int, t: float, stamp_ns: int, dt_ns: int) -> DecodedField:
    dt = dt_ns * 1e-9
    (roll, pitch, yaw), _ = motion.euler(t)
    if descriptor == 0xD5:
        return ReferenceTime(stamp_ns)
    if descriptor == 0xD6:
        return ReferenceTimeDelta(dt_ns)
    if data_set == FILTER_SET:
        if descriptor == 0x03:
            return FilterQuaternion(motion.quat_wxyz(t), 1)
        if descriptor == 0x05:
            return FilterEulerAngles((roll, pitch, yaw), 1)
        return FilterStatus(filter_state=2, dynamics_mode=1, status_flags=0)  # 0x10: "running, valid"
    gyro = motion.body_rates_rad_s(t)
    accel = motion.specific_force_g(t)
    table: dict[int, DecodedField] = {
        0x04: ScaledAccel(accel),
        0x05: ScaledGyro(gyro),
        0x06: ScaledMag(_ned_to_body(_EARTH_FIELD_NED_GAUSS, roll, pitch, yaw)),
        0x07: DeltaTheta((gyro[0] * dt, gyro[1] * dt, gyro[2] * dt)),
        0x08: DeltaVelocity((accel[0] * dt, accel[1] * dt, accel[2] * dt)),
        0x0A: CompQuaternion(motion.quat_wxyz(t)),
        0x0C: CompEulerAngles((roll, pitch, yaw)),
    }
    return table[descriptor]


def fields_at(
    motion: WaveMotion, data_set: int, stamp_ns: int, dt_ns: int, descriptors: Iterable[int]
) -> list[tuple[int, bytes]]:
    """Encoded (descriptor, data) pairs for one packet of ``data_set`` at device time ``stamp_ns``.

    Shared time fields go first, as the real device sends them.
    """
    ordered = sorted(descriptors, key=lambda d: (d < 0xD0, d))
    t = stamp_ns * 1e-9
    return [encode_field_data(_value(motion, data_set, d, t, stamp_ns, dt_ns)) for d in ordered]
