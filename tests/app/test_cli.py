"""The `pierlio` command end to end: outputs, and one clear line with exit 1 on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pierlio.sim.boat_config import default_config_path

KEYS = {
    "case",
    "wave_height_m",
    "wave_period_s",
    "sway_suppression",
    "path_following",
    "cross_track_rms_m",
    "cross_track_max_m",
    "corner_miss_max_m",
    "roll_rate_rms_rad_s",
    "pitch_rate_rms_rad_s",
    "duration_s",
}


def pierlio(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", "from pierlio.app.cli import main; main()", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_table2_writes_results_table_and_plots(tmp_path: Path) -> None:
    proc = pierlio("table2", "--cases", "1-1,3-1", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [r["case"] for r in rows] == ["1-1", "3-1"]
    assert set(rows[0]) >= KEYS
    assert rows[1]["path_following"] is True and rows[0]["sway_suppression"] is False
    assert "| 3-1 |" in (tmp_path / "results.md").read_text()
    for name in ("1-1", "3-1"):
        assert (tmp_path / f"case-{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "3-1" in proc.stdout


def test_decay_reports_both_runs(tmp_path: Path) -> None:
    proc = pierlio("decay", "--axis", "roll", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "decay-roll.json").read_text())
    assert summary["settle_time_with_s"] < summary["settle_time_without_s"]
    assert (tmp_path / "decay-roll.png").exists()


def one_line_error(proc: subprocess.CompletedProcess[str], *words: str) -> None:
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0]


def test_unknown_case_is_one_line(tmp_path: Path) -> None:
    one_line_error(pierlio("table2", "--cases", "1-1,4-9", "--out", str(tmp_path)), "4-9")


def test_unknown_decay_axis_is_one_line(tmp_path: Path) -> None:
    one_line_error(pierlio("decay", "--axis", "yaw", "--out", str(tmp_path)), "yaw")


def test_config_with_a_typo_names_the_key(tmp_path: Path) -> None:
    text = default_config_path().read_text().replace("K_theta:", "K_tehta:")
    bad = tmp_path / "boat.yaml"
    bad.write_text(text)
    one_line_error(pierlio("table2", "--cases", "3-0", "--config", str(bad), "--out", str(tmp_path)), "K_tehta")


@pytest.mark.parametrize(
    ("old", "new", "word"),
    [("mass_kg: 53.0", "mass_kg: -53.0", "mass_kg"), ("voltage_v: 16.0", "voltage_v: 30.0", "voltage_v")],
)
def test_config_with_a_bad_value_names_the_key(tmp_path: Path, old: str, new: str, word: str) -> None:
    bad = tmp_path / "boat.yaml"
    bad.write_text(default_config_path().read_text().replace(old, new))
    one_line_error(pierlio("decay", "--config", str(bad), "--out", str(tmp_path)), word)


def test_missing_and_malformed_config(tmp_path: Path) -> None:
    one_line_error(pierlio("decay", "--config", str(tmp_path / "nope.yaml"), "--out", str(tmp_path)), "nope.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("hull: [unclosed\n")
    one_line_error(pierlio("decay", "--config", str(broken), "--out", str(tmp_path)), "YAML")
