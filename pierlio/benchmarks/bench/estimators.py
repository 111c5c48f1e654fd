"""The estimators a benchmark compares, each behind one small adapter from a recording to an `EstimateRun`.

Every adapter reads the same recording through the same reader and returns base_link poses in its own
local frame L plus the recording's ground truth, so that the metrics never depend on which estimator ran.
The adapters are looked up by name inside the worker process (a name pickles; a closure may not).
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pierlio.benchmarks.peers import PeerResult, run_kiss_icp, run_sweep_odometry
from pierlio.core.errors import ConfigError
from pierlio.core.geodesy import Datum
from pierlio.drivers.types import GnssFix
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.run import run_estimator
from pierlio.recordings.recording import Recording

FloatArray = np.ndarray


@dataclass
class EstimateRun:
    """What one estimator made of one recording (poses of base_link in its local frame L)."""

    estimator: str
    stamps_ns: np.ndarray
    T_L_B: np.ndarray
    truth_stamps_ns: np.ndarray
    truth_T_W_B: np.ndarray
    processing_s: float  # the estimator's own work, not the bag reading
    duration_s: float
    scans: int
    map_points_L: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    gnss_decisions: list[tuple[GnssFix, bool, str]] = field(default_factory=list)
    T_ENU_L: FloatArray | None = None
    datum: Datum | None = None
    loop_closures: int = 0
    config: dict[str, object] = field(default_factory=dict)  # what the adapter ran with, for the report

    @property
    def ms_per_scan(self) -> float:
        return 1e3 * self.processing_s / self.scans if self.scans else float("nan")

    @property
    def realtime_factor(self) -> float:
        return self.duration_s / self.processing_s if self.processing_s > 0 else float("inf")


Adapter = Callable[[Recording], EstimateRun]


def _ours(name: str, config: EstimatorConfig) -> Adapter:
    def adapter(recording: Recording) -> EstimateRun:
        result = run_estimator(recording, config)
        datum = result.datum if isinstance(result.datum, Datum) else None
        return EstimateRun(
            estimator=name,
            stamps_ns=result.stamps_ns,
            T_L_B=result.T_L_B,
            truth_stamps_ns=result.truth_stamps_ns,
            truth_T_W_B=result.truth_T,
            processing_s=result.stats.processing_s,
            duration_s=result.duration_s,
            scans=result.stats.scans,
            map_points_L=np.asarray(result.map_points, dtype=np.float64).reshape(-1, 3),
            gnss_decisions=list(result.gnss_decisions),
            T_ENU_L=None if result.T_ENU_L is None else np.asarray(result.T_ENU_L),
            datum=datum,
            loop_closures=result.stats.loop_closures,
            config={"deskew": config.deskew, "use_gnss": config.use_gnss, "loops": config.loops.enabled},
        )

    return adapter


def _peer(peer: PeerResult, pipeline: str) -> EstimateRun:
    return EstimateRun(
        estimator=peer.name,
        stamps_ns=peer.stamps_ns,
        T_L_B=peer.T_L_B,
        truth_stamps_ns=peer.truth_stamps_ns,
        truth_T_W_B=peer.truth_T,
        processing_s=peer.processing_s,
        duration_s=peer.duration_s,
        scans=len(peer.stamps_ns),
        config={"pipeline": pipeline, "deskew": "constant velocity", "max_range_m": 60.0},
    )


def _kiss_icp(recording: Recording) -> EstimateRun:
    return _peer(run_kiss_icp(recording), "kiss_icp.KissICP")


def _genz_icp(recording: Recording) -> EstimateRun:
    """genz-icp (a kiss-icp derivative with point-to-plane/point-to-point weighting against degeneracy), fed
    the same sweeps as kiss-icp with the same range limits and its constant-velocity deskew."""
    # Imported by name: an optional, untyped package (typed as Any here rather than stubbed).
    genz: Any = importlib.import_module("genz_icp.genz_icp")
    genz_config: Any = importlib.import_module("genz_icp.config")
    data = genz_config.config.DataConfig(max_range=60.0, min_range=1.0, deskew=True)
    odometry = genz.GenZICP(genz_config.GenZConfig(data=data))
    return _peer(run_sweep_odometry(recording, "genz-icp", odometry), "genz_icp.GenZICP")


# Our variants: what each changes on the settings it starts from (the built-in ones, or the user's --config).
OURS_VARIANTS: dict[str, dict[str, object]] = {
    "ours": {},
    "ours-no-deskew": {"deskew": "none"},
    "ours-no-gnss": {"use_gnss": False},
    "ours-no-loops": {"loops": False},
}


def ours_config(name: str, base: EstimatorConfig | None = None) -> EstimatorConfig:
    """The settings our variant ``name`` runs with: ``base`` (the built-in settings when None) with the
    variant's one change."""
    settings = base if base is not None else EstimatorConfig()
    update = dict(OURS_VARIANTS[name])
    if "loops" in update:
        update["loops"] = settings.loops.model_copy(update={"enabled": update["loops"]})
    return settings.model_copy(update=update)


ESTIMATORS: dict[str, Adapter] = {name: _ours(name, ours_config(name)) for name in OURS_VARIANTS}
ESTIMATORS["kiss-icp"] = _kiss_icp
# Peers from PyPI join only where they are installed (genz-icp is a compiled wheel; not every platform has one).
if importlib.util.find_spec("genz_icp") is not None:
    ESTIMATORS["genz-icp"] = _genz_icp


def estimator_names() -> list[str]:
    return list(ESTIMATORS)


def resolve_estimators(spec: str | None, default: list[str] | None = None) -> list[str]:
    """A comma-separated list of names (or "all"); an unknown name is one line listing the known ones."""
    if spec is None:
        return list(default) if default is not None else estimator_names()
    names = [s.strip() for s in spec.split(",") if s.strip()]
    if names == ["all"]:
        return estimator_names()
    unknown = [n for n in names if n not in ESTIMATORS]
    if unknown or not names:
        raise ConfigError(f"unknown estimator '{(unknown or [spec])[0]}' (available: {', '.join(estimator_names())})")
    return list(dict.fromkeys(names))


def run_adapter(name: str, recording: Recording, base: EstimatorConfig | None = None) -> EstimateRun:
    """Run the estimator called ``name`` on ``recording``; our variants start from ``base`` when given (the
    peers have settings of their own)."""
    if name not in ESTIMATORS:
        raise ConfigError(f"unknown estimator '{name}' (available: {', '.join(estimator_names())})")
    if base is not None and name in OURS_VARIANTS:
        return _ours(name, ours_config(name, base))(recording)
    return ESTIMATORS[name](recording)
