"""Closed-loop behaviour on truth feedback: what the paper's experiments show, measured on the simulator."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from pierlio.app.simulate_cmd import resolve_scenario
from pierlio.benchmarks.decay import run_decay
from pierlio.benchmarks.table2 import CaseResult, run_case
from pierlio.drivers.t200 import T200Model
from pierlio.nav.mission import square
from pierlio.sim.boat_config import BoatConfig, load_boat_config
from pierlio.sim.scenario_run import run_scenario
from pierlio.sim.table2 import CASES

CONFIG = load_boat_config()
T200 = T200Model.default()


def without_observer() -> BoatConfig:
    observer = CONFIG.controller.observer.model_copy(update={"gain": 0.0})
    return CONFIG.model_copy(update={"controller": CONFIG.controller.model_copy(update={"observer": observer})})


@functools.cache  # several tests look at the same runs; each takes about a second
def case(name: str, heading_deg: float = 0.0, seed: int = 0, observer: bool = True) -> CaseResult:
    config = CONFIG if observer else without_observer()
    return run_case(CASES[name], config, T200, heading_deg=heading_deg, seed=seed)[0]


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_sway_suppression_shortens_the_decay(axis: str) -> None:
    without = run_decay(CONFIG, T200, axis, sway_suppression=False)
    with_ = run_decay(CONFIG, T200, axis, sway_suppression=True)
    assert with_.settle_time_s < without.settle_time_s
    if axis == "roll":  # roll is the lightly damped axis (zeta 0.2), where suppression matters most
        assert with_.settle_time_s < 0.8 * without.settle_time_s


@pytest.mark.parametrize(("off", "on"), [("1-1", "2-1"), ("1-5", "2-5")])
def test_sway_suppression_lowers_roll_and_pitch_rates_in_waves(off: str, on: str) -> None:
    a, b = case(off), case(on)
    assert b.roll_rate_rms_rad_s < 0.9 * a.roll_rate_rms_rad_s
    assert b.pitch_rate_rms_rad_s < a.pitch_rate_rms_rad_s


def test_calm_water_square_is_flown_accurately() -> None:
    r = case("3-0")
    assert r.completed
    assert r.cross_track_rms_m < 0.03
    assert r.cross_track_max_m < 0.10
    assert r.corner_miss_max_m <= CONFIG.controller.reach_radius_m


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 180.0])
def test_path_following_beats_heading_for_the_corner_in_30cm_waves(heading_deg: float) -> None:
    follow, direct = case("3-1", heading_deg), case("2-5", heading_deg)
    assert follow.completed and direct.completed
    # Both reach every corner (inside the correction circle); without path following the boat strays
    # between them (Figs. 10-12).
    assert direct.corner_miss_max_m <= CONFIG.controller.circle_radius_m
    assert follow.cross_track_rms_m < 0.5 * direct.cross_track_rms_m
    assert follow.cross_track_max_m < 0.6 * direct.cross_track_max_m


@pytest.mark.parametrize("heading_deg", [0.0, 45.0, 90.0, 180.0])
def test_the_30cm_2s_case_with_path_following_and_sway_suppression(heading_deg: float) -> None:
    # The bound is RMS <= 0.10 m and max <= 0.25 m. Measured (seed 0): RMS 0.049 / 0.046 / 0.028 /
    # 0.049 m, max 0.134 / 0.124 / 0.101 / 0.126 m at 0 / 45 / 90 / 180 deg; seeds 0-3 in
    # docs/path-following.md. The bounds below guard those numbers with a margin, inside the issue's.
    r = case("3-1", heading_deg)
    assert r.completed
    assert r.cross_track_rms_m < 0.07
    assert r.cross_track_max_m < 0.18


def test_the_disturbance_observer_is_what_meets_the_bound() -> None:
    # The paper's law alone (observer gain 0) measured 0.109 m RMS / 0.40 m max in beam seas: the 26 N
    # mean drift force outruns the integral and the first-order force is not rejected.
    on, off = case("3-1", 90.0), case("3-1", 90.0, observer=False)
    assert off.cross_track_max_m > 0.3
    assert on.cross_track_rms_m < 0.4 * off.cross_track_rms_m
    assert on.cross_track_max_m < 0.4 * off.cross_track_max_m
    # The price: thrust against the wave force, applied below the centre of gravity, rolls the boat more.
    assert on.roll_rate_rms_rad_s > off.roll_rate_rms_rad_s


def test_every_table2_case_completes_the_square() -> None:
    for name in ("1-0", "1-4", "2-6", "3-2"):
        r = case(name)
        assert r.completed, name
        assert r.corner_miss_max_m <= CONFIG.controller.circle_radius_m, name
    assert square().points().shape == (5, 2)


@pytest.mark.parametrize(("seed", "heading_deg"), [(22, -60.0), (5, 150.0)])
def test_a_fixed_duration_run_keeps_station_after_its_mission(seed: int, heading_deg: float) -> None:
    """A run longer than its mission holds the last waypoint against the wave drift (it used to drift with the
    thrusters off, 10.9 m in 82 s for the first case, through the quay face)."""
    waves = {"waves.height_m": 0.2, "waves.period_s": 2.5, "waves.heading_deg": heading_deg}
    scenario = resolve_scenario("open-sea-square", {"seed": seed, "duration_s": 90.0, **waves})
    run = run_scenario(scenario, CONFIG, T200)
    traj = run.trajectory
    done = traj.segment >= len(scenario.mission_S_m)  # the start is the path's first point
    held_s = (int(traj.time_ns[-1]) - int(traj.time_ns[done][0])) / 1e9
    assert run.mission_done and 10 < held_s < 40  # done with time to spare
    last_x = scenario.start.x_m + scenario.mission_S_m[-1][0]  # S is the start pose, heading along +x
    last_y = scenario.start.y_m + scenario.mission_S_m[-1][1]
    away = np.hypot(traj.pose_xy_psi[done, 0] - last_x, traj.pose_xy_psi[done, 1] - last_y)
    assert float(away.max()) < 0.5, float(away.max())
    assert traj.duration_s == pytest.approx(90.0, abs=0.1)  # and the run was not cut at the mission's end
