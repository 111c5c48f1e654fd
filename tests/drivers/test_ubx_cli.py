"""`pierlio decode ubx`: real streams to CSV, and truncated or junk input (one line, the right exit code)."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import pytest

from pierlio.app.cli import main
from pierlio.drivers.ubx.synth import boat_track, epoch_burst


def run_cli(monkeypatch: pytest.MonkeyPatch, *args: str) -> int:
    monkeypatch.setattr(sys, "argv", ["pierlio", "decode", "ubx", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    code = exit_info.value.code
    return code if isinstance(code, int) else 1


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_real_hp_stream_to_csv(
    shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "hp.csv"
    assert run_cli(monkeypatch, str(shared_data / "ublox" / "ublox-zed-f9p-hp.ubx"), "--out", str(out)) == 0
    rows = read_rows(out)
    assert len(rows) == 29
    second = rows[1]  # the first epoch gpsd reports too
    assert second["time_utc"] == "2019-04-22T21:19:21.000Z"
    assert (second["lat_deg"], second["lon_deg"]) == ("-45.877525179", "170.500132760")
    assert second["height_m"] == "29.3384"
    assert (second["fix_type"], second["carr_soln"], second["num_sv"]) == ("3", "none", "16")
    assert (second["h_acc_m"], second["v_acc_m"]) == ("14.3600", "12.8510")
    assert second["cov_ee_m2"] == ""  # this stream has no NAV-COV
    printed = capsys.readouterr().out
    assert "293 good UBX messages" in printed and "0 checksum errors" in printed


def test_real_rtk_stream_to_csv(shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "rtk.csv"
    assert run_cli(monkeypatch, str(shared_data / "ublox" / "ublox-zed-f9p-rtk.ubx"), "--out", str(out)) == 0
    rows = read_rows(out)
    assert len(rows) == 10
    assert {r["carr_soln"] for r in rows} == {"float"}
    assert {r["quality"] for r in rows} == {"rtk_float"}
    assert rows[0]["sats_used"] == "21"


def test_truncated_and_dirty_stream_decodes_up_to_last_good(
    shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    data = (shared_data / "ublox" / "ublox-zed-f9p-hp.ubx").read_bytes()
    dirty = b"\x00junk\xb5b\x01" + data[:2000] + b"\xb5\x62\x01\x07\xff\xff" + data[2000:5000]
    src = tmp_path / "dirty.ubx"
    src.write_bytes(dirty)
    out = tmp_path / "dirty.csv"
    assert run_cli(monkeypatch, str(src), "--out", str(out)) == 0
    rows = read_rows(out)
    # The insert at 2000 breaks epoch 6's NAV-DOP (not needed); the cut at 5000 falls inside epoch 13's
    # NAV-HPPOSECEF, after its NAV-PVT but before its NAV-HPPOSLLH: 13 rows, the last at PVT precision.
    assert len(rows) == 13
    assert rows[5]["time_utc"] == "2019-04-22T21:19:25.000Z" and rows[5]["lat_deg"] == "-45.877510259"
    assert rows[-1]["time_utc"] == "2019-04-22T21:19:32.000Z"
    assert len(rows[-1]["lat_deg"].rstrip("0").split(".")[1]) <= 7
    printed = capsys.readouterr().out
    assert "ends inside a message" in printed


def test_junk_file_is_one_line_and_exit_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "junk.ubx"
    src.write_bytes(bytes(range(256)) * 8 + epoch_burst(boat_track(0, 200), {"NAV-COV": 1}))
    out = tmp_path / "junk.csv"
    assert run_cli(monkeypatch, str(src), "--out", str(out)) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "no navigation epoch decoded" in err and "1 good UBX messages" in err
    assert not out.exists()


def test_missing_file_is_one_line_and_exit_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run_cli(monkeypatch, str(tmp_path / "absent.ubx"), "--out", str(tmp_path / "x.csv")) == 1
    err = capsys.readouterr().err
    assert "cannot read" in err and "Traceback" not in err
