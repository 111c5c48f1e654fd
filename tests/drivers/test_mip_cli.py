"""`pierlio decode mip`: the real capture, a truncated one, junk and a missing file, via the real entry."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from pierlio.drivers.mip.parser import parse_bytes

ENTRY = "from pierlio.app.cli import main; main()"


def _run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", ENTRY, "decode", "mip", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.fixture(scope="module")
def capture(shared_data: Path) -> Path:
    return shared_data / "mip" / "mip_sdk_capture.bin"


def test_decodes_the_real_capture(capture: Path, tmp_path: Path) -> None:
    out = tmp_path / "mip.csv"
    result = _run(capture, "--out", out)
    assert result.returncode == 0, result.stderr
    assert "8384 packets decoded, 0 checksum errors, 0 malformed, 0 stray bytes" in result.stdout
    with out.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 8384
    imu = [r for r in rows if r["accel_z_m_s2"]]
    assert len(imu) == 4473
    assert 9.0 < float(imu[0]["accel_z_m_s2"]) < 10.5
    assert rows[0]["descriptor_set"] == "0x01" and rows[0]["accel_x_m_s2"] == ""
    mag_only = [r for r in rows if r["mag_x_gauss"] and not r["accel_x_m_s2"]]
    assert mag_only and all(r["stamp_ns"] == "" for r in mag_only)  # no time field: stamp left empty
    filt = [r for r in rows if r["descriptor_set"] == "0x82"]
    assert len(filt) == 714 and all(r["roll_ned_rad"] for r in filt)


def test_truncated_capture_with_junk_decodes_what_is_good(capture: Path, tmp_path: Path) -> None:
    data = capture.read_bytes()
    packets, _ = parse_bytes(data)
    cut, end = packets[20].offset, packets[40].offset + 5  # junk between whole packets; the 41st cut short
    junk, false_packet = b"\x13\x37junk", b"\x75\x65\x80\x30garbage"
    damaged = tmp_path / "damaged.bin"
    damaged.write_bytes(junk + data[:cut] + false_packet + data[cut:end])
    result = _run(damaged, "--out", tmp_path / "d.csv")
    assert result.returncode == 0, result.stderr
    lost = len(junk) + len(false_packet) + 5
    assert f"40 packets decoded, 1 checksum errors, 0 malformed, {lost} stray bytes" in result.stdout
    assert "ended inside a packet" in result.stdout
    assert "Traceback" not in result.stderr


def test_junk_file_is_one_line_and_exit_1(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 8 + b"\x75\x65\x80")
    result = _run(junk, "--out", tmp_path / "j.csv")
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no valid MIP packet in 2051 bytes" in lines[0]
    assert not (tmp_path / "j.csv").exists()


def test_missing_file_is_one_line_and_exit_1(tmp_path: Path) -> None:
    result = _run(tmp_path / "absent.bin", "--out", tmp_path / "x.csv")
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot read" in lines[0]
