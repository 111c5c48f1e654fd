"""The job runner: in process, on a spawned process pool, and on a Dask cluster; a crash is one failed outcome."""

from __future__ import annotations

import importlib.util
import os

import pytest

from pierlio.benchmarks.bench.runner import Engine, Outcome, run_all
from pierlio.core.errors import ConfigError


def square_or_fail(x: int) -> tuple[int, int]:
    """A job (module-level, so spawned workers import it): fails on 3, reports the process that ran it."""
    if x == 3:
        raise ValueError("three is not allowed")
    return x * x, os.getpid()


JOBS = [(f"job {i}", i) for i in range(6)]


def _check(outcomes: list[Outcome[tuple[int, int]]], progress: list[tuple[int, int, str]]) -> set[int]:
    assert [o.label for o in outcomes] == [label for label, _ in JOBS]  # the jobs' order, whatever finished first
    failed = [o for o in outcomes if not o.ok]
    assert [o.label for o in failed] == ["job 3"]
    assert failed[0].error == "ValueError: three is not allowed" and failed[0].value is None
    values = [o.value for o in outcomes if o.value is not None]
    assert [v[0] for v in values] == [0, 1, 4, 16, 25]
    assert [p[0] for p in progress] == list(range(1, 7)) and {p[1] for p in progress} == {6}
    return {v[1] for v in values}


def test_in_process_runs_every_job_and_records_the_crash() -> None:
    progress: list[tuple[int, int, str]] = []
    outcomes = run_all(square_or_fail, JOBS, Engine(1), lambda *p: progress.append(p))
    assert _check(outcomes, progress) == {os.getpid()}


def test_the_pool_runs_jobs_in_other_processes() -> None:
    progress: list[tuple[int, int, str]] = []
    outcomes = run_all(square_or_fail, JOBS, Engine(2), lambda *p: progress.append(p))
    pids = _check(outcomes, progress)
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


def test_engine_settings_are_checked() -> None:
    with pytest.raises(ConfigError, match="at least 1"):
        Engine(0)
    with pytest.raises(ConfigError, match="needs --address"):
        Engine(1, "dask", None)
    if importlib.util.find_spec("ray") is None:
        with pytest.raises(ConfigError, match="ray is not installed"):
            Engine(1, "ray", "127.0.0.1:6379")


@pytest.mark.netns
def test_a_dask_cluster_gets_the_same_jobs_and_outcomes() -> None:
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=1, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        progress: list[tuple[int, int, str]] = []
        outcomes = run_all(square_or_fail, JOBS, Engine(1, "dask", cluster.scheduler_address),
                           lambda *p: progress.append(p))  # fmt: skip
        _check(outcomes, progress)
