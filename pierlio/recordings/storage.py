"""Raw, time-ordered messages from any bag: rosbag2 (MCAP, sqlite3; folder or bare file) and ROS1.

rosbags' AnyReader does the reading. A bag it cannot open because its end is missing (a truncated MCAP has
no footer or summary; a truncated .db3 fails its first full query) is read again from the front by the
recovery readers of ``recovery.py``. Either way a bag that breaks off yields every message before the break
and then raises ``TruncatedRecordingError`` saying how many came through.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader

from pierlio.core.errors import RecordingError
from pierlio.recordings.typestore import ros2_typestore

STORAGE_SUFFIXES = (".mcap", ".db3")


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """A topic of a bag and its message count (from the bag's index or metadata when it has one)."""

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One serialized message: ``log_ns`` is the bag's receive time, not the header stamp."""

    log_ns: int
    topic: str
    msgtype: str
    data: bytes | memoryview


class TruncatedRecordingError(RecordingError):
    """The bag breaks off (or is corrupt) after ``messages`` readable messages; those were all yielded."""

    def __init__(self, path: Path, messages: int, detail: str) -> None:
        super().__init__(f"{path}: bag is truncated or corrupt after {messages} messages ({detail})")
        self.messages = messages


class Storage(ABC):
    """A bag opened for reading raw messages. Subclasses raise anything from ``_raw``; ``messages`` turns
    a failure part-way into a TruncatedRecordingError that counts what came before it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.recovered = False  # True when read without the bag's index (the recovery readers)

    @abstractmethod
    def topics(self) -> dict[str, TopicInfo]: ...

    @abstractmethod
    def _raw(self, topics: frozenset[str]) -> Iterator[RawMessage]: ...

    @abstractmethod
    def deserialize(self, raw: RawMessage) -> Any: ...

    def custom_data(self) -> dict[str, str]:
        """rosbag2 ``custom_data`` of the bag's metadata.yaml (empty when it has none)."""
        return {}

    @abstractmethod
    def close(self) -> None:
        """Release the file handles (idempotent)."""

    def messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        """Messages on ``topics`` in the bag's order (log time, or file order for a recovered bag)."""
        count = 0
        try:
            for raw in self._raw(frozenset(topics)):
                count += 1
                yield raw
        except TruncatedRecordingError:
            raise
        except RecordingError as err:
            raise TruncatedRecordingError(self.path, count, str(err)) from err
        except Exception as err:  # sqlite, struct, zstd, rosbags' own: a bag breaking off surfaces as any
            raise TruncatedRecordingError(self.path, count, f"{type(err).__name__}: {err}") from err


class AnyReaderStorage(Storage):
    """A bag as rosbags' AnyReader reads it: index and metadata available, messages in log-time order."""

    def __init__(self, path: Path, location: Path) -> None:
        super().__init__(path)
        self._reader = AnyReader([location], default_typestore=ros2_typestore())
        self._reader.open()
        self._location = location

    def topics(self) -> dict[str, TopicInfo]:
        out = {}
        for name, info in self._reader.topics.items():
            msgtype = info.msgtype or info.connections[0].msgtype
            out[name] = TopicInfo(name, msgtype, int(info.msgcount))
        return out

    def _raw(self, topics: frozenset[str]) -> Iterator[RawMessage]:
        connections = [c for c in self._reader.connections if c.topic in topics]
        if not connections:
            return
        for connection, log_ns, data in self._reader.messages(connections=connections):
            yield RawMessage(int(log_ns), connection.topic, connection.msgtype, data)

    def deserialize(self, raw: RawMessage) -> Any:
        try:
            return self._reader.deserialize(bytes(raw.data), raw.msgtype)
        except Exception as err:  # rosbags' serde raises assorted types on malformed bytes
            raise RecordingError(f"{self.path}: cannot deserialize {raw.msgtype} on {raw.topic}: {err}") from err

    def custom_data(self) -> dict[str, str]:
        return read_custom_data(self._location)

    def close(self) -> None:
        if self._reader.stack is not None:
            self._reader.close()


def read_custom_data(location: Path) -> dict[str, str]:
    """The ``custom_data`` mapping of a rosbag2 folder's metadata.yaml ({} for a bare file or ROS1)."""
    meta = location / "metadata.yaml"
    if not location.is_dir() or not meta.is_file():
        return {}
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise RecordingError(f"{meta}: unreadable rosbag2 metadata: {err}") from err
    custom = info.get("custom_data") or {}
    return {str(k): str(v) for k, v in custom.items()}


def locate(path: Path) -> tuple[Path, list[Path]]:
    """What to hand AnyReader (a rosbag2 folder, a bare storage file or a ROS1 .bag) and the storage files
    the recovery readers would read. A storage file inside its rosbag2 folder opens the folder."""
    if not path.exists():
        raise RecordingError(f"{path}: no such file or folder")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return path, _listed_files(path)
        files = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES)
        if len(files) == 1:  # a recorder that died before writing metadata.yaml
            return files[0], files
        raise RecordingError(f"{path}: not a rosbag2 folder (no metadata.yaml; {len(files)} .mcap/.db3 files)")
    if path.suffix == ".bag":
        return path, []
    if path.suffix in STORAGE_SUFFIXES:
        folder = path.parent
        if (folder / "metadata.yaml").is_file() and path in _listed_files(folder):
            return folder, _listed_files(folder)
        return path, [path]
    raise RecordingError(f"{path}: not a recording this reader knows (.mcap, .db3, rosbag2 folder, .bag, .pcap)")


def _listed_files(folder: Path) -> list[Path]:
    try:
        info = yaml.safe_load((folder / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        names = [Path(str(name)).name for name in info["relative_file_paths"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise RecordingError(f"{folder / 'metadata.yaml'}: unreadable rosbag2 metadata: {err}") from err
    return [folder / name for name in names]
