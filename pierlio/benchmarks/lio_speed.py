"""Estimator speed against plain kiss-icp on the same bags
(python -m pierlio.benchmarks.lio_speed [--config FILE] BAG...; FILE: estimator settings as ``pierlio run``
takes them, GNSS always off).

Both read the same sweeps through the same reader; the time compared is each pipeline's own processing
(ours: IMU, deskew, registration, smoothing, loop closure; kiss-icp: its register_frame), and the real-time
factor is the recording's duration over that time. Accuracy is reported beside it (first-pose ATE), so that a
speed-up never hides a loss. Ours is also timed over its first and its last ``_EDGE`` tracked scans: a cost
that grows with the run's length (the smoother's graph is not bounded yet) shows as their difference.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pierlio.benchmarks.ate import ate
from pierlio.benchmarks.peers import run_kiss_icp
from pierlio.core.errors import ConfigError, PierlioError
from pierlio.core.model import load_model
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import INIT_REASON
from pierlio.lio.run import run_estimator
from pierlio.recordings.source import open_recording

_EDGE = 100  # scans at each end of the run timed on their own


def _edge_ms(processing_ms: list[float]) -> tuple[float, float]:
    """Mean per-scan time of the first and of the last ``_EDGE`` tracked scans (nan when there are none)."""
    if not processing_ms:
        return float("nan"), float("nan")
    head, tail = processing_ms[:_EDGE], processing_ms[-_EDGE:]
    return sum(head) / len(head), sum(tail) / len(tail)


def _stage_table(rows: list[tuple[str, int, dict[str, float]]]) -> Table:
    """Ours per stage, ms per scan (registration's own parts indented under it)."""
    names = sorted({n for _, _, stages in rows for n in stages}, key=lambda n: (n.split(":")[0], n))
    table = Table(title="ours by stage, ms per scan (tracked scans; the rest: initialization, bookkeeping)")
    table.add_column("stage")
    for bag, _, _ in rows:
        table.add_column(bag)
    for name in names:
        label = "  " + name.split(": ", 1)[1] if ": " in name else name
        table.add_row(label, *[f"{1e3 * stages.get(name, 0.0) / max(n, 1):.2f}" for _, n, stages in rows])
    return table


def parse_args(argv: list[str]) -> tuple[EstimatorConfig, list[Path]]:
    """(the estimator's settings, GNSS off; the bags) from ``[--config FILE] BAG...``."""
    args = list(argv)
    config = EstimatorConfig(use_gnss=False)
    if args[:1] == ["--config"]:
        if len(args) < 2:
            raise ConfigError("--config needs a file")
        config = load_model(EstimatorConfig, Path(args[1])).model_copy(update={"use_gnss": False})
        args = args[2:]
    if not args:
        raise ConfigError("usage: python -m pierlio.benchmarks.lio_speed [--config FILE] BAG [BAG ...]")
    return config, [Path(arg) for arg in args]


def main(bags: list[Path], config: EstimatorConfig) -> None:
    table = Table(title="estimator vs plain kiss-icp, same bags")
    for col in (
        "bag",
        "scans",
        "ours ms/scan",
        "kiss ms/scan",
        "ratio",
        f"ours first/last {_EDGE} ms",
        "ours x real time",
        "ours ATE m",
        "kiss ATE m",
    ):
        table.add_column(col)
    stage_rows: list[tuple[str, int, dict[str, float]]] = []
    for bag in bags:
        with open_recording(bag) as rec:
            ours = run_estimator(rec, config)
        with open_recording(bag) as rec:
            peer = run_kiss_icp(rec)
        scans = max(ours.stats.scans, 1)
        stage_rows.append((bag.name, scans, dict(ours.stats.stage_s)))
        ours_ms, kiss_ms = 1e3 * ours.stats.processing_s / scans, 1e3 * peer.processing_s / max(len(peer.stamps_ns), 1)
        e_ours = ate(ours.stamps_ns, ours.T_L_B, ours.truth_stamps_ns, ours.truth_T).rmse_m
        e_kiss = ate(peer.stamps_ns, peer.T_L_B, peer.truth_stamps_ns, peer.truth_T).rmse_m
        first_ms, last_ms = _edge_ms([r.processing_ms for r in ours.records if r.reason != INIT_REASON])
        table.add_row(
            bag.name, str(scans), f"{ours_ms:.1f}", f"{kiss_ms:.1f}", f"{ours_ms / kiss_ms:.2f}",
            f"{first_ms:.1f} / {last_ms:.1f}",
            f"{ours.duration_s / ours.stats.processing_s:.1f}", f"{e_ours:.3f}", f"{e_kiss:.3f}",
        )  # fmt: skip
    Console(width=160).print(table)
    Console(width=160).print(_stage_table(stage_rows))


if __name__ == "__main__":
    try:
        settings, paths = parse_args(sys.argv[1:])
        main(paths, settings)
    except PierlioError as err:  # the one error root, reported once at the boundary
        sys.exit(f"lio_speed: {err}")
