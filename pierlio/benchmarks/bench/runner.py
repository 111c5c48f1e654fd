"""Run many independent jobs: in this process, on a local process pool, or on a distributed engine.

A job that raises is an `Outcome` with its error string; the others complete. The pool uses the "spawn"
start method (a forked child would inherit open3d's and GTSAM's thread state). A distributed engine (Dask or
Ray) is used only when it is installed AND an address is given; the functions shipped must be importable
module-level functions of pierlio on the workers too.
"""

from __future__ import annotations

import importlib
import importlib.util
import multiprocessing
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

from pierlio.core.errors import ConfigError

T = TypeVar("T")
R = TypeVar("R")
EngineName = Literal["dask", "ray"]
Progress = Callable[[int, int, str], None]  # (done, total, label of the job just finished)


@dataclass(frozen=True)
class Engine:
    """Where the jobs go: ``workers`` local processes (1: this process), or an engine at ``address``."""

    workers: int = 1
    name: EngineName | None = None
    address: str | None = None

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError(f"--workers must be at least 1, not {self.workers}")
        if self.name is not None and not self.address:
            raise ConfigError(f"--engine {self.name} needs --address (the scheduler of a running cluster)")
        if self.name is not None and importlib.util.find_spec(self.name) is None:
            extra = "dask[distributed]" if self.name == "dask" else "ray"
            raise ConfigError(f"--engine {self.name}: {self.name} is not installed (pip install '{extra}')")

    def describe(self) -> str:
        if self.name is not None:
            return f"{self.name} at {self.address}"
        return "this process" if self.workers == 1 else f"{self.workers} local processes"


@dataclass(frozen=True)
class Outcome(Generic[R]):
    label: str
    value: R | None
    error: str | None
    wall_s: float

    @property
    def ok(self) -> bool:
        return self.error is None


def guarded(fn: Callable[[T], R], label: str, item: T) -> Outcome[R]:
    """Run one job, turning any exception into its outcome's error (so one crash never stops a sweep)."""
    tic = time.perf_counter()
    try:
        value = fn(item)
    except Exception as err:  # a job may fail in any library; it is reported, not raised
        return Outcome(label, None, f"{type(err).__name__}: {err}", time.perf_counter() - tic)
    return Outcome(label, value, None, time.perf_counter() - tic)


def run_all(
    fn: Callable[[T], R],
    jobs: Sequence[tuple[str, T]],
    engine: Engine = Engine(),
    progress: Progress | None = None,
) -> list[Outcome[R]]:
    """Every job's outcome, in the order of ``jobs``; ``progress`` sees each completion as it happens."""
    if not jobs:
        return []
    if engine.name == "dask":
        stream = _dask(fn, jobs, engine.address or "")
    elif engine.name == "ray":
        stream = _ray(fn, jobs, engine.address or "")
    elif engine.workers == 1 or len(jobs) == 1:
        stream = ((i, guarded(fn, label, item)) for i, (label, item) in enumerate(jobs))
    else:
        stream = _pool(fn, jobs, engine.workers)
    results: list[Outcome[R] | None] = [None] * len(jobs)
    for done, (index, outcome) in enumerate(stream, start=1):
        results[index] = outcome
        if progress is not None:
            progress(done, len(jobs), outcome.label)
    return [r for r in results if r is not None]


def _pool(fn: Callable[[T], R], jobs: Sequence[tuple[str, T]], workers: int) -> Iterator[tuple[int, Outcome[R]]]:
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
        futures: dict[Future[Outcome[R]], int] = {
            pool.submit(guarded, fn, label, item): i for i, (label, item) in enumerate(jobs)
        }
        for future in as_completed(futures):
            yield futures[future], _collect(future, jobs[futures[future]][0])


def _collect(future: Future[Outcome[R]], label: str) -> Outcome[R]:
    # A worker that died (segfault, out of memory) breaks the pool: its job and the ones still queued fail.
    try:
        return future.result()
    except Exception as err:
        return Outcome(label, None, f"{type(err).__name__}: {err}", 0.0)


def _dask(fn: Callable[[T], R], jobs: Sequence[tuple[str, T]], address: str) -> Iterator[tuple[int, Outcome[R]]]:
    distributed: Any = importlib.import_module("dask.distributed")  # optional and untyped: used as Any
    try:
        client = distributed.Client(address, timeout="10s")
    except (OSError, TimeoutError) as err:
        raise ConfigError(f"--engine dask: cannot reach the scheduler at {address}: {err}") from err
    try:
        futures = [client.submit(guarded, fn, label, item, pure=False) for label, item in jobs]
        index = {f.key: i for i, f in enumerate(futures)}
        for future in distributed.as_completed(futures):
            i = index[future.key]
            try:
                yield i, future.result()
            except Exception as err:  # the worker itself was lost
                yield i, Outcome(jobs[i][0], None, f"{type(err).__name__}: {err}", 0.0)
    finally:
        client.close()


def _ray(fn: Callable[[T], R], jobs: Sequence[tuple[str, T]], address: str) -> Iterator[tuple[int, Outcome[R]]]:
    ray: Any = importlib.import_module("ray")
    try:
        ray.init(address=address, ignore_reinit_error=True)
    except (ConnectionError, RuntimeError) as err:
        raise ConfigError(f"--engine ray: cannot connect to {address}: {err}") from err
    remote: Any = ray.remote(guarded)
    refs = {remote.remote(fn, label, item): i for i, (label, item) in enumerate(jobs)}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        i = refs[ready[0]]
        try:
            yield i, ray.get(ready[0])
        except Exception as err:  # the worker itself was lost
            yield i, Outcome(jobs[i][0], None, f"{type(err).__name__}: {err}", 0.0)
