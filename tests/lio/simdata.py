"""Short simulated under-pier runs for the front-end tests: the truth, the world, decoded sweeps and a
noise-free (or datasheet-noisy) IMU, built once per wave height and cached for the whole session.

The IMU and the LiDAR are mounted off B's origin and rotated (an IMU upside down and turned, a LiDAR on a
mast with a small yaw), so that every extrinsic is exercised.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from pierlio.drivers.t200 import T200Model
from pierlio.drivers.types import PointCloud
from pierlio.lio import so3
from pierlio.lio.imu_buffer import ImuBuffer
from pierlio.lio.propagation import NavState
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.scenario import Scenario, WaveSpec, builtin_scenario
from pierlio.sim.scenario_run import ScenarioRun, run_scenario
from pierlio.sim.sensors.imu import ImuModel, ImuSpec
from pierlio.sim.sensors.lidar import Vlp16Sim, Vlp16Spec
from pierlio.sim.sensors.lidar_stream import LidarStream
from pierlio.sim.sensors.mount import Mount
from pierlio.sim.world import World
from pierlio.sim.worlds import build_world

FloatArray = np.ndarray
SECOND_NS = 1_000_000_000
IMU_MOUNT = Mount(translation_m=(0.25, -0.1, 0.3), rpy_deg=(180.0, 0.0, 90.0))
LIDAR_MOUNT = Mount(translation_m=(0.1, 0.0, 0.6), rpy_deg=(0.0, 0.0, 10.0))


@dataclass(frozen=True)
class SimData:
    scenario: Scenario
    run: ScenarioRun
    world: World
    sweeps: list[PointCloud]
    imu: ImuBuffer  # noise-free readings
    T_B_imu: FloatArray
    T_B_lidar: FloatArray

    def truth_T(self, t_ns: int) -> FloatArray:
        """(4, 4) the true T_W_B (the tests take L = W)."""
        p, R = self.run.track.pose(np.array([t_ns], dtype=np.int64))
        return so3.transform(R[0], p[0])

    def truth_state(self, t_ns: int) -> NavState:
        m = self.run.track.sample(np.array([t_ns], dtype=np.int64), with_alpha=False)
        return NavState(int(t_ns), m.R_W_B[0], m.p_W[0], m.v_W[0])


def scenario(wave_height_m: float, seconds: float) -> Scenario:
    """The under-pier run, started 2 m in under the deck (the pier's end is at x = 0)."""
    base = builtin_scenario("under-pier")
    return base.model_copy(
        update={
            "duration_s": seconds,
            "seed": 3,
            "start": base.start.model_copy(update={"x_m": base.start.x_m + 7.0}),
            "waves": WaveSpec(height_m=wave_height_m, period_s=2.0, heading_deg=-60.0),
            "imu": ImuSpec(mount=IMU_MOUNT),
            "lidar": Vlp16Spec(mount=LIDAR_MOUNT),
        }
    )


@cache
def pier_run(wave_height_m: float = 0.3, seconds: float = 6.0, noisy_imu: bool = False) -> SimData:
    sc = scenario(wave_height_m, seconds)
    run = run_scenario(sc, load_boat_config(), T200Model.default())
    track = run.track
    world = build_world(sc)
    lidar = Vlp16Sim(sc.lidar, world, run.wave_field, np.random.default_rng(11), track.start_ns)
    _, sweeps = LidarStream().push(lidar.packets(track, track.start_ns, track.end_ns - SECOND_NS // 5))
    model = ImuModel(sc.imu, np.random.default_rng(5))
    times = model.sample_times_ns(track.start_ns, track.end_ns)
    if noisy_imu:
        batch = model.sample(track.sample(times))
        gyro, accel = batch.gyro_rad_s, batch.accel_m_s2
    else:
        gyro, accel = model.ideal_outputs(track.sample(times))
    buffer = ImuBuffer(period_ns=sc.imu.period_ns)
    for t, w, f in zip(times.tolist(), gyro.tolist(), accel.tolist(), strict=True):
        buffer.append_values(t, w, f)
    return SimData(sc, run, world, [s.cloud for s in sweeps], buffer, sc.imu.T_B_I, sc.lidar.mount.matrix())
