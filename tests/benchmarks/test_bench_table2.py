"""Table II with SLAM in the loop: the findings' rules, and the bench's folder with a failed case recorded.

The closed-loop flights themselves are tested in test_slam_loop.py; here the flight is replaced by a stand-in
that returns chosen metrics (or raises), so that what is checked is the bench around it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from pierlio.benchmarks.bench import table2_bench
from pierlio.benchmarks.bench.results import Table2Row, read_results
from pierlio.benchmarks.bench.runner import Engine
from pierlio.benchmarks.bench.table2_bench import CaseJob, findings

METRICS = {  # case -> (SLAM-vs-truth ATE, cross-track RMS) per seed
    "1-1": [(0.40, 0.30), (0.30, 0.35)],
    "2-1": [(0.05, 0.20), (0.07, 0.22)],
    "3-1": [(0.06, 0.08), (0.05, 0.09)],
}


def _rows(metrics: dict[str, list[tuple[float, float]]]) -> list[Table2Row]:
    return [
        Table2Row(case=case, seed=seed, ok=True, values={"ate_rmse_m": a, "cross_track_rms_m": x})
        for case, values in metrics.items()
        for seed, (a, x) in enumerate(values)
    ]


def test_the_three_findings_follow_their_rules() -> None:
    result = {f.case: f for f in findings(_rows(METRICS))}
    assert all(result[c].reproduced is True for c in ("1-1", "2-1", "3-1"))
    assert "0.350 m" in result["1-1"].detail  # the median over seeds
    worse = dict(METRICS, **{"1-1": [(0.08, 0.3)], "3-1": [(0.05, 0.25)]})
    result = {f.case: f for f in findings(_rows(worse))}
    assert result["1-1"].reproduced is False and result["3-1"].reproduced is False
    assert result["2-1"].reproduced is True
    missing = {f.case: f for f in findings(_rows({"2-1": METRICS["2-1"]}))}
    assert missing["1-1"].reproduced is None and missing["3-1"].reproduced is None


def _fake_fly(job: CaseJob) -> dict[str, Any]:
    if job.case == "3-1" and job.seed == 1:
        raise RuntimeError("the estimator never initialized")
    ate, xtrack = METRICS[job.case][job.seed]
    return {"completed": True, "ate_rmse_m": ate, "cross_track_rms_m": xtrack, "nav_error_rms_m": 0.01}


def test_the_bench_records_every_case_and_a_failed_one(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(table2_bench, "fly_case", _fake_fly)
    folder, results = table2_bench.run_table2_bench(tmp_path, "1-1,2-1,3-1", 2, Engine(1), "test")
    assert [(r.case, r.seed, r.ok) for r in results.table2] == [
        ("1-1", 0, True), ("1-1", 1, True), ("2-1", 0, True), ("2-1", 1, True), ("3-1", 0, True), ("3-1", 1, False)
    ]  # fmt: skip
    assert results.table2[-1].error == "RuntimeError: the estimator never initialized"
    assert {f.case: f.reproduced for f in results.findings} == {"1-1": True, "2-1": True, "3-1": True}
    report = (folder / "report.md").read_text()
    assert "never initialized" in report and "SLAM drifts from the truth" in report
    assert (folder / "table2_ate.png").is_file() and (folder / "table2.csv").is_file()
    assert read_results(folder).model_dump_json() == results.model_dump_json()
