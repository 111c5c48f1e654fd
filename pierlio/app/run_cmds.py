"""`pierlio table2` and `pierlio decay`: closed-loop runs of the paper's experiments on the simulator."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import track
from rich.table import Table

from pierlio.benchmarks.decay import run_decay
from pierlio.benchmarks.plots import plot_case, plot_decay
from pierlio.benchmarks.table2 import CaseResult, run_case
from pierlio.core.errors import ConfigError
from pierlio.drivers.t200 import T200Model
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.table2 import select_cases

console = Console(width=132) if Console().width < 132 else Console()

ConfigOpt = Annotated[Path | None, typer.Option("--config", help="boat YAML (default: the reference boat)")]
OutOpt = Annotated[Path, typer.Option("--out", help="folder for results, tables and plots")]


def _prepare_out(out: Path) -> Path:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create output folder {out}: {err.strerror or err}") from err
    return out


def table2(
    out: OutOpt,
    cases: Annotated[str, typer.Option(help="comma-separated cases such as 1-1,2-1,3-1, or all")] = "all",
    wave_heading: Annotated[float, typer.Option("--wave-heading", help="direction the waves travel, deg")] = 0.0,
    seed: Annotated[int, typer.Option(help="picks the wave phase at the start")] = 0,
    config: ConfigOpt = None,
) -> None:
    """Run the paper's Table II cases on the 5 m square (truth feedback); write results.json/.md and plots."""
    if not math.isfinite(wave_heading):
        raise ConfigError("--wave-heading must be a finite number of degrees")
    selected = select_cases(cases)
    boat = load_boat_config(config)
    t200 = T200Model.default()
    out = _prepare_out(out)
    results: list[CaseResult] = []
    for case in track(selected, description="Table II cases", console=console, transient=True):
        result, traj, mission = run_case(case, boat, t200, heading_deg=wave_heading, seed=seed)
        plot_case(out / f"case-{case.name}.png", result, traj, mission.points())
        results.append(result)
    (out / "results.json").write_text(json.dumps([r.as_dict() for r in results], indent=2) + "\n")
    (out / "results.md").write_text(_markdown(results, wave_heading, seed))
    console.print(_table(results))
    console.print(f"wrote {out / 'results.json'}, {out / 'results.md'} and {len(results)} plots")


COLUMNS = [
    ("case", "case", "{}"),
    ("wave_height_m", "H m", "{:.2f}"),
    ("wave_period_s", "T s", "{:g}"),
    ("sway_suppression", "sway", "{}"),
    ("path_following", "path", "{}"),
    ("completed", "done", "{}"),
    ("duration_s", "time s", "{:.1f}"),
    ("cross_track_rms_m", "xtrk RMS m", "{:.3f}"),
    ("cross_track_max_m", "xtrk max m", "{:.3f}"),
    ("corner_miss_max_m", "corner m", "{:.3f}"),
    ("roll_rate_rms_rad_s", "roll rad/s", "{:.3f}"),
    ("pitch_rate_rms_rad_s", "pitch rad/s", "{:.3f}"),
]


def _cells(r: CaseResult) -> list[str]:
    d = r.as_dict()
    return [("yes" if v else "no") if isinstance(v := d[key], bool) else fmt.format(v) for key, _, fmt in COLUMNS]


def _table(results: list[CaseResult]) -> Table:
    table = Table(title="Table II on the simulated boat (truth feedback)")
    for _, head, _ in COLUMNS:
        table.add_column(head, justify="right")
    for r in results:
        table.add_row(*_cells(r))
    return table


def _markdown(results: list[CaseResult], heading_deg: float, seed: int) -> str:
    lines = [
        "# Table II on the simulated boat",
        "",
        f"Regular waves travelling at {heading_deg:g} deg, seed {seed}; the 5 m square; the controller reads truth.",
        "",
        "| " + " | ".join(head for _, head, _ in COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in results]
    return "\n".join(lines) + "\n"


def decay(
    out: OutOpt,
    axis: Annotated[str, typer.Option(help="roll or pitch")] = "roll",
    initial_rate: Annotated[float, typer.Option("--initial-rate", help="rad/s given by the push")] = 0.5,
    config: ConfigOpt = None,
) -> None:
    """The "pushed by hand" test: decay of an initial roll/pitch rate with and without sway suppression."""
    if not (math.isfinite(initial_rate) and 0 < abs(initial_rate) <= 3.0):
        raise ConfigError("--initial-rate must be a non-zero rate of at most 3 rad/s")
    boat = load_boat_config(config)
    t200 = T200Model.default()
    out = _prepare_out(out)
    runs = [run_decay(boat, t200, axis, sway, initial_rate) for sway in (False, True)]
    plot_decay(out / f"decay-{axis}.png", runs)
    summary = {
        "axis": axis,
        "initial_rate_rad_s": initial_rate,
        "settle_time_without_s": runs[0].settle_time_s,
        "settle_time_with_s": runs[1].settle_time_s,
    }
    (out / f"decay-{axis}.json").write_text(json.dumps(summary, indent=2) + "\n")
    console.print(
        f"{axis} rate decays below 10 % in {runs[0].settle_time_s:.2f} s without sway suppression, "
        f"{runs[1].settle_time_s:.2f} s with it; plot: {out / f'decay-{axis}.png'}"
    )
