"""Run outputs: TUM round trip to the nanosecond, a readable PCD, CSV rows, JSON without NaN."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial.transform import Rotation

from pierlio.lio.outputs import OutputError, read_tum, write_json, write_pcd, write_rows_csv, write_tum


def test_tum_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    T = np.tile(np.eye(4), (20, 1, 1))
    T[:, :3, :3] = Rotation.random(20, random_state=1).as_matrix()
    T[:, :3, 3] = rng.normal(0, 50, (20, 3))
    stamps = 1_781_517_600_000_000_000 + np.arange(20, dtype=np.int64) * 100_000_007
    write_tum(tmp_path / "t.tum", stamps, T)
    back_t, back_T = read_tum(tmp_path / "t.tum")
    np.testing.assert_array_equal(back_t, stamps)
    np.testing.assert_allclose(back_T, T, atol=2e-6)
    (tmp_path / "bad.tum").write_text("1.0 2 3\n")
    with pytest.raises(OutputError, match=r"bad\.tum:1"):
        read_tum(tmp_path / "bad.tum")


def test_pcd_csv_json(tmp_path: Path) -> None:
    points = np.random.default_rng(2).normal(size=(100, 3))
    write_pcd(tmp_path / "map.pcd", points)
    back = np.asarray(o3d.io.read_point_cloud(tmp_path / "map.pcd").points, dtype=np.float64)
    np.testing.assert_allclose(back, points)

    @dataclass
    class Row:
        t_s: float
        used: bool

    write_rows_csv(tmp_path / "rows.csv", [Row(1.5, True), Row(float("nan"), False)])
    assert (tmp_path / "rows.csv").read_text().splitlines() == ["t_s,used", "1.5,True", ",False"]
    write_json(tmp_path / "s.json", {"a": float("nan"), "b": np.float64(2.0), "c": np.arange(2)})
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": None, "b": 2.0, "c": [0, 1]}
