"""report.md, the CSVs and every PNG of a results folder, from its results.json alone.

`write_report` is the only writer: a benchmark command calls it right after writing results.json, and
`pierlio bench report DIR` calls it again on the same file, so both produce the same report.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pierlio.benchmarks.ate import MetricsError
from pierlio.benchmarks.bench.results import Results, RunData, read_results
from pierlio.benchmarks.bench.scoring import curve_from_data
from pierlio.benchmarks.bench_plots import (
    estimator_colours,
    plot_bars,
    plot_drift_vs_rate,
    plot_gnss_timeline,
    plot_trajectories,
)
from pierlio.benchmarks.foxglove_mcap import GnssMark, NamedTrajectory

MAX_TRAJECTORY_PLOTS = 8
SUMMARY_COLUMNS = (
    "estimator",
    "runs",
    "failed",
    "ATE median m",
    "drift median %",
    "slope %/(rad/s)",
    "ms/scan",
    "x real time",
    "GNSS used/rejected",
)


def regenerate(folder: Path) -> Path:
    """Rebuild the report of ``folder`` (a results folder, or OUT with its ``latest`` link) from results.json."""
    results = read_results(folder)
    target = folder if (folder / "results.json").is_file() else folder / "latest"
    return write_report(target, results)


def write_report(folder: Path, results: Results) -> Path:
    colours = estimator_colours([r.estimator for r in results.runs] or ["-"])
    lines = [f"# {results.title}", "", f"Created {results.created_utc} by `{results.command}`.", ""]
    lines += _summary_md(results)
    if "drift" in results.sections:
        lines += _drift_md(folder, results, colours)
    if "gnss" in results.sections:
        lines += _gnss_md(folder, results, colours)
    if "speed" in results.sections:
        lines += _speed_md(folder, results, colours)
    if "table2" in results.sections:
        lines += _table2_md(folder, results)
    if "trajectories" in results.sections:
        lines += _trajectories_md(folder, results, colours)
    lines += _failures_md(results)
    lines += [
        "## Resolved configuration",
        "",
        "```yaml",
        yaml.safe_dump(results.config, sort_keys=False).rstrip(),
        "```",
        "",
    ]
    (folder / "config.yaml").write_text(yaml.safe_dump(results.config, sort_keys=False))
    _write_csvs(folder, results)
    path = folder / "report.md"
    path.write_text("\n".join(lines))
    return path


def summary_rows(results: Results) -> list[list[str]]:
    """Per estimator: the headline numbers (also the console's closing table)."""
    rows = []
    for name in dict.fromkeys(r.estimator for r in results.runs):
        runs = [r for r in results.runs if r.estimator == name]
        ok = [r for r in runs if r.ok]
        ate = [r.ate_rmse_m for r in ok if r.ate_rmse_m is not None]
        drift = [s.drift_pct for r in ok for s in r.segments]
        curve = results.drift.get(name)
        speed = next((s for s in results.speed if s.estimator == name), None)
        rows.append(
            [
                name,
                str(len(runs)),
                str(len(runs) - len(ok)),
                _f(np.median(ate) if ate else None, 3),
                _f(np.median(drift) if drift else None, 2),
                _f(curve.slope_pct_per_rad_s if curve else None, 2),
                _f(speed.ms_per_scan if speed else None, 1),
                _f(speed.realtime_factor if speed else None, 1),
                f"{sum(r.gnss_used for r in ok)}/{sum(r.gnss_rejected for r in ok)}",
            ]
        )
    return rows


def _summary_md(results: Results) -> list[str]:
    bags = ", ".join(f"`{b.name}`" for b in results.bags[:12]) + (" ..." if len(results.bags) > 12 else "")
    lines = [f"{len(results.bags)} bag(s): {bags}; {len(results.runs)} run(s) in {results.wall_s:.0f} s.", ""]
    if results.runs:
        lines += ["## Summary", "", *_table(SUMMARY_COLUMNS, summary_rows(results)), ""]
        lines += [
            "ATE: first-pose alignment, RMSE per run, median over runs. Drift: relative translation error per "
            "distance over segments of the horizontal truth path (evo RPE).",
            "",
        ]
    return lines


def _drift_md(folder: Path, results: Results, colours: dict[str, str]) -> list[str]:
    lines = ["## Drift versus wave-induced angular rate", ""]
    if not results.drift:
        return [*lines, "No segments (every path was shorter than one segment, or every run failed).", ""]
    segment_m = results.config.get("segment_m", "?")
    lines += [
        f"Segments of {segment_m} m; rate = RMS of sqrt(wx^2 + wy^2) from the IMU over each segment. "
        "Slope: least squares through the segments.",
        "",
    ]
    head = ("estimator", "segments", "slope %/(rad/s)", "median drift %", "bins (rate rad/s: median %, n)")
    rows = []
    for name, c in results.drift.items():
        bins = "; ".join(
            f"{r:.2f}: {_f(m, 2)} ({n})"
            for r, m, n in zip(c.rate_centers_rad_s, c.median_pct, c.counts, strict=True)
            if n
        )
        med = float(np.median(c.segment_drift_pct)) if c.segment_drift_pct else None
        rows.append([name, str(len(c.segment_drift_pct)), _f(c.slope_pct_per_rad_s, 2), _f(med, 2), bins])
    lines += [*_table(head, rows), ""]
    lines += _slope_claim(results)
    curves = {k: curve_from_data(v) for k, v in results.drift.items()}
    lines += _plot(
        lambda p: plot_drift_vs_rate(p, curves, "drift vs roll/pitch rate", colours=colours),
        folder / "drift_vs_rate.png",
        "drift versus rate",
    )
    return lines


def _slope_claim(results: Results) -> list[str]:
    """Issue 6's claim, stated with its numbers: ours has the lowest slope of ours, no-deskew and kiss-icp."""
    slopes = {k: results.drift[k].slope_pct_per_rad_s for k in ("ours", "ours-no-deskew", "kiss-icp")
              if k in results.drift}  # fmt: skip
    if "ours" not in slopes or len(slopes) < 2 or not all(math.isfinite(v) for v in slopes.values()):
        return []
    others = {k: v for k, v in slopes.items() if k != "ours"}
    holds = all(slopes["ours"] < v for v in others.values())
    versus = ", ".join(f"{k} {v:+.2f}" for k, v in others.items())
    verdict = "holds" if holds else "does NOT hold"
    return [f"Lower slope than {' and '.join(others)}: {verdict} (ours {slopes['ours']:+.2f}; {versus} %/(rad/s)).", ""]


def _gnss_md(folder: Path, results: Results, colours: dict[str, str]) -> list[str]:
    lines = ["## GNSS on and off, open sea and under the pier", ""]
    rules = sorted({b.span_rule for b in results.bags})
    lines += [f"Classes by: {'; '.join(rules) or 'n/a'}.", ""]
    head = ("estimator", "class", "bags", "poses", "ATE m", "drift median %", "fixes used", "rejected", "used share")
    rows = [
        [
            g.estimator,
            g.segment_class,
            str(g.bags),
            str(g.poses),
            _f(g.ate_rmse_m, 3),
            _f(g.drift_median_pct, 2),
            str(g.fixes_used),
            str(g.fixes_rejected),
            _share(g.fixes_used, g.fixes_rejected),
        ]
        for g in results.gnss
    ]
    lines += [*_table(head, rows), ""] if rows else ["No GNSS spans in these bags.", ""]
    for bag in results.bags[:MAX_TRAJECTORY_PLOTS]:
        runs = {r.estimator: _marks(r) for r in results.runs if r.bag == bag.name and r.ok and r.gnss_marks}
        if not runs:
            continue
        t0 = bag.truth.stamps_ns[0] if bag.truth.stamps_ns else None
        spans = [
            ((s.t0_ns - (t0 or 0)) / 1e9, (s.t1_ns - (t0 or 0)) / 1e9, s.label)
            for s in bag.spans
            if s.label == "under-pier"
        ]
        lines += _plot(
            lambda p, runs=runs, spans=spans, t0=t0, name=bag.name: plot_gnss_timeline(
                p, runs, f"GNSS fixes: {name}", spans, t0_ns=t0
            ),
            folder / f"gnss_{_slug(bag.name)}.png",
            f"GNSS timeline {bag.name}",
        )
    return lines


def _speed_md(folder: Path, results: Results, colours: dict[str, str]) -> list[str]:
    lines = [
        "## Speed",
        "",
        "Each pipeline's own processing time (not the bag reading), pooled over the bags. "
        f"Workers: {results.config.get('engine', '?')}; a shared 2-core machine makes these noisy.",
        "",
    ]
    head = ("estimator", "runs", "scans", "ms/scan", "x real time", "ratio to kiss-icp")
    rows = [
        [
            s.estimator,
            str(s.runs),
            str(s.scans),
            _f(s.ms_per_scan, 1),
            _f(s.realtime_factor, 1),
            _f(s.ratio_to_kiss_icp, 2),
        ]
        for s in results.speed
    ]
    lines += [*_table(head, rows), ""]
    table = {"ms per scan": {s.estimator: s.ms_per_scan for s in results.speed}}
    if results.speed:
        lines += _plot(
            lambda p: plot_bars(p, table, "ms per scan", "processing time per scan", colours=colours),
            folder / "speed.png",
            "speed",
        )
    return lines


def _table2_md(folder: Path, results: Results) -> list[str]:
    lines = ["## Table II with SLAM in the loop", ""]
    keys = (
        "completed",
        "nav_error_rms_m",
        "ate_rmse_m",
        "cross_track_rms_m",
        "cross_track_max_m",
        "roll_rate_rms_rad_s",
        "pitch_rate_rms_rad_s",
    )
    head = ("case", "seed", *keys)
    rows = [
        [t.case, str(t.seed), *[_cell(t.values.get(k)) for k in keys]]
        if t.ok
        else [t.case, str(t.seed), f"failed: {t.error}", *[""] * (len(keys) - 1)]
        for t in results.table2
    ]
    lines += [*_table(head, rows), ""]
    lines += ["### The paper's findings", ""]
    frows = [
        [f.case, f.claim, f.rule, {True: "yes", False: "NO", None: "n/a"}[f.reproduced], f.detail]
        for f in results.findings
    ]
    lines += [*_table(("case", "finding", "rule", "reproduced", "values"), frows), ""]
    table: dict[str, dict[str, float]] = {}
    for t in results.table2:
        if t.ok:
            table.setdefault(t.case, {})[f"seed {t.seed}"] = float(t.values.get("ate_rmse_m", math.nan))
    if table:
        lines += _plot(
            lambda p: plot_bars(p, table, "SLAM vs truth ATE [m]", "Table II: SLAM in the loop"),
            folder / "table2_ate.png",
            "Table II ATE",
        )
    return lines


def _trajectories_md(folder: Path, results: Results, colours: dict[str, str]) -> list[str]:
    lines = ["## Trajectories", "", "Top view in the truth's frame; each estimate placed there by its first pose.", ""]
    for bag in results.bags[:MAX_TRAJECTORY_PLOTS]:
        tracks = [
            NamedTrajectory(r.estimator, np.asarray(r.trajectory.stamps_ns, np.int64), r.trajectory.matrices())
            for r in results.runs
            if r.bag == bag.name and r.ok and r.trajectory and r.trajectory.stamps_ns
        ]
        truth = NamedTrajectory("truth", np.asarray(bag.truth.stamps_ns, np.int64), bag.truth.matrices())
        points = np.asarray(bag.map_xyz_m, dtype=np.float64).reshape(-1, 3) if bag.map_xyz_m else None
        lines += _plot(
            lambda p, tracks=tracks, truth=truth, points=points, name=bag.name: plot_trajectories(
                p, tracks, truth, points, name, colours=colours
            ),
            folder / f"trajectories_{_slug(bag.name)}.png",
            f"trajectories {bag.name}",
        )
    ate = {
        b.name: {
            r.estimator: (r.ate_rmse_m if r.ok and r.ate_rmse_m is not None else math.nan)
            for r in results.runs
            if r.bag == b.name
        }
        for b in results.bags
    }
    if any(ate.values()):
        lines += _plot(
            lambda p: plot_bars(p, ate, "ATE RMSE [m]", "ATE per bag (first-pose alignment)", colours=colours),
            folder / "ate.png",
            "ATE per bag",
        )
    return lines


def _failures_md(results: Results) -> list[str]:
    failed = [r for r in results.runs if not r.ok]
    failed_t2 = [t for t in results.table2 if not t.ok]
    if not failed and not failed_t2:
        return ["## Failed runs", "", "None.", ""]
    rows = [[r.bag, r.estimator, (r.error or "").replace("|", "/")] for r in failed]
    rows += [
        [f"table2 {t.case} seed {t.seed}", "ours (SLAM in the loop)", (t.error or "").replace("|", "/")]
        for t in failed_t2
    ]
    return ["## Failed runs", "", *_table(("bag", "estimator", "error"), rows), ""]


_RUN_COLUMNS = (
    "bag", "estimator", "ok", "error", "scans", "duration_s", "processing_s", "ms_per_scan", "realtime_factor",
    "ate_rmse_m", "end_error_pct", "gnss_used", "gnss_rejected", "loop_closures",
)  # fmt: skip


def _write_csvs(folder: Path, results: Results) -> None:
    _csv(
        folder / "runs.csv",
        _RUN_COLUMNS,
        ([getattr(r, k) for k in _RUN_COLUMNS] for r in results.runs),
    )
    _csv(
        folder / "segments.csv",
        ("bag", "estimator", "t0_ns", "t1_ns", "length_m", "rate_rad_s", "drift_pct", "class"),
        (
            [r.bag, r.estimator, s.t0_ns, s.t1_ns, s.length_m, s.rate_rad_s, s.drift_pct, s.label]
            for r in results.runs
            for s in r.segments
        ),
    )
    if results.drift:
        _csv(
            folder / "drift_curves.csv",
            ("estimator", "rate_center_rad_s", "median_pct", "q25_pct", "q75_pct", "count", "slope_pct_per_rad_s"),
            (
                [n, *row, c.slope_pct_per_rad_s]
                for n, c in results.drift.items()
                for row in zip(c.rate_centers_rad_s, c.median_pct, c.q25_pct, c.q75_pct, c.counts, strict=True)
            ),
        )
    if results.gnss:
        _csv(
            folder / "gnss.csv",
            list(type(results.gnss[0]).model_fields),
            (list(g.model_dump().values()) for g in results.gnss),
        )
    if results.speed:
        _csv(
            folder / "speed.csv",
            list(type(results.speed[0]).model_fields),
            (list(s.model_dump().values()) for s in results.speed),
        )
    if results.table2:
        keys = sorted({k for t in results.table2 for k in t.values if not isinstance(t.values[k], dict)})
        _csv(
            folder / "table2.csv",
            ("case", "seed", "ok", "error", *keys),
            ([t.case, t.seed, t.ok, t.error, *[t.values.get(k) for k in keys]] for t in results.table2),
        )


def _csv(path: Path, head: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(head)
        writer.writerows(rows)


def _plot(draw: Any, path: Path, what: str) -> list[str]:
    try:
        draw(path)
    except MetricsError as err:
        return [f"({what}: no plot: {err})", ""]
    return [f"![{what}]({path.name})", ""]


def _marks(run: RunData) -> list[GnssMark]:
    return [GnssMark(m.stamp_ns, m.p_m, m.used, m.reason, m.error_m) for m in run.gnss_marks]


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _f(value: float | None, digits: int) -> str:
    if value is None or not math.isfinite(float(value)):
        return "-"
    return f"{float(value):.{digits}f}"


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3f}"
    return "-" if value is None else str(value)


def _share(used: int, rejected: int) -> str:
    return f"{100 * used / (used + rejected):.0f} %" if used + rejected else "-"


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
