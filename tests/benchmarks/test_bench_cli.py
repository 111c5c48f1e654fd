"""`pierlio bench`: bad input is one clear line listing what is available (exit 1); the sweep spec's checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from pierlio.benchmarks.bench.estimators import estimator_names, ours_config, resolve_estimators
from pierlio.benchmarks.bench.sweep import SweepSpec, expand, load_sweep
from pierlio.core.errors import ConfigError
from pierlio.drivers.types import ImuSample
from pierlio.lio.config import EstimatorConfig, LoopParams
from pierlio.recordings.writer import BagWriter
from tests.app.test_cli import pierlio

REPO = Path(__file__).resolve().parents[2]


def _one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error:") and "Traceback" not in stderr
    return lines[0]


@pytest.fixture(scope="module")
def imu_only_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag with IMU and nothing else (no LiDAR, no truth)."""
    path = tmp_path_factory.mktemp("cli") / "imu_only"
    with BagWriter(path, "mcap") as writer:
        for i in range(10):
            stamp = 10**18 + i * 10_000_000
            writer.write_imu("/imu/data", stamp, ImuSample(stamp, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)), "imu_link")
    return path


def test_an_unknown_estimator_lists_the_known_ones(imu_only_bag: Path, tmp_path: Path) -> None:
    proc = pierlio("bench", "drift", str(imu_only_bag), "--out", str(tmp_path), "--estimators", "ours,kiss-slam")
    assert proc.returncode == 1
    line = _one_error_line(proc.stderr)
    assert "unknown estimator 'kiss-slam'" in line and "ours-no-deskew" in line and "kiss-icp" in line
    assert not any(tmp_path.iterdir())  # nothing was started


def test_a_bag_without_the_truth_topic_says_what_it_has(imu_only_bag: Path, tmp_path: Path) -> None:
    proc = pierlio("bench", "gnss", str(imu_only_bag), "--out", str(tmp_path), "--truth-topic", "/mocap/odom")
    assert proc.returncode == 1
    line = _one_error_line(proc.stderr)
    assert "ground truth /mocap/odom" in line and "/imu/data" in line and "--truth-topic" in line


def test_a_typo_in_the_sweep_spec_lists_the_valid_keys(tmp_path: Path) -> None:
    spec = tmp_path / "typo.yaml"
    spec.write_text("scenario: under-pier\nwave_hieght_m: [0.1]\n")
    proc = pierlio("bench", "drift", "--sweep", str(spec), "--out", str(tmp_path / "out"))
    assert proc.returncode == 1
    line = _one_error_line(proc.stderr)
    assert "unknown key 'wave_hieght_m'" in line and "wave_height_m" in line and "sway_suppression" in line


def test_bags_and_a_sweep_together_are_refused(tmp_path: Path) -> None:
    proc = pierlio("bench", "drift", "some_bag", "--sweep", "x.yaml", "--out", str(tmp_path))
    assert proc.returncode == 1 and "either bag paths or --sweep" in _one_error_line(proc.stderr)


def test_report_of_a_folder_without_results(tmp_path: Path) -> None:
    proc = pierlio("bench", "report", str(tmp_path))
    assert proc.returncode == 1 and "no results.json" in _one_error_line(proc.stderr)


def test_the_example_sweep_expands_to_its_product(tmp_path: Path) -> None:
    spec = load_sweep(REPO / "config" / "sweeps" / "waves.yaml")
    points = expand(spec, tmp_path)
    heights = sorted({p.scenario.waves.height_m for p in points})
    assert heights == [0.0, 0.1, 0.2, 0.3] and len(points) == 8
    assert all(not p.scenario.sway_suppression and p.scenario.duration_s == 60 for p in points)
    assert len({p.bag for p in points}) == 8  # every combination has its own cache entry
    assert expand(spec, tmp_path) == points  # and the same one on every expansion


@pytest.mark.parametrize("spec_file", sorted((REPO / "config" / "sweeps").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_sweep_expands(spec_file: Path, tmp_path: Path) -> None:
    points = expand(load_sweep(spec_file), tmp_path)
    assert points and len({p.bag for p in points}) == len(points)


def test_sweep_values_are_validated_by_the_scenario() -> None:
    with pytest.raises(ConfigError, match="height_m"):
        expand(SweepSpec(wave_height_m=[5.0]), Path("unused"))
    with pytest.raises(ConfigError, match="empty list"):
        expand(SweepSpec(seed=[]), Path("unused"))


def test_resolve_estimators() -> None:
    assert resolve_estimators("kiss-icp, ours,ours") == ["kiss-icp", "ours"]
    assert resolve_estimators("all") == estimator_names()
    assert resolve_estimators(None, ["ours"]) == ["ours"]


def test_ours_config_keeps_the_base_and_applies_the_variant() -> None:
    base = EstimatorConfig(deskew="none", loops=LoopParams(min_path_m=3.0))
    assert ours_config("ours", base) == base
    no_loops = ours_config("ours-no-loops", base)
    assert not no_loops.loops.enabled and no_loops.loops.min_path_m == 3.0 and no_loops.deskew == "none"
    assert ours_config("ours-no-gnss").use_gnss is False and ours_config("ours-no-gnss").deskew == "imu"


def test_a_bad_estimator_config_is_one_line(imu_only_bag: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("frontend:\n  max_iteratons: 3\n")
    proc = pierlio("bench", "drift", str(imu_only_bag), "--out", str(tmp_path / "out"), "--config", str(bad))
    assert proc.returncode == 1
    assert "max_iteratons" in _one_error_line(proc.stderr)
    assert not (tmp_path / "out").exists()  # refused before anything started
    proc = pierlio(
        "bench", "speed", str(imu_only_bag), "--out", str(tmp_path / "out"), "--config", str(tmp_path / "none.yaml")
    )
    assert proc.returncode == 1 and "none.yaml" in _one_error_line(proc.stderr)
