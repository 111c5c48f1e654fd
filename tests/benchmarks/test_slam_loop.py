"""SLAM in the loop on a short mission: the controller steers on the estimator's pose in S while the simulator
keeps the truth; the true path is scored against the mission placed where S truly was."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pierlio.benchmarks.metrics import distance_to_polyline, rms
from pierlio.benchmarks.slam_loop import SlamLoopResult, SlamLoopSettings, run_slam_in_loop
from pierlio.core.errors import SimError
from pierlio.drivers.t200 import T200Model
from pierlio.lio.config import EstimatorConfig
from pierlio.nav.mission import Mission
from pierlio.recordings.inspect import inspect_recording
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.scenario import Scenario, builtin_scenario
from tests.app.test_cli import pierlio

SQUARE_2M = [(2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0)]
OFFSET_Y_M = 0.3


def _pool_square(seed: int) -> Scenario:
    """The pool case 3-1 (30 cm / 2 s waves, path following and sway suppression) on a 2 m square."""
    base = builtin_scenario("table2-3-1")
    return base.model_copy(update={"seed": seed, "timeout_s": 60.0, "mission_S_m": SQUARE_2M})


def _fly(scenario: Scenario, out: Path | None = None, offset: tuple[float, float] = (0.0, 0.0)) -> SlamLoopResult:
    settings = SlamLoopSettings(estimate_offset_S_m=offset)
    return run_slam_in_loop(scenario, load_boat_config(), T200Model.default(), EstimatorConfig(), out, settings)


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[SlamLoopResult, Path]:
    bag = tmp_path_factory.mktemp("slam_loop") / "bag"
    return _fly(_pool_square(0), bag), bag


def test_follows_the_square_on_the_estimate(flown: tuple[SlamLoopResult, Path]) -> None:
    result, _ = flown
    assert result.completed
    # The thrusters waited for the estimator: S is defined only once it has initialized (~2-4 s of scans).
    assert 1.0 <= result.start_defined_s <= 6.0, result.start_defined_s
    assert result.recoveries == 0 and result.lidar_rejected == 0
    # Measured 0.07-0.08 m RMS and 0.19-0.22 m max over seeds (0.08 / 0.25 on truth feedback).
    assert result.cross_track_rms_m <= 0.12, result
    assert result.cross_track_max_m <= 0.35, result
    # What the controller was told, against the truth at the estimate's own stamp: measured ~1.5 cm RMS.
    assert result.nav_error_rms_m <= 0.05, result
    # ... and it really was the estimate, not the truth in disguise.
    error = np.hypot(*(result.estimate_S[:, :2] - result.estimate_truth_S[:, :2]).T)
    assert float(np.median(error)) > 0.002, result
    assert result.ate_rmse_m <= 0.15, result
    # The truth went round the whole square: every corner was visited.
    pts = np.asarray(SQUARE_2M)
    assert np.min(np.linalg.norm(result.truth_S[:, None, :2] - pts[None], axis=2), axis=0).max() <= 0.3


def test_the_bag_holds_truth_and_estimate(flown: tuple[SlamLoopResult, Path]) -> None:
    result, bag = flown
    topics = {t.topic: t for t in inspect_recording(bag).topics}
    for name in ("/velodyne_points", "/velodyne_packets", "/imu/data", "/ground_truth/odom", "/tf_static"):
        assert name in topics, name
    assert "/gnss/fix" not in topics  # indoors
    assert topics["/velodyne_points"].count == pytest.approx(result.scans, abs=1)
    # One estimate per control step of the autonomous run, at 50 Hz.
    assert topics["/slam/odom"].count == pytest.approx(result.time_ns.size, abs=2)
    assert topics["/slam/odom"].rate_hz == pytest.approx(50.0, rel=0.02)


def test_an_error_in_the_estimate_moves_the_true_path() -> None:
    """Tell the controller it is 0.3 m left of where the estimator says: a controller steering on the estimate
    puts the true boat 0.3 m right of the square, and follows the shifted square as well as the true one."""
    result = _fly(_pool_square(0), offset=(0.0, OFFSET_Y_M))
    # The boat starts on the true line and converges onto the shifted one over the first metre: judge the
    # leg after that (measured -0.22 m mean over 0.5-1.5 m, the transient included; the estimate's own error
    # there is 0.302 m, the offset itself).
    first_leg = (result.truth_S[:, 0] > 1.0) & (result.truth_S[:, 0] < 1.6) & (result.truth_S[:, 1] < 1.0)
    assert first_leg.sum() > 25
    assert float(np.mean(result.truth_S[first_leg, 1])) == pytest.approx(-OFFSET_Y_M, abs=0.08)
    shifted = Mission(name="shifted", waypoints_m=SQUARE_2M).points() - np.array([0.0, OFFSET_Y_M])
    assert rms(distance_to_polyline(result.truth_S[:, :2], shifted)) <= 0.12
    assert result.cross_track_rms_m >= 0.15  # against the real square it shows


def test_cli_writes_results_and_bag(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = pierlio("simulate", "table2-3-1", "--out", str(out), "--slam-in-loop", "--duration", "6")
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "results.json").read_text())
    assert data["scenario"] == "table2-3-1" and 1.0 <= data["start_defined_s"] <= 5.0
    assert data["nav_error_rms_m"] < 0.1 and data["realtime_factor"] > 0
    assert any(p.suffix == ".mcap" for p in (out / "bag").iterdir())
    again = pierlio("simulate", "table2-3-1", "--out", str(out), "--slam-in-loop", "--duration", "6")
    assert again.returncode == 1 and "already exists" in again.stderr


def test_a_flight_into_the_quay_stops_where_the_hull_touches_it() -> None:
    """No contact forces in the loop either: steered at the quay from 2 m off, the flight ends with the part
    named, within the few seconds it takes to get there."""
    base = builtin_scenario("open-sea-square")
    start = base.start.model_copy(update={"y_m": 2.0, "yaw_deg": -90.0})
    with pytest.raises(SimError, match=r"runs into 'quay' at t = [2-9]\.\d s"):
        _fly(base.model_copy(update={"start": start}))
