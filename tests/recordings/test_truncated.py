"""A bag cut short (recorder killed, copy interrupted): every message before the cut, then a clear error."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

from pierlio.core.errors import RecordingError
from pierlio.recordings import BagWriter, TruncatedRecordingError, convert, open_recording
from pierlio.recordings.pointcloud2 import cloud_to_msg
from pierlio.recordings.typestore import ros2_typestore
from tests.recordings.samples import T0_NS, Written, cloud, imu

STORE = ros2_typestore()


def sample_run(seconds: int) -> list[Written]:
    """100 Hz IMU and 10 Hz clouds of 3000 points: about 0.75 MB per second, several 1 MiB MCAP chunks."""
    rng = np.random.default_rng(4)
    out = []
    for k in range(seconds * 100):
        stamp = T0_NS + k * 10_000_000
        out.append(Written("imu", "/imu/data", stamp + 1000, imu(rng, stamp, with_orientation=True)))
        if k % 10 == 0:
            out.append(Written("scan", "/velodyne_points", stamp + 2000, cloud(rng, stamp, 3000)))
    return out


def payload(w: Written) -> bytes:
    msg = convert.imu_to_msg(w.record, "imu") if w.kind == "imu" else cloud_to_msg(w.record, "velodyne")  # type: ignore[arg-type]
    return bytes(STORE.serialize_cdr(msg, msg.__msgtype__))


def write(path: Path, written: list[Written], storage: Literal["mcap", "sqlite3"]) -> Path:
    with BagWriter(path, storage) as bag:
        for w in written:
            if w.kind == "imu":
                bag.write_imu(w.topic, w.log_ns, w.record, "imu")  # type: ignore[arg-type]
            else:
                bag.write_points(w.topic, w.log_ns, w.record, "velodyne")  # type: ignore[arg-type]
    return next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))


def read_until_error(path: Path) -> tuple[list[tuple[str, int]], TruncatedRecordingError | None]:
    got: list[tuple[str, int]] = []
    try:
        with open_recording(path) as rec:
            assert rec.recovered
            for m in rec.measurements():
                got.append((m.kind, m.log_ns))
    except TruncatedRecordingError as err:
        return got, err
    return got, None


@pytest.mark.parametrize("fraction", [0.05, 0.37, 0.62, 0.93])
@pytest.mark.parametrize("bare_file", [False, True])
def test_truncated_mcap_yields_every_message_before_the_cut(tmp_path: Path, fraction: float, bare_file: bool) -> None:
    written = sample_run(seconds=4)
    storage_file = write(tmp_path / "bag", written, "mcap")
    data = storage_file.read_bytes()
    cut = int(len(data) * fraction)
    # A message is recoverable when its record, which ends with its payload, lies wholly before the cut.
    ends = [data.find(payload(w)) + len(payload(w)) for w in written]
    assert all(end > 0 for end in ends) and ends == sorted(ends)
    expected = [(w.kind, w.log_ns) for w, end in zip(written, ends, strict=True) if end <= cut]
    target = tmp_path / "cut.mcap" if bare_file else storage_file
    target.write_bytes(data[:cut])
    got, err = read_until_error(target if bare_file else tmp_path / "bag")
    assert got == expected and 0 < len(expected) < len(written)
    assert err is not None and err.messages == len(expected)
    assert f"truncated or corrupt after {len(expected)} messages" in str(err)


def test_truncated_sqlite_yields_a_prefix_then_the_error(tmp_path: Path) -> None:
    written = sample_run(seconds=3)
    storage_file = write(tmp_path / "bag", written, "sqlite3")
    data = storage_file.read_bytes()
    storage_file.write_bytes(data[: len(data) // 2])
    got, err = read_until_error(tmp_path / "bag")
    # Rows are read in insertion order until the first page past the cut: a prefix of what was written,
    # and most of the first half (pages hold rows in the order they were appended).
    assert got == [(w.kind, w.log_ns) for w in written[: len(got)]]
    assert len(written) * 0.35 < len(got) < len(written) * 0.6
    assert err is not None and err.messages == len(got) and "malformed" in str(err)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_topics_of_a_truncated_bag_count_what_is_left(tmp_path: Path, storage: Literal["mcap", "sqlite3"]) -> None:
    written = sample_run(seconds=2)
    storage_file = write(tmp_path / "bag", written, storage)
    data = storage_file.read_bytes()
    storage_file.write_bytes(data[: len(data) * 2 // 3])
    with open_recording(tmp_path / "bag") as rec:
        counts = {t.topic: t.count for t in rec.topics_info()}
        got, err = read_until_error(tmp_path / "bag")
    assert sum(counts.values()) == len(got) > 0 and err is not None


def test_garbage_is_not_mistaken_for_a_truncated_bag(tmp_path: Path) -> None:
    for name in ("junk.mcap", "junk.db3"):
        (tmp_path / name).write_bytes(b"this is not a bag" * 100)
        with pytest.raises(RecordingError, match="cannot open bag") as info:
            open_recording(tmp_path / name)
        assert not isinstance(info.value, TruncatedRecordingError)
    folder = tmp_path / "folder"
    folder.mkdir()
    shutil.copy(tmp_path / "junk.mcap", folder / "a.mcap")
    shutil.copy(tmp_path / "junk.mcap", folder / "b.mcap")
    with pytest.raises(RecordingError, match="not a rosbag2 folder"):
        open_recording(folder)
