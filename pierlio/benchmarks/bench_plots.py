"""The benchmark report's PNG plots: trajectories over the map, drift versus angular rate, GNSS timelines, bars.

Figures are built as bare ``Figure`` objects on an Agg canvas, never through pyplot, so nothing lands in
pyplot's global figure list and the functions are safe in worker processes. Each function refuses empty input
(MetricsError) rather than writing an empty figure. An estimator keeps one colour across plots when the caller
passes the same ``colours`` (see ``estimator_colours``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure

from pierlio.benchmarks.ate import MetricsError
from pierlio.benchmarks.foxglove_mcap import GnssMark, NamedTrajectory

FloatArray = npt.NDArray[np.float64]
MAX_MAP_POINTS = 50_000
_PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
_DPI = 110


@dataclass(frozen=True)
class DriftCurve:
    """One estimator's drift binned by wave-induced angular rate (design section 6)."""

    rate_centers_rad_s: FloatArray  # (k,) bin centres
    median_pct: FloatArray  # (k,) NaN for empty bins
    q25_pct: FloatArray
    q75_pct: FloatArray
    counts: npt.NDArray[np.int64]
    slope_pct_per_rad_s: float  # shown in the legend
    segment_rates_rad_s: FloatArray  # raw per-segment points, scattered faintly
    segment_drift_pct: FloatArray

    def __post_init__(self) -> None:
        k = np.shape(self.rate_centers_rad_s)
        binned = (self.median_pct, self.q25_pct, self.q75_pct, self.counts)
        if len(k) != 1 or any(np.shape(a) != k for a in binned):
            shapes = [np.shape(a) for a in (self.rate_centers_rad_s, *binned)]
            raise MetricsError(f"drift curve: bin arrays must share one (k,) shape, got {shapes}")
        if np.shape(self.segment_rates_rad_s) != np.shape(self.segment_drift_pct):
            raise MetricsError("drift curve: segment_rates_rad_s and segment_drift_pct differ in shape")

    @property
    def has_data(self) -> bool:
        return bool(np.isfinite(self.median_pct).any() or np.isfinite(self.segment_drift_pct).any())


def estimator_colours(names: Sequence[str]) -> dict[str, str]:
    """A colour per name in sorted order, so the same set of estimators is coloured alike in every plot."""
    return {name: _PALETTE[i % len(_PALETTE)] for i, name in enumerate(sorted(set(names)))}


def plot_trajectories(
    path: Path,
    trajectories: Sequence[NamedTrajectory],
    truth: NamedTrajectory | None,
    map_points_L: FloatArray | None,
    title: str,
    *,
    colours: Mapping[str, str] | None = None,
) -> None:
    """Top view (x/y in L): the map in light grey cropped to the paths, truth in black, each estimator coloured."""
    tracks = [*trajectories, *([] if truth is None else [truth])]
    if not tracks:
        raise MetricsError("plot_trajectories: no trajectory and no truth to draw")
    colour = _colours([t.name for t in trajectories], colours)
    xy_all = np.vstack([t.T_L_B[:, :2, 3] for t in tracks])
    # A square window around the paths (not the whole world map), so equal axes fill the figure.
    centre = (xy_all.min(axis=0) + xy_all.max(axis=0)) / 2
    half = float((xy_all.max(axis=0) - xy_all.min(axis=0)).max()) / 2
    half += max(5.0, 0.1 * half)
    low, high = centre - half, centre + half
    fig, ax = _figure((7.0, 7.0))
    if map_points_L is not None:
        xy = _map_in_window(np.asarray(map_points_L, dtype=np.float64), low, high)
        ax.scatter(xy[:, 0], xy[:, 1], s=0.3, c="0.8", linewidths=0, rasterized=True, label="map", zorder=1)
    # Truth first and underneath, so an estimator that matches it stays visible.
    styled = ([(truth, "black", 2.2, 2)] if truth else []) + [(t, colour[t.name], 1.2, 3) for t in trajectories]
    for track, c, width, z in styled:
        xy = track.T_L_B[:, :2, 3]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=c, lw=width, label=track.name, zorder=z)
        ax.plot(*xy[0], "o", color=c, mec="black", ms=7, zorder=4)
        ax.plot(*xy[-1], "s", color=c, mec="black", ms=6, zorder=4)
    ax.plot([], [], "o", color="white", mec="black", label="start")
    ax.plot([], [], "s", color="white", mec="black", label="end")
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x in L [m]")
    ax.set_ylabel("y in L [m]")
    legend = ax.legend(fontsize=8, loc="best")
    for handle in legend.legend_handles:
        if isinstance(handle, PathCollection):
            handle.set_sizes([12.0])  # the map's dots are too small to see in the legend
    _finish(fig, ax, path, title)


def plot_drift_vs_rate(
    path: Path, curves: Mapping[str, DriftCurve], title: str, *, colours: Mapping[str, str] | None = None
) -> None:
    """Median drift per rate bin with its interquartile band per estimator, raw segments scattered faintly."""
    if not curves or not any(curve.has_data for curve in curves.values()):
        raise MetricsError("plot_drift_vs_rate: no drift values to draw")
    colour = _colours(list(curves), colours)
    fig, ax = _figure((7.5, 4.5))
    for name, curve in curves.items():
        c = colour[name]
        ax.scatter(curve.segment_rates_rad_s, curve.segment_drift_pct, s=6, color=c, alpha=0.15, linewidths=0)
        band = np.isfinite(curve.q25_pct) & np.isfinite(curve.q75_pct)
        x = curve.rate_centers_rad_s
        ax.fill_between(x, curve.q25_pct, curve.q75_pct, where=band, color=c, alpha=0.2, linewidth=0)
        slope = curve.slope_pct_per_rad_s
        label = f"{name}: slope {slope:+.2f} %/(rad/s)" if np.isfinite(slope) else f"{name}: slope n/a"
        # NaN medians (empty bins) break the line instead of bridging the gap.
        ax.plot(x, curve.median_pct, "o-", color=c, ms=4, lw=1.6, label=label)
    ax.set_xlabel("RMS roll/pitch rate per segment [rad/s]")
    ax.set_ylabel("drift [% of distance]")
    top = ax.secondary_xaxis("top", functions=(np.degrees, np.radians))
    top.set_xlabel("[deg/s]")
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=8, loc="upper left")
    _finish(fig, ax, path, title)


def plot_gnss_timeline(
    path: Path,
    runs: Mapping[str, Sequence[GnssMark]],
    title: str,
    spans: Sequence[tuple[float, float, str]] = (),
    *,
    t0_ns: int | None = None,
) -> None:
    """Per run a row of fixes (used / rejected); horizontal error on a second panel when any is known.

    x is seconds from ``t0_ns`` (default: the first fix of all runs); ``spans`` are (start_s, end_s, label) on
    that same axis.
    """
    stamps = [m.stamp_ns for marks in runs.values() for m in marks]
    if not stamps:
        raise MetricsError("plot_gnss_timeline: no GNSS fixes to draw")
    origin = min(stamps) if t0_ns is None else t0_ns
    with_error = any(_known_error(m) for marks in runs.values() for m in marks)
    fig = Figure(figsize=(8.0, 4.8 if with_error else 1.6 + 0.5 * len(runs)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 if with_error else 1, 1, sharex=True, squeeze=False)[:, 0]
    rows = axes[0]
    names = list(runs)
    for row, name in enumerate(names):
        marks = runs[name]
        t = np.array([(m.stamp_ns - origin) / 1e9 for m in marks])
        used = np.array([m.used for m in marks], dtype=bool)
        y = np.full(t.size, -row, dtype=np.float64)
        rows.plot(t[used], y[used], "o", color="tab:green", ms=4, label="used" if row == 0 else None)
        rows.plot(t[~used], y[~used], "x", color="tab:red", ms=5, label="rejected" if row == 0 else None)
    rows.set_yticks([-r for r in range(len(names))])
    rows.set_yticklabels([f"{n}\n{sum(m.used for m in runs[n])}/{len(runs[n])} used" for n in names], fontsize=8)
    rows.set_ylim(-len(names) + 0.5, 0.5)
    rows.legend(fontsize=8, loc="lower right", ncols=2)
    if with_error:
        _error_panel(axes[1], runs, origin)
    for ax in axes:
        for start_s, end_s, _label in spans:
            ax.axvspan(start_s, end_s, color="tab:blue", alpha=0.12, linewidth=0)
    for start_s, end_s, label in spans:
        mid = (start_s + end_s) / 2
        rows.text(mid, 0.97, label, transform=rows.get_xaxis_transform(), ha="center", va="top", fontsize=8)
    axes[-1].set_xlabel(f"time from {'the first fix' if t0_ns is None else 'the start'} [s]")
    _finish(fig, rows, path, title)


def plot_bars(
    path: Path,
    table: Mapping[str, Mapping[str, float]],
    metric_label: str,
    title: str,
    *,
    colours: Mapping[str, str] | None = None,
) -> None:
    """Grouped bars: one group per case, one bar per estimator; NaN (a failed run) is a hatched stub marked x."""
    estimators = list(dict.fromkeys(name for row in table.values() for name in row))
    if not estimators:
        raise MetricsError("plot_bars: no values to draw")
    colour = _colours(estimators, colours)
    cases = list(table)
    values = np.array([[table[c].get(e, np.nan) for e in estimators] for c in cases], dtype=np.float64)
    present = np.array([[e in table[c] for e in estimators] for c in cases], dtype=bool)
    finite = values[np.isfinite(values)]
    stub = 0.12 * float(np.abs(finite).max()) if finite.size and np.abs(finite).max() > 0 else 1.0
    width = 0.8 / len(estimators)
    fig, ax = _figure((max(6.0, 1.2 + 0.4 * values.size), 4.2))
    for j, name in enumerate(estimators):
        x = np.arange(len(cases)) + (j - (len(estimators) - 1) / 2) * width
        ok = np.isfinite(values[:, j])
        bars = ax.bar(x[ok], values[ok, j], width * 0.95, color=colour[name], label=name)
        ax.bar_label(bars, fmt="%.3g", fontsize=7)
        failed = ~ok & present[:, j]
        ax.bar(x[failed], stub, width * 0.95, fill=False, hatch="xx", edgecolor=colour[name], linewidth=1)
        for xf in x[failed]:
            ax.text(xf, stub, "x", color="tab:red", ha="center", va="bottom", fontsize=10, fontweight="bold")
    ax.set_xticks(np.arange(len(cases)))
    ax.set_xticklabels(cases, rotation=30 if len(cases) > 4 else 0, ha="right" if len(cases) > 4 else "center")
    ax.set_ylabel(metric_label)
    if (~np.isfinite(values) & present).any():
        ax.plot([], [], "x", color="tab:red", label="failed run")
    ax.legend(fontsize=8)
    _finish(fig, ax, path, title)


def _colours(names: Sequence[str], given: Mapping[str, str] | None) -> dict[str, str]:
    auto = estimator_colours(names)
    return {name: (given or {}).get(name, auto[name]) for name in names}


def _map_in_window(points: FloatArray, low: FloatArray, high: FloatArray) -> FloatArray:
    """The map's x/y inside the plotted window, at most MAX_MAP_POINTS of them (seeded, so plots repeat)."""
    points = points.reshape(0, 3) if points.size == 0 else points
    if points.ndim != 2 or points.shape[1] < 2:
        raise MetricsError(f"map_points_L has shape {points.shape}, expected (m, 3)")
    xy = points[:, :2]
    xy = xy[np.isfinite(xy).all(axis=1) & (xy >= low).all(axis=1) & (xy <= high).all(axis=1)]
    if xy.shape[0] > MAX_MAP_POINTS:
        xy = xy[np.random.default_rng(0).choice(xy.shape[0], MAX_MAP_POINTS, replace=False)]
    return xy


def _known_error(mark: GnssMark) -> bool:
    return mark.error_m is not None and bool(np.isfinite(mark.error_m))


def _error_panel(ax: Axes, runs: Mapping[str, Sequence[GnssMark]], origin: int) -> None:
    colour = _colours(list(runs), None)
    errors: list[float] = []
    for name, marks in runs.items():
        known = [m for m in marks if _known_error(m)]
        t = np.array([(m.stamp_ns - origin) / 1e9 for m in known])
        e = np.array([m.error_m for m in known], dtype=np.float64)
        used = np.array([m.used for m in known], dtype=bool)
        ax.plot(t, e, "-", color=colour[name], lw=0.8, alpha=0.7, label=name)
        ax.plot(t[~used], e[~used], "x", color="tab:red", ms=4)
        errors += e.tolist()
    positive = np.array([v for v in errors if v > 0])
    if positive.size and positive.min() * 100 <= positive.max():
        ax.set_yscale("log")  # RTK centimetres beside multipath metres
    ax.set_ylabel("horizontal error [m]")
    ax.legend(fontsize=8, loc="best")
    ax.grid(True, alpha=0.3)


def _figure(size: tuple[float, float]) -> tuple[Figure, Axes]:
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _finish(fig: Figure, ax: Axes, path: Path, title: str) -> None:
    ax.set_title(title, fontsize=10)
    for axis in fig.axes:
        axis.grid(True, alpha=0.3)
    fig.tight_layout()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=_DPI, format="png")
    except OSError as err:
        raise MetricsError(f"{path}: cannot write the plot: {err.strerror or err}") from err
