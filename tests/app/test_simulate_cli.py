"""`pierlio simulate` and `pierlio inspect` from the command line: a bag in both storages, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.app.test_cli import pierlio


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_simulate_then_inspect(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "pool"
    proc = pierlio(
        "simulate", "table2-2-5", "--out", str(bag), "--duration", "2", "--storage", storage,
        "--imu-rate", "400", "--return-mode", "dual", "--seed", "2",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "real time" in proc.stdout
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert any(p.suffix == suffix for p in bag.iterdir())
    report = tmp_path / "report.json"
    proc = pierlio("inspect", str(bag), "--json", str(report))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(report.read_text())
    topics = {t["topic"]: t for t in data["topics"]}
    assert topics["/imu/data"]["rate_hz"] == pytest.approx(400.0, rel=0.01)
    assert "/gnss/fix" not in topics  # indoors: the pool has no GNSS
    assert data["scenario"]["name"] == "table2-2-5" and data["scenario"]["lidar"]["return_mode"] == "dual"
    assert data["imu"]["roll_pitch_rate_rms_rad_s"] > 0.01  # 30 cm waves move the boat


def test_simulate_refuses_bad_input_in_one_line(tmp_path: Path) -> None:
    existing = tmp_path / "there"
    existing.mkdir()
    for args, message in [
        (["nowhere", "--out", str(tmp_path / "a")], "unknown scenario 'nowhere'"),
        (["under-pier", "--out", str(existing), "--duration", "1"], "already exists"),
        (["under-pier", "--out", str(tmp_path / "b"), "--imu-rate", "50"], "imu.rate_hz"),
    ]:
        proc = pierlio("simulate", *args)
        assert proc.returncode == 1, proc.stderr
        assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    proc = pierlio("inspect", str(tmp_path / "missing"))
    assert proc.returncode == 1 and "no such" in proc.stderr
