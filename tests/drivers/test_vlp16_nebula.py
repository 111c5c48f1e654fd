"""The last sweep of Nebula's real VLP-16 dual-return bag against the cloud Nebula itself decoded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from pierlio.drivers.vlp16 import decode_datagrams, load_calibration, open_source
from tests.drivers.pcd import read_pcd, xyz


def _dataset(shared_data: Path) -> Path:
    return shared_data / "vlp16" / "nebula-vlp16-dual"


def test_last_scan_matches_nebula(shared_data: Path) -> None:
    folder = _dataset(shared_data)
    reference = read_pcd(folder / "expected_last_scan.pcd")
    assert len(reference) == 14_831
    # Nebula's sweeps run from azimuth 0 to 360 (its reference spans 0.31..358.98 deg): cut at 0 deg.
    azimuth_deg = np.degrees(reference["azimuth"])
    assert azimuth_deg.min() < 1.0 and azimuth_deg.max() > 358.0
    result = decode_datagrams(
        open_source(str(folder / "bag")), load_calibration(folder / "VLP16-calibration.yaml"), 0.0
    )
    assert result.packets == 603 and not result.skipped
    last = [scan for scan in result.scans if scan.complete][-1].cloud
    assert abs(len(last) - len(reference)) / len(reference) < 0.02
    distance, _ = cKDTree(last.xyz_m).query(xyz(reference))
    assert np.mean(distance < 0.05) >= 0.99
    assert np.median(distance) < 0.01
    # Nebula keeps an identical dual return once; so do we (BOTH), and the pairs that differ twice.
    both = np.count_nonzero(last.return_type == 2)
    assert abs(both - np.count_nonzero(reference["return_type"] == 6)) / len(reference) < 0.02


def test_scans_have_increasing_stamps_and_ordered_times(shared_data: Path) -> None:
    folder = _dataset(shared_data)
    result = decode_datagrams(open_source(str(folder / "bag")), cut_angle_deg=0.0)
    stamps = [scan.cloud.stamp_ns for scan in result.scans]
    assert stamps == sorted(stamps) and len(stamps) == 5
    complete = [scan for scan in result.scans if scan.complete]
    assert [s.index for s in complete] == [1, 2, 3]
    for scan in complete:
        span = scan.cloud.time_ns.max() - scan.cloud.time_ns.min()
        assert 0.095e9 < span < 0.105e9  # one turn at 10 Hz
        assert scan.cloud.time_ns.min() == scan.cloud.stamp_ns
