"""results.mcap read back with mcap's own reader: schemas, topics, counts, and the payloads decode to the input."""

from __future__ import annotations

import base64
import json
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from pierlio.benchmarks.ate import MetricsError
from pierlio.benchmarks.foxglove_mcap import GnssMark, NamedTrajectory, read_results_summary, write_results_mcap
from pierlio.core.errors import RecordingError

T0_NS = 1_700_000_000_123_456_789


def _trajectory(name: str, n: int, seed: int, dt_ns: int = 100_000_000) -> NamedTrajectory:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0)
    return NamedTrajectory(name, T0_NS + np.arange(n, dtype=np.int64) * dt_ns, T)


def _marks() -> list[GnssMark]:
    return [
        GnssMark(T0_NS + 0, (1.0, 2.0, 0.5), True, "", 0.02),
        GnssMark(T0_NS + 1_000_000_000, (1.5, 2.5, 0.5), True, ""),
        GnssMark(T0_NS + 2_000_000_000, (9.0, -4.0, 0.5), False, "chi-square gate", 6.3),
        GnssMark(T0_NS + 3_000_000_000, (float("nan"),) * 3, False, "no position"),
        # numpy scalars and arrays, as a caller slicing its own arrays would pass them
        GnssMark(
            cast(Any, np.int64(T0_NS + 4_000_000_000)),
            cast(Any, np.array([2.0, 3.0, 0.5])),
            cast(Any, np.True_),
            "",
            np.float64(0.03),
        ),
    ]


def _messages(path: Path) -> tuple[dict[str, tuple[str, str]], dict[str, list[tuple[int, Any]]]]:
    """topic -> (schema name, schema encoding) and topic -> [(log time, decoded JSON)] in log-time order."""
    schemas: dict[str, tuple[str, str]] = {}
    out: dict[str, list[tuple[int, Any]]] = {}
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            assert schema is not None and channel.message_encoding == "json"
            json.loads(schema.data)  # the schema itself is valid JSON
            schemas[channel.topic] = (schema.name, schema.encoding)
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return schemas, out


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    path = tmp_path_factory.mktemp("mcap") / "results.mcap"
    path.write_bytes(b"an older, unrelated file")  # must be overwritten
    inputs: dict[str, Any] = {
        "ours": _trajectory("ours", 55, seed=1),
        "kiss": _trajectory("kiss-icp", 40, seed=2),
        "truth": _trajectory("ground truth", 110, seed=3, dt_ns=50_000_000),
        "map": np.random.default_rng(4).uniform(-50, 50, size=(10_000, 3)),
    }
    write_results_mcap(path, [inputs["ours"], inputs["kiss"]], inputs["truth"], inputs["map"], _marks())
    return path, inputs


def test_schemas_topics_and_counts(written: tuple[Path, dict[str, Any]]) -> None:
    path, _ = written
    schemas, _msgs = _messages(path)
    expected_schema = {
        "/ours/pose": "foxglove.PoseInFrame",
        "/ours/path": "foxglove.PosesInFrame",
        "/kiss-icp/pose": "foxglove.PoseInFrame",
        "/kiss-icp/path": "foxglove.PosesInFrame",
        "/truth/pose": "foxglove.PoseInFrame",
        "/truth/path": "foxglove.PosesInFrame",
        "/map": "foxglove.PointCloud",
        "/gnss/used": "foxglove.SceneUpdate",
        "/gnss/rejected": "foxglove.SceneUpdate",
    }
    assert {topic: name for topic, (name, _enc) in schemas.items()} == expected_schema
    assert {enc for _name, enc in schemas.values()} == {"jsonschema"}
    counts = read_results_summary(path)
    # 5.4 s of ours at 10 Hz: growing paths at 0..5 s (6) plus the whole path; truth 5.45 s likewise.
    assert counts == {
        "/ours/pose": 55,
        "/kiss-icp/pose": 40,
        "/truth/pose": 110,
        "/ours/path": 7,
        "/kiss-icp/path": 5,
        "/truth/path": 7,
        "/map": 1,
        "/gnss/used": 3,
        "/gnss/rejected": 2,
    }


def test_poses_decode_to_the_input(written: tuple[Path, dict[str, Any]]) -> None:
    path, inputs = written
    _, msgs = _messages(path)
    ours: NamedTrajectory = inputs["ours"]
    decoded = msgs["/ours/pose"]
    assert [log for log, _ in decoded] == ours.stamps_ns.tolist()
    for i in (0, 17, 54):
        _log, msg = decoded[i]
        assert msg["frame_id"] == "map"
        assert msg["timestamp"]["sec"] * 1_000_000_000 + msg["timestamp"]["nsec"] == ours.stamps_ns[i]
        p, q = msg["pose"]["position"], msg["pose"]["orientation"]
        np.testing.assert_allclose([p["x"], p["y"], p["z"]], ours.T_L_B[i, :3, 3], atol=1e-9)
        quat_xyzw = np.array([q["x"], q["y"], q["z"], q["w"]])
        expected = Rotation.from_matrix(ours.T_L_B[i, :3, :3]).as_quat()
        sign = np.sign(quat_xyzw @ expected)  # q and -q are the same rotation
        np.testing.assert_allclose(sign * quat_xyzw, expected, atol=1e-9)
        np.testing.assert_allclose(Rotation.from_quat(quat_xyzw).as_matrix(), ours.T_L_B[i, :3, :3], atol=1e-9)


def test_paths_grow_and_end_whole(written: tuple[Path, dict[str, Any]]) -> None:
    path, inputs = written
    _, msgs = _messages(path)
    truth: NamedTrajectory = inputs["truth"]
    lengths = [len(m["poses"]) for _, m in msgs["/truth/path"]]
    assert lengths[:-1] == list(range(1, len(lengths)))  # one pose per second so far
    assert lengths[-1] == 110
    last_log, last = msgs["/truth/path"][-1]
    assert last_log == truth.stamps_ns[-1]
    xyz = np.array([[p["position"][k] for k in "xyz"] for p in last["poses"]])
    np.testing.assert_allclose(xyz, truth.T_L_B[:, :3, 3], atol=1e-9)


def test_point_cloud_decodes_to_the_map(written: tuple[Path, dict[str, Any]]) -> None:
    path, inputs = written
    _, msgs = _messages(path)
    [(log, cloud)] = msgs["/map"]
    assert log == T0_NS  # stamped at the start so Foxglove shows it throughout
    assert cloud["point_stride"] == 12
    assert [(f["name"], f["offset"], f["type"]) for f in cloud["fields"]] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
    points = np.frombuffer(base64.b64decode(cloud["data"]), dtype="<f4").reshape(-1, 3)
    np.testing.assert_allclose(points, inputs["map"], rtol=1e-6, atol=1e-5)


def test_gnss_spheres_are_coloured_and_carry_the_reason(written: tuple[Path, dict[str, Any]]) -> None:
    path, _ = written
    _, msgs = _messages(path)
    used = [m["entities"][0] for _, m in msgs["/gnss/used"]]
    rejected = [m["entities"][0] for _, m in msgs["/gnss/rejected"]]
    assert all(e["spheres"][0]["color"]["g"] > e["spheres"][0]["color"]["r"] for e in used)
    gated, unknown = rejected
    assert gated["spheres"][0]["color"]["r"] > gated["spheres"][0]["color"]["g"]
    assert gated["spheres"][0]["pose"]["position"] == {"x": 9.0, "y": -4.0, "z": 0.5}
    assert {kv["key"]: kv["value"] for kv in gated["metadata"]}["reason"] == "chi-square gate"
    assert unknown["spheres"] == []  # NaN position: kept, not drawn
    assert len({e["id"] for e in used + rejected}) == 5


def test_bad_input_is_refused(tmp_path: Path) -> None:
    good = _trajectory("ours", 5, seed=1)
    out = tmp_path / "r.mcap"
    with pytest.raises(MetricsError, match="empty"):
        NamedTrajectory("ours", np.array([], dtype=np.int64), np.zeros((0, 4, 4)))
    with pytest.raises(MetricsError, match="shape"):
        NamedTrajectory("ours", good.stamps_ns, good.T_L_B[:4])
    with pytest.raises(MetricsError, match="time order"):
        NamedTrajectory("ours", good.stamps_ns[::-1], good.T_L_B)
    sheared = good.T_L_B.copy()
    sheared[2, 0, 1] += 0.1
    with pytest.raises(MetricsError, match=r"T_L_B\[2\] is not a rigid"):
        NamedTrajectory("ours", good.stamps_ns, sheared)
    with pytest.raises(MetricsError, match="no trajectory"):
        write_results_mcap(out, [], None, None)
    with pytest.raises(MetricsError, match="collide"):
        write_results_mcap(out, [good, NamedTrajectory("ours", good.stamps_ns, good.T_L_B)], None, None)
    with pytest.raises(MetricsError, match="map_points_L has shape"):
        write_results_mcap(out, [good], None, np.zeros((10, 2)))
    with pytest.raises(MetricsError, match="NaN"):
        write_results_mcap(out, [good], None, np.full((3, 3), np.nan))
    assert not out.exists() and not list(tmp_path.iterdir())
    with pytest.raises(RecordingError, match="not a readable MCAP"):
        (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
        read_results_summary(tmp_path / "junk.mcap")


def test_a_long_run_writes_fast(tmp_path: Path) -> None:
    traj = _trajectory("ours", 3000, seed=5)
    points = np.random.default_rng(6).normal(scale=30.0, size=(200_000, 3))
    start = time.perf_counter()
    write_results_mcap(tmp_path / "r.mcap", [traj], None, points)
    elapsed = time.perf_counter() - start
    assert elapsed < 1.0, f"{elapsed:.2f} s"  # generous: about 0.05 s unloaded
    assert read_results_summary(tmp_path / "r.mcap")["/ours/pose"] == 3000


def test_an_empty_map_is_an_empty_cloud(tmp_path: Path) -> None:
    write_results_mcap(tmp_path / "r.mcap", [_trajectory("ours", 3, seed=7)], None, np.empty(0))
    _, msgs = _messages(tmp_path / "r.mcap")
    [(_log, cloud)] = msgs["/map"]
    assert cloud["data"] == "" and cloud["point_stride"] == 12
    assert read_results_summary(tmp_path / "r.mcap")["/gnss/used"] == 0
