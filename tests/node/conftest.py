"""The simulated under-pier bag the live tests replay (made once per session: ~5 s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pierlio.drivers.types import OdometrySample
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.run import run_estimator
from pierlio.recordings.source import open_recording
from pierlio.recordings.tf import odometry_pose
from tests.node.live_helpers import simulate_under_pier


@pytest.fixture(scope="session")
def pier_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate_under_pier(tmp_path_factory.mktemp("pier") / "bag", 25, 1)


@pytest.fixture(scope="session")
def pier_offline(pier_bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """`run_estimator` offline on the bag: (stamps ns, T_L_B) of every state, as finally smoothed."""
    with open_recording(pier_bag) as recording:
        result = run_estimator(recording, EstimatorConfig())
    return result.stamps_ns, result.T_L_B


@pytest.fixture(scope="session")
def pier_truth(pier_bag: Path) -> tuple[np.ndarray, np.ndarray]:
    stamps, poses = [], []
    with open_recording(pier_bag) as recording:
        for item in recording.measurements(["truth"]):
            assert isinstance(item.record, OdometrySample)
            stamps.append(item.record.stamp_ns)
            poses.append(odometry_pose(item.record))
    return np.array(stamps, dtype=np.int64), np.array(poses)
