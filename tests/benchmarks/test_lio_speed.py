"""The speed benchmark's per-stage table (every stage of every bag, per scan, registration's parts under it)
and its arguments."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from rich.console import Console

from pierlio.benchmarks.lio_speed import _edge_ms, _stage_table, pair_ratios, parse_args, tail_ms
from pierlio.core.errors import ConfigError


def test_the_stage_table_shows_every_stage_per_scan() -> None:
    rows = [
        ("a", 100, {"registration": 0.5, "registration: icp": 0.2, "smoother": 0.1}),
        ("b", 50, {"registration": 0.5, "deskew": 0.05}),
    ]
    out = io.StringIO()
    Console(file=out, width=200).print(_stage_table(rows))
    text = out.getvalue()
    lines = {line.split("│")[1].strip(): line for line in text.splitlines() if line.count("│") >= 3}
    assert "5.00" in lines["registration"] and "10.00" in lines["registration"]  # 0.5 s over 100 and 50 scans
    assert "2.00" in lines["icp"] and "0.00" in lines["icp"]  # a stage one bag lacks shows as zero
    assert "1.00" in lines["deskew"]
    # Registration's parts sit right under it.
    order = [key for key in lines if key in ("registration", "icp", "smoother")]
    assert order == ["registration", "icp", "smoother"]


def test_edge_times_of_an_empty_run_are_nan() -> None:
    first, last = _edge_ms([])
    assert first != first and last != last
    assert _edge_ms([1.0, 3.0]) == (2.0, 2.0)


def test_the_slowest_scans_are_reported_beside_the_mean() -> None:
    # A loop closure's scan among fast ones: the mean (14.9 ms) hides it, the tail does not.
    times = [5.0] * 199 + [2000.0]
    p99, worst = tail_ms(times)
    assert worst == 2000.0
    assert 5.0 <= p99 < 2000.0
    assert tail_ms([3.0]) == (3.0, 3.0)
    first, last = tail_ms([])
    assert first != first and last != last


def test_the_arguments_take_an_estimator_config_and_keep_gnss_off(tmp_path: Path) -> None:
    config, repeat, bags = parse_args(["a", "b"])
    assert bags == [Path("a"), Path("b")] and not config.use_gnss and repeat == 3
    settings = tmp_path / "est.yaml"
    settings.write_text("use_gnss: true\nfrontend:\n  frame_voxel_share: 0.5\n")
    config, repeat, bags = parse_args(["--config", str(settings), "bag"])
    assert bags == [Path("bag")] and config.frontend.frame_voxel_share == 0.5 and not config.use_gnss
    config, repeat, bags = parse_args(["--repeat", "5", "--config", str(settings), "bag"])
    assert repeat == 5 and config.frontend.frame_voxel_share == 0.5 and bags == [Path("bag")]
    settings.write_text("frontend:\n  frame_voxel_shar: 0.5\n")
    with pytest.raises(ConfigError, match="frame_voxel_shar"):
        parse_args(["--config", str(settings), "bag"])
    for bad in ([], ["--config"], ["--config", str(settings)], ["--repeat"], ["--repeat", "bag"]):
        with pytest.raises(ConfigError):
            parse_args(bad)
    for runs in ("0", "-2", "two", "1.5"):
        with pytest.raises(ConfigError, match="--repeat"):
            parse_args(["--repeat", runs, "bag"])


def test_the_ratio_is_taken_per_pair_not_between_the_fastest_of_each() -> None:
    # Ours 2 ms/scan against kiss-icp's 1 in a fast spell, 3 against 4 in a slow one: the fastest of each
    # would say 2/1 = 2.0, though ours was never more than twice as slow as the run beside it.
    ratios = pair_ratios([(2.0, 1.0), (3.0, 4.0)])
    assert ratios == pytest.approx([0.75, 2.0])
    assert pair_ratios([]) == []
