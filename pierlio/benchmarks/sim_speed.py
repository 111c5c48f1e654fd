"""How much faster than real time the closed-loop simulation runs (python -m pierlio.benchmarks.sim_speed).

The peer measured in the same run is the same case with the thrusters off, i.e. the physics alone: the
ratio shows what the controller, the allocation and the T200 curve cost on top of the dynamics.
"""

from __future__ import annotations

import time

from pierlio.benchmarks.table2 import run_case, wave_field
from pierlio.drivers.t200 import T200Model
from pierlio.sim import dynamics as dyn
from pierlio.sim.boat import make_model
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.closed_loop import RunSettings, simulate
from pierlio.sim.table2 import CASES


def main() -> None:
    config, t200 = load_boat_config(), T200Model.default()
    case = CASES["3-1"]
    start = time.perf_counter()
    _, traj, _ = run_case(case, config, t200)
    closed = time.perf_counter() - start
    model = make_model(config.hull, config.hydro, config.seakeeping, config.thrusters, wave_field(case, 0.0, 0))
    start = time.perf_counter()
    simulate(model, None, RunSettings(duration_s=traj.duration_s), dyn.initial_state(), t200)
    physics = time.perf_counter() - start
    rate = config.controller.control_rate_hz
    print(f"case 3-1: {traj.duration_s:.1f} s simulated (200 Hz physics, {rate:g} Hz control)")
    print(f"closed loop : {closed:.2f} s wall, {traj.duration_s / closed:.1f}x real time")
    print(f"physics only: {physics:.2f} s wall, {traj.duration_s / physics:.1f}x real time")
    print(f"controller + allocation + T200 cost: {closed / physics:.2f}x the physics alone")


if __name__ == "__main__":
    main()
