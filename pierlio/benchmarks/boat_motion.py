"""Are the simulated wave-induced angular rates of a real boat's size and spectrum?

The reference is a real boat under way (a Furuno SCX-20's roll/pitch/yaw rates, NMEA 2000 PGN 130842, 10 Hz;
../shared/data/boat-motion/). For each run the statistics are the same: the standard deviation of the
roll and pitch rates and the frequency of their spectral peak (Welch). A bigger boat in a longer sea rolls
slower; what must match is the order of magnitude of the rates and a peak at the wave (encounter) frequency,
not the numbers of one particular hull.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.signal import welch

from pierlio.core.errors import RecordingError
from pierlio.nav.geometry import FloatArray


@dataclass(frozen=True)
class RateStats:
    """Angular-rate statistics of one run (deg/s, Hz)."""

    source: str
    duration_s: float
    roll_rate_std_deg_s: float
    pitch_rate_std_deg_s: float
    roll_peak_hz: float
    pitch_peak_hz: float

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def load_rates_csv(path: Path) -> tuple[FloatArray, FloatArray]:
    """(t_s (n,), rates_deg_s (n, 3) roll, pitch, yaw) from the reference CSV; a bad file is a clear error."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
        data = np.array(
            [[float(r["t_s"]), float(r["roll_rate_deg_s"]), float(r["pitch_rate_deg_s"]), float(r["yaw_rate_deg_s"])]
             for r in rows]
        )  # fmt: skip
    except (OSError, KeyError, ValueError, TypeError) as err:
        raise RecordingError(f"{path}: not an angular-rate CSV (t_s, roll/pitch/yaw_rate_deg_s): {err}") from err
    if data.shape[0] < 64 or not np.all(np.isfinite(data)) or np.any(np.diff(data[:, 0]) <= 0):
        raise RecordingError(f"{path}: needs at least 64 finite rows with increasing time")
    return data[:, 0], data[:, 1:]


def rate_stats(source: str, t_s: FloatArray, rates_deg_s: FloatArray) -> RateStats:
    """Statistics of roll (column 0) and pitch (column 1) rates sampled at (nearly) regular times."""
    fs = (t_s.size - 1) / float(t_s[-1] - t_s[0])
    nper = int(min(t_s.size, 2 ** math.floor(math.log2(max(fs * 60.0, 64)))))  # ~1 min windows
    peaks = []
    for col in (0, 1):
        freq, power = welch(rates_deg_s[:, col] - rates_deg_s[:, col].mean(), fs=fs, nperseg=nper)
        band = freq > 0.05  # below that is heading changes, not waves
        peaks.append(float(freq[band][np.argmax(power[band])]))
    return RateStats(
        source=source,
        duration_s=float(t_s[-1] - t_s[0]),
        roll_rate_std_deg_s=float(np.std(rates_deg_s[:, 0])),
        pitch_rate_std_deg_s=float(np.std(rates_deg_s[:, 1])),
        roll_peak_hz=peaks[0],
        pitch_peak_hz=peaks[1],
    )


def simulated_stats(scenario_names: list[str], duration_s: float = 120.0) -> list[RateStats]:
    """Fly each built-in scenario (truth feedback, no sensors) and take its body rates' statistics."""
    from pierlio.drivers.t200 import T200Model
    from pierlio.sim.boat_config import load_boat_config
    from pierlio.sim.scenario import builtin_scenario
    from pierlio.sim.scenario_run import run_scenario

    config, t200 = load_boat_config(), T200Model.default()
    out = []
    for name in scenario_names:
        scenario = builtin_scenario(name).model_copy(update={"duration_s": duration_s})
        traj = run_scenario(scenario, config, t200).trajectory
        out.append(rate_stats(name, traj.time_ns / 1e9, np.degrees(traj.body_rates_rad_s)))
    return out


def irregular_sea(name: str, hs_m: float, tp_s: float, heading_deg: float) -> RateStats:
    """The open-sea square in an irregular (JONSWAP) sea: closer to the reference boat's conditions."""
    from pierlio.drivers.t200 import T200Model
    from pierlio.sim.boat_config import load_boat_config
    from pierlio.sim.scenario import WaveSpec, builtin_scenario
    from pierlio.sim.scenario_run import run_scenario

    waves = WaveSpec(height_m=hs_m, period_s=tp_s, heading_deg=heading_deg, spectrum="jonswap")
    scenario = builtin_scenario("open-sea-square").model_copy(update={"waves": waves, "duration_s": 240.0})
    traj = run_scenario(scenario, load_boat_config(), T200Model.default()).trajectory
    return rate_stats(name, traj.time_ns / 1e9, np.degrees(traj.body_rates_rad_s))


def main() -> None:
    import json
    import sys

    from rich.console import Console
    from rich.table import Table

    default = Path("../shared/data/boat-motion/furuno-scx20-angular-rates.csv")
    reference = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    rows = [rate_stats("real boat (Furuno SCX-20)", *load_rates_csv(reference))]
    rows += simulated_stats(["table2-1-1", "table2-1-2", "table2-1-3", "table2-1-5", "table2-2-5"])
    rows.append(irregular_sea("open sea, JONSWAP Hs 0.3 m Tp 3 s", 0.3, 3.0, -60.0))
    rows.append(irregular_sea("open sea, JONSWAP Hs 0.5 m Tp 4.5 s", 0.5, 4.5, -60.0))
    rows.append(irregular_sea("open sea, JONSWAP Hs 0.2 m Tp 5 s", 0.2, 5.0, -60.0))
    table = Table(title="roll/pitch rates: simulated vs a real boat")
    for col in ("run", "roll std deg/s", "pitch std deg/s", "roll peak Hz", "pitch peak Hz"):
        table.add_column(col)
    for r in rows:
        table.add_row(r.source, f"{r.roll_rate_std_deg_s:.2f}", f"{r.pitch_rate_std_deg_s:.2f}",
                      f"{r.roll_peak_hz:.2f}", f"{r.pitch_peak_hz:.2f}")  # fmt: skip
    Console().print(table)
    print(json.dumps([r.as_dict() for r in rows]))


if __name__ == "__main__":
    main()
