"""Estimator speed against plain kiss-icp on the same bags
(python -m pierlio.benchmarks.lio_speed [--config FILE] [--repeat N] BAG...; FILE: estimator settings as
``pierlio run`` takes them, GNSS always off; N runs of each, default 3).

Both read the same sweeps through the same reader; the time compared is each pipeline's own processing
(ours: IMU, deskew, registration, smoothing, loop closure; kiss-icp: its register_frame), and the real-time
factor is the recording's duration over that time, for both: kiss-icp's own factor says how fast this machine
is at the time (its core is C++ and two-threaded; on this VM it took 4.6 ms/scan on os_s9 one day and 9.8
on another). Accuracy is reported beside it (first-pose ATE), so that a
speed-up never hides a loss.

Each pipeline runs ``N`` times per bag, the two interleaved and in alternating order (ours, kiss-icp, kiss-icp,
ours, ...), and each is timed by its fastest run. On this 2-core virtual machine the same run's time moved
by up to 2x within minutes (CPU taken by its neighbours: /proc/stat's steal); one run of each, one after the
other, gave ratios of 0.62 and 2.11 for the same code on os_s9. The fastest of several is the least disturbed.
The ratio is also taken per pair (a run of ours and the run of kiss-icp next to it, seconds apart, so in the
same spell of the machine) and its median and range reported: the two fastest runs may come from different
spells (os_c2's ratio of the fastest moved from 1.03 to 1.30 between two sittings minutes apart).

Ours is also timed over its first and its last ``_EDGE`` tracked scans: a cost that grows with the run's
length (the smoother's graph is not bounded) shows as their difference. And by its slowest scans (the 99th
percentile and the worst): the mean hides the scan that closes a loop, whose iSAM2 updates re-eliminate the
whole loop (a 400 s under-pier run with 74 loops: 7.7 ms/scan on average, 38 at the 99th percentile, 504 at worst).
Live, such a scan delays the ones queued behind it (the node's queue keeps them; none is dropped).
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from pierlio.benchmarks.ate import ate
from pierlio.benchmarks.peers import PeerResult, run_kiss_icp
from pierlio.core.errors import ConfigError, PierlioError
from pierlio.core.model import load_model
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator_types import INIT_REASON
from pierlio.lio.run import RunResult, run_estimator
from pierlio.recordings.source import open_recording

_EDGE = 100  # scans at each end of the run timed on their own


def _edge_ms(processing_ms: list[float]) -> tuple[float, float]:
    """Mean per-scan time of the first and of the last ``_EDGE`` tracked scans (nan when there are none)."""
    if not processing_ms:
        return float("nan"), float("nan")
    head, tail = processing_ms[:_EDGE], processing_ms[-_EDGE:]
    return sum(head) / len(head), sum(tail) / len(tail)


def tail_ms(processing_ms: list[float]) -> tuple[float, float]:
    """(99th percentile, worst) of the per-scan times (nan when there are none)."""
    if not processing_ms:
        return float("nan"), float("nan")
    return float(np.percentile(processing_ms, 99)), max(processing_ms)


def _stage_table(rows: list[tuple[str, int, dict[str, float]]]) -> Table:
    """Ours per stage, ms per scan (registration's own parts indented under it)."""
    names = sorted({n for _, _, stages in rows for n in stages}, key=lambda n: (n.split(":")[0], n))
    table = Table(title="ours by stage, ms per scan (the initialization spread over every scan; the rest: bookkeeping)")
    table.add_column("stage")
    for bag, _, _ in rows:
        table.add_column(bag)
    for name in names:
        label = "  " + name.split(": ", 1)[1] if ": " in name else name
        table.add_row(label, *[f"{1e3 * stages.get(name, 0.0) / max(n, 1):.2f}" for _, n, stages in rows])
    return table


_USAGE = "usage: python -m pierlio.benchmarks.lio_speed [--config FILE] [--repeat N] BAG [BAG ...]"


def parse_args(argv: list[str]) -> tuple[EstimatorConfig, int, list[Path]]:
    """(the estimator's settings, GNSS off; runs per bag; the bags) from ``[--config FILE] [--repeat N] BAG...``."""
    args = list(argv)
    config, repeat = EstimatorConfig(use_gnss=False), 3
    while args[:1] in (["--config"], ["--repeat"]):
        if len(args) < 2:
            raise ConfigError(f"{args[0]} needs a value; {_USAGE}")
        if args[0] == "--config":
            config = load_model(EstimatorConfig, Path(args[1])).model_copy(update={"use_gnss": False})
        elif args[1].isdigit() and int(args[1]) >= 1:
            repeat = int(args[1])
        else:
            raise ConfigError(f"--repeat must be a whole number of runs, at least 1; got {args[1]!r}")
        args = args[2:]
    if not args or args[0].startswith("--"):
        raise ConfigError(_USAGE)
    return config, repeat, [Path(arg) for arg in args]


def _pairs(bag: Path, config: EstimatorConfig, repeat: int) -> list[tuple[RunResult, PeerResult]]:
    """Ours and kiss-icp on ``bag``, ``repeat`` times each, as pairs run back to back, in alternating order
    (so that neither is always the one on a warm cache)."""

    def ours() -> RunResult:
        with open_recording(bag) as rec:
            return run_estimator(rec, config)

    def kiss() -> PeerResult:
        with open_recording(bag) as rec:
            return run_kiss_icp(rec)

    pairs: list[tuple[RunResult, PeerResult]] = []
    for i in range(repeat):
        if i % 2 == 0:
            mine = ours()
            pairs.append((mine, kiss()))
        else:
            peer = kiss()
            pairs.append((ours(), peer))
    return pairs


def _ms_per_scan(run: RunResult | PeerResult) -> float:
    if isinstance(run, RunResult):
        return 1e3 * run.stats.processing_s / max(run.stats.scans, 1)
    return 1e3 * run.processing_s / max(len(run.stamps_ns), 1)


def pair_ratios(ms_per_scan: list[tuple[float, float]]) -> list[float]:
    """Ours over kiss-icp's ms per scan, per pair (ours, kiss-icp), ascending."""
    return sorted(ours / peer for ours, peer in ms_per_scan)


def main(bags: list[Path], config: EstimatorConfig, repeat: int = 3) -> None:
    table = Table(title=f"estimator vs plain kiss-icp, same bags (each the fastest of {repeat} interleaved runs)")
    for col in (
        "bag",
        "scans",
        "ours ms/scan",
        "kiss ms/scan",
        "ratio of fastest",
        "ratio per pair: median (range)",
        f"ours first/last {_EDGE} ms",
        "ours p99 / worst scan ms",
        "ours x real time",
        "kiss x real time",
        "ours ATE m",
        "kiss ATE m",
    ):
        table.add_column(col)
    stage_rows: list[tuple[str, int, dict[str, float]]] = []
    for bag in bags:
        pairs = _pairs(bag, config, repeat)
        ours = min((o for o, _ in pairs), key=_ms_per_scan)
        peer = min((p for _, p in pairs), key=_ms_per_scan)
        ratios = pair_ratios([(_ms_per_scan(o), _ms_per_scan(p)) for o, p in pairs])
        scans = max(ours.stats.scans, 1)
        stage_rows.append((bag.name, scans, dict(ours.stats.stage_s)))
        ours_ms, kiss_ms = _ms_per_scan(ours), _ms_per_scan(peer)
        e_ours = ate(ours.stamps_ns, ours.T_L_B, ours.truth_stamps_ns, ours.truth_T).rmse_m
        e_kiss = ate(peer.stamps_ns, peer.T_L_B, peer.truth_stamps_ns, peer.truth_T).rmse_m
        tracked = [r.processing_ms for r in ours.records if r.reason != INIT_REASON]
        first_ms, last_ms = _edge_ms(tracked)
        p99_ms, worst_ms = tail_ms(tracked)
        table.add_row(
            bag.name, str(scans), f"{ours_ms:.1f}", f"{kiss_ms:.1f}", f"{ours_ms / kiss_ms:.2f}",
            f"{statistics.median(ratios):.2f} ({ratios[0]:.2f}-{ratios[-1]:.2f})",
            f"{first_ms:.1f} / {last_ms:.1f}", f"{p99_ms:.0f} / {worst_ms:.0f}",
            f"{ours.duration_s / ours.stats.processing_s:.1f}", f"{peer.realtime_factor:.1f}", f"{e_ours:.3f}",
            f"{e_kiss:.3f}",
        )  # fmt: skip
    Console(width=220).print(table)
    Console(width=160).print(_stage_table(stage_rows))


if __name__ == "__main__":
    try:
        settings, runs, paths = parse_args(sys.argv[1:])
        main(paths, settings, runs)
    except PierlioError as err:  # the one error root, reported once at the boundary
        sys.exit(f"lio_speed: {err}")
