"""The angular-rate comparison with a real boat: the reference file's statistics and a simulated wave peak."""

from __future__ import annotations

from pathlib import Path

import pytest

from pierlio.benchmarks.boat_motion import load_rates_csv, rate_stats, simulated_stats
from pierlio.core.errors import RecordingError


def test_reference_boat_statistics(shared_data: Path) -> None:
    t, rates = load_rates_csv(shared_data / "boat-motion" / "furuno-scx20-angular-rates.csv")
    stats = rate_stats("furuno", t, rates)
    assert stats.duration_s == pytest.approx(241, abs=2)
    assert 0.5 < stats.roll_rate_std_deg_s < 0.9  # MANIFEST: about 0.74 deg/s
    assert 0.15 < stats.roll_peak_hz < 0.3  # MANIFEST: near 0.23 Hz


def test_simulated_rates_peak_at_the_wave_frequency() -> None:
    (stats,) = simulated_stats(["table2-1-2"], duration_s=60.0)  # 10 cm, 2 s waves
    assert stats.pitch_peak_hz == pytest.approx(0.5, abs=0.05)
    assert 0.5 < stats.pitch_rate_std_deg_s < 20.0


def test_a_bad_file_is_one_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "rates.csv"
    bad.write_text("t_s,roll\n0,1\n")
    with pytest.raises(RecordingError, match="not an angular-rate CSV"):
        load_rates_csv(bad)
