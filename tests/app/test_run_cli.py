"""`pierlio run` from the command line: every output the issue names, written and readable, and one-line errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import yaml

from pierlio.lio.outputs import read_tum
from tests.app.test_cli import one_line_error, pierlio

SUMMARY_KEYS = {
    "duration_s", "scans", "keyframes", "processing_s", "realtime_factor", "gnss_fixes_used", "gnss_fixes_rejected",
    "loop_closures", "ate_rmse_m", "ate_alignment", "frontend_ate_rmse_m",
}  # fmt: skip


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("run") / "pier"
    proc = pierlio("simulate", "under-pier", "--out", str(bag), "--duration", "8", "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    return bag


def test_run_writes_every_output(short_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = pierlio("run", str(short_bag), "--out", str(out), "--no-gnss")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS, SUMMARY_KEYS - set(summary)
    assert summary["ate_alignment"] == "first-pose" and summary["gnss_fixes_used"] == 0
    stamps, poses = read_tum(out / "trajectory.tum")
    assert len(stamps) == summary["poses"] and np.all(np.diff(stamps) > 0)
    assert 0 < summary["keyframes"] <= summary["states"] < summary["poses"] <= summary["scans"]
    imu_stamps, _ = read_tum(out / "trajectory_imu.tum")
    assert len(imu_stamps) > 10 * len(stamps)  # 200 Hz against 10 Hz
    # The front end's chain: one pose per scan it placed (initialization and tracking), in time order.
    front_stamps, front = read_tum(out / "trajectory_frontend.tum")
    assert len(front_stamps) == len(stamps) and np.all(np.diff(front_stamps) > 0)
    assert np.allclose(front[0][:3, 3], poses[0][:3, 3], atol=0.05)  # both start in L
    # 8 s under the pier, seed 3: measured 0.065 m smoothed and 0.030 m for the front end's chain.
    assert summary["ate_rmse_m"] < 0.1 and summary["frontend_ate_rmse_m"] < 0.3, summary
    with (out / "keyframes.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == summary["scans"] and {"t_s", "degenerate", "gnss_used", "loop_closure"} <= set(rows[0])
    assert len(o3d.io.read_point_cloud(out / "map.pcd").points) > 1000
    assert yaml.safe_load((out / "config.yaml").read_text())["use_gnss"] is False
    assert "frontend_ate_rmse_m" in proc.stdout


def test_run_errors_are_one_line(short_bag: Path, tmp_path: Path) -> None:
    one_line_error(pierlio("run", str(tmp_path / "missing"), "--out", str(tmp_path / "a")), "missing")
    bad = tmp_path / "bad.yaml"
    bad.write_text("frontend:\n  voxel_sise_m: 1.0\n")
    one_line_error(pierlio("run", str(short_bag), "--out", str(tmp_path / "b"), "--config", str(bad)), "voxel_sise_m")
