"""Bags x estimators: run every job, score every run against its bag's truth, pool the runs per estimator.

The library API behind `pierlio bench drift|gnss|speed` and `pierlio demo`: `evaluate` returns the bags,
the runs (a failed one with its error) and the pooled tables, all as results-model objects ready for
results.json. Every estimator sees exactly the same bags in the same run (design section 6).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pierlio.benchmarks.bench import drift as drift_mod
from pierlio.benchmarks.bench import scoring
from pierlio.benchmarks.bench.bags import BagInfo, BagJob, BagSource, prepare_bag
from pierlio.benchmarks.bench.estimators import EstimateRun, run_adapter
from pierlio.benchmarks.bench.results import (
    BagData,
    DriftCurveData,
    GnssRow,
    RunData,
    SpanData,
    SpeedRow,
    decimate_points,
)
from pierlio.benchmarks.bench.runner import Engine, Outcome, Progress, run_all
from pierlio.benchmarks.bench.speed import speed_rows
from pierlio.lio.config import EstimatorConfig
from pierlio.recordings.source import open_recording
from pierlio.recordings.topics import Topics


@dataclass(frozen=True)
class SuiteSettings:
    estimators: list[str]
    segment_m: float = 5.0
    topics: Topics = field(default_factory=Topics)
    engine: Engine = field(default_factory=Engine)
    rate_bins: int = 6
    estimator_config: EstimatorConfig | None = None  # our variants' starting settings (None: built-in)


@dataclass(frozen=True)
class RunJob:
    source: BagSource
    estimator: str
    topics: Topics
    estimator_config: EstimatorConfig | None = None


@dataclass
class Evaluation:
    bags: list[BagData]
    runs: list[RunData]
    drift: dict[str, DriftCurveData] = field(default_factory=dict)
    drift_bins_rad_s: list[float] = field(default_factory=list)
    gnss: list[GnssRow] = field(default_factory=list)
    speed: list[SpeedRow] = field(default_factory=list)


def execute(job: BagJob | RunJob) -> BagInfo | EstimateRun:
    """One job in a worker: read a bag's truth and rates, or run one estimator over it."""
    if isinstance(job, BagJob):
        return prepare_bag(job)
    with open_recording(job.source.path, job.topics) as recording:
        return run_adapter(job.estimator, recording, job.estimator_config)


def evaluate(
    bags: Sequence[BagSource],
    settings: SuiteSettings,
    folder: Path,
    progress: Progress | None = None,
    on_scored: Callable[[RunData], None] | None = None,
) -> Evaluation:
    """Run everything, score it, write each run's results.mcap under ``folder/runs``."""
    jobs: list[tuple[str, BagJob | RunJob]] = [(f"{b.name}: truth", BagJob(b, settings.topics)) for b in bags]
    jobs += [
        (f"{b.name}: {e}", RunJob(b, e, settings.topics, settings.estimator_config))
        for b in bags
        for e in settings.estimators
    ]
    outcomes = run_all(execute, jobs, settings.engine, progress)
    infos: dict[str, Outcome[BagInfo | EstimateRun]] = {}
    runs: list[RunData] = []
    maps: dict[str, np.ndarray] = {}
    for (_, job), outcome in zip(jobs, outcomes, strict=True):
        if isinstance(job, BagJob):
            infos[job.source.name] = outcome
    for (_, job), outcome in zip(jobs, outcomes, strict=True):
        if isinstance(job, RunJob):
            run, map_W = _score(job, outcome, infos[job.source.name], settings, folder)
            runs.append(run)
            # The bag's map for the plots: ours when it ran, else the first estimator that builds one.
            if len(map_W) and (job.source.name not in maps or job.estimator == "ours"):
                maps[job.source.name] = map_W
            if on_scored is not None:
                on_scored(run)
    bag_data = [_bag_data(o.value, maps) for o in infos.values() if o.ok and isinstance(o.value, BagInfo)]
    evaluation = Evaluation(bags=bag_data, runs=runs, speed=speed_rows(runs), gnss=scoring.gnss_rows(runs))
    evaluation.drift, evaluation.drift_bins_rad_s = _curves(runs, settings)
    return evaluation


def _score(
    job: RunJob,
    outcome: Outcome[BagInfo | EstimateRun],
    info: Outcome[BagInfo | EstimateRun],
    settings: SuiteSettings,
    folder: Path,
) -> tuple[RunData, np.ndarray]:
    none = np.zeros((0, 3))
    bag, name, wall = job.source.name, job.estimator, outcome.wall_s
    if not info.ok or not isinstance(info.value, BagInfo):
        error = f"the bag could not be read: {info.error}"
        return RunData(bag=bag, estimator=name, wall_s=wall, ok=False, error=error), none
    if not outcome.ok or not isinstance(outcome.value, EstimateRun):
        return RunData(bag=bag, estimator=name, wall_s=wall, ok=False, error=outcome.error or "no result"), none
    run_dir = folder / "runs" / _safe(job.source.name) / _safe(job.estimator)
    return scoring.score_run(info.value, outcome.value, settings.segment_m, run_dir, outcome.wall_s)


def _curves(runs: Sequence[RunData], settings: SuiteSettings) -> tuple[dict[str, DriftCurveData], list[float]]:
    ok = [r for r in runs if r.ok]
    edges = drift_mod.bin_edges([s.rate_rad_s for r in ok for s in r.segments], settings.rate_bins)
    curves: dict[str, DriftCurveData] = {}
    for name in settings.estimators:
        segs = [
            drift_mod.Segment(s.t0_ns, s.t1_ns, s.length_m, s.drift_pct, s.rate_rad_s)
            for r in ok
            if r.estimator == name
            for s in r.segments
        ]
        if segs:
            curves[name] = scoring.curve_data(drift_mod.drift_curve(segs, edges))
    return curves, [float(e) for e in edges]


def _bag_data(info: BagInfo | EstimateRun | None, maps: dict[str, np.ndarray]) -> BagData:
    assert isinstance(info, BagInfo)
    return BagData(
        name=info.source.name,
        path=str(info.source.path),
        params=info.source.params,
        simulated=info.scenario is not None,
        duration_s=info.duration_s,
        imu_rate_rms_rad_s=info.rates.rms if np.isfinite(info.rates.rms) else 0.0,
        span_rule=info.span_rule,
        spans=[SpanData(t0_ns=s.t0_ns, t1_ns=s.t1_ns, label=s.label) for s in info.spans],
        truth=scoring.truth_data(info),
        map_xyz_m=decimate_points(maps.get(info.source.name, np.zeros((0, 3)))),
    )


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
