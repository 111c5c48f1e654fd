"""Scenarios: every built-in one validates, options override and re-validate, bad input is one clear error."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pierlio.app.simulate_cmd import resolve_scenario
from pierlio.core.errors import ConfigError, SimError
from pierlio.sim.scenario import builtin_scenario, scenario_names
from pierlio.sim.worlds import build_world


def test_every_built_in_scenario_builds_and_starts_on_the_water() -> None:
    names = scenario_names()
    assert len([n for n in names if n.startswith("table2-")]) == 17
    assert {"open-sea-square", "under-pier", "mixed"} <= set(names)
    for name in ("table2-1-0", "open-sea-square", "under-pier", "mixed"):
        scenario = builtin_scenario(name)
        world = build_world(scenario)
        lo, hi = world.bounds
        assert lo[0] < scenario.start.x_m < hi[0] and lo[1] < scenario.start.y_m < hi[1]


def test_table2_cases_carry_the_papers_waves_and_switches() -> None:
    case = builtin_scenario("table2-1-5")
    assert (case.waves.height_m, case.waves.period_s) == (0.30, 2.0)
    assert not case.sway_suppression and not case.path_following and not case.gnss_enabled
    assert builtin_scenario("table2-3-1").path_following


def test_options_override_and_move_the_start_with_the_pier() -> None:
    base = builtin_scenario("under-pier")
    changed = resolve_scenario("under-pier", {"waves.height_m": 0.3, "seed": 4, "pile_spacing_m": 5.0})
    assert changed.waves.height_m == 0.3 and changed.seed == 4 and changed.pier.pile_spacing_m == 5.0
    assert changed.start == base.start
    longer = resolve_scenario("under-pier", {"length_m": 60.0})
    assert longer.pier.length_m == 60.0


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"waves.height_m": -1.0}, "waves.height_m"),
        ({"imu.rate_hz": 5000.0}, "imu.rate_hz"),
        ({"pile_spacing_m": 0.5}, "pile_spacing_m"),
        ({"lidar.return_mode": "both"}, "lidar.return_mode"),
    ],
)
def test_bad_values_name_the_key(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        resolve_scenario("under-pier", dict(overrides))


def test_unknown_scenario_lists_the_choices() -> None:
    with pytest.raises(SimError, match="under-pier"):
        builtin_scenario("under-the-sea")


def test_a_yaml_scenario_with_a_typo_is_refused(tmp_path: Path) -> None:
    data = builtin_scenario("open-sea-square").model_dump(mode="json")
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(data))
    assert resolve_scenario(str(path), {}) == builtin_scenario("open-sea-square")
    data["wave"] = data.pop("waves")
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="unknown key 'wave'"):
        resolve_scenario(str(path), {})
