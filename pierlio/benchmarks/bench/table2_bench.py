"""Table II with SLAM in the loop: the paper's cases flown on the estimator's pose, scored against truth,
with the paper's three qualitative findings checked on our runs.

The paper's findings and the rules that decide whether a run reproduces them (medians over the seeds):
- 1-1 (no sway suppression, 10 cm / 1 s waves): SLAM drifts from the truth: its SLAM-vs-truth ATE is at least
  ``DRIFT_FACTOR`` times that of 2-1 (the same waves with sway suppression);
- 2-1: SLAM and truth agree: SLAM-vs-truth ATE at most ``AGREE_M``;
- 3-1 (sway suppression and path following): a smaller path deviation (cross-track RMS against the square)
  than 2-1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from pierlio.benchmarks.bench.report import write_report
from pierlio.benchmarks.bench.results import Finding, Results, Table2Row, create_results_dir, utc_stamp, write_results
from pierlio.benchmarks.bench.runner import Engine, Progress, run_all
from pierlio.sim.table2 import CASES, select_cases

DRIFT_FACTOR = 1.5
AGREE_M = 0.10
TIMEOUT_S = 180.0


@dataclass(frozen=True)
class CaseJob:
    case: str
    seed: int


def fly_case(job: CaseJob) -> dict[str, Any]:
    """One case on the estimator's pose (a worker-process job): the metrics of SlamLoopResult."""
    from pierlio.benchmarks.slam_loop import run_slam_in_loop
    from pierlio.drivers.t200 import T200Model
    from pierlio.lio.config import EstimatorConfig
    from pierlio.sim.boat_config import load_boat_config
    from pierlio.sim.scenario import builtin_scenario

    scenario = builtin_scenario(f"table2-{job.case}").model_copy(update={"seed": job.seed, "timeout_s": TIMEOUT_S})
    result = run_slam_in_loop(scenario, load_boat_config(None), T200Model.default(), EstimatorConfig())
    case = CASES[job.case]
    return {
        "wave_height_m": case.wave_height_m,
        "wave_period_s": case.wave_period_s,
        "sway_suppression": case.sway_suppression,
        "path_following": case.path_following,
        **result.as_dict(),
    }


def run_table2_bench(
    out: Path, cases: str, seeds: int, engine: Engine, command: str, progress: Progress | None = None
) -> tuple[Path, Results]:
    selected = [c.name for c in select_cases(cases)]
    tic = time.perf_counter()
    folder = create_results_dir(out)
    jobs = [(f"{c} seed {s}", CaseJob(c, s)) for c in selected for s in range(seeds)]
    rows = [
        Table2Row(case=job.case, seed=job.seed, ok=o.ok, error=o.error, values=o.value or {})
        for (_, job), o in zip(jobs, run_all(fly_case, jobs, engine, progress), strict=True)
    ]
    results = Results(
        kind="table2",
        title="Table II with SLAM in the loop",
        created_utc=utc_stamp(),
        command=command,
        sections=["table2"],
        config={
            "cases": selected,
            "seeds": seeds,
            "timeout_s": TIMEOUT_S,
            "engine": engine.describe(),
            "estimator": "ours (EstimatorConfig defaults)",
            "drift_factor": DRIFT_FACTOR,
            "agree_m": AGREE_M,
        },
        table2=rows,
        findings=findings(rows),
        wall_s=time.perf_counter() - tic,
    )
    write_results(folder, results)
    write_report(folder, results)
    return folder, results


def _median(rows: list[Table2Row], case: str, key: str) -> float | None:
    values = [float(r.values[key]) for r in rows if r.ok and r.case == case and key in r.values]
    return float(np.median(values)) if values else None


def findings(rows: list[Table2Row]) -> list[Finding]:
    ate_11, ate_21 = _median(rows, "1-1", "ate_rmse_m"), _median(rows, "2-1", "ate_rmse_m")
    xt_21, xt_31 = _median(rows, "2-1", "cross_track_rms_m"), _median(rows, "3-1", "cross_track_rms_m")

    def fmt(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.3f} m"

    return [
        Finding(
            case="1-1",
            claim="SLAM drifts from the truth",
            rule=f"ATE(1-1) >= {DRIFT_FACTOR:g} x ATE(2-1)",
            reproduced=None if ate_11 is None or ate_21 is None else ate_11 >= DRIFT_FACTOR * ate_21,
            detail=f"ATE 1-1 {fmt(ate_11)}, 2-1 {fmt(ate_21)}",
        ),
        Finding(
            case="2-1",
            claim="SLAM and truth agree",
            rule=f"ATE(2-1) <= {AGREE_M:g} m",
            reproduced=None if ate_21 is None else ate_21 <= AGREE_M,
            detail=f"ATE 2-1 {fmt(ate_21)}",
        ),
        Finding(
            case="3-1",
            claim="smaller path deviation than 2-1",
            rule="cross-track RMS(3-1) < RMS(2-1)",
            reproduced=None if xt_21 is None or xt_31 is None else xt_31 < xt_21,
            detail=f"cross-track RMS 3-1 {fmt(xt_31)}, 2-1 {fmt(xt_21)}",
        ),
    ]


def findings_table(results: Results) -> Table:
    table = Table(title="Table II with SLAM in the loop: the paper's findings")
    for col in ("case", "finding", "rule", "reproduced", "values"):
        table.add_column(col)
    for f in results.findings:
        mark = {True: "[green]yes[/]", False: "[red]no[/]", None: "n/a"}[f.reproduced]
        table.add_row(f.case, f.claim, f.rule, mark, f.detail)
    return table
