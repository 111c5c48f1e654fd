"""`pierlio demo`: the README's first command (simulate, run three estimators, write the report)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from pierlio.app.bench_cmd import console, print_summary, progress_bar
from pierlio.benchmarks.bench.demo import DemoSettings, run_demo


def demo(
    out: Annotated[
        Path, typer.Option("--out", help="results go to OUT/<timestamp>/ (OUT/latest); bags to OUT/cache")
    ] = Path("results"),
    workers: Annotated[int, typer.Option("--workers", help="parallel local processes")] = 2,
) -> None:
    """Simulate a mixed run in 30 cm / 2 s waves (cached), run ours, ours without GNSS and kiss-icp, report."""
    tic = time.perf_counter()
    with progress_bar("demo") as bar:
        sim = bar.add_task("simulating the mixed run (cached after the first time)", total=None)
        run = bar.add_task("estimators", total=None, visible=False)

        def simulating(done: int, total: int, label: str) -> None:
            bar.update(sim, completed=done, total=total, description=f"simulated {label}")

        def running(done: int, total: int, label: str) -> None:
            bar.update(run, completed=done, total=total, description=label, visible=True)

        folder, results = run_demo(DemoSettings(out, workers), "pierlio demo", simulating, running)
    print_summary(results, folder)
    console.print(f"plots: {', '.join(sorted(p.name for p in folder.glob('*.png')))}")
    console.print(f"done in {time.perf_counter() - tic:.0f} s")
