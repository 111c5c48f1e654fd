"""The world a scenario runs in: the pool hall, the port (quay and pier), or a user's mesh."""

from __future__ import annotations

from pathlib import Path

from pierlio.sim.scenario import Scenario
from pierlio.sim.world import World, load_mesh, pool_hall, port


def build_world(scenario: Scenario) -> World:
    if scenario.world == "pool":
        return pool_hall(scenario.pool)
    if scenario.world == "port":
        return port(scenario.port, scenario.pier)
    return load_mesh(Path(scenario.world))
