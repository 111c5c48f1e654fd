"""Recovering the messages of an MCAP file whose end is missing (a recorder killed, a copy cut short).

Without the footer and summary rosbags cannot open the file, but the data section is a plain sequence of
records: the ``mcap`` package's non-seeking StreamReader walks it from the front. It cannot use a chunk that
is cut short, so the records of that last, partial chunk are parsed here when it is uncompressed (as rosbags
writes it): every message that lies wholly before the cut is recovered.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from pierlio.core.errors import RecordingError

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x03, 0x04, 0x05, 0x06
_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression string length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time

Record = Schema | Channel | Message


@dataclass
class McapEnd:
    """How the walk ended: ``cut`` is None when the data section was complete, else what went wrong."""

    cut: str | None = None


def recover_records(path: Path, end: McapEnd) -> Iterator[Record]:
    """Schemas, channels and messages in file order, up to the cut; ``end.cut`` says why it stopped."""
    try:
        handle = path.open("rb")
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err
    with handle:
        if handle.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f"{path}: not an MCAP file (bad magic)")
        handle.seek(0)
        yield from _walk(handle, end)


def _walk(handle: BinaryIO, end: McapEnd) -> Iterator[Record]:
    reader = StreamReader(handle, emit_chunks=True, record_size_limit=None)
    next_record = len(MCAP_MAGIC)
    try:
        for record in reader.records:
            if isinstance(record, Chunk):
                yield from _chunk_records(record)
            elif isinstance(record, Schema | Channel | Message):
                yield record
            elif isinstance(record, DataEnd | Footer):
                return
            next_record = handle.tell()  # the stream reader reads exactly one record per step
    except (EndOfFile, struct.error):
        end.cut = "the file ends inside a record"
    except (McapError, ValueError) as err:
        end.cut = f"{type(err).__name__}: {err}"
    else:
        end.cut = "no end-of-data record"
    handle.seek(next_record)
    yield from _partial_chunk(handle.read())


def _chunk_records(chunk: Chunk) -> Iterator[Record]:
    for record in breakup_chunk(chunk):
        if isinstance(record, Schema | Channel | Message):
            yield record


def _partial_chunk(tail: bytes) -> Iterator[Record]:
    """The complete records at the front of a chunk that was cut short (uncompressed chunks only)."""
    if len(tail) < _RECORD_HEAD.size + _CHUNK_HEAD.size or tail[0] != _OP_CHUNK:
        return
    pos = _RECORD_HEAD.size
    *_, compression_length = _CHUNK_HEAD.unpack_from(tail, pos)
    pos += _CHUNK_HEAD.size
    if compression_length != 0:  # a compressed stream cut in the middle cannot be split into records
        return
    pos += 8  # the records' byte length, as written (it counts bytes that are not there)
    yield from _records_in(memoryview(tail)[pos:])


def _records_in(buffer: memoryview) -> Iterator[Record]:
    pos = 0
    while pos + _RECORD_HEAD.size <= len(buffer):
        opcode, length = _RECORD_HEAD.unpack_from(buffer, pos)
        body_start = pos + _RECORD_HEAD.size
        if body_start + length > len(buffer):
            return
        body = buffer[body_start : body_start + length]
        if opcode == _OP_MESSAGE and length >= _MESSAGE_HEAD.size:
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body)
            yield Message(
                channel_id=channel_id,
                log_time=log_time,
                data=bytes(body[_MESSAGE_HEAD.size :]),
                publish_time=publish_time,
                sequence=sequence,
            )
        elif opcode == _OP_SCHEMA:
            yield Schema.read(ReadDataStream(BytesIO(body)))
        elif opcode == _OP_CHANNEL:
            yield Channel.read(ReadDataStream(BytesIO(body)))
        pos = body_start + length
