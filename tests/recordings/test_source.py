"""BagWriter + open_recording: every kind of message survives a bag (MCAP, sqlite3, ROS1) to the nanosecond,
in log-time order; packets become sweeps; pcaps read alike; missing or mistyped topics are clear errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
import yaml
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.typesys import Stores, get_typestore

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import GnssFix, ImuSample, PointCloud
from pierlio.drivers.vlp16 import decode_datagrams
from pierlio.drivers.vlp16.bag import read_bag_packets
from pierlio.drivers.vlp16.pcap import write_pcap
from pierlio.recordings import BagWriter, Stamped, Topics, convert, open_recording
from pierlio.recordings.pointcloud2 import cloud_to_msg
from pierlio.recordings.tf import tf_from_msg
from tests.recordings.samples import T0_NS, Written, packet_stream, run

TIME_TOL_NS = 5  # per-point times travel as float32 seconds from the sweep start
PACKETS_PER_MESSAGE = 76


def write_run(path: Path, written: list[Written], storage: Literal["mcap", "sqlite3"]) -> None:
    with BagWriter(path, storage) as bag:
        bag.set_metadata("pierlio.scenario", "unit-test")
        bag.write_tf_static(T0_NS - 10, [("base_link", "velodyne", np.eye(4))])
        bag.write_string("/sim/scenario", T0_NS - 5, json.dumps({"case": "2-1"}))
        for w in written:
            if w.kind == "imu":
                bag.write_imu(w.topic, w.log_ns, w.record, "imu_link")  # type: ignore[arg-type]
            elif w.kind == "gnss":
                bag.write_gnss(w.topic, w.log_ns, w.record, "gnss")  # type: ignore[arg-type]
                bag.write_bytes("/gnss/ubx", w.log_ns + 1, b"\xb5\x62" + w.log_ns.to_bytes(8, "little"))
            elif w.kind == "truth":
                bag.write_odometry(w.topic, w.log_ns, w.record)  # type: ignore[arg-type]
            else:
                bag.write_points(w.topic, w.log_ns, w.record, "velodyne")  # type: ignore[arg-type]


def assert_same(got: list[Stamped], written: list[Written]) -> None:
    assert [(m.log_ns, m.kind, m.topic) for m in got] == [(w.log_ns, w.kind, w.topic) for w in written]
    for m, w in zip(got, written, strict=True):
        if isinstance(w.record, PointCloud):
            assert isinstance(m.record, PointCloud) and m.record.stamp_ns == w.record.stamp_ns
            np.testing.assert_array_equal(m.record.xyz_m, w.record.xyz_m)
            np.testing.assert_array_equal(m.record.return_type, w.record.return_type)
            assert np.abs(m.record.time_ns - w.record.time_ns).max(initial=0) <= TIME_TOL_NS
        elif isinstance(w.record, GnssFix):
            np.testing.assert_equal(m.record, w.record)  # NaN positions of no-fix epochs compare equal
        else:
            assert m.record == w.record


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_every_kind(tmp_path: Path, storage: Literal["mcap", "sqlite3"]) -> None:
    written = run(np.random.default_rng(11), seconds=3)
    path = tmp_path / "run"
    write_run(path, written, storage)
    with open_recording(path) as rec:
        assert rec.present_kinds == ("scan", "imu", "gnss", "truth") and rec.lidar_source == "points"
        counts = {t.topic: t.count for t in rec.topics_info()}
        assert counts["/imu/data"] == 300 and counts["/velodyne_points"] == 30 and counts["/gnss/fix"] == 3
        assert rec.custom_data() == {"pierlio.scenario": "unit-test"}
        assert_same(list(rec.measurements()), written)
        assert rec.stats.scans == 30 and rec.stats.untimed_scans == 0
        extras = {raw.topic: rec.decode(raw) for raw in rec.messages(["/tf_static", "/sim/scenario", "/gnss/ubx"])}
    assert json.loads(convert.string_from_msg(extras["/sim/scenario"])) == {"case": "2-1"}
    assert convert.bytes_from_msg(extras["/gnss/ubx"])[:2] == b"\xb5\x62"
    (tf,) = tf_from_msg(extras["/tf_static"])
    assert (tf.parent, tf.child, tf.stamp_ns) == ("base_link", "velodyne", T0_NS - 10)
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == storage
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in meta["topics_with_message_count"]
    }
    assert qos["/tf_static"][0]["durability"] == "transient_local" and qos["/imu/data"] == []
    # The storage file itself opens the same bag (its folder), and a subset of kinds filters.
    storage_file = next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    with open_recording(storage_file) as rec:
        imu = list(rec.measurements(["imu"]))
    assert_same(imu, [w for w in written if w.kind == "imu"])


def test_ros1_bag_round_trip(tmp_path: Path) -> None:
    noetic = get_typestore(Stores.ROS1_NOETIC)
    written = run(np.random.default_rng(5), seconds=2, points=100)
    path = tmp_path / "run.bag"
    builders: dict[str, Any] = {
        "imu": lambda r: convert.imu_to_msg(r, "imu", noetic),
        "gnss": lambda r: convert.gnss_to_msg(r, "gnss", noetic),
        "truth": lambda r: convert.odometry_to_msg(r, noetic),
        "scan": lambda r: cloud_to_msg(r, "velodyne", noetic),
    }
    with Ros1Writer(path) as bag:
        connections: dict[str, Any] = {}
        for w in written:
            msg = builders[w.kind](w.record)
            if w.topic not in connections:
                connections[w.topic] = bag.add_connection(w.topic, msg.__msgtype__, typestore=noetic)
            bag.write(connections[w.topic], w.log_ns, noetic.serialize_ros1(msg, msg.__msgtype__))
    with open_recording(path) as rec:
        assert_same(list(rec.measurements()), written)


def test_packets_become_sweeps_at_the_completing_message(tmp_path: Path) -> None:
    datagrams = packet_stream(PACKETS_PER_MESSAGE * 6)
    path = tmp_path / "packets"
    log_of_message = []
    with BagWriter(path) as bag:
        for m in range(6):
            batch = datagrams[m * PACKETS_PER_MESSAGE : (m + 1) * PACKETS_PER_MESSAGE]
            raw = np.stack([np.frombuffer(dg.payload, np.uint8) for dg in batch])
            stamps = np.array([dg.stamp_ns for dg in batch])
            log_ns = int(stamps[-1]) + 500_000
            log_of_message.append(log_ns)
            bag.write_packets("/velodyne_packets", log_ns, int(stamps[0]), raw, stamps, "velodyne")
            bag.write_imu("/imu/data", log_ns + 1, ImuSample(log_ns, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)), "imu")
    expected = [s.cloud for s in decode_datagrams(datagrams).scans if s.complete]
    # Sweep k ends where the encoder azimuth (1234 + 20 per firing sequence, in 0.01 deg) next crosses 0.
    unwrapped = 1234 + np.arange(len(datagrams) * 12) * 2 * 20
    first_block_of_turn = np.searchsorted(unwrapped, 36000 * np.arange(1, 8))
    completing = first_block_of_turn // 12 // PACKETS_PER_MESSAGE
    with open_recording(path) as rec:
        assert rec.lidar_source == "packets" and rec.present_kinds == ("scan", "imu")
        got = list(rec.measurements())
        scans = [m for m in got if m.kind == "scan"]
        assert rec.stats.partial_sweeps == 2 and rec.stats.packets == len(datagrams)
    assert [m.log_ns for m in got] == sorted(m.log_ns for m in got)
    assert len(scans) == len(expected) >= 3
    assert [m.log_ns for m in scans] == [log_of_message[c] for c in completing[1 : len(scans) + 1]]
    for scan, cloud in zip(scans, expected, strict=True):
        assert isinstance(scan.record, PointCloud)
        np.testing.assert_array_equal(scan.record.time_ns, cloud.time_ns)
        np.testing.assert_array_equal(scan.record.xyz_m, cloud.xyz_m)


def test_pcap_is_a_lidar_only_recording(tmp_path: Path) -> None:
    datagrams = packet_stream(PACKETS_PER_MESSAGE * 4)
    path = tmp_path / "capture.pcap"
    write_pcap(path, datagrams)
    expected = [s.cloud for s in decode_datagrams(datagrams).scans if s.complete]
    with open_recording(path) as rec:
        assert [(t.topic, t.count) for t in rec.topics_info()] == [("udp:2368", len(datagrams))]
        scans = [m.record for m in rec.measurements()]
        with pytest.raises(RecordingError, match="only LiDAR"):
            rec.measurements(["imu"])
    assert len(scans) == len(expected) >= 2
    for got, cloud in zip(scans, expected, strict=True):
        np.testing.assert_array_equal(got.xyz_m, cloud.xyz_m)  # type: ignore[union-attr]
    with pytest.raises(RecordingError, match="raw packets"):
        open_recording(path, lidar="points")


def test_missing_and_mistyped_topics_are_clear_errors(tmp_path: Path) -> None:
    written = [w for w in run(np.random.default_rng(2), seconds=1, points=10) if w.kind in ("imu", "gnss")]
    path = tmp_path / "no-lidar"
    write_run(path, written, "mcap")
    with open_recording(path) as rec:
        assert rec.present_kinds == ("imu", "gnss") and rec.lidar_source is None
        assert len(list(rec.measurements())) == len(written)
        with pytest.raises(RecordingError, match=r"no truth topic /ground_truth/odom \(the bag has: .*/imu/data"):
            rec.measurements(["imu", "truth"])
        with pytest.raises(RecordingError, match="neither /velodyne_points nor /velodyne_packets"):
            rec.measurements(["scan"])
    with pytest.raises(RecordingError, match="no points topic /velodyne_points"):
        open_recording(path, lidar="points")
    with (
        open_recording(path, Topics(imu="/sim/scenario")) as rec,
        pytest.raises(RecordingError, match="expected sensor_msgs/msg/Imu"),
    ):
        rec.measurements()
    with pytest.raises(RecordingError, match="no such file"):
        open_recording(tmp_path / "nothing-here")
    (tmp_path / "run.txt").write_text("x")
    with pytest.raises(RecordingError, match="not a recording this reader knows"):
        open_recording(tmp_path / "run.txt")


def test_writer_refuses_overwrite_and_misuse(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    path.mkdir()
    with pytest.raises(RecordingError, match="already exists"):
        BagWriter(path)
    shutil.rmtree(path)
    with pytest.raises(RecordingError, match="unknown storage"):
        BagWriter(path, "rosbag1")  # type: ignore[arg-type]
    writer = BagWriter(path)
    with pytest.raises(RecordingError, match="not open"):
        writer.write_string("/a", 0, "x")
    with writer:
        writer.write_string("/a", 1, "x")
        with pytest.raises(RecordingError, match="is std_msgs/msg/String; cannot write a std_msgs/msg/UInt8MultiArray"):
            writer.write_bytes("/a", 2, b"x")
        with pytest.raises(RecordingError, match="negative"):
            writer.write_string("/a", -1, "x")
    assert (path / "metadata.yaml").is_file()


def test_the_real_nebula_bag_reads_as_sweeps(shared_data: Path) -> None:
    bag = shared_data / "vlp16" / "nebula-vlp16-dual" / "bag"
    expected = [s.cloud for s in decode_datagrams(read_bag_packets(bag)).scans if s.complete]
    with open_recording(bag) as rec:
        assert rec.lidar_source == "packets" and rec.present_kinds == ("scan",)
        scans = [m.record for m in rec.measurements()]
    assert len(scans) == len(expected) >= 1
    assert [len(s) for s in scans] == [len(c) for c in expected]  # type: ignore[arg-type]
