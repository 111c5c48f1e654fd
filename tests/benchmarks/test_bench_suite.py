"""A short simulated under-pier bag (cached through a sweep), ours and kiss-icp and a crashing estimator on it:
results.json, the report (regenerated from results.json alone), results.mcap, the GNSS classes."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from pierlio.benchmarks.bench import estimators
from pierlio.benchmarks.bench.benches import bench_bags, sweep_bags
from pierlio.benchmarks.bench.estimators import EstimateRun
from pierlio.benchmarks.bench.report import regenerate
from pierlio.benchmarks.bench.results import Results, read_results
from pierlio.benchmarks.bench.runner import Engine
from pierlio.benchmarks.bench.suite import RunJob, SuiteSettings, execute
from pierlio.benchmarks.bench.sweep import SweepSpec
from pierlio.benchmarks.foxglove_mcap import read_results_summary
from pierlio.lio.config import EstimatorConfig
from pierlio.recordings.recording import Recording
from pierlio.recordings.topics import Topics

SPEC = SweepSpec(scenario="under-pier", duration_s=15.0, wave_height_m=[0.2], sway_suppression=[False])


def _crash(recording: Recording) -> EstimateRun:
    raise RuntimeError(f"boom on {recording.path.name}")


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Path, Results]]:
    root = tmp_path_factory.mktemp("bench")
    made = sweep_bags(SPEC, root / "cache", Engine(1))
    assert made.generated == 1 and not made.failed
    estimators.ESTIMATORS["crash"] = _crash  # in process (one worker), so the registry change is seen
    try:
        settings = SuiteSettings(["ours", "kiss-icp", "crash"], segment_m=2.0)
        folder, results = bench_bags("demo", made.bags, settings, root / "out", "test", config={"note": "x"})
    finally:
        del estimators.ESTIMATORS["crash"]
    yield root, folder, results


def test_a_rerun_finds_the_bag_in_the_cache(bench: tuple[Path, Path, Results]) -> None:
    root, _, results = bench
    again = sweep_bags(SPEC, root / "cache", Engine(1))
    assert again.generated == 0
    assert [str(b.path) for b in again.bags] == [results.bags[0].path]
    other = sweep_bags(SPEC.model_copy(update={"wave_height_m": [0.1]}), root / "cache", Engine(1))
    assert other.bags[0].path != again.bags[0].path and other.generated == 1


def test_every_run_is_recorded_and_the_crash_does_not_stop_the_rest(bench: tuple[Path, Path, Results]) -> None:
    _, folder, results = bench
    runs = {r.estimator: r for r in results.runs}
    assert not runs["crash"].ok and runs["crash"].error == "RuntimeError: boom on bag"
    ours, kiss = runs["ours"], runs["kiss-icp"]
    assert ours.ok and kiss.ok
    assert ours.ate_rmse_m is not None and ours.ate_rmse_m < 0.1, ours.ate_rmse_m
    assert ours.segments and kiss.segments  # 2 m segments on a ~5 m run
    assert all(0.0 < s.rate_rad_s < 2.0 for s in ours.segments)  # rolling: sway suppression is off
    assert set(results.drift) == {"ours", "kiss-icp"}
    report = (folder / "report.md").read_text()
    assert "| bag | estimator | error |" in report and "boom on bag" in report
    assert (folder.parent / "latest").resolve() == folder.resolve()


def test_gnss_is_classed_open_sea_then_under_the_pier(bench: tuple[Path, Path, Results]) -> None:
    _, _, results = bench
    bag = results.bags[0]
    labels = [s.label for s in bag.spans]
    assert labels[0] == "open-sea" and labels[-1] == "under-pier", labels
    ours = next(r for r in results.runs if r.estimator == "ours")
    under, open_sea = ours.classes["under-pier"], ours.classes["open-sea"]
    assert open_sea.fixes_used > 0 and under.fixes_rejected > under.fixes_used
    assert ours.gnss_used == sum(m.used for m in ours.gnss_marks) and ours.gnss_marks


def test_results_mcap_of_each_run_reads_back(bench: tuple[Path, Path, Results]) -> None:
    _, _, results = bench
    ours = next(r for r in results.runs if r.estimator == "ours")
    assert ours.run_dir is not None
    counts = read_results_summary(Path(ours.run_dir) / "results.mcap")
    assert counts["/map"] == 1
    assert any(topic.endswith("/pose") and n >= 100 for topic, n in counts.items()), counts
    assert counts["/gnss/used"] + counts["/gnss/rejected"] == len(ours.gnss_marks)


def test_the_report_regenerates_from_results_json_alone(bench: tuple[Path, Path, Results]) -> None:
    _, folder, results = bench
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.suffix in (".md", ".csv")}
    pngs = sorted(p.name for p in folder.glob("*.png"))
    assert {"drift_vs_rate.png", "speed.png"} <= set(pngs) and any(n.startswith("gnss_") for n in pngs)
    for p in folder.iterdir():
        if p.suffix in (".md", ".csv", ".png"):
            p.unlink()
    regenerate(folder.parent)  # through OUT/latest
    after = {p.name: p.read_bytes() for p in folder.iterdir() if p.suffix in (".md", ".csv")}
    assert after == before
    assert sorted(p.name for p in folder.glob("*.png")) == pngs
    assert read_results(folder).model_dump_json() == results.model_dump_json()  # NaN != NaN: compare the text
    assert json.loads((folder / "results.json").read_text())["config"]["note"] == "x"


def test_speed_is_pooled_per_estimator_with_the_ratio_to_kiss_icp(bench: tuple[Path, Path, Results]) -> None:
    _, _, results = bench
    rows = {s.estimator: s for s in results.speed}
    assert set(rows) == {"ours", "kiss-icp"}  # the crashed run has no speed
    runs = {r.estimator: r for r in results.runs}
    assert rows["ours"].ms_per_scan == pytest.approx(1e3 * runs["ours"].processing_s / runs["ours"].scans)
    assert rows["kiss-icp"].ratio_to_kiss_icp == pytest.approx(1.0)
    assert rows["ours"].ratio_to_kiss_icp == pytest.approx(rows["ours"].ms_per_scan / rows["kiss-icp"].ms_per_scan)
    assert rows["ours"].realtime_factor == pytest.approx(runs["ours"].duration_s / runs["ours"].processing_s)


def test_our_variants_start_from_the_users_settings(bench: tuple[Path, Path, Results]) -> None:
    root, _, _ = bench
    made = sweep_bags(SPEC, root / "cache", Engine(1))
    assert made.generated == 0  # the fixture's bag, from the cache
    base = EstimatorConfig(deskew="none", state_interval_s=0.5)
    job = RunJob(made.bags[0], "ours-no-gnss", Topics(), base)
    run = execute(job)
    assert isinstance(run, EstimateRun)
    # The variant's own change on top of the user's: deskew off from the file, GNSS off from the variant.
    assert run.config == {"deskew": "none", "use_gnss": False, "loops": True}
    assert len(run.stamps_ns) > 0
