"""Encoding a known solution as the UBX burst a ZED-F9P would send for it (built with pyubx2).

The emulator streams these; tests decode them back. Positions are integers in the receiver's own units
(1e-9 deg, 0.1 mm) so that the encoded value is exact and a round trip can be compared for equality.
"""

from __future__ import annotations

import calendar
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone

from pyubx2 import GET, UBXMessage

# GPS time is ahead of UTC by the leap seconds since 1980 (18 s since 2017).
GPS_EPOCH_UNIX_S = 315_964_800
LEAP_SECONDS = 18


@dataclass(frozen=True, slots=True)
class SolutionTruth:
    """One epoch's solution in receiver units; ``utc_ns`` is exact to the nanosecond (whole ms here)."""

    utc_ns: int
    lat_e9: int  # 1e-9 deg
    lon_e9: int
    height_e4: int  # 0.1 mm, ellipsoidal
    fix_type: int = 3
    carr_soln: int = 2
    diff_soln: bool = True
    gnss_fix_ok: bool = True
    num_sv: int = 24
    h_acc_mm: int = 14
    v_acc_mm: int = 21
    cov_ned_m2: tuple[float, float, float, float, float, float] = (2e-4, 1e-5, 0.0, 3e-4, -2e-5, 6e-4)

    @property
    def itow_ms(self) -> int:
        gps_ms = (self.utc_ns // 1_000_000) - GPS_EPOCH_UNIX_S * 1000 + LEAP_SECONDS * 1000
        return gps_ms % (7 * 86_400_000)


def boat_track(index: int, period_ms: int, start_utc_ns: int = 1_700_000_000_000_000_000) -> SolutionTruth:
    """A boat drifting north-east at about 0.3 m/s near a pier (used when no truth is given)."""
    return SolutionTruth(
        utc_ns=start_utc_ns + index * period_ms * 1_000_000,
        lat_e9=-33_858_000_000 + index * 27 * period_ms // 10,
        lon_e9=151_214_000_000 + index * 33 * period_ms // 10,
        height_e4=254_321 + (index % 7) * 13,
        num_sv=20 + index % 5,
    )


def _split(value: int, base: int) -> tuple[int, int]:
    """Standard and high-precision parts as u-blox splits them: HP has the same sign and abs(hp) < base."""
    std = abs(value) // base * (1 if value >= 0 else -1)
    return std, value - std * base


def _pvt(t: SolutionTruth) -> UBXMessage:
    moment = datetime.fromtimestamp(t.utc_ns // 1_000_000_000, tz=timezone.utc)
    height_mm = round(t.height_e4 / 10)
    return UBXMessage(
        "NAV", "NAV-PVT", GET, iTOW=t.itow_ms,
        year=moment.year, month=moment.month, day=moment.day,
        hour=moment.hour, min=moment.minute, second=moment.second, nano=t.utc_ns % 1_000_000_000,
        validDate=1, validTime=1, fullyResolved=1, fixType=t.fix_type, gnssFixOk=int(t.gnss_fix_ok),
        diffSoln=int(t.diff_soln), carrSoln=t.carr_soln, numSV=t.num_sv,
        lat=_scaled(round(t.lat_e9 / 100), 1e-7), lon=_scaled(round(t.lon_e9 / 100), 1e-7),
        height=height_mm, hMSL=height_mm - 21_000, hAcc=t.h_acc_mm, vAcc=t.v_acc_mm,
    )  # fmt: skip


def _hpposllh(t: SolutionTruth) -> UBXMessage:
    lat, lat_hp = _split(t.lat_e9, 100)
    lon, lon_hp = _split(t.lon_e9, 100)
    h, h_hp = _split(t.height_e4, 10)
    return UBXMessage(
        "NAV", "NAV-HPPOSLLH", GET, iTOW=t.itow_ms,
        lat=_scaled(lat, 1e-7), _HPlat=_scaled(lat_hp, 1e-9),
        lon=_scaled(lon, 1e-7), _HPlon=_scaled(lon_hp, 1e-9),
        height=h, _HPheight=_scaled(h_hp, 0.1), hMSL=h - 21_000,
        hAcc=_scaled(t.h_acc_mm * 10, 0.1), vAcc=_scaled(t.v_acc_mm * 10, 0.1),
    )  # fmt: skip


def _scaled(units: int, scale: float) -> float:
    """A value pyubx2 will encode as exactly ``units``: it truncates value/scale, so aim half a unit out."""
    return (units + 0.5 * ((units > 0) - (units < 0))) * scale


def _cov(t: SolutionTruth) -> UBXMessage:
    nn, ne, nd, ee, ed, dd = t.cov_ned_m2
    return UBXMessage(
        "NAV", "NAV-COV", GET, iTOW=t.itow_ms, posCovValid=1,
        posCovNN=nn, posCovNE=ne, posCovND=nd, posCovEE=ee, posCovED=ed, posCovDD=dd,
    )  # fmt: skip


def _sat(t: SolutionTruth) -> UBXMessage:
    count = t.num_sv + 4  # a few tracked but unused, as a real sky always has
    fields: dict[str, int] = {}
    for k in range(1, count + 1):
        fields.update({f"gnssId_{k:02d}": 0, f"svId_{k:02d}": k, f"cno_{k:02d}": 30 + k % 15})
        fields[f"svUsed_{k:02d}"] = int(k <= t.num_sv)
    return UBXMessage("NAV", "NAV-SAT", GET, iTOW=t.itow_ms, numSvs=count, **fields)


_BUILDERS = {"NAV-PVT": _pvt, "NAV-HPPOSLLH": _hpposllh, "NAV-COV": _cov, "NAV-SAT": _sat}


def epoch_burst(truth: SolutionTruth, rates: Mapping[str, int], index: int = 0) -> bytes:
    """The bytes of one epoch: each enabled message whose rate divides ``index``, then NAV-EOE if enabled."""
    out = bytearray()
    for name, build in _BUILDERS.items():
        rate = rates.get(name, 0)
        if rate > 0 and index % rate == 0:
            out += build(truth).serialize()
    if rates.get("NAV-EOE", 0) > 0:
        out += UBXMessage("NAV", "NAV-EOE", GET, iTOW=truth.itow_ms).serialize()
    return bytes(out)


def utc_ns_of(year: int, month: int, day: int, hour: int = 0, minute: int = 0, second: int = 0) -> int:
    """UTC calendar time to integer nanoseconds since the Unix epoch."""
    return calendar.timegm((year, month, day, hour, minute, second, 0, 0, 0)) * 1_000_000_000
