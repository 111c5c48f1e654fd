"""One text row per epoch fix, for CSV export: fixed columns, printed to the precision the source carries.

Latitude and longitude get 9 decimals (NAV-HPPOSLLH's 1e-9 deg), heights 4 (its 0.1 mm); the covariance
columns are empty when the epoch had no valid NAV-COV, so a reader can tell measured from derived.
"""

from __future__ import annotations

from datetime import datetime, timezone

from pierlio.drivers.ubx.decode import CARR_SOLN_NAMES, UbxFix

COLUMNS = (
    "time_utc",
    "itow_ms",
    "lat_deg",
    "lon_deg",
    "height_m",
    "quality",
    "fix_type",
    "gnss_fix_ok",
    "carr_soln",
    "num_sv",
    "sats_used",
    "mean_cno_dbhz",
    "h_acc_m",
    "v_acc_m",
    "cov_ee_m2",
    "cov_en_m2",
    "cov_eu_m2",
    "cov_nn_m2",
    "cov_nu_m2",
    "cov_uu_m2",
)


def iso8601_ms(utc_ns: int) -> str:
    """``YYYY-MM-DDTHH:MM:SS.mmmZ``, rounded to the nearest millisecond (half up)."""
    total_ms = (utc_ns + 500_000) // 1_000_000
    seconds, ms = divmod(total_ms, 1000)
    stamp = datetime.fromtimestamp(seconds, tz=timezone.utc)
    return f"{stamp:%Y-%m-%dT%H:%M:%S}.{ms:03d}Z"


def _opt(value: float | int | None, fmt: str) -> str:
    return "" if value is None else format(value, fmt)


def fix_row(ufix: UbxFix) -> dict[str, str]:
    """The CSV row of one epoch's fix, keyed by ``COLUMNS``."""
    fix = ufix.fix
    cov = fix.cov_enu_m2
    measured = ufix.cov_source == "NAV-COV"
    row = {
        "time_utc": "" if fix.time_utc_ns is None else iso8601_ms(fix.time_utc_ns),
        "itow_ms": str(ufix.itow_ms),
        "lat_deg": f"{fix.lat_deg:.9f}",
        "lon_deg": f"{fix.lon_deg:.9f}",
        "height_m": f"{fix.height_m:.4f}",
        "quality": fix.quality.name.lower(),
        "fix_type": str(ufix.fix_type),
        "gnss_fix_ok": str(int(ufix.gnss_fix_ok)),
        "carr_soln": CARR_SOLN_NAMES[ufix.carr_soln] if 0 <= ufix.carr_soln < 3 else str(ufix.carr_soln),
        "num_sv": str(fix.num_sv),
        "sats_used": _opt(ufix.sats_used, "d"),
        "mean_cno_dbhz": _opt(ufix.mean_cno_used_dbhz, ".1f"),
        "h_acc_m": _opt(fix.h_acc_m, ".4f"),
        "v_acc_m": _opt(fix.v_acc_m, ".4f"),
    }
    pairs = {"ee": (0, 0), "en": (0, 1), "eu": (0, 2), "nn": (1, 1), "nu": (1, 2), "uu": (2, 2)}
    for name, (r, c) in pairs.items():
        row[f"cov_{name}_m2"] = f"{cov[r][c]:.6g}" if measured else ""
    return row
