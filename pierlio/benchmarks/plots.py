"""PNG plots of closed-loop runs (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from pierlio.benchmarks.decay import DecayResult
from pierlio.benchmarks.table2 import CaseResult
from pierlio.nav.geometry import FloatArray
from pierlio.sim.closed_loop import Trajectory


def plot_case(path: Path, result: CaseResult, traj: Trajectory, mission_points: FloatArray) -> None:
    """Trajectory over the mission polyline, with the corners."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(mission_points[:, 0], mission_points[:, 1], "-", color="tab:green", lw=2, label="target path")
    ax.plot(mission_points[1:, 0], mission_points[1:, 1], "ko", ms=5, label="corners")
    xy = traj.pose_xy_psi[:, :2]
    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue", lw=1, label="boat (truth)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    waves = "calm" if result.wave_height_m == 0 else f"{result.wave_height_m * 100:.0f} cm / {result.wave_period_s:g} s"
    ax.set_title(
        f"case {result.case}: {waves}, sway {'on' if result.sway_suppression else 'off'}, "
        f"path following {'on' if result.path_following else 'off'}\n"
        f"cross-track RMS {result.cross_track_rms_m:.3f} m, max {result.cross_track_max_m:.3f} m",
        fontsize=9,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="center")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_decay(path: Path, runs: list[DecayResult]) -> None:
    """Rate over time for each run (the paper's Figs. 8-9)."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for run in runs:
        label = f"{'with' if run.sway_suppression else 'without'} sway suppression (settles {run.settle_time_s:.2f} s)"
        ax.plot(run.time_s, run.rate_rad_s, color="black" if run.sway_suppression else "gray", label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{runs[0].axis} rate [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
