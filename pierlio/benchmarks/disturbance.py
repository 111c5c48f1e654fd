"""How hard the waves of each Table II case push the boat with its thrusters off.

Run ``python -m pierlio.benchmarks.disturbance``: per wave case, the drift in 60 s, the peak horizontal wave
force on the hull and its mean (drift) part, and the wave-frequency surge amplitude. The derivation of the
force is in docs/wave-disturbance.md; these numbers are what the controller's results stand against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pierlio.benchmarks.table2 import wave_field
from pierlio.drivers.t200 import T200Model
from pierlio.sim import dynamics as dyn
from pierlio.sim.boat import make_model
from pierlio.sim.boat_config import BoatConfig, load_boat_config
from pierlio.sim.closed_loop import RunSettings, simulate
from pierlio.sim.table2 import CASES


@dataclass(frozen=True)
class Disturbance:
    wave_height_m: float
    wave_period_s: float
    pushed_60s_m: float
    peak_force_n: float
    mean_force_n: float


def measure(config: BoatConfig, t200: T200Model, height_m: float, period_s: float) -> Disturbance:
    case = next(c for c in CASES.values() if (c.wave_height_m, c.wave_period_s) == (height_m, period_s))
    field = wave_field(case, 0.0, 0)
    model = make_model(config.hull, config.hydro, config.seakeeping, config.thrusters, field)
    traj = simulate(model, None, RunSettings(duration_s=60.0), dyn.initial_state(), t200)
    times = np.linspace(0.0, period_s, 200, endpoint=False)
    fx = np.array([model.wave_loads(0.0, 0.0, 0.0, float(t))[3] for t in times])
    return Disturbance(
        height_m, period_s, float(np.hypot(*traj.pose_xy_psi[-1, :2])), float(np.abs(fx).max()), float(fx.mean())
    )


def main() -> None:
    config, t200 = load_boat_config(), T200Model.default()
    waves = sorted({(c.wave_height_m, c.wave_period_s) for c in CASES.values() if c.wave_height_m > 0})
    _, hi = t200.limits_n(config.thrusters.voltage_v)
    print(f"thrusters off, head seas; the four T200s can push {4 * hi * np.sqrt(0.5):.0f} N forward in surge")
    print("H [m]  T [s]  pushed in 60 s [m]  peak force [N]  mean (drift) force [N]")
    for h, p in waves:
        d = measure(config, t200, h, p)
        print(f"{h:5.2f}  {p:5.1f}  {d.pushed_60s_m:18.2f}  {d.peak_force_n:14.1f}  {d.mean_force_n:22.2f}")


if __name__ == "__main__":
    main()
