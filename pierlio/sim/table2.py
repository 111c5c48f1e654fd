"""The 17 cases of the paper's Table II: an indoor pool, regular waves, the 5 m square."""

from __future__ import annotations

from dataclasses import dataclass

from pierlio.core.errors import SimError


@dataclass(frozen=True)
class Table2Case:
    """One row of Table II (wave height 0 means calm water)."""

    name: str
    wave_height_m: float
    wave_period_s: float
    sway_suppression: bool
    path_following: bool


def _series(prefix: str, sway: bool, path: bool, waves: list[tuple[float, float]]) -> list[Table2Case]:
    return [Table2Case(f"{prefix}-{i}", h, p, sway, path) for i, (h, p) in enumerate(waves)]


_WAVES_12 = [(0.0, 0.0), (0.10, 1.0), (0.10, 2.0), (0.10, 3.0), (0.10, 4.0), (0.30, 2.0), (0.30, 3.0)]
_WAVES_3 = [(0.0, 0.0), (0.30, 2.0), (0.30, 3.0)]

CASES: dict[str, Table2Case] = {
    c.name: c
    for c in _series("1", False, False, _WAVES_12)
    + _series("2", True, False, _WAVES_12)
    + _series("3", True, True, _WAVES_3)
}


def select_cases(spec: str | None) -> list[Table2Case]:
    """``None`` or "all" for every case, else a comma-separated list such as "1-1,2-1,3-1"."""
    if spec is None or spec.strip().lower() == "all":
        return list(CASES.values())
    names = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [n for n in names if n not in CASES]
    if unknown or not names:
        raise SimError(f"unknown Table II case '{(unknown or [spec])[0]}' (cases are {', '.join(CASES)})")
    return [CASES[n] for n in names]
