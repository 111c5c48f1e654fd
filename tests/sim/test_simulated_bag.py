"""A simulated under-pier bag end to end: topics, consistency of packets and points, GNSS under the deck,
the round trip through the source abstraction, and an independent consumer (kiss-icp) reading it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pierlio.drivers.t200 import T200Model
from pierlio.drivers.types import FixQuality, GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.recordings.inspect import inspect_recording
from pierlio.recordings.source import open_recording
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.record import record
from pierlio.sim.scenario import Scenario, WaveSpec, builtin_scenario
from tests.support.vlp16_reference import decode_with_velodyne_decoder

vd = pytest.importorskip("velodyne_decoder", reason="velodyne-decoder (a dev dependency) is not installed")


def _scenario(duration_s: float) -> Scenario:
    """Start 5 m short of the pier's end (open sky), run in under the deck, in 30 cm / 2 s waves."""
    base = builtin_scenario("under-pier")
    return base.model_copy(
        update={
            "duration_s": duration_s,
            "waves": WaveSpec(height_m=0.3, period_s=2.0, heading_deg=-60.0),
            "seed": 3,
        }
    )


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "under-pier"
    record(_scenario(30.0), load_boat_config(), T200Model.default(), out, "mcap")
    return out


def test_topics_types_and_rates(bag: Path) -> None:
    report = inspect_recording(bag)
    topics = {t.topic: t for t in report.topics}
    expected = {
        "/velodyne_packets": "velodyne_msgs/msg/VelodyneScan",
        "/velodyne_points": "sensor_msgs/msg/PointCloud2",
        "/imu/data": "sensor_msgs/msg/Imu",
        "/gnss/fix": "sensor_msgs/msg/NavSatFix",
        "/gnss/ubx": "std_msgs/msg/UInt8MultiArray",
        "/ground_truth/odom": "nav_msgs/msg/Odometry",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/sim/scenario": "std_msgs/msg/String",
    }
    for topic, msgtype in expected.items():
        assert topics[topic].msgtype == msgtype
    assert topics["/imu/data"].rate_hz == pytest.approx(200.0, rel=0.01)
    assert topics["/velodyne_points"].rate_hz == pytest.approx(10.0, rel=0.02)
    assert topics["/gnss/fix"].rate_hz == pytest.approx(5.0, rel=0.02)
    # The bag says how it was made: the scenario validates back into the model it came from.
    assert report.scenario is not None
    scenario = dict(report.scenario)
    scenario.pop("run")
    assert Scenario.model_validate(scenario) == _scenario(30.0)


def test_gnss_is_fixed_in_open_water_and_absent_or_corrupted_under_the_deck(bag: Path) -> None:
    report = inspect_recording(bag, bin_s=2.0)
    assert report.gnss is not None and report.gnss.corruption_checked
    shares = report.gnss.timeline
    assert shares[0]["rtk_fixed"] == 1.0, report.gnss.timeline_chars  # the first 2 s: open sky
    last = shares[-2]  # the boat is several metres in under the deck by now
    assert last["no_fix"] + last["corrupted"] == pytest.approx(1.0), report.gnss.timeline_chars


def test_points_are_the_packets_decoded_by_an_independent_decoder(bag: Path, tmp_path: Path) -> None:
    with open_recording(bag, lidar="points") as rec:
        points = [m.record for m in rec.measurements({"scan"})]
    with open_recording(bag, lidar="packets") as rec:
        from_packets = [m.record for m in rec.measurements({"scan"})]
    assert isinstance(points[0], PointCloud) and len(points) >= 200
    ours = {p.stamp_ns: p for p in from_packets if isinstance(p, PointCloud)}
    # Our driver re-decoding the packets gives exactly the published sweeps.
    for cloud in points[5:8]:
        assert isinstance(cloud, PointCloud)
        twin = ours[cloud.stamp_ns]
        np.testing.assert_allclose(twin.xyz_m, cloud.xyz_m, atol=1e-6)
        np.testing.assert_allclose(twin.time_ns - cloud.stamp_ns, cloud.time_ns - cloud.stamp_ns, atol=100)  # float32 s
    # velodyne-decoder, on the same packets, gives the same points within 1 mm.
    raw, stamps = _packets_between(bag, points[5].stamp_ns, points[6].stamp_ns)
    _, decoded = decode_with_velodyne_decoder(vd, raw, stamps, tmp_path)
    theirs = decoded[:, :3].astype(np.float64)
    cloud = points[5]
    assert isinstance(cloud, PointCloud)
    distance, _ = cKDTree(theirs).query(cloud.xyz_m)
    assert np.max(distance) < 0.001


def _packets_between(bag: Path, t0_ns: int, t1_ns: int) -> tuple[list[bytes], list[int]]:
    from pierlio.drivers.vlp16.bag import read_bag_packets

    raw, stamps = [], []
    for dg in read_bag_packets(bag):
        if t0_ns - 2_000_000 <= dg.stamp_ns <= t1_ns + 2_000_000:
            raw.append(dg.payload)
            stamps.append(dg.stamp_ns)
    return raw, stamps


def test_round_trip_through_the_source_in_time_order(bag: Path) -> None:
    with open_recording(bag) as rec:
        items = list(rec.measurements())
    logs = np.array([m.log_ns for m in items])
    assert np.all(np.diff(logs) >= 0)
    kinds = {m.kind for m in items}
    assert kinds == {"scan", "imu", "gnss", "truth"}
    imu = [m.record for m in items if m.kind == "imu"]
    assert all(isinstance(s, ImuSample) for s in imu)
    stamps = np.array([s.stamp_ns for s in imu if isinstance(s, ImuSample)])
    assert np.all(np.diff(stamps) == 5_000_000)  # 200 Hz, to the nanosecond
    truth = [m.record for m in items if m.kind == "truth"]
    assert isinstance(truth[0], OdometrySample) and truth[0].frame_id == "world"
    fixes = [m.record for m in items if m.kind == "gnss"]
    assert isinstance(fixes[0], GnssFix) and fixes[0].quality == FixQuality.RTK_FIXED


@pytest.mark.slow
def test_kiss_icp_reads_our_points_and_follows_the_boat(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "kiss"
    env = {**os.environ, "kiss_icp_out_dir": str(out)}
    exe = Path(sys.executable).parent / "kiss_icp_pipeline"
    done = subprocess.run(
        [str(exe), str(bag), "--topic", "/velodyne_points"],
        env=env, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    poses_files = list(out.rglob("*_poses.npy"))
    assert poses_files, list(out.rglob("*"))
    poses = np.load(poses_files[0])
    with open_recording(bag) as rec:
        items = list(rec.measurements({"scan", "truth"}))
    scans = [m.record for m in items if m.kind == "scan"]
    truth = [m.record for m in items if isinstance(m.record, OdometrySample)]
    assert poses.shape == (len(scans), 4, 4)
    # Along the pier (+x, the bow's heading): kiss-icp's distance agrees with the truth's to 10 %.
    travelled = poses[-1, :3, 3] - poses[0, :3, 3]
    true_travel = np.subtract(truth[-1].position_m, truth[0].position_m)
    assert true_travel[0] > 5.0
    assert travelled[0] == pytest.approx(true_travel[0], rel=0.10), (travelled, true_travel)
    assert abs(travelled[1]) < 1.0, travelled
