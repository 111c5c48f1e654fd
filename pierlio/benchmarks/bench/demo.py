"""The main demo: a simulated `mixed` run (open sea, under the pier, back out) in 30 cm / 2 s waves, cached;
ours with and without GNSS and plain kiss-icp on it; the report with its plots."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pierlio.benchmarks.bench.benches import DEFAULT_ESTIMATORS, bench_bags, sweep_bags
from pierlio.benchmarks.bench.results import Results
from pierlio.benchmarks.bench.runner import Engine, Progress
from pierlio.benchmarks.bench.suite import SuiteSettings
from pierlio.benchmarks.bench.sweep import SweepSpec

DEMO_SPEC = SweepSpec(scenario="mixed", wave_height_m=[0.3], wave_period_s=[2.0], seed=[0])


@dataclass(frozen=True)
class DemoSettings:
    out: Path = Path("results")
    workers: int = 2
    spec: SweepSpec = DEMO_SPEC


def run_demo(
    settings: DemoSettings,
    command: str = "pierlio demo",
    simulating: Progress | None = None,
    running: Progress | None = None,
) -> tuple[Path, Results]:
    """Simulate (unless cached), run the three estimators with the pool, write the report; its folder."""
    engine = Engine(settings.workers)
    cache = settings.out / "cache"
    made = sweep_bags(settings.spec, cache, engine, simulating)
    suite = SuiteSettings(DEFAULT_ESTIMATORS["demo"], engine=engine)
    extra = {"sweep": settings.spec.model_dump(), "cache_dir": str(cache), "bag_simulated": made.generated > 0}
    return bench_bags("demo", made.bags, suite, settings.out, command, running, extra, made.failed)
