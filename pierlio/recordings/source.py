"""One reader for every recording: bags (rosbag2 MCAP/sqlite3, ROS1) and pcap captures, as a time-ordered
stream of measurement records.

``open_recording`` picks the reader; ``Recording.measurements`` yields ``Stamped`` records in log-time order
(a recovered bag: file order). LiDAR comes from the points topic when the bag has it, else from the raw
packets (decoded and cut into sweeps by the vlp16 driver; a sweep is emitted at the log time of the message
that completed it, and the partial first and last sweeps are left out and counted).
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Literal

from pierlio.core.errors import PierlioError, RecordingError
from pierlio.drivers.vlp16.calibration import Calibration
from pierlio.recordings import convert
from pierlio.recordings.pcap_source import PcapRecording, looks_like_pcap
from pierlio.recordings.pointcloud2 import cloud_from_msg
from pierlio.recordings.recording import LidarSource, ReadStats, Recording, Stamped
from pierlio.recordings.recovery import McapRecoveryStorage, SqliteRecoveryStorage
from pierlio.recordings.storage import AnyReaderStorage, RawMessage, Storage, TopicInfo, locate
from pierlio.recordings.sweeps import SweepDecoder
from pierlio.recordings.topics import KINDS, Kind, Topics

__all__ = ["BagRecording", "LidarChoice", "ReadStats", "Recording", "Stamped", "open_recording", "open_storage"]

LidarChoice = Literal["auto", "points", "packets"]
_PCAP_SUFFIXES = (".pcap", ".cap")


def open_recording(
    path: Path,
    topics: Topics = Topics(),
    lidar: LidarChoice = "auto",
    calibration: Calibration | None = None,
    cut_angle_deg: float = 0.0,
) -> Recording:
    """A bag (rosbag2 folder or its .mcap/.db3, a ROS1 .bag) or a .pcap (LiDAR only). ``calibration`` and
    ``cut_angle_deg`` apply when sweeps are decoded from raw packets (default: the VLP-16 table, 0 deg)."""
    if lidar not in ("auto", "points", "packets"):
        raise RecordingError(f"lidar must be auto, points or packets, not '{lidar}'")
    if not path.exists():
        raise RecordingError(f"{path}: no such file or folder")
    if path.is_file() and (path.suffix in _PCAP_SUFFIXES or looks_like_pcap(path)):
        if lidar == "points":
            raise RecordingError(f"{path}: a pcap holds raw packets, not {topics.points} point clouds")
        return PcapRecording(path, calibration, cut_angle_deg)
    return BagRecording(open_storage(path), topics, lidar, calibration, cut_angle_deg)


def open_storage(path: Path) -> Storage:
    """A bag's raw messages; a rosbag2 bag rosbags refuses is handed to its format's recovery reader."""
    location, files = locate(path)
    try:
        return AnyReaderStorage(path, location)
    except Exception as err:  # rosbags raises its own, yaml, sqlite and struct errors on a bad bag
        reason = f"{type(err).__name__}: {err}"
        if files and all(f.suffix == ".mcap" for f in files):
            return McapRecoveryStorage(path, files, reason)
        if files and all(f.suffix == ".db3" for f in files):
            return SqliteRecoveryStorage(path, files, reason)
        raise RecordingError(f"{path}: cannot open bag: {reason}") from err


class BagRecording(Recording):
    """A bag read through a Storage; the topic of each kind is taken from ``topics``."""

    def __init__(
        self,
        storage: Storage,
        topics: Topics,
        lidar: LidarChoice,
        calibration: Calibration | None,
        cut_angle_deg: float,
    ) -> None:
        super().__init__(storage.path)
        self._storage = storage
        self.topics = topics
        self._calibration = calibration
        self._cut_angle_deg = cut_angle_deg
        try:
            self._info = storage.topics()
            self.lidar_source = self._pick_lidar(lidar)
        except BaseException:
            storage.close()
            raise

    @property
    def recovered(self) -> bool:
        return self._storage.recovered

    def _pick_lidar(self, lidar: LidarChoice) -> LidarSource | None:
        if lidar == "points" or (lidar == "auto" and self.topics.points in self._info):
            self._require("points")
            return "points"
        if lidar == "packets" or (lidar == "auto" and self.topics.packets in self._info):
            self._require("packets")
            return "packets"
        return None

    def _require(self, role: str, what: str | None = None) -> str:
        """The topic of ``role``, checked to be in the bag with the right type."""
        topic, want = self.topics.topic_and_type(role)
        if topic not in self._info:
            raise RecordingError(f"{self.path}: no {what or role} topic {topic} (the bag has: {self._found()})")
        have = self._info[topic].msgtype
        if have != want:
            raise RecordingError(f"{self.path}: topic {topic} is {have}, expected {want} for {what or role}")
        return topic

    def _found(self) -> str:
        return ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(self._info.items())) or "no topics"

    def _role(self, kind: Kind) -> str:
        if kind == "scan":
            return "points" if self.lidar_source == "points" else "packets"
        return kind

    @property
    def present_kinds(self) -> tuple[Kind, ...]:
        kinds: list[Kind] = []
        for kind in KINDS:
            if kind == "scan":
                if self.lidar_source is not None:
                    kinds.append(kind)
            elif self.topics.topic_and_type(kind)[0] in self._info:
                kinds.append(kind)
        return tuple(kinds)

    def topics_info(self) -> list[TopicInfo]:
        return [self._info[name] for name in sorted(self._info)]

    def custom_data(self) -> dict[str, str]:
        return self._storage.custom_data()

    def messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        return self._storage.messages(topics)

    def decode(self, raw: RawMessage) -> object:
        return self._storage.deserialize(raw)

    def close(self) -> None:
        self._storage.close()

    def measurements(self, kinds: Collection[Kind] | None = None) -> Iterator[Stamped]:
        """Records of ``kinds`` (default: every kind the bag has; a kind asked for by name must be there)."""
        wanted = self.present_kinds if kinds is None else tuple(k for k in KINDS if k in set(kinds))
        unknown = set(kinds or ()) - set(KINDS)
        if unknown:
            raise RecordingError(f"unknown measurement kind(s) {sorted(unknown)}; known: {', '.join(KINDS)}")
        if "scan" in wanted and self.lidar_source is None:
            raise RecordingError(
                f"{self.path}: no LiDAR topic: neither {self.topics.points} nor {self.topics.packets} "
                f"(the bag has: {self._found()})"
            )
        topic_kind = {self._require(self._role(kind), kind): kind for kind in wanted}
        return self._iterate(topic_kind)

    def _iterate(self, topic_kind: dict[str, Kind]) -> Iterator[Stamped]:
        sweeps = SweepDecoder(self._calibration, self._cut_angle_deg)
        for raw in self._storage.messages(topic_kind):
            kind = topic_kind[raw.topic]
            try:
                yield from self._convert(raw, kind, sweeps)
            except PierlioError as err:
                raise RecordingError(f"{self.path}: {raw.topic} at log time {raw.log_ns} ns: {err}") from err
        sweeps.finish()
        self._tally(sweeps)

    def _convert(self, raw: RawMessage, kind: Kind, sweeps: SweepDecoder) -> Iterator[Stamped]:
        msg = self._storage.deserialize(raw)
        if kind == "imu":
            yield Stamped(raw.log_ns, kind, raw.topic, convert.imu_from_msg(msg))
        elif kind == "gnss":
            yield Stamped(raw.log_ns, kind, raw.topic, convert.gnss_from_msg(msg))
        elif kind == "truth":
            yield Stamped(raw.log_ns, kind, raw.topic, convert.odometry_from_msg(msg))
        elif self.lidar_source == "points":
            read = cloud_from_msg(msg)
            self.stats.scans += 1
            self.stats.dropped_non_finite_points += read.dropped_non_finite
            self.stats.untimed_scans += read.time_field is None
            yield Stamped(raw.log_ns, kind, raw.topic, read.cloud)
        else:
            packets, stamps = convert.packets_from_msg(msg)
            for cloud in sweeps.push(packets, stamps):
                self.stats.scans += 1
                yield Stamped(raw.log_ns, kind, raw.topic, cloud)
            self._tally(sweeps)

    def _tally(self, sweeps: SweepDecoder) -> None:
        self.stats.packets = sweeps.packets
        self.stats.skipped_packets = +sweeps.skipped
        self.stats.partial_sweeps = sweeps.partial_sweeps
