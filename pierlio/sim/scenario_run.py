"""Flying a scenario's mission closed loop on the true state, keeping the truth every sensor will sample."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pierlio.drivers.t200 import T200Model
from pierlio.nav.controller import Controller, Switches
from pierlio.nav.mission import Mission
from pierlio.nav.start_frame import StartFrame
from pierlio.sim import dynamics as dyn
from pierlio.sim import waves
from pierlio.sim.boat import make_allocator, make_model
from pierlio.sim.boat_config import BoatConfig
from pierlio.sim.closed_loop import RunSettings, Trajectory, controller_policy, simulate
from pierlio.sim.scenario import Scenario
from pierlio.sim.track import MotionTrack


@dataclass(frozen=True)
class ScenarioRun:
    """The closed-loop result: the control-rate trajectory, the dense truth, and what made them."""

    scenario: Scenario
    trajectory: Trajectory
    track: MotionTrack
    wave_field: waves.WaveField
    mission_done: bool


def wave_field(scenario: Scenario) -> waves.WaveField:
    """The scenario's sea; the seed picks the phases (regular) or the random components (irregular)."""
    spec = scenario.waves
    if spec.height_m == 0:
        return waves.calm()
    heading = math.radians(spec.heading_deg)
    rng = np.random.default_rng(scenario.seed)
    if spec.spectrum == "regular":
        return waves.regular(spec.height_m, spec.period_s, heading, float(rng.uniform(0.0, 2 * math.pi)))
    return waves.irregular(spec.height_m, spec.period_s, heading, scenario.seed, spectrum=spec.spectrum)


def run_scenario(scenario: Scenario, config: BoatConfig, t200: T200Model) -> ScenarioRun:
    """Simulate until the mission is done (or ``duration_s``), at least long enough for one LiDAR sweep."""
    field = wave_field(scenario)
    current = dyn.Current(scenario.current.speed_m_s, math.radians(scenario.current.heading_deg))
    model = make_model(config.hull, config.hydro, config.seakeeping, config.thrusters, field, current)
    gains = config.controller
    mission = Mission(name=scenario.name, waypoints_m=list(scenario.mission_S_m))
    controller = Controller(
        gains,
        make_allocator(config.thrusters, t200, gains.use_null_space),
        mission,
        Switches(sway_suppression=scenario.sway_suppression, path_following=scenario.path_following),
    )
    start = scenario.start
    start_frame = StartFrame.at_pose([start.x_m, start.y_m, scenario.start_yaw_rad])
    fixed = scenario.duration_s is not None
    # With a fixed duration the boat keeps station at the last waypoint instead of ending the run. (It used to
    # get zero thrust from then on and drift with the waves: an open-sea square in 0.2 m / 2.5 s waves from
    # -60 deg, seed 22, drifted 10.9 m in the 82 s after its mission ended, through the quay face, and the
    # LiDAR of a 300 s run then saw the inside of the quay. Held, it stays within 0.15 m of the waypoint.)
    policy = controller_policy(controller, start_frame, gains.control_rate_hz, end_when_done=not fixed)
    settings = RunSettings(
        duration_s=scenario.duration_s if scenario.duration_s is not None else scenario.timeout_s,
        control_rate_hz=gains.control_rate_hz,
        voltage_v=config.thrusters.voltage_v,
        keep_states=True,
    )
    state0 = dyn.initial_state(start.x_m, start.y_m, scenario.start_yaw_rad)
    traj = simulate(model, policy, settings, state0, t200, lambda: controller.state.segment)
    assert traj.states is not None
    track = MotionTrack(traj.states, settings.physics_rate_hz, scenario.start_ns)
    return ScenarioRun(scenario, traj, track, field, controller.done)
