"""`pierlio bench drift|gnss|speed|table2|report`: thin wiring onto pierlio.benchmarks.bench."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from pierlio.benchmarks.bench.bags import BagSource
from pierlio.benchmarks.bench.benches import DEFAULT_ESTIMATORS, Kind, bench_bags, sweep_bags
from pierlio.benchmarks.bench.estimators import resolve_estimators
from pierlio.benchmarks.bench.report import SUMMARY_COLUMNS, regenerate, summary_rows
from pierlio.benchmarks.bench.results import Results, read_results
from pierlio.benchmarks.bench.runner import Engine
from pierlio.benchmarks.bench.suite import SuiteSettings
from pierlio.benchmarks.bench.sweep import expand, load_sweep
from pierlio.core.errors import ConfigError
from pierlio.core.model import load_model
from pierlio.lio.config import EstimatorConfig
from pierlio.recordings.topics import Topics
from pierlio.sim.table2 import select_cases

console = Console(width=140) if Console().width < 140 else Console()
bench_app = typer.Typer(
    help="Benchmarks: drift vs wave rate, GNSS on/off, Table II with SLAM, speed; reports.", no_args_is_help=True
)


class EngineOption(str, Enum):
    dask = "dask"
    ray = "ray"


BagsArg = Annotated[list[Path] | None, typer.Argument(help="bags with a ground-truth topic", show_default=False)]
SweepOpt = Annotated[Path | None, typer.Option("--sweep", help="a sweep spec YAML (config/sweeps/waves.yaml)")]
OutOpt = Annotated[Path, typer.Option("--out", help="results go to OUT/<timestamp>/ with OUT/latest")]
EstOpt = Annotated[str | None, typer.Option("--estimators", help="comma-separated names, or all")]
SegOpt = Annotated[float, typer.Option("--segment", help="segment length along the truth path, m")]
WorkersOpt = Annotated[int, typer.Option("--workers", help="parallel local processes")]
TruthOpt = Annotated[str | None, typer.Option("--truth-topic", help="ground-truth Odometry topic")]
EngineOpt = Annotated[EngineOption | None, typer.Option("--engine", help="hand the jobs to a running cluster")]
AddressOpt = Annotated[str | None, typer.Option("--address", help="the cluster's scheduler address")]
CacheOpt = Annotated[Path | None, typer.Option("--cache", help="simulated-bag cache (default: OUT/cache)")]
ConfigOpt = Annotated[
    Path | None, typer.Option("--config", help="estimator settings YAML for our variants, as `pierlio run` takes")
]


@contextmanager
def progress_bar(what: str) -> Iterator[Progress]:
    with Progress(
        TextColumn(f"[bold]{what}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        yield bar


def _run(
    kind: Kind,
    bags: list[Path] | None,
    sweep: Path | None,
    out: Path,
    estimators: str | None,
    segment: float,
    workers: int,
    truth_topic: str | None,
    engine: EngineOption | None,
    address: str | None,
    cache: Path | None,
    config: Path | None = None,
) -> None:
    if bool(bags) == (sweep is not None):
        raise ConfigError("give either bag paths or --sweep SPEC (one of the two)")
    if not segment > 0:
        raise ConfigError(f"--segment must be a positive length in metres, not {segment}")
    names = resolve_estimators(estimators, DEFAULT_ESTIMATORS[kind])
    settings_base = load_model(EstimatorConfig, config) if config is not None else None
    runner = Engine(workers, engine.value if engine else None, address)
    topics = Topics(truth=truth_topic) if truth_topic else Topics()
    failed: list[tuple[str, str]] = []
    extra: dict[str, object] = {}
    if sweep is not None:
        spec = load_sweep(sweep)
        cache_dir = cache or (Path(spec.cache_dir) if spec.cache_dir else out / "cache")
        expand(spec, cache_dir)  # a bad value fails here, in one line, before any bar is drawn
        with progress_bar("simulating bags") as bar:
            task = bar.add_task("", total=None)
            made = sweep_bags(
                spec, cache_dir, runner, lambda d, n, label: bar.update(task, completed=d, total=n, description=label)
            )
        console.print(
            f"{len(made.bags)} bag(s) from {sweep} ({made.generated} simulated, the rest cached in {cache_dir})"
        )
        sources, failed = made.bags, made.failed
        extra = {"sweep": spec.model_dump(), "cache_dir": str(cache_dir)}
    else:
        sources = [_source(p) for p in bags or []]
    settings = SuiteSettings(names, segment, topics, runner, estimator_config=settings_base)
    if settings_base is not None:
        extra["estimator_config"] = {"file": str(config), **settings_base.model_dump(mode="json")}
    command = "pierlio " + shlex.join(sys.argv[1:])
    with progress_bar(f"{kind}: {len(sources)} bag(s) x {len(names)} estimator(s)") as bar:
        task = bar.add_task("", total=None)
        folder, results = bench_bags(
            kind,
            sources,
            settings,
            out,
            command,
            lambda d, n, label: bar.update(task, completed=d, total=n, description=label),
            extra,
            failed,
        )
    print_summary(results, folder)


def _source(path: Path) -> BagSource:
    # A cached sweep bag lives in <name>-<hash>/bag: its folder's name says more than "bag".
    name = path.parent.name if path.name == "bag" else (path.stem if path.is_file() else path.name)
    return BagSource(path, name)


def print_summary(results: Results, folder: Path) -> None:
    table = Table(title=results.title)
    for col in SUMMARY_COLUMNS:
        table.add_column(col, justify="left" if col == "estimator" else "right")
    for row in summary_rows(results):
        table.add_row(*row)
    console.print(table)
    failed = [r for r in results.runs if not r.ok] + [t for t in results.table2 if not t.ok]
    if failed:
        console.print(f"[yellow]{len(failed)} failed run(s): see the report[/]")
    console.print(f"report: {folder / 'report.md'}")


@bench_app.command()
def drift(
    bags: BagsArg = None,
    sweep: SweepOpt = None,
    out: OutOpt = Path("results"),
    estimators: EstOpt = None,
    segment: SegOpt = 5.0,
    workers: WorkersOpt = 1,
    truth_topic: TruthOpt = None,
    engine: EngineOpt = None,
    address: AddressOpt = None,
    cache: CacheOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Drift (% of distance per segment) versus the wave-induced roll/pitch rate, one curve per estimator."""
    _run("drift", bags, sweep, out, estimators, segment, workers, truth_topic, engine, address, cache, config)


@bench_app.command()
def gnss(
    bags: BagsArg = None,
    sweep: SweepOpt = None,
    out: OutOpt = Path("results"),
    estimators: EstOpt = None,
    segment: SegOpt = 5.0,
    workers: WorkersOpt = 1,
    truth_topic: TruthOpt = None,
    engine: EngineOpt = None,
    address: AddressOpt = None,
    cache: CacheOpt = None,
    config: ConfigOpt = None,
) -> None:
    """ATE and drift with and without GNSS factors, open sea and under the pier separately."""
    _run("gnss", bags, sweep, out, estimators, segment, workers, truth_topic, engine, address, cache, config)


@bench_app.command()
def speed(
    bags: BagsArg = None,
    sweep: SweepOpt = None,
    out: OutOpt = Path("results"),
    estimators: EstOpt = None,
    workers: WorkersOpt = 1,
    truth_topic: TruthOpt = None,
    engine: EngineOpt = None,
    address: AddressOpt = None,
    cache: CacheOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Processing time per scan and real-time factor per estimator, with the ratio to plain kiss-icp."""
    _run("speed", bags, sweep, out, estimators, 5.0, workers, truth_topic, engine, address, cache, config)


@bench_app.command()
def table2(
    out: OutOpt = Path("results"),
    seeds: Annotated[int, typer.Option(help="seeds per case")] = 1,
    cases: Annotated[str, typer.Option(help="comma-separated cases such as 1-1,2-1,3-1, or all")] = "all",
    workers: WorkersOpt = 1,
    engine: EngineOpt = None,
    address: AddressOpt = None,
) -> None:
    """The paper's 17 cases flown on the estimator's pose (SLAM in the loop), with its findings checked."""
    from pierlio.benchmarks.bench.table2_bench import run_table2_bench

    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, not {seeds}")
    select_cases(cases)  # an unknown case fails here, before any bar is drawn
    runner = Engine(workers, engine.value if engine else None, address)
    command = "pierlio " + shlex.join(sys.argv[1:])
    with progress_bar("Table II, SLAM in the loop") as bar:
        task = bar.add_task("", total=None)
        folder, results = run_table2_bench(
            out,
            cases,
            seeds,
            runner,
            command,
            lambda d, n, label: bar.update(task, completed=d, total=n, description=label),
        )
    from pierlio.benchmarks.bench.table2_bench import findings_table

    console.print(findings_table(results))
    console.print(f"report: {folder / 'report.md'}")


@bench_app.command()
def report(folder: Annotated[Path, typer.Argument(help="a results folder (or OUT, for OUT/latest)")]) -> None:
    """Rebuild report.md, the CSVs and the plots of a results folder from its results.json alone."""
    path = regenerate(folder)
    results = read_results(path.parent)
    print_summary(results, path.parent)
