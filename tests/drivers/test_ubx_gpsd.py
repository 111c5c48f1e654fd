"""The two real ZED-F9P streams, decoded here and by gpsd (its .expected.chk regression output).

What gpsd does, read off its output, and how the comparison stays honest:
- gpsd's TPV lat/lon carry 9 decimals and equal NAV-HPPOSLLH when the stream has it (NAV-PVT only has
  7), so latitude and longitude must agree to every digit gpsd prints.
- gpsd's altHAE/altMSL are NAV-PVT's millimetre heights even when HPPOSLLH is present (29.3380 where
  HPPOSLLH says 29.3384). Our height is HPPOSLLH's 0.1 mm value, so it must agree with gpsd to the
  half millimetre that rounding the same solution to whole millimetres allows; without HPPOSLLH exactly.
- gpsd emits no TPV for the first epoch of either stream (it is still identifying the device), so our
  epochs after the first must pair one to one with its TPVs, time for time.
- TPV ``mode`` is the fix dimension (3 = 3-D); ``status`` is absent for a plain fix, 2 for DGNSS,
  3 for RTK fixed, 4 for RTK float.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from pierlio.drivers.types import FixQuality
from pierlio.drivers.ubx.fixes import UbxDecodeResult, decode_ubx_bytes
from pierlio.drivers.ubx.table import iso8601_ms

STREAMS = ("ublox-zed-f9p-hp", "ublox-zed-f9p-rtk")
GPSD_STATUS = {1: FixQuality.SINGLE, 2: FixQuality.DGNSS, 3: FixQuality.RTK_FIXED, 4: FixQuality.RTK_FLOAT}


def gpsd_objects(chk: Path, cls: str) -> list[dict[str, Any]]:
    """The JSON objects of one class, skipping the '#' header and the NMEA gpsd generated."""
    objects = []
    for line in chk.read_text(encoding="utf-8").splitlines():
        if line.startswith("{"):
            obj = json.loads(line)
            if obj.get("class") == cls:
                objects.append(obj)
    return objects


def decode(shared_data: Path, name: str) -> UbxDecodeResult:
    return decode_ubx_bytes((shared_data / "ublox" / f"{name}.ubx").read_bytes())


@pytest.mark.parametrize("name", STREAMS)
def test_every_gpsd_epoch_agrees(shared_data: Path, name: str) -> None:
    result = decode(shared_data, name)
    tpvs = gpsd_objects(shared_data / "ublox" / f"{name}.expected.chk", "TPV")
    assert len(tpvs) >= 9
    assert len(result.fixes) == len(tpvs) + 1
    first = result.fixes[0].fix.time_utc_ns
    assert first is not None
    assert iso8601_ms(first + 1_000_000_000) == tpvs[0]["time"]
    for ufix, tpv in zip(result.fixes[1:], tpvs, strict=True):
        fix = ufix.fix
        assert fix.time_utc_ns is not None
        assert iso8601_ms(fix.time_utc_ns) == tpv["time"]
        assert f"{fix.lat_deg:.9f}" == f"{tpv['lat']:.9f}"
        assert f"{fix.lon_deg:.9f}" == f"{tpv['lon']:.9f}"
        if ufix.position_source == "NAV-HPPOSLLH":
            assert abs(fix.height_m - tpv["altHAE"]) <= 0.0005 + 1e-9
        else:
            assert f"{fix.height_m:.4f}" == f"{tpv['altHAE']:.4f}"
        assert tpv["mode"] == (3 if ufix.fix_type in (3, 4) else ufix.fix_type)
        assert fix.quality == GPSD_STATUS[tpv.get("status", 1)]


def test_position_sources_and_counts(shared_data: Path) -> None:
    hp, rtk = (decode(shared_data, name) for name in STREAMS)
    assert {f.position_source for f in hp.fixes} == {"NAV-HPPOSLLH"}
    assert {f.position_source for f in rtk.fixes} == {"NAV-PVT"}
    # 293 and 70 messages, no corruption; each file ends with one newline byte gpsd's test harness adds.
    assert (hp.stats.ubx_messages, hp.stats.checksum_errors, hp.stats.stray_bytes) == (293, 0, 1)
    assert (rtk.stats.ubx_messages, rtk.stats.checksum_errors, rtk.stats.stray_bytes) == (70, 0, 1)
    assert (hp.epochs, rtk.epochs) == (29, 10)


@pytest.mark.parametrize("name", STREAMS)
def test_satellites_used_agree_with_gpsd_sky(shared_data: Path, name: str) -> None:
    result = decode(shared_data, name)
    sky = {
        o["time"]: o["uSat"]
        for o in gpsd_objects(shared_data / "ublox" / f"{name}.expected.chk", "SKY")
        if "uSat" in o and "time" in o
    }
    with_sat = [f for f in result.fixes if f.sats_used is not None]
    assert len(with_sat) == len(sky) > 0
    for ufix in with_sat:
        assert ufix.fix.time_utc_ns is not None
        assert ufix.sats_used == sky[iso8601_ms(ufix.fix.time_utc_ns)]
        assert ufix.mean_cno_used_dbhz is not None and 10.0 < ufix.mean_cno_used_dbhz < 60.0


def test_real_accuracy_becomes_covariance(shared_data: Path) -> None:
    rtk = decode(shared_data, "ublox-zed-f9p-rtk")
    fix = rtk.fixes[0].fix
    # NAV-PVT of the first epoch: hAcc 323 mm, vAcc 545 mm; no NAV-COV in this stream.
    assert (fix.h_acc_m, fix.v_acc_m) == (0.323, 0.545)
    assert rtk.fixes[0].cov_source == "hAcc/vAcc"
    assert fix.cov_enu_m2[0][0] == pytest.approx(0.323**2)
    assert fix.cov_enu_m2[2][2] == pytest.approx(0.545**2)
    assert fix.cov_enu_m2[0][1] == 0.0
