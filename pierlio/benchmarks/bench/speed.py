"""Speed per estimator on the same bags: processing time per scan, real-time factor, ratio to plain kiss-icp.

The time counted is each pipeline's own work (ours: IMU, deskew, registration, smoothing, loop closure;
a peer: its register_frame), not the bag reading, which is the same for all. Pooled over the bags of the
run: total time over total scans. On a shared machine, or with several workers on two cores, the numbers
carry the load of everything else that ran: compare estimators within one run, never across runs.
"""

from __future__ import annotations

from collections.abc import Sequence

from pierlio.benchmarks.bench.results import RunData, SpeedRow

REFERENCE = "kiss-icp"


def speed_rows(runs: Sequence[RunData]) -> list[SpeedRow]:
    """One row per estimator (in first-seen order) over its successful runs."""
    names = list(dict.fromkeys(r.estimator for r in runs))
    pooled: dict[str, tuple[int, int, float, float]] = {}
    for name in names:
        ok = [r for r in runs if r.estimator == name and r.ok and r.scans > 0]
        if ok:
            pooled[name] = (
                len(ok),
                sum(r.scans for r in ok),
                sum(r.processing_s for r in ok),
                sum(r.duration_s for r in ok),
            )
    reference = pooled.get(REFERENCE)
    ref_ms = 1e3 * reference[2] / reference[1] if reference else None
    rows = []
    for name, (n, scans, spent, duration) in pooled.items():
        ms = 1e3 * spent / scans
        rows.append(
            SpeedRow(
                estimator=name,
                runs=n,
                scans=scans,
                ms_per_scan=ms,
                realtime_factor=duration / spent if spent > 0 else float("inf"),
                ratio_to_kiss_icp=ms / ref_ms if ref_ms else None,
            )
        )
    return rows
