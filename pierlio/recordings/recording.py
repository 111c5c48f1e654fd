"""What every recording offers, whatever its format: the interface the estimator and tools program against."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Literal

from pierlio.drivers.types import GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.recordings.storage import RawMessage, TopicInfo
from pierlio.recordings.topics import Kind

LidarSource = Literal["points", "packets"]
Record = PointCloud | ImuSample | GnssFix | OdometrySample


@dataclass(frozen=True, slots=True)
class Stamped:
    """One measurement as the recording delivered it: ``log_ns`` is the receive (bag) time, the record
    carries its own measurement stamp. ``kind`` is one of scan, imu, gnss, truth."""

    log_ns: int
    kind: Kind
    topic: str
    record: Record


@dataclass
class ReadStats:
    """Counts gathered while iterating measurements: what a user needs to trust what came out.

    ``untimed_scans`` had no per-point time field (their points all carry the header stamp and cannot be
    deskewed); ``partial_sweeps`` are packet sweeps left out because their start or end was not recorded.
    """

    scans: int = 0
    dropped_non_finite_points: int = 0
    untimed_scans: int = 0
    packets: int = 0
    skipped_packets: Counter[str] = field(default_factory=Counter)
    partial_sweeps: int = 0


class Recording(ABC):
    """A recording opened for reading; use as a context manager."""

    lidar_source: LidarSource | None

    def __init__(self, path: Path) -> None:
        self.path = path
        self.stats = ReadStats()

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    def recovered(self) -> bool:
        """True when the recording lacks its index (a truncated bag) and is read from the front."""
        return False

    @property
    @abstractmethod
    def present_kinds(self) -> tuple[Kind, ...]:
        """The measurement kinds this recording has (the default of ``measurements``)."""

    @abstractmethod
    def topics_info(self) -> list[TopicInfo]:
        """Every topic with its type and message count, from the index where there is one."""

    @abstractmethod
    def measurements(self, kinds: Collection[Kind] | None = None) -> Iterator[Stamped]:
        """Measurement records in log-time order; ``kinds`` named explicitly must all be present."""

    @abstractmethod
    def messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        """Raw messages of any topics, for tools that need more than the four kinds."""

    @abstractmethod
    def decode(self, raw: RawMessage) -> object:
        """Deserialize a raw message of this recording into its ROS message object."""

    def custom_data(self) -> dict[str, str]:
        """Key-value metadata stored with the recording (rosbag2 custom_data), {} when there is none."""
        return {}

    @abstractmethod
    def close(self) -> None:
        """Release the files (idempotent)."""
