"""One library function per benchmark, each writing a results folder and returning what it measured.

``bench_bags`` is drift, gnss and speed (they differ in default estimators and in the report's sections);
``sweep_bags`` turns a sweep spec into cached simulated bags first. The CLI is a thin layer over these.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pierlio.benchmarks.bench.bags import BagSource, check_bag
from pierlio.benchmarks.bench.report import write_report
from pierlio.benchmarks.bench.results import Results, RunData, Section, create_results_dir, utc_stamp, write_results
from pierlio.benchmarks.bench.runner import Engine, Progress, run_all
from pierlio.benchmarks.bench.suite import SuiteSettings, evaluate
from pierlio.benchmarks.bench.sweep import GenerateJob, SweepSpec, expand, generate
from pierlio.core.errors import ConfigError

Kind = Literal["drift", "gnss", "speed", "demo"]
DEFAULT_ESTIMATORS: dict[Kind, list[str]] = {
    "drift": ["ours", "ours-no-deskew", "ours-no-gnss", "ours-no-loops", "kiss-icp"],
    "gnss": ["ours", "ours-no-gnss"],
    "speed": ["ours", "kiss-icp"],
    "demo": ["ours", "ours-no-gnss", "kiss-icp"],
}
SECTIONS: dict[Kind, list[Section]] = {
    "drift": ["drift", "trajectories", "speed"],
    "gnss": ["gnss", "trajectories"],
    "speed": ["speed"],
    "demo": ["drift", "gnss", "speed", "trajectories"],
}
TITLES: dict[Kind, str] = {
    "drift": "Drift versus wave-induced angular rate",
    "gnss": "GNSS on versus off",
    "speed": "Estimator speed",
    "demo": "pierlio demo: a mixed run (open sea, under the pier, back) in 30 cm / 2 s waves",
}


@dataclass(frozen=True)
class SweepBags:
    bags: list[BagSource]
    failed: list[tuple[str, str]]  # (bag name, why it could not be simulated)
    generated: int


def sweep_bags(spec: SweepSpec, cache_dir: Path, engine: Engine, progress: Progress | None = None) -> SweepBags:
    """The sweep's bags, simulating (in parallel) only those not yet in the cache."""
    points = expand(spec, cache_dir)
    missing = [p for p in points if not p.cached]
    jobs = [(p.name, GenerateJob(p.scenario.model_dump_json(), str(p.bag))) for p in missing]
    outcomes = {o.label: o for o in run_all(generate, jobs, engine, progress)}
    bags, failed = [], []
    for p in points:
        outcome = outcomes.get(p.name)
        if outcome is not None and not outcome.ok:
            failed.append((p.name, outcome.error or "unknown error"))
        else:
            bags.append(BagSource(p.bag, p.name, p.params))
    return SweepBags(bags, failed, len(missing))


def bench_bags(
    kind: Kind,
    bags: Sequence[BagSource],
    settings: SuiteSettings,
    out: Path,
    command: str,
    progress: Progress | None = None,
    config: dict[str, Any] | None = None,
    failed_bags: Sequence[tuple[str, str]] = (),
) -> tuple[Path, Results]:
    """Check the bags, run every estimator on every bag, write results.json and the report under ``out``."""
    if not bags and not failed_bags:
        raise ConfigError("no bags: give bag paths or --sweep SPEC")
    names = [b.name for b in bags]
    if len(set(names)) != len(names):
        raise ConfigError(
            f"two bags share a name ({', '.join(sorted({n for n in names if names.count(n) > 1}))}); rename one folder"
        )
    for bag in bags:
        check_bag(bag.path, settings.topics)
    tic = time.perf_counter()
    folder = create_results_dir(out)
    evaluation = evaluate(bags, settings, folder, progress)
    runs = list(evaluation.runs)
    runs += [
        RunData(bag=name, estimator=e, ok=False, error=f"the bag could not be simulated: {error}")
        for name, error in failed_bags
        for e in settings.estimators
    ]
    resolved = {
        "kind": kind,
        "estimators": settings.estimators,
        "segment_m": settings.segment_m,
        "rate_bins": settings.rate_bins,
        "topics": settings.topics.model_dump(),
        "engine": settings.engine.describe(),
        "bags": [{"name": b.name, "path": str(b.path), **b.params} for b in bags],
        **(config or {}),
    }
    results = Results(
        kind=kind,
        title=TITLES[kind],
        created_utc=utc_stamp(),
        command=command,
        sections=SECTIONS[kind],
        config=resolved,
        bags=evaluation.bags,
        runs=runs,
        drift=evaluation.drift,
        drift_bins_rad_s=evaluation.drift_bins_rad_s,
        gnss=evaluation.gnss,
        speed=evaluation.speed,
        wall_s=time.perf_counter() - tic,
    )
    write_results(folder, results)
    write_report(folder, results)
    return folder, results
