"""Mapping one UBX navigation epoch (pyubx2 messages) onto the project's GnssFix.

Sources, in order of preference:
- position: NAV-HPPOSLLH (0.1 mm, 1e-9 deg) unless it flags itself invalid, else NAV-PVT (1 mm, 1e-7 deg);
- quality: NAV-PVT's fixType, gnssFixOk, diffSoln and carrSoln;
- covariance: NAV-COV's position block (NED, m^2) rotated to ENU when it says it is valid, else a diagonal
  built from hAcc/vAcc (see ``accuracy_covariance_enu``);
- satellites: NAV-PVT's numSV; NAV-SAT's svUsed count and mean C/N0 ride along when the epoch has it.
"""

from __future__ import annotations

import calendar
from dataclasses import dataclass
from typing import Any

import numpy as np

from pierlio.core.timebase import NS_PER_S
from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.drivers.ubx.epochs import UbxEpoch

Cov3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]

# u-blox fixType values (NAV-PVT): 0 none, 1 dead reckoning only, 2 2-D, 3 3-D, 4 GNSS + DR, 5 time only.
_GNSS_FIX_TYPES = (2, 3, 4)
CARR_SOLN_NAMES = ("none", "float", "fixed")
# NED -> ENU: swap north and east, negate down. C_enu = P C_ned P^T.
_P_ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True, slots=True)
class UbxFix:
    """A GnssFix plus the u-blox specifics it was classified from (kept for tables and gating)."""

    fix: GnssFix
    itow_ms: int
    fix_type: int
    gnss_fix_ok: bool
    diff_soln: bool
    carr_soln: int  # 0 none, 1 float, 2 fixed
    position_source: str  # "NAV-HPPOSLLH" or "NAV-PVT"
    cov_source: str  # "NAV-COV" or "hAcc/vAcc"
    sats_used: int | None = None  # from NAV-SAT, when the epoch carried it
    mean_cno_used_dbhz: float | None = None


def classify(fix_type: int, gnss_fix_ok: bool, diff_soln: bool, carr_soln: int) -> FixQuality:
    """The quality ladder: a fix the receiver itself does not vouch for (gnssFixOk = 0) is no fix."""
    if fix_type not in _GNSS_FIX_TYPES or not gnss_fix_ok:
        return FixQuality.NO_FIX
    if carr_soln == 2:
        return FixQuality.RTK_FIXED
    if carr_soln == 1:
        return FixQuality.RTK_FLOAT
    return FixQuality.DGNSS if diff_soln else FixQuality.SINGLE


def pvt_time_utc_ns(pvt: Any) -> int | None:
    """UTC of the solution from NAV-PVT date, time and (signed) nano; None unless date and time are valid."""
    if not (pvt.validDate and pvt.validTime):
        return None
    if not (1 <= pvt.month <= 12 and 1 <= pvt.day <= 31 and pvt.hour < 24 and pvt.min < 60 and pvt.second <= 60):
        return None
    # timegm (unlike datetime) accepts second = 60, the leap second, and rolls it into the next minute.
    seconds = calendar.timegm((pvt.year, pvt.month, pvt.day, pvt.hour, pvt.min, pvt.second, 0, 0, 0))
    return int(seconds) * NS_PER_S + int(pvt.nano)


def cov_ned_to_enu(nn: float, ne: float, nd: float, ee: float, ed: float, dd: float) -> Cov3:
    """Rotate a symmetric NED covariance (m^2) into ENU."""
    c_ned = np.array([[nn, ne, nd], [ne, ee, ed], [nd, ed, dd]], dtype=np.float64)
    c_enu = _P_ENU_FROM_NED @ c_ned @ _P_ENU_FROM_NED.T
    return _as_cov3(c_enu)


def accuracy_covariance_enu(h_acc_m: float, v_acc_m: float) -> Cov3:
    """Diagonal ENU covariance from the receiver's accuracy estimates.

    hAcc is a horizontal (2-D) figure; using it whole on each of east and north (rather than hAcc/sqrt2)
    is deliberately conservative, the convention of the common ROS u-blox drivers.
    """
    return _as_cov3(np.diag([h_acc_m**2, h_acc_m**2, v_acc_m**2]))


def _as_cov3(c: np.ndarray[Any, np.dtype[np.float64]]) -> Cov3:
    rows = [tuple(float(v) for v in row) for row in c]
    return (
        (rows[0][0], rows[0][1], rows[0][2]),
        (rows[1][0], rows[1][1], rows[1][2]),
        (rows[2][0], rows[2][1], rows[2][2]),
    )


def _position(epoch: UbxEpoch) -> tuple[float, float, float, str]:
    """lat_deg, lon_deg, height_m (ellipsoidal) and which message they came from."""
    hp = epoch.hpposllh
    if hp is not None and not hp.invalidLlh:
        return float(hp.lat), float(hp.lon), float(hp.height) / 1000.0, "NAV-HPPOSLLH"
    pvt = epoch.pvt
    return float(pvt.lat), float(pvt.lon), float(pvt.height) / 1000.0, "NAV-PVT"


def _covariance(epoch: UbxEpoch, h_acc_m: float, v_acc_m: float) -> tuple[Cov3, str]:
    cov = epoch.cov
    if cov is not None and cov.posCovValid:
        c = cov_ned_to_enu(cov.posCovNN, cov.posCovNE, cov.posCovND, cov.posCovEE, cov.posCovED, cov.posCovDD)
        return c, "NAV-COV"
    return accuracy_covariance_enu(h_acc_m, v_acc_m), "hAcc/vAcc"


def satellites_used(sat: Any) -> tuple[int, float | None]:
    """Count of satellites NAV-SAT marks as used, and their mean C/N0 (dB-Hz)."""
    cnos = [
        float(getattr(sat, f"cno_{k:02d}")) for k in range(1, int(sat.numSvs) + 1) if getattr(sat, f"svUsed_{k:02d}", 0)
    ]
    return len(cnos), (float(np.mean(cnos)) if cnos else None)


def fix_from_epoch(epoch: UbxEpoch) -> UbxFix | None:
    """The epoch's fix, or None when it holds no NAV-PVT (nothing to classify it by).

    ``stamp_ns`` is the receiver's UTC when valid, else the host arrival time, else GPS time of week
    (still monotonic within a week, which is all a recording without a trusted clock can offer).
    """
    pvt = epoch.pvt
    if pvt is None:
        return None
    fix_type, ok, diff, carr = int(pvt.fixType), bool(pvt.gnssFixOk), bool(pvt.diffSoln), int(pvt.carrSoln)
    lat, lon, height, source = _position(epoch)
    h_acc, v_acc = float(pvt.hAcc) / 1000.0, float(pvt.vAcc) / 1000.0
    cov, cov_source = _covariance(epoch, h_acc, v_acc)
    utc_ns = pvt_time_utc_ns(pvt)
    stamp = utc_ns if utc_ns is not None else epoch.rx_stamp_ns
    if stamp is None:
        stamp = epoch.itow_ms * 1_000_000
    used, cno = satellites_used(epoch.sat) if epoch.sat is not None else (None, None)
    fix = GnssFix(
        stamp_ns=stamp,
        lat_deg=lat,
        lon_deg=lon,
        height_m=height,
        quality=classify(fix_type, ok, diff, carr),
        num_sv=int(pvt.numSV),
        cov_enu_m2=cov,
        h_acc_m=h_acc,
        v_acc_m=v_acc,
        time_utc_ns=utc_ns,
    )
    return UbxFix(fix, epoch.itow_ms, fix_type, ok, diff, carr, source, cov_source, used, cno)
