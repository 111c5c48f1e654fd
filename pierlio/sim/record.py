"""A scenario, flown and sensed, written as a rosbag2: the `pierlio simulate` job as one library function.

The mission is flown first (the controller steers on the truth), then every sensor samples that truth in
one-second chunks: VLP-16 packets and their decoded sweeps, IMU, GNSS (fixes, raw UBX, and the true antenna
position beside each fix), and the ground truth. Messages are merged by log time (when a driver would have
received them) so the bag is in order whatever each sensor's latency.
"""

from __future__ import annotations

import heapq
import itertools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from pierlio.drivers.t200 import T200Model
from pierlio.recordings.writer import BagWriter
from pierlio.sim.boat_config import BoatConfig
from pierlio.sim.clearance import check_clearance
from pierlio.sim.scenario import Scenario
from pierlio.sim.scenario_run import ScenarioRun, run_scenario
from pierlio.sim.sensors.lidar import Vlp16Sim
from pierlio.sim.sensors.lidar_stream import LidarStream, ScanMessage, SweepMessage
from pierlio.sim.sensors.suite import SensorSuite
from pierlio.sim.track import MotionTrack
from pierlio.sim.worlds import build_world

CHUNK_NS = 1_000_000_000
_HOLD_BACK_NS = 500_000_000  # a message may arrive this much later than its chunk (a sweep's publish)

Storage = Literal["mcap", "sqlite3"]


@dataclass
class RecordStats:
    """What was written, for the command's summary and the speed benchmark."""

    sim_duration_s: float = 0.0
    messages: dict[str, int] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)

    def add_time(self, stage: str, since: float) -> None:
        """Charge the wall time since ``since`` (a perf_counter reading) to ``stage``."""
        self.wall_s[stage] = self.wall_s.get(stage, 0.0) + time.perf_counter() - since

    @property
    def realtime_factor(self) -> float:
        total = sum(self.wall_s.values())
        return self.sim_duration_s / total if total > 0 else float("inf")


class _Merger:
    """Orders messages by log time across sensors before they reach the writer."""

    def __init__(self, writer: BagWriter, stats: RecordStats) -> None:
        self.writer, self.stats = writer, stats
        self._heap: list[tuple[int, int, str, Callable[[], None]]] = []
        self._seq = itertools.count()

    def put(self, log_ns: int, topic: str, write: Callable[[], None]) -> None:
        heapq.heappush(self._heap, (log_ns, next(self._seq), topic, write))

    def flush(self, before_ns: int | None = None) -> None:
        while self._heap and (before_ns is None or self._heap[0][0] < before_ns):
            _, _, topic, write = heapq.heappop(self._heap)
            write()
            self.stats.messages[topic] = self.stats.messages.get(topic, 0) + 1


def record(
    scenario: Scenario,
    config: BoatConfig,
    t200: T200Model,
    out: Path,
    storage: Storage = "mcap",
    progress: Callable[[float], None] | None = None,
) -> tuple[ScenarioRun, RecordStats]:
    """Fly ``scenario`` and write its bag to ``out``; ``progress`` sees the share done (0..1)."""
    stats = RecordStats()
    tic = time.perf_counter()
    run = run_scenario(scenario, config, t200)
    stats.wall_s["dynamics"] = time.perf_counter() - tic
    world = build_world(scenario)
    check_clearance(world, run.trajectory, config.hull)  # before anything is written
    track = run.track
    stats.sim_duration_s = track.duration_s
    rng = np.random.default_rng(scenario.seed)
    lidar_rng, suite_rng = rng.spawn(2)
    lidar = Vlp16Sim(scenario.lidar, world, run.wave_field, lidar_rng, track.start_ns)
    suite = SensorSuite(scenario, world, suite_rng)
    stream = LidarStream()
    with BagWriter(out, storage=storage) as writer:
        merger = _Merger(writer, stats)
        suite.write_static(writer, merger.put, track.start_ns)
        writer.set_metadata("pierlio.scenario", scenario.model_dump_json())
        text = _scenario_json(scenario, run)
        merger.put(track.start_ns, "/sim/scenario", lambda: writer.write_string("/sim/scenario", track.start_ns, text))
        # The last packet's final firing must stay inside the run: stop one packet period early.
        end_ns = track.end_ns - lidar.packet_period_ns
        for t0 in range(track.start_ns, end_ns, CHUNK_NS):
            t1 = min(t0 + CHUNK_NS, end_ns)
            _lidar_chunk(lidar, stream, track, t0, t1, writer, merger, stats)
            tic = time.perf_counter()
            suite.chunk(track, t0, t1, writer, merger.put)
            stats.add_time("imu_gnss_truth", tic)
            tic = time.perf_counter()
            merger.flush(before_ns=t1 - _HOLD_BACK_NS)
            stats.add_time("bag", tic)
            if progress is not None:
                progress((t1 - track.start_ns) / max(end_ns - track.start_ns, 1))
        for message in stream.finish():
            merger.put(message.stamp_ns, "/velodyne_packets", _packets_writer(writer, message))
        merger.flush()
    return run, stats


def _lidar_chunk(
    lidar: Vlp16Sim,
    stream: LidarStream,
    track: MotionTrack,
    t0: int,
    t1: int,
    writer: BagWriter,
    merger: _Merger,
    stats: RecordStats,
) -> None:
    tic = time.perf_counter()
    batch = lidar.packets(track, t0, t1)
    stats.add_time("lidar_rays", tic)
    tic = time.perf_counter()
    messages, sweeps = stream.push(batch)
    stats.add_time("lidar_decode", tic)
    for message in messages:
        merger.put(message.stamp_ns, "/velodyne_packets", _packets_writer(writer, message))
    for sweep in sweeps:
        merger.put(sweep.log_ns, "/velodyne_points", _points_writer(writer, sweep))


def _points_writer(writer: BagWriter, sweep: SweepMessage) -> Callable[[], None]:
    return lambda: writer.write_points("/velodyne_points", sweep.log_ns, sweep.cloud, "velodyne")


def _packets_writer(writer: BagWriter, message: ScanMessage) -> Callable[[], None]:
    def write() -> None:
        stamp = message.stamp_ns
        writer.write_packets("/velodyne_packets", stamp, stamp, message.raw, message.packet_stamps_ns, "velodyne")

    return write


def _scenario_json(scenario: Scenario, run: ScenarioRun) -> str:
    """The scenario plus what the run itself decided (duration, whether the mission finished)."""
    data = json.loads(scenario.model_dump_json())
    data["run"] = {"duration_s": run.track.duration_s, "mission_done": run.mission_done}
    return json.dumps(data, sort_keys=True)
