"""Reading rosbag2 storage files that rosbags refuses because their end is missing.

MCAP: the data section is walked from the front (``mcap_recover``). sqlite3: the messages table is read in
row order, which is insertion order, until the first page that is not there. Both yield messages in file
order (the order the recorder received them) and use the bag's own message definitions when it has them.
Message counts need a full pass here (there is no index to ask); ``topics()`` makes it once.
"""

from __future__ import annotations

import sqlite3
from collections import Counter
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path
from typing import Any

from mcap.records import Channel, Schema
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore

from pierlio.core.errors import RecordingError
from pierlio.recordings.mcap_recover import MCAP_MAGIC, McapEnd, recover_records
from pierlio.recordings.storage import RawMessage, Storage, TopicInfo, read_custom_data
from pierlio.recordings.typestore import ros2_typestore

_IDL_SEPARATOR = "=" * 80 + "\n"


class _Definitions:
    """Message types from the bag's own definitions; types it does not define come from the project store."""

    def __init__(self) -> None:
        self._texts: dict[str, tuple[str, str]] = {}
        self._store = get_typestore(Stores.EMPTY)
        self._registered: set[str] = set()

    def add(self, msgtype: str, encoding: str, text: str) -> None:
        if text.strip():
            self._texts.setdefault(msgtype, (encoding, text))

    def deserialize(self, data: bytes | memoryview, msgtype: str) -> Any:
        if msgtype not in self._texts:
            return ros2_typestore().deserialize_cdr(data, msgtype)
        if msgtype not in self._registered:
            self._register(msgtype)
        return self._store.deserialize_cdr(data, msgtype)

    def _register(self, msgtype: str) -> None:
        encoding, text = self._texts[msgtype]
        try:
            if encoding == "ros2msg":
                types = get_types_from_msg(text, msgtype)
            elif encoding == "ros2idl":
                types = {}
                sections = text.split(_IDL_SEPARATOR)[1:] if text.startswith(_IDL_SEPARATOR) else ["IDL: \n" + text]
                for section in sections:
                    types.update(get_types_from_idl(section.split("\n", 1)[1]))
            else:
                raise RecordingError(f"definition of {msgtype} has unknown encoding '{encoding}'")
            self._store.register(types)
        except TypesysError as err:
            raise RecordingError(f"definition of {msgtype} in the bag cannot be used: {err}") from err
        self._registered.add(msgtype)


class _RecoveryStorage(Storage):
    """Shared by both formats: counting by a full pass, filtering, deserializing with the bag's types."""

    def __init__(self, path: Path, files: list[Path], reason: str) -> None:
        super().__init__(path)
        self.recovered = True
        self.reason = reason
        self._files = files
        self._types = _Definitions()
        self._topics: dict[str, TopicInfo] | None = None

    def _all(self) -> Iterator[RawMessage]:
        raise NotImplementedError

    def topics(self) -> dict[str, TopicInfo]:
        if self._topics is None:
            counts: Counter[tuple[str, str]] = Counter()
            try:
                for raw in self._all():
                    counts[(raw.topic, raw.msgtype)] += 1
            except Exception:
                pass
            self._topics = {topic: TopicInfo(topic, msgtype, n) for (topic, msgtype), n in sorted(counts.items())}
        return self._topics

    def _raw(self, topics: frozenset[str]) -> Iterator[RawMessage]:
        return (raw for raw in self._all() if raw.topic in topics)

    def deserialize(self, raw: RawMessage) -> Any:
        try:
            return self._types.deserialize(raw.data, raw.msgtype)
        except RecordingError:
            raise
        except Exception as err:  # rosbags' serde raises assorted types on malformed bytes
            raise RecordingError(f"{self.path}: cannot deserialize {raw.msgtype} on {raw.topic}: {err}") from err

    def custom_data(self) -> dict[str, str]:
        return read_custom_data(self.path) if self.path.is_dir() else {}

    def close(self) -> None:
        """Nothing stays open between passes: each pass opens and closes its files."""


class McapRecoveryStorage(_RecoveryStorage):
    """An MCAP without its summary and footer, read record by record."""

    def __init__(self, path: Path, files: list[Path], reason: str) -> None:
        super().__init__(path, files, reason)
        for file in files:
            try:
                with file.open("rb") as handle:
                    magic = handle.read(len(MCAP_MAGIC))
            except OSError as err:
                raise RecordingError(f"{path}: cannot read {file.name}: {err.strerror or err}") from err
            if magic != MCAP_MAGIC:
                raise RecordingError(f"{path}: cannot open bag ({reason}); {file.name} is not an MCAP file")

    def _all(self) -> Iterator[RawMessage]:
        for file in self._files:
            end = McapEnd()
            schemas: dict[int, tuple[str, str, str]] = {}
            channels: dict[int, tuple[str, str]] = {}
            for record in recover_records(file, end):
                if isinstance(record, Schema):
                    schemas[record.id] = (record.name, record.encoding, record.data.decode("utf-8", "replace"))
                elif isinstance(record, Channel):
                    channels[record.id] = self._channel(file, record, schemas)
                else:
                    topic, msgtype = channels.get(record.channel_id, ("", ""))
                    if not topic:
                        raise RecordingError(f"{file.name}: message on undeclared channel {record.channel_id}")
                    yield RawMessage(int(record.log_time), topic, msgtype, record.data)
            if end.cut is not None:
                raise RecordingError(f"{file.name}: {end.cut}")

    def _channel(self, file: Path, channel: Channel, schemas: dict[int, tuple[str, str, str]]) -> tuple[str, str]:
        if channel.schema_id not in schemas:
            raise RecordingError(f"{file.name}: channel {channel.topic} has no schema")
        if channel.message_encoding != "cdr":
            raise RecordingError(f"{file.name}: channel {channel.topic} is {channel.message_encoding}, not cdr")
        name, encoding, text = schemas[channel.schema_id]
        self._types.add(name, encoding, text)
        return str(channel.topic), name


class SqliteRecoveryStorage(_RecoveryStorage):
    """A .db3 whose tail is missing, read row by row in insertion order."""

    def __init__(self, path: Path, files: list[Path], reason: str) -> None:
        super().__init__(path, files, reason)
        try:
            self._topic_of = [self._read_topics(file) for file in files]
        except sqlite3.Error as err:
            raise RecordingError(f"{path}: cannot open bag ({reason}); as sqlite: {err}") from err

    @staticmethod
    def _connect(file: Path) -> sqlite3.Connection:
        db = sqlite3.connect(file.resolve().as_uri() + "?mode=ro&immutable=1", uri=True)
        # SQLite refuses a file shorter than its header's page count unless the schema is "writable"; the
        # connection is read-only and immutable, so this only lifts that check and nothing can be written.
        db.execute("PRAGMA writable_schema = ON")
        return db

    def _read_topics(self, file: Path) -> dict[int, tuple[str, str]]:
        with closing(self._connect(file)) as db:
            rows = db.execute("SELECT id, name, type FROM topics")
            topics = {int(i): (str(name), str(kind)) for i, name, kind in rows}
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "message_definitions" in tables:
                query = "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
                for msgtype, encoding, text in db.execute(query):
                    self._types.add(str(msgtype), str(encoding), str(text))
        return topics

    def _all(self) -> Iterator[RawMessage]:
        for file, topic_of in zip(self._files, self._topic_of, strict=True):
            with closing(self._connect(file)) as db:
                for topic_id, log_ns, data in db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                    topic, msgtype = topic_of.get(int(topic_id), ("", ""))
                    if not topic:
                        raise RecordingError(f"{file.name}: message on unknown topic id {topic_id}")
                    yield RawMessage(int(log_ns), topic, msgtype, data)
