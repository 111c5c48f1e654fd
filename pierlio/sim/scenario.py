"""Scenarios: everything that decides a simulated recording, as one validated, serializable model.

A bag carries its scenario as JSON, so a recording says exactly how it was made and can be made again.
Built-in scenarios are the paper's 17 Table II cases (the pool hall, motion-capture truth, no GNSS
indoors), the 5 m square in open water beside a quay, the 15 m straight round trip under a pier deck, and
a mixed run (open water, under the deck, back out).
"""

from __future__ import annotations

import math
from datetime import datetime, timezone
from typing import Literal

from pydantic import Field, field_validator

from pierlio.core.errors import SimError
from pierlio.core.model import StrictModel
from pierlio.sim.sensors.gnss import GnssSpec
from pierlio.sim.sensors.imu import ImuSpec
from pierlio.sim.sensors.lidar import Vlp16Spec
from pierlio.sim.table2 import CASES as TABLE2_CASES
from pierlio.sim.world import PierLayout, PoolLayout, PortLayout


class WaveSpec(StrictModel):
    """Regular waves (height, period) or an irregular sea (significant height, peak period)."""

    height_m: float = Field(0.0, ge=0.0, le=2.0)
    period_s: float = Field(2.0, ge=0.5, le=20.0)
    heading_deg: float = Field(0.0, ge=-360.0, le=360.0)
    spectrum: Literal["regular", "jonswap", "ittc"] = "regular"


class CurrentSpec(StrictModel):
    speed_m_s: float = Field(0.0, ge=0.0, le=2.0)
    heading_deg: float = Field(0.0, ge=-360.0, le=360.0)


class StartPose(StrictModel):
    """Where the boat is when the run starts (world frame W, ENU); this pose defines the start frame S."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_deg: float = 0.0


class Scenario(StrictModel):
    name: str
    world: Literal["pool", "port"] | str = "port"  # or the path of a user's PLY/OBJ mesh
    duration_s: float | None = Field(None, gt=0.0, le=3600.0)  # None: until the mission is done (+2 s)
    timeout_s: float = Field(600.0, gt=0.0, le=3600.0)
    seed: int = Field(0, ge=0)
    waves: WaveSpec = WaveSpec()
    current: CurrentSpec = CurrentSpec()
    sway_suppression: bool = True
    path_following: bool = True
    start: StartPose = StartPose()
    mission_S_m: list[tuple[float, float]] = Field(min_length=1)  # waypoints in the start frame
    pool: PoolLayout = PoolLayout()
    port: PortLayout = PortLayout()
    pier: PierLayout = PierLayout()
    lidar: Vlp16Spec = Vlp16Spec()
    imu: ImuSpec = ImuSpec()
    gnss: GnssSpec = GnssSpec()
    gnss_enabled: bool = True
    truth_rate_hz: float = Field(100.0, ge=10.0, le=1000.0)
    truth: Literal["simulator", "motion-capture"] = "simulator"
    start_utc: str = "2026-06-15T10:00:00Z"

    @field_validator("start_utc")
    @classmethod
    def _iso_time(cls, value: str) -> str:
        try:
            parsed = datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError as err:
            raise ValueError(f"not an ISO 8601 time: {value!r}") from err
        if parsed.tzinfo is None:
            raise ValueError("give a time zone (e.g. a trailing Z for UTC)")
        return value

    @property
    def start_ns(self) -> int:
        parsed = datetime.fromisoformat(self.start_utc.replace("Z", "+00:00")).astimezone(timezone.utc)
        return int(parsed.timestamp()) * 1_000_000_000 + parsed.microsecond * 1000

    @property
    def start_yaw_rad(self) -> float:
        return math.radians(self.start.yaw_deg)


def _table2(case_name: str) -> Scenario:
    case = TABLE2_CASES[case_name]
    return Scenario(
        name=f"table2-{case_name}",
        world="pool",
        waves=WaveSpec(height_m=case.wave_height_m, period_s=case.wave_period_s or 2.0),
        sway_suppression=case.sway_suppression,
        path_following=case.path_following,
        mission_S_m=[(5.0, 0.0), (5.0, 5.0), (0.0, 5.0), (0.0, 0.0)],
        gnss_enabled=False,  # indoors
        truth="motion-capture",
    )


# In the port the waves come in from the open sea, obliquely toward the quay (which runs along y = 0), so a
# boat running along the quay or the pier rolls and pitches; in the pool they come from the wave generator.
_PORT_WAVES = WaveSpec(height_m=0.0, period_s=2.0, heading_deg=-60.0)


def _open_sea_square() -> Scenario:
    # 6 m off the quay wall and 15 m short of the pier: open sky, structure in LiDAR range.
    return Scenario(
        name="open-sea-square",
        waves=_PORT_WAVES,
        start=StartPose(x_m=-20.0, y_m=6.0),
        mission_S_m=[(5.0, 0.0), (5.0, 5.0), (0.0, 5.0), (0.0, 0.0)],
    )


def _under_pier(pier: PierLayout, length_m: float = 15.0) -> Scenario:
    lane = pier.lanes_y_m()[0]
    return Scenario(
        name="under-pier",
        waves=_PORT_WAVES,
        start=StartPose(x_m=pier.x0_m - 5.0, y_m=lane),
        mission_S_m=[(length_m, 0.0), (0.0, 0.0)],
        pier=pier,
    )


def _mixed(pier: PierLayout) -> Scenario:
    lane = pier.lanes_y_m()[0]
    # Open water first (a 5 m square 15 m off the pier's end), then 10 m in under the deck, then back out.
    return Scenario(
        name="mixed",
        waves=_PORT_WAVES,
        start=StartPose(x_m=pier.x0_m - 20.0, y_m=lane),
        mission_S_m=[(5.0, 0.0), (5.0, 5.0), (0.0, 5.0), (0.0, 0.0), (30.0, 0.0), (0.0, 0.0)],
        pier=pier,
    )


def scenario_names() -> list[str]:
    return [f"table2-{name}" for name in TABLE2_CASES] + ["open-sea-square", "under-pier", "mixed"]


def builtin_scenario(name: str) -> Scenario:
    """A built-in scenario with its default parameters (options then override them)."""
    if name.startswith("table2-") and name[len("table2-") :] in TABLE2_CASES:
        return _table2(name[len("table2-") :])
    if name == "open-sea-square":
        return _open_sea_square()
    if name == "under-pier":
        return _under_pier(PierLayout())
    if name == "mixed":
        return _mixed(PierLayout())
    raise SimError(f"unknown scenario '{name}' (scenarios: {', '.join(scenario_names())})")


def with_pier(scenario: Scenario, pier: PierLayout) -> Scenario:
    """The same scenario beside a different pier: pier-relative start poses move with it."""
    if scenario.name == "under-pier":
        length = scenario.mission_S_m[0][0]
        rebuilt = _under_pier(pier, length)
    elif scenario.name == "mixed":
        rebuilt = _mixed(pier)
    else:
        return scenario.model_copy(update={"pier": pier})
    return scenario.model_copy(update={"pier": pier, "start": rebuilt.start})
