"""`inspect_recording` and `pierlio inspect` on a bag with known content: rates, GNSS shares and timeline
(corruption judged only against /sim/gnss_truth), angular-rate RMS, the scenario."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from pierlio.app.inspect_cmd import inspect
from pierlio.core.errors import ConfigError, RecordingError
from pierlio.drivers.types import FixQuality, ImuSample
from pierlio.recordings import BagWriter
from pierlio.recordings.inspect import classify_fix, horizontal_distance_m, inspect_recording
from tests.recordings.samples import T0_NS, fix

LAT, LON = 43.3, 5.36
METRE_LAT_DEG = 1.0 / 111_132.0  # about, at 43 deg: enough to place a fix metres off the truth
ROLL_AMP, PITCH_AMP = 0.2, 0.05
SCENARIO = {"case": "2-1", "waves": {"height_m": 0.1, "period_s": 2.0}}

# 10 s of each, at 1 Hz: fixed, float, single, no fix, then "fixed" fixes 5 m off the truth.
PHASES = [
    (FixQuality.RTK_FIXED, 0.014, 0.0),
    (FixQuality.RTK_FLOAT, 0.25, 0.3),  # 0.3 m off: within max(3 x 0.25, 0.5) m
    (FixQuality.SINGLE, 1.2, 2.0),  # 2 m off: within 3 x 1.2 m
    (FixQuality.NO_FIX, 0.0, 0.0),
    (FixQuality.RTK_FIXED, 0.014, 5.0),  # what the paper saw under the pier
]


def write_bag(path: Path, with_truth: bool) -> None:
    with BagWriter(path) as bag:
        bag.write_string("/sim/scenario", T0_NS, json.dumps(SCENARIO))
        for k in range(50 * 200):  # 200 Hz IMU, 50 s: whole periods of the 0.5 Hz roll and 0.25 Hz pitch
            stamp = T0_NS + k * 5_000_000
            t = k / 200.0
            gyro = (ROLL_AMP * math.sin(2 * math.pi * 0.5 * t), PITCH_AMP * math.cos(2 * math.pi * 0.25 * t), 0.1)
            bag.write_imu("/imu/data", stamp + 1000, ImuSample(stamp, gyro, (0.0, 0.0, 9.81)), "imu")
        for second in range(50):
            stamp = T0_NS + second * 1_000_000_000 + 500_000_000
            quality, sigma, off_m = PHASES[second // 10]
            f = fix(stamp, quality, sigma, LAT + off_m * METRE_LAT_DEG, LON)
            bag.write_gnss("/gnss/fix", stamp + 50_000_000, f, "gnss")
            if with_truth:
                bag.write_gnss(
                    "/sim/gnss_truth", stamp + 50_000_001, fix(stamp, FixQuality.RTK_FIXED, 0.0, LAT, LON), "gnss"
                )


def test_report_of_a_known_bag(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", with_truth=True)
    report = inspect_recording(tmp_path / "bag")
    topics = {t.topic: t for t in report.topics}
    assert set(topics) == {"/sim/scenario", "/imu/data", "/gnss/fix", "/sim/gnss_truth"}
    assert topics["/imu/data"].count == 10_000 and topics["/imu/data"].rate_hz == pytest.approx(200.0)
    assert topics["/gnss/fix"].rate_hz == pytest.approx(1.0) and topics["/sim/scenario"].rate_hz is None
    assert report.duration_s == pytest.approx(49.995001, abs=1e-9)  # scenario at T0 .. the last IMU message
    gnss = report.gnss
    assert gnss is not None and gnss.corruption_checked and gnss.fixes == 50 and gnss.fixes_without_truth == 0
    assert gnss.shares == pytest.approx({c: 0.2 for c in gnss.shares})
    assert gnss.timeline_chars == "FFffss--XX"
    assert gnss.timeline[9] == {
        "rtk_fixed": 0.0,
        "rtk_float": 0.0,
        "single_dgnss": 0.0,
        "no_fix": 0.0,
        "corrupted": 1.0,
    }
    imu = report.imu
    assert imu is not None
    assert imu.roll_rate_rms_rad_s == pytest.approx(ROLL_AMP / math.sqrt(2), rel=1e-3)
    assert imu.pitch_rate_rms_rad_s == pytest.approx(PITCH_AMP / math.sqrt(2), rel=1e-3)
    assert imu.roll_pitch_rate_rms_rad_s == pytest.approx(math.sqrt((ROLL_AMP**2 + PITCH_AMP**2) / 2), rel=1e-3)
    assert report.scenario == SCENARIO and report.truncated is None
    as_json = json.loads(json.dumps(report.as_dict()))
    assert as_json["imu"]["roll_rate_rms_deg_s"] == pytest.approx(math.degrees(ROLL_AMP / math.sqrt(2)), rel=1e-3)


def test_without_truth_corruption_is_not_judged(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", with_truth=False)
    gnss = inspect_recording(tmp_path / "bag", bin_s=10.0).gnss
    assert gnss is not None and not gnss.corruption_checked
    assert gnss.timeline_chars == "Ffs-F" and gnss.shares["corrupted"] == 0.0
    assert gnss.shares["rtk_fixed"] == pytest.approx(0.4)


def test_classification_thresholds() -> None:
    truth = fix(0, FixQuality.RTK_FIXED, 0.0, LAT, LON)
    near = fix(0, FixQuality.RTK_FIXED, 0.01, LAT + 0.45 * METRE_LAT_DEG, LON)
    assert horizontal_distance_m(near, truth) == pytest.approx(0.45, rel=0.01)
    assert classify_fix(near, truth) == "rtk_fixed"  # 0.45 m < the 0.5 m floor
    far = fix(0, FixQuality.SINGLE, 1.0, LAT + 3.2 * METRE_LAT_DEG, LON)
    assert classify_fix(far, truth) == "corrupted" and classify_fix(far, None) == "single_dgnss"
    assert classify_fix(fix(0, FixQuality.NO_FIX, 0.0), truth) == "no_fix"


def test_inspect_command_prints_tables_and_writes_json(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", with_truth=True)
    app = typer.Typer()
    app.command()(inspect)
    app.command("other")(lambda: None)  # a second command keeps typer's subcommand form, as in cli.py
    out = tmp_path / "report.json"
    result = CliRunner().invoke(app, ["inspect", str(tmp_path / "bag"), "--json", str(out)], terminal_width=160)
    assert result.exit_code == 0, result.output
    assert "FFffss--XX" in result.output and "/sim/gnss_truth" in result.output
    assert "waves.height_m" in result.output and "sqrt(wx^2 + wy^2)" in result.output
    assert json.loads(out.read_text())["gnss"]["timeline_chars"] == "FFffss--XX"
    bad = CliRunner().invoke(app, ["inspect", str(tmp_path / "bag"), "--imu-topic", "imu"])
    assert isinstance(bad.exception, ConfigError) and "absolute ROS topic" in str(bad.exception)
    missing = CliRunner().invoke(app, ["inspect", str(tmp_path / "nope")])
    assert isinstance(missing.exception, RecordingError)


def test_inspect_of_a_pcap_lists_its_ports(tmp_path: Path) -> None:
    from pierlio.drivers.vlp16.pcap import write_pcap
    from tests.recordings.samples import packet_stream

    write_pcap(tmp_path / "c.pcap", packet_stream(100))
    report = inspect_recording(tmp_path / "c.pcap")
    assert [(t.topic, t.count) for t in report.topics] == [("udp:2368", 100)]
    assert report.gnss is None and report.imu is None
    assert report.topics[0].rate_hz == pytest.approx(1e9 / 1_327_000, rel=1e-3)
    assert np.isfinite(report.duration_s)
