"""The hull's clearance: a run that sails into a solid is refused with the time, place and part, before any
bag is written; the built-in missions stay clear."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pierlio.core.errors import SimError
from pierlio.drivers.t200 import T200Model
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.clearance import CONTACT_MARGIN_M, check_clearance, first_contact, footprint_rim_B
from pierlio.sim.closed_loop import Trajectory
from pierlio.sim.record import record
from pierlio.sim.scenario import builtin_scenario
from pierlio.sim.scenario_run import run_scenario
from pierlio.sim.world.mesh import MeshBuilder, Part
from pierlio.sim.world.scene import World
from pierlio.sim.worlds import build_world

HULL = load_boat_config().hull


def _wall_world() -> World:
    """A wall whose face is the plane x = 10 (and a post far away, another part)."""
    builder = MeshBuilder()
    builder.add_box(Part("wall", "concrete", 0.4), (10.0, -20.0, -4.0), (12.0, 20.0, 3.0))
    builder.add_box(Part("post", "steel", 0.2), (-30.0, 30.0, -4.0), (-29.0, 31.0, 3.0))
    return World.from_builder("wall", builder)


def _straight(x0: float, x1: float, yaw_rad: float, n: int = 2001) -> Trajectory:
    x = np.linspace(x0, x1, n)
    pose = np.column_stack([x, np.zeros(n), np.full(n, yaw_rad)])
    zeros2, zeros3 = np.zeros((n, 2)), np.zeros((n, 3))
    time_ns = np.arange(n, dtype=np.int64) * 20_000_000  # 50 Hz
    return Trajectory(time_ns, pose, zeros2, zeros3, zeros3, np.zeros((n, 4)), np.zeros(n, dtype=np.int64))


def test_the_rim_is_the_footprint_of_the_hull() -> None:
    rim = footprint_rim_B(HULL)
    assert np.allclose(np.abs(rim[:, :2]).max(axis=0), [HULL.length_m / 2, HULL.beam_m / 2])
    assert np.all(rim[:, 2] == 0.0) and len(np.unique(rim, axis=0)) == len(rim)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 30.0])
def test_contact_is_found_where_the_rim_reaches_the_face(yaw_deg: float) -> None:
    """Sailing at the wall: the first contact is where the footprint's leading edge comes within the margin."""
    yaw = math.radians(yaw_deg)
    traj = _straight(0.0, 20.0, yaw)
    contact = first_contact(_wall_world(), traj.pose_xy_psi, footprint_rim_B(HULL))
    assert contact is not None
    step, part = contact
    assert part == "wall"
    rim = footprint_rim_B(HULL)
    reach = float(np.max(rim[:, 0] * math.cos(yaw) - rim[:, 1] * math.sin(yaw)))  # leading edge ahead of centre
    x_contact = float(traj.pose_xy_psi[step, 0])
    slack_m = 2 * 20.0 / 2000  # a control step either side (and float32 distances)
    assert abs(x_contact - (10.0 - reach - CONTACT_MARGIN_M)) <= slack_m, x_contact


def test_a_run_that_stays_clear_passes_and_one_that_does_not_names_the_part() -> None:
    world = _wall_world()
    assert first_contact(world, _straight(0.0, 8.0, 0.0).pose_xy_psi, footprint_rim_B(HULL)) is None
    check_clearance(world, _straight(0.0, 8.0, 0.0), HULL)
    with pytest.raises(SimError, match=r"runs into 'wall' at t = 1\d\.\d s \(x 9\.\d m, y 0\.0 m\)"):
        check_clearance(world, _straight(0.0, 20.0, 0.0), HULL)


def test_every_built_in_mission_stays_clear() -> None:
    config, t200 = load_boat_config(), T200Model.default()
    for name in ("table2-1-0", "table2-3-1", "open-sea-square", "under-pier", "mixed"):
        scenario = builtin_scenario(name)
        run = run_scenario(scenario, config, t200)
        rim = footprint_rim_B(config.hull)
        assert first_contact(build_world(scenario), run.trajectory.pose_xy_psi, rim) is None, name


def test_a_mission_into_the_quay_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    """The open-sea square turned to start south, 2 m off the quay face (y = 0): its first leg hits the wall."""
    base = builtin_scenario("open-sea-square")
    scenario = base.model_copy(update={"start": base.start.model_copy(update={"y_m": 2.0, "yaw_deg": -90.0})})
    out = tmp_path / "bag"
    with pytest.raises(SimError, match="runs into 'quay"):
        record(scenario, load_boat_config(), T200Model.default(), out)
    assert not out.exists()


def test_the_cli_says_so_in_one_line(tmp_path: Path) -> None:
    data = builtin_scenario("open-sea-square").model_dump(mode="json")
    data["start"].update({"y_m": 2.0, "yaw_deg": -90.0})
    scenario = tmp_path / "into_quay.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "bag"
    cli = [sys.executable, "-c", "from pierlio.app.cli import main; main()"]
    done = subprocess.run(
        [*cli, "simulate", str(scenario), "--out", str(out)], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert "runs into 'quay" in done.stderr + done.stdout
    assert not out.exists()
