"""Recordings: one reader for every bag and capture, a bag writer, and the summary behind `pierlio inspect`.

Typical use::

    from pierlio.recordings import open_recording
    with open_recording(Path("run.mcap")) as rec:
        for m in rec.measurements():          # Stamped(log_ns, kind, topic, record), in log-time order
            ...
"""

from __future__ import annotations

from pierlio.recordings.pointcloud2 import CloudRead, cloud_from_msg, cloud_to_msg, has_point_times
from pierlio.recordings.recording import ReadStats, Recording, Stamped
from pierlio.recordings.source import open_recording
from pierlio.recordings.storage import RawMessage, TopicInfo, TruncatedRecordingError
from pierlio.recordings.topics import KINDS, Kind, Topics
from pierlio.recordings.typestore import ros2_typestore
from pierlio.recordings.writer import BagWriter

__all__ = [
    "KINDS",
    "BagWriter",
    "CloudRead",
    "Kind",
    "RawMessage",
    "ReadStats",
    "Recording",
    "Stamped",
    "TopicInfo",
    "Topics",
    "TruncatedRecordingError",
    "cloud_from_msg",
    "cloud_to_msg",
    "has_point_times",
    "open_recording",
    "ros2_typestore",
]
