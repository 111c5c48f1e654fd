"""`pierlio simulate`: a scenario (built-in name or YAML file), its options, and a bag with ground truth."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from pierlio.core.errors import ConfigError
from pierlio.core.model import load_model, validate_mapping
from pierlio.drivers.t200 import T200Model
from pierlio.sim.boat_config import BoatConfig, load_boat_config
from pierlio.sim.record import RecordStats, record
from pierlio.sim.scenario import Scenario, builtin_scenario, scenario_names, with_pier

console = Console()


class Spectrum(str, Enum):
    regular = "regular"
    jonswap = "jonswap"
    ittc = "ittc"


class ReturnModeOption(str, Enum):
    strongest = "strongest"
    last = "last"
    dual = "dual"


class StorageOption(str, Enum):
    mcap = "mcap"
    sqlite3 = "sqlite3"


def resolve_scenario(name_or_path: str, overrides: dict[str, Any]) -> Scenario:
    """A built-in scenario or a YAML file, with the command line's values laid over it and re-validated."""
    path = Path(name_or_path)
    if name_or_path.endswith((".yaml", ".yml")) or path.is_file():
        base = load_model(Scenario, path)
    else:
        base = builtin_scenario(name_or_path)
    pier_keys = {k: overrides.pop(k) for k in ("length_m", "pile_spacing_m") if k in overrides}
    data = base.model_dump()
    for dotted, value in overrides.items():
        target = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            target = target[key]
        target[leaf] = value
    scenario = validate_mapping(Scenario, data, f"scenario {base.name}")
    if pier_keys:
        pier = validate_mapping(type(scenario.pier), {**scenario.pier.model_dump(), **pier_keys}, "pier")
        scenario = with_pier(scenario, pier)
    return scenario


def simulate(
    scenario: Annotated[str, typer.Argument(help=f"one of: {', '.join(scenario_names())}; or a scenario YAML")],
    out: Annotated[Path, typer.Option("--out", help="the bag to write (a rosbag2 folder; must not exist)")],
    duration: Annotated[float | None, typer.Option(help="seconds (default: until the mission is done)")] = None,
    seed: Annotated[int | None, typer.Option(help="random seed of waves and sensor noise")] = None,
    wave_height: Annotated[float | None, typer.Option(help="wave height (significant height if irregular), m")] = None,
    wave_period: Annotated[float | None, typer.Option(help="wave period (peak period if irregular), s")] = None,
    wave_heading: Annotated[float | None, typer.Option(help="direction the waves travel, deg from east")] = None,
    spectrum: Annotated[Spectrum | None, typer.Option(help="regular waves or an irregular sea")] = None,
    current: Annotated[float | None, typer.Option(help="current speed, m/s")] = None,
    current_heading: Annotated[float | None, typer.Option(help="direction the current flows, deg")] = None,
    sway_suppression: Annotated[bool | None, typer.Option("--sway-suppression/--no-sway-suppression")] = None,
    path_following: Annotated[bool | None, typer.Option("--path-following/--no-path-following")] = None,
    pier_length: Annotated[float | None, typer.Option(help="pier deck length, m")] = None,
    pile_spacing: Annotated[float | None, typer.Option(help="pile spacing along the pier, m")] = None,
    imu_rate: Annotated[float | None, typer.Option(help="IMU rate, Hz (100-1000)")] = None,
    return_mode: Annotated[ReturnModeOption | None, typer.Option(help="VLP-16 return mode")] = None,
    storage: Annotated[StorageOption, typer.Option(help="rosbag2 storage")] = StorageOption.mcap,
    config: Annotated[Path | None, typer.Option(help="boat config YAML (default: the reference boat)")] = None,
    slam_in_loop: Annotated[
        bool,
        typer.Option(
            "--slam-in-loop",
            help="steer on the estimator's pose (truth kept by the simulator); --out is then a folder for "
            "results.json and the bag",
        ),
    ] = False,
) -> None:
    """Simulate a scenario with every sensor and write a rosbag2 with ground truth."""
    options: dict[str, Any] = {
        "duration_s": duration,
        "seed": seed,
        "waves.height_m": wave_height,
        "waves.period_s": wave_period,
        "waves.heading_deg": wave_heading,
        "waves.spectrum": spectrum.value if spectrum else None,
        "current.speed_m_s": current,
        "current.heading_deg": current_heading,
        "sway_suppression": sway_suppression,
        "path_following": path_following,
        "length_m": pier_length,
        "pile_spacing_m": pile_spacing,
        "imu.rate_hz": imu_rate,
        "lidar.return_mode": return_mode.value if return_mode else None,
    }
    chosen = resolve_scenario(scenario, {k: v for k, v in options.items() if v is not None})
    if out.exists():
        raise ConfigError(f"{out}: already exists (choose a new path; bags are never overwritten)")
    boat = load_boat_config(config)
    if slam_in_loop:
        _slam_in_loop(chosen, boat, out, storage.value)
        return
    with Progress(
        TextColumn(f"[bold]{chosen.name}"), BarColumn(), TaskProgressColumn(), TimeElapsedColumn(), console=console
    ) as bar:
        task = bar.add_task("sensors", total=1.0)
        run, stats = record(chosen, boat, T200Model.default(), out, storage.value,
                            progress=lambda share: bar.update(task, completed=share))  # fmt: skip
    _summary(chosen, stats, run.mission_done, out)


def _slam_in_loop(scenario: Scenario, boat: BoatConfig, out: Path, storage: Literal["mcap", "sqlite3"]) -> None:
    """The mission flown on the estimator's pose: DIR/results.json (metrics against truth) and DIR/bag."""
    import json

    from pierlio.benchmarks.slam_loop import run_slam_in_loop
    from pierlio.lio.config import EstimatorConfig

    try:
        out.mkdir(parents=True)
    except OSError as err:
        raise ConfigError(f"{out}: cannot create the output folder: {err}") from err
    with Progress(
        TextColumn(f"[bold]{scenario.name} (SLAM in the loop)"), BarColumn(), TaskProgressColumn(),
        TextColumn("{task.description}"), TimeElapsedColumn(), console=console,
    ) as bar:  # fmt: skip
        task = bar.add_task("", total=1.0)

        def progress(sim_s: float, share: float) -> None:
            bar.update(task, completed=share, description=f"{sim_s:.0f} s simulated")

        result = run_slam_in_loop(scenario, boat, T200Model.default(), EstimatorConfig(), out / "bag",
                                  storage=storage, progress=progress)  # fmt: skip
    (out / "results.json").write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    table = Table(title=f"{scenario.name}: steered on the estimate, scored against truth")
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        ("mission", "done" if result.completed else "not done"),
        ("S defined at", f"{result.start_defined_s:.2f} s"),
        ("cross-track RMS / max (truth)", f"{result.cross_track_rms_m:.3f} / {result.cross_track_max_m:.3f} m"),
        ("estimate error in S, RMS / max", f"{result.nav_error_rms_m:.3f} / {result.nav_error_max_m:.3f} m"),
        (f"estimator ATE ({result.ate_alignment})", f"{result.ate_rmse_m:.3f} m"),
        ("roll / pitch rate RMS", f"{result.roll_rate_rms_rad_s:.3f} / {result.pitch_rate_rms_rad_s:.3f} rad/s"),
        ("speed", f"{result.realtime_factor:.1f}x real time"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    console.print(f"wrote {out / 'results.json'} and {out / 'bag'}")


def _summary(scenario: Scenario, stats: RecordStats, done: bool, out: Path) -> None:
    mission = "done" if done else "not done"
    table = Table(title=f"{scenario.name}: {stats.sim_duration_s:.1f} s simulated, mission {mission}")
    table.add_column("topic")
    table.add_column("messages", justify="right")
    for topic, count in sorted(stats.messages.items()):
        table.add_row(topic, str(count))
    console.print(table)
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in stats.wall_s.items())
    console.print(f"{stats.realtime_factor:.1f}x real time ({stages})")
    console.print(f"wrote {out}")
