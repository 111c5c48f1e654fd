"""The report's plots: each writes a real, non-blank PNG, copes with NaN bins and failed runs, refuses empty input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib.image as mpimg
import matplotlib.pyplot as plt
import numpy as np
import pytest

from pierlio.benchmarks.ate import MetricsError
from pierlio.benchmarks.bench_plots import (
    DriftCurve,
    estimator_colours,
    plot_bars,
    plot_drift_vs_rate,
    plot_gnss_timeline,
    plot_trajectories,
)
from pierlio.benchmarks.foxglove_mcap import GnssMark, NamedTrajectory

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _assert_png(path: Path) -> np.ndarray:
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = np.asarray(mpimg.imread(path))
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
    assert image[..., :3].std() > 0.02, "the image is blank"
    return image


def _circle(name: str, radius: float, n: int = 300, drift: float = 0.0) -> NamedTrajectory:
    a = np.linspace(0.0, 2 * np.pi, n)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = radius * np.cos(a) + drift * a
    T[:, 1, 3] = radius * np.sin(a)
    return NamedTrajectory(name, np.arange(n, dtype=np.int64) * 100_000_000, T)


def _curve(seed: int, slope: float, empty_bins: tuple[int, ...] = ()) -> DriftCurve:
    rng = np.random.default_rng(seed)
    rates = rng.uniform(0.0, 0.5, 200)
    drift = 0.5 + slope * rates + rng.normal(scale=0.2, size=200)
    centers = np.linspace(0.05, 0.45, 5)
    median = 0.5 + slope * centers
    median[list(empty_bins)] = np.nan
    counts = np.full(5, 40, dtype=np.int64)
    counts[list(empty_bins)] = 0
    return DriftCurve(centers, median, median - 0.2, median + 0.2, counts, slope, rates, drift)


def test_trajectories_over_a_large_map(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    world = rng.uniform(-300.0, 300.0, size=(300_000, 3))  # far larger than the paths and the point budget
    out = tmp_path / "plots" / "trajectories.png"  # the folder is created
    figures_before = plt.get_fignums()
    plot_trajectories(
        out, [_circle("ours", 10.0), _circle("kiss-icp", 10.0, drift=1.0)], _circle("t", 10.0), world, "x"
    )
    image = _assert_png(out)
    assert plt.get_fignums() == figures_before  # nothing left in pyplot's global state
    # Truth is drawn black: some pixels are near-black beyond the axes' frame lines.
    assert (image[..., :3].max(axis=2) < 0.15).mean() > 0.002


def test_truth_alone_is_enough_but_nothing_is_not(tmp_path: Path) -> None:
    plot_trajectories(tmp_path / "t.png", [], _circle("truth", 5.0), None, "truth only")
    _assert_png(tmp_path / "t.png")
    with pytest.raises(MetricsError, match="no trajectory"):
        plot_trajectories(tmp_path / "none.png", [], None, None, "nothing")
    assert not (tmp_path / "none.png").exists()


def test_drift_vs_rate_with_empty_bins(tmp_path: Path) -> None:
    curves = {"ours": _curve(1, 2.0, empty_bins=(0, 3)), "kiss-icp": _curve(2, 8.0, empty_bins=(4,))}
    plot_drift_vs_rate(tmp_path / "drift.png", curves, "drift vs rate")
    _assert_png(tmp_path / "drift.png")
    binned = _curve(3, 1.0, empty_bins=(0, 1, 2, 3, 4))  # all bins empty, raw points remain, slope unknown
    only_segments = dataclasses.replace(binned, slope_pct_per_rad_s=float("nan"))
    plot_drift_vs_rate(tmp_path / "segments.png", {"ours": only_segments}, "segments only")
    _assert_png(tmp_path / "segments.png")


def test_drift_vs_rate_refuses_empty_and_malformed_curves(tmp_path: Path) -> None:
    with pytest.raises(MetricsError, match="no drift values"):
        plot_drift_vs_rate(tmp_path / "d.png", {}, "empty")
    nothing = np.full(3, np.nan)
    blank = DriftCurve(
        np.arange(3.0), nothing, nothing, nothing, np.zeros(3, np.int64), np.nan, np.empty(0), np.empty(0)
    )
    with pytest.raises(MetricsError, match="no drift values"):
        plot_drift_vs_rate(tmp_path / "d.png", {"ours": blank}, "all NaN")
    with pytest.raises(MetricsError, match="one"):
        DriftCurve(
            np.arange(3.0), np.arange(2.0), nothing, nothing, np.zeros(3, np.int64), 1.0, np.empty(0), np.empty(0)
        )
    assert not (tmp_path / "d.png").exists()


def _fixes(n: int, rejected_from: int, with_error: bool) -> list[GnssMark]:
    return [
        GnssMark(
            5_000_000_000 + i * 1_000_000_000,
            (float(i), 0.0, 0.0),
            used=i < rejected_from,
            reason="" if i < rejected_from else "chi-square gate",
            error_m=(0.02 if i < rejected_from else 4.0 + i) if with_error else None,
        )
        for i in range(n)
    ]


def test_gnss_timeline_with_and_without_errors(tmp_path: Path) -> None:
    runs = {"ours": _fixes(30, 18, True), "ours-no-loop": _fixes(25, 10, True)}
    plot_gnss_timeline(tmp_path / "g.png", runs, "gnss", spans=[(12.0, 20.0, "under the deck")])
    two_panels = _assert_png(tmp_path / "g.png")
    plot_gnss_timeline(tmp_path / "g1.png", {"ours": _fixes(30, 18, False)}, "no truth")
    one_panel = _assert_png(tmp_path / "g1.png")
    assert two_panels.shape[0] > one_panel.shape[0]  # the error panel is there only when errors are known
    with pytest.raises(MetricsError, match="no GNSS fixes"):
        plot_gnss_timeline(tmp_path / "g2.png", {"ours": []}, "empty")


def test_bars_mark_failed_runs(tmp_path: Path) -> None:
    table = {
        "1-1": {"ours": 0.12, "kiss-icp": 0.40},
        "2-1": {"ours": 0.08, "kiss-icp": float("nan")},  # kiss-icp failed here
        "3-1": {"ours": 0.10},  # not run: no bar at all
    }
    plot_bars(tmp_path / "b.png", table, "ATE [m]", "ATE per case")
    with_failure = _assert_png(tmp_path / "b.png")
    table["2-1"]["kiss-icp"] = 0.35
    plot_bars(tmp_path / "b2.png", table, "ATE [m]", "ATE per case")
    without = _assert_png(tmp_path / "b2.png")
    assert with_failure.shape == without.shape and not np.array_equal(with_failure, without)
    with pytest.raises(MetricsError, match="no values"):
        plot_bars(tmp_path / "b3.png", {"1-1": {}}, "ATE [m]", "empty")


def test_colours_are_stable_per_set_and_overridable(tmp_path: Path) -> None:
    assert estimator_colours(["kiss-icp", "ours"]) == estimator_colours(["ours", "kiss-icp", "ours"])
    assert len(set(estimator_colours(["a", "b", "c", "d"]).values())) == 4
    red = {"ours": "#ff0000"}
    plot_bars(tmp_path / "r.png", {"case": {"ours": 1.0}}, "m", "red bar", colours=red)
    image = _assert_png(tmp_path / "r.png")
    pure_red = (image[..., 0] > 0.95) & (image[..., 1] < 0.05) & (image[..., 2] < 0.05)
    assert pure_red.mean() > 0.05
