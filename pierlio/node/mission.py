"""Missions on the live pose: start and stop by topic, the paper's controller on the estimator's pose in S.

The start frame S is placed at the estimator's pose at the moment a mission starts (eqs. 9-11), exactly as
the simulation with SLAM in the loop does (benchmarks/slam_loop.py): the controller steers on the latest
optimized state carried by the IMU to the newest sample, sway suppression reads the raw gyro turned into
base_link. A stop (or a finished mission) ends in neutral. Start requests are taken in the thread stepping
the controller (the one receiving the IMU); stops act at once from any thread.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pierlio.core.errors import PierlioError
from pierlio.drivers.t200 import T200Model
from pierlio.drivers.types import ThrustCommand
from pierlio.nav.controller import Controller, Switches
from pierlio.nav.mission import Mission, load_mission
from pierlio.nav.start_frame import StartFrame
from pierlio.node.params import MissionParams
from pierlio.node.thrust_out import ThrustOutput
from pierlio.sim.boat import make_allocator
from pierlio.sim.boat_config import BoatConfig, load_boat_config

FloatArray = np.ndarray


@dataclass(frozen=True)
class MissionStep:
    """What one control step produced: the pose in S (for /pose_start_frame) and the forces."""

    pose_S: FloatArray
    forces_n: FloatArray
    done: bool


def planar_pose(T_L_B: FloatArray) -> FloatArray:
    return np.array([T_L_B[0, 3], T_L_B[1, 3], math.atan2(T_L_B[1, 0], T_L_B[0, 0])])


class MissionRunner:
    """Runs ``params.mission`` when asked; ``status`` says what it is doing, for the diagnostics."""

    def __init__(self, params: MissionParams, thrust: ThrustOutput, R_B_imu: FloatArray) -> None:
        self.mission: Mission | None = load_mission(params.mission) if params.mission else None
        self.boat: BoatConfig = load_boat_config(Path(params.boat_config) if params.boat_config else None)
        self._switches = Switches(params.sway_suppression, params.path_following)
        self._thrust = thrust
        self.R_B_imu = np.asarray(R_B_imu, dtype=np.float64)
        self.period_ns = round(1e9 / self.boat.controller.control_rate_hz)
        self.controller: Controller | None = None
        self.start_frame: StartFrame | None = None
        self.status = "no mission loaded" if self.mission is None else "ready"
        self._lock = threading.Lock()
        self._start_requested = False
        self._last_step_ns: int | None = None
        self.steps = 0

    @property
    def active(self) -> bool:
        return self.controller is not None

    def request_start(self) -> None:
        with self._lock:
            if self.mission is None:
                self.status = "start refused: no mission loaded (parameter mission.mission)"
                return
            self._start_requested = True

    def stop(self, reason: str) -> None:
        """End the mission now: thrusters to neutral (callable from any thread)."""
        with self._lock:
            self._start_requested = False
            was_active = self.controller is not None
            self.controller = None
            self._last_step_ns = None
        if was_active or self._thrust.armed:
            self._thrust.neutral(reason)
        self.status = f"stopped: {reason}"

    def step(self, t_ns: int, T_L_B: FloatArray, v_L: FloatArray, gyro_I: FloatArray) -> MissionStep | None:
        """Called with every propagated pose; starts a requested mission, steps the controller when due."""
        with self._lock:
            starting, self._start_requested = self._start_requested, False
        if starting:
            self._start(T_L_B)
        controller, start = self.controller, self.start_frame
        if controller is None or start is None:
            return None
        if self._last_step_ns is not None and t_ns - self._last_step_ns < self.period_ns:
            return None
        dt_s = self.period_ns / 1e9 if self._last_step_ns is None else (t_ns - self._last_step_ns) / 1e9
        self._last_step_ns = t_ns
        pose_S = start.to_start(planar_pose(T_L_B))
        vel_S = start.velocity_to_start(np.asarray(v_L, dtype=np.float64)[:2])
        omega_B = self.R_B_imu @ np.asarray(gyro_I, dtype=np.float64)
        out = controller.step(t_ns, pose_S, vel_S, omega_B, dt_s)
        forces = np.asarray(out.forces_n, dtype=np.float64)
        self.steps += 1
        if not self._thrust.command(ThrustCommand(t_ns, (forces[0], forces[1], forces[2], forces[3]))):
            self.controller = None  # the output went neutral underneath (e-stop, link failure, guard)
            self.status = f"ended: thrusters {self._thrust.state} ({self._thrust.reason})"
        elif out.done:
            self.stop("mission complete")
        else:
            self.status = f"running segment {out.segment + 1} of {len(controller.points) - 1}"
        return MissionStep(pose_S, forces, out.done)

    def _start(self, T_L_B: FloatArray) -> None:
        assert self.mission is not None
        try:
            self._thrust.arm()
        except PierlioError as err:
            self.status = f"start refused: {err}"
            return
        gains = self.boat.controller
        allocator = make_allocator(self.boat.thrusters, T200Model.default(), gains.use_null_space)
        self.start_frame = StartFrame.at_pose(planar_pose(T_L_B))
        self._last_step_ns = None
        self.controller = Controller(gains, allocator, self.mission, self._switches)
        self.status = f"started '{self.mission.name}'"
