"""How much faster than real time a full simulated recording is made (python -m pierlio.benchmarks.sensor_speed).

Each scenario is flown and sensed with every sensor (VLP-16 rays and packets, decoded sweeps, IMU, GNSS with
UBX, ground truth) and written to a real bag; the peer measured in the same run is the closed-loop dynamics
of that very run, so the ratio says what the sensors and the bag cost on top of the boat itself.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pierlio.drivers.t200 import T200Model
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.record import record
from pierlio.sim.scenario import builtin_scenario

SCENARIOS = ("under-pier", "open-sea-square", "table2-3-1")


def main(seconds: float = 30.0) -> None:
    table = Table(title=f"simulating {seconds:g} s with all sensors (30 cm / 2 s waves)")
    for col in ("scenario", "wall s", "x real time", "dynamics x real time", "sensors+bag / dynamics", "stages s"):
        table.add_column(col)
    config, t200 = load_boat_config(), T200Model.default()
    for name in SCENARIOS:
        base = builtin_scenario(name)
        scenario = base.model_copy(
            update={"duration_s": seconds, "waves": base.waves.model_copy(update={"height_m": 0.3, "period_s": 2.0})}
        )
        with tempfile.TemporaryDirectory() as tmp:
            tic = time.perf_counter()
            _, stats = record(scenario, config, t200, Path(tmp) / "bag")
            wall = time.perf_counter() - tic
        dynamics = stats.wall_s["dynamics"]
        stages = ", ".join(f"{k} {v:.2f}" for k, v in stats.wall_s.items())
        table.add_row(
            name,
            f"{wall:.2f}",
            f"{seconds / wall:.1f}",
            f"{seconds / dynamics:.0f}",
            f"{(wall - dynamics) / dynamics:.1f}",
            stages,
        )
    Console(width=200).print(table)


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 30.0)
