"""Table II of the paper on the simulated boat: each case closed loop on truth, with its metrics."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from pierlio.benchmarks.metrics import corner_miss, distance_to_polyline, rms
from pierlio.drivers.t200 import T200Model
from pierlio.nav.controller import Controller, Switches
from pierlio.nav.mission import Mission, square
from pierlio.nav.start_frame import StartFrame
from pierlio.sim import dynamics as dyn
from pierlio.sim import waves
from pierlio.sim.boat import make_allocator, make_model
from pierlio.sim.boat_config import BoatConfig
from pierlio.sim.closed_loop import RunSettings, Trajectory, controller_policy, simulate
from pierlio.sim.table2 import Table2Case


@dataclass(frozen=True)
class CaseResult:
    """One row of results.json."""

    case: str
    wave_height_m: float
    wave_period_s: float
    wave_heading_deg: float
    sway_suppression: bool
    path_following: bool
    completed: bool
    duration_s: float
    cross_track_rms_m: float
    cross_track_max_m: float
    corner_miss_max_m: float
    roll_rate_rms_rad_s: float
    pitch_rate_rms_rad_s: float
    allocation_saturated_share: float

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def wave_field(case: Table2Case, heading_deg: float, seed: int) -> waves.WaveField:
    """The case's regular wave; the seed picks its phase when the boat starts (the pool is not synchronised)."""
    if case.wave_height_m == 0:
        return waves.calm()
    phase = float(np.random.default_rng(seed).uniform(0.0, 2 * math.pi))
    return waves.regular(case.wave_height_m, case.wave_period_s, math.radians(heading_deg), phase)


def run_case(
    case: Table2Case,
    config: BoatConfig,
    t200: T200Model,
    heading_deg: float = 0.0,
    seed: int = 0,
    timeout_s: float = 180.0,
    mission: Mission | None = None,
) -> tuple[CaseResult, Trajectory, Mission]:
    """Fly the mission (the 5 m square by default) in the case's waves; truth feedback."""
    mission = mission or square()
    model = make_model(
        config.hull, config.hydro, config.seakeeping, config.thrusters, wave_field(case, heading_deg, seed)
    )
    gains = config.controller
    controller = Controller(
        gains,
        make_allocator(config.thrusters, t200, gains.use_null_space),
        mission,
        Switches(sway_suppression=case.sway_suppression, path_following=case.path_following),
    )
    saturated: list[bool] = []
    policy = controller_policy(
        controller,
        StartFrame.at_pose([0.0, 0.0, 0.0]),
        gains.control_rate_hz,
        observe=lambda out: saturated.append(out.scale < 1.0),
    )

    settings = RunSettings(
        duration_s=timeout_s, control_rate_hz=gains.control_rate_hz, voltage_v=config.thrusters.voltage_v
    )
    traj = simulate(model, policy, settings, dyn.initial_state(), t200, lambda: controller.state.segment)
    result = _score(case, heading_deg, traj, mission, controller.done, float(np.mean(saturated)))
    return result, traj, mission


def _score(
    case: Table2Case, heading_deg: float, traj: Trajectory, mission: Mission, done: bool, sat: float
) -> CaseResult:
    pts = mission.points()
    xy = traj.pose_xy_psi[:, :2]
    xtrack = distance_to_polyline(xy, pts)
    return CaseResult(
        case=case.name,
        wave_height_m=case.wave_height_m,
        wave_period_s=case.wave_period_s,
        wave_heading_deg=heading_deg,
        sway_suppression=case.sway_suppression,
        path_following=case.path_following,
        completed=done,
        duration_s=round(traj.duration_s, 3),
        cross_track_rms_m=rms(xtrack),
        cross_track_max_m=float(xtrack.max()),
        corner_miss_max_m=float(corner_miss(xy, pts[1:]).max()),
        roll_rate_rms_rad_s=rms(traj.body_rates_rad_s[:, 0]),
        pitch_rate_rms_rad_s=rms(traj.body_rates_rad_s[:, 1]),
        allocation_saturated_share=sat,
    )
