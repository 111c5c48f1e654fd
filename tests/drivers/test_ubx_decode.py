"""Epoch grouping and the mapping to GnssFix: quality ladder, covariance frames, time, round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyubx2 import GET, UBXMessage

from pierlio.drivers.types import FixQuality
from pierlio.drivers.ubx.decode import accuracy_covariance_enu, classify, cov_ned_to_enu
from pierlio.drivers.ubx.epochs import group_epochs
from pierlio.drivers.ubx.fixes import UbxFixReader, decode_ubx_bytes
from pierlio.drivers.ubx.stream import read_all
from pierlio.drivers.ubx.synth import SolutionTruth, boat_track, epoch_burst, utc_ns_of
from pierlio.drivers.ubx.table import fix_row, iso8601_ms

ALL = {"NAV-PVT": 1, "NAV-HPPOSLLH": 1, "NAV-COV": 1, "NAV-SAT": 1, "NAV-EOE": 1}


@pytest.mark.parametrize(
    ("fix_type", "ok", "diff", "carr", "expected"),
    [
        (0, True, False, 0, FixQuality.NO_FIX),
        (1, True, False, 0, FixQuality.NO_FIX),  # dead reckoning only is not a GNSS fix
        (5, True, False, 0, FixQuality.NO_FIX),  # time only
        (3, False, True, 2, FixQuality.NO_FIX),  # the receiver does not vouch for it
        (2, True, False, 0, FixQuality.SINGLE),
        (3, True, True, 0, FixQuality.DGNSS),
        (3, True, True, 1, FixQuality.RTK_FLOAT),
        (4, True, True, 2, FixQuality.RTK_FIXED),
    ],
)
def test_quality_ladder(fix_type: int, ok: bool, diff: bool, carr: int, expected: FixQuality) -> None:
    assert classify(fix_type, ok, diff, carr) is expected


def test_ned_to_enu_covariance() -> None:
    c = np.array(cov_ned_to_enu(nn=4.0, ne=0.5, nd=0.2, ee=9.0, ed=-0.3, dd=16.0))
    expected = np.array([[9.0, 0.5, 0.3], [0.5, 4.0, -0.2], [0.3, -0.2, 16.0]])
    np.testing.assert_allclose(c, expected)
    np.testing.assert_allclose(accuracy_covariance_enu(0.02, 0.03), np.diag([4e-4, 4e-4, 9e-4]))


def test_iso_time_rounds_to_the_nearest_millisecond() -> None:
    t = utc_ns_of(2019, 4, 22, 21, 19, 21)
    assert iso8601_ms(t - 128_414) == "2019-04-22T21:19:21.000Z"  # NAV-PVT's nano is signed
    assert iso8601_ms(t + 1_499_999) == "2019-04-22T21:19:21.001Z"
    assert iso8601_ms(t + 1_500_000) == "2019-04-22T21:19:21.002Z"


truths = st.builds(
    SolutionTruth,
    utc_ns=st.integers(utc_ns_of(2020, 1, 1), utc_ns_of(2035, 1, 1)).map(lambda n: n - n % 1_000_000),
    lat_e9=st.integers(-89_999_999_999, 89_999_999_999),
    lon_e9=st.integers(-179_999_999_999, 179_999_999_999),
    height_e4=st.integers(-1_000_000, 90_000_000),
    fix_type=st.sampled_from([0, 2, 3, 4]),
    carr_soln=st.sampled_from([0, 1, 2]),
    diff_soln=st.booleans(),
    gnss_fix_ok=st.booleans(),
    num_sv=st.integers(0, 40),
)


@settings(max_examples=60, deadline=None)
@given(truth=truths)
def test_synthetic_epoch_round_trip(truth: SolutionTruth) -> None:
    result = decode_ubx_bytes(epoch_burst(truth, ALL))
    (ufix,) = result.fixes
    fix = ufix.fix
    assert round(fix.lat_deg * 1e9) == truth.lat_e9
    assert round(fix.lon_deg * 1e9) == truth.lon_e9
    assert round(fix.height_m * 1e4) == truth.height_e4
    assert fix.time_utc_ns == fix.stamp_ns == truth.utc_ns
    assert ufix.itow_ms == truth.itow_ms
    assert fix.quality is classify(truth.fix_type, truth.gnss_fix_ok, truth.diff_soln, truth.carr_soln)
    assert ufix.sats_used == fix.num_sv == truth.num_sv
    assert ufix.cov_source == "NAV-COV"
    nn, ne, nd, ee, ed, dd = truth.cov_ned_m2
    np.testing.assert_allclose(np.array(fix.cov_enu_m2), cov_ned_to_enu(nn, ne, nd, ee, ed, dd), rtol=1e-6)
    row = fix_row(ufix)
    assert row["lat_deg"] == f"{truth.lat_e9 / 1e9:.9f}"
    assert row["cov_uu_m2"] != ""


def test_epochs_without_eoe_split_on_itow() -> None:
    rates = {"NAV-PVT": 1, "NAV-COV": 1}
    data = b"".join(epoch_burst(boat_track(i, 100), rates, i) for i in range(5))
    messages, _ = read_all(data)
    epochs = group_epochs(messages)
    assert [e.itow_ms for e in epochs] == [boat_track(i, 100).itow_ms for i in range(5)]
    assert not any(e.ended_by_eoe for e in epochs)
    assert all(e.pvt is not None and e.cov is not None and e.hpposllh is None for e in epochs)


def test_live_reader_emits_an_epoch_as_soon_as_eoe_arrives() -> None:
    reader = UbxFixReader()
    first = reader.feed(epoch_burst(boat_track(0, 200), ALL), rx_stamp_ns=123)
    assert len(first) == 1  # NAV-EOE closed it; no need to wait for the next epoch
    no_eoe = reader.feed(epoch_burst(boat_track(1, 200), {"NAV-PVT": 1}))
    assert no_eoe == []  # without NAV-EOE the epoch is open until something else arrives
    assert len(reader.finish()) == 1


def test_without_cov_or_hp_falls_back_to_pvt() -> None:
    truth = boat_track(3, 200)
    (ufix,) = decode_ubx_bytes(epoch_burst(truth, {"NAV-PVT": 1})).fixes
    assert ufix.position_source == "NAV-PVT"
    assert ufix.cov_source == "hAcc/vAcc"
    assert round(ufix.fix.lat_deg * 1e7) == round(truth.lat_e9 / 100)
    assert ufix.fix.cov_enu_m2[1][1] == pytest.approx((truth.h_acc_mm / 1000) ** 2)
    assert fix_row(ufix)["cov_ee_m2"] == ""


def test_invalid_hpposllh_and_untrusted_time() -> None:
    truth = boat_track(0, 200)
    pvt = UBXMessage(
        "NAV", "NAV-PVT", GET, iTOW=truth.itow_ms, validDate=0, validTime=0, fixType=3, gnssFixOk=1,
        lat=-33.8580001, lon=151.2140001, height=25000, hAcc=900, vAcc=1500, numSV=7,
    )  # fmt: skip
    hp = UBXMessage("NAV", "NAV-HPPOSLLH", GET, iTOW=truth.itow_ms, invalidLlh=1, lat=1.0, lon=2.0)
    (ufix,) = decode_ubx_bytes(pvt.serialize() + hp.serialize()).fixes
    assert ufix.position_source == "NAV-PVT"
    assert ufix.fix.lat_deg == pytest.approx(-33.8580001, abs=2e-7)
    assert ufix.fix.time_utc_ns is None
    assert ufix.fix.stamp_ns == truth.itow_ms * 1_000_000  # no trusted clock, no host stamp
    assert fix_row(ufix)["time_utc"] == ""
    assert ufix.fix.quality is FixQuality.SINGLE


def test_epoch_without_pvt_is_counted_not_invented() -> None:
    truth = boat_track(0, 200)
    result = decode_ubx_bytes(epoch_burst(truth, {"NAV-COV": 1, "NAV-EOE": 1}))
    assert result.fixes == ()
    assert (result.epochs, result.epochs_without_pvt) == (1, 1)
