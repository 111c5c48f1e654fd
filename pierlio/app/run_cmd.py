"""`pierlio run BAG --out DIR`: the estimator over a recording, its outputs, and a results table."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, cast

import numpy as np
import typer
import yaml
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from pierlio.benchmarks.ate import Alignment, AteResult, MetricsError, ate
from pierlio.benchmarks.gnss_eval import count_rejections, enu_error
from pierlio.core.errors import ConfigError, NavError
from pierlio.core.geodesy import Datum
from pierlio.core.model import load_model
from pierlio.drivers.types import GnssFix
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.outputs import write_json, write_pcd, write_rows_csv, write_tum
from pierlio.lio.run import RunResult, run_estimator, sim_extras
from pierlio.recordings.source import open_recording
from pierlio.recordings.topics import Topics

console = Console()


class AlignmentOption(str, Enum):
    first_pose = "first-pose"
    first_pose_yaw = "first-pose-yaw"
    se3 = "se3"
    none = "none"


def run(
    bag: Annotated[Path, typer.Argument(help="a rosbag2 folder or file (MCAP, sqlite3), a ROS1 .bag")],
    out: Annotated[Path, typer.Option("--out", help="folder for the results (created)")],
    config: Annotated[Path | None, typer.Option(help="estimator config YAML (default: built-in)")] = None,
    gnss: Annotated[bool | None, typer.Option("--gnss/--no-gnss", help="use GNSS factors (default: config)")] = None,
    points_topic: Annotated[str | None, typer.Option(help="PointCloud2 topic")] = None,
    packets_topic: Annotated[str | None, typer.Option(help="VelodyneScan topic")] = None,
    imu_topic: Annotated[str | None, typer.Option(help="IMU topic")] = None,
    gnss_topic: Annotated[str | None, typer.Option(help="NavSatFix topic")] = None,
    truth_topic: Annotated[str | None, typer.Option(help="ground-truth Odometry topic")] = None,
    alignment: Annotated[AlignmentOption, typer.Option(help="ATE alignment")] = AlignmentOption.first_pose,
) -> None:
    """Estimate the trajectory of a recording: trajectory.tum, map.pcd, keyframes.csv, summary.json."""
    cfg = load_model(EstimatorConfig, config) if config is not None else EstimatorConfig()
    if gnss is not None:
        cfg = cfg.model_copy(update={"use_gnss": gnss})
    chosen = {"points": points_topic, "packets": packets_topic, "imu": imu_topic, "gnss": gnss_topic,
              "truth": truth_topic}  # fmt: skip
    topics = Topics(**{k: v for k, v in chosen.items() if v is not None})
    with open_recording(bag, topics) as recording:
        missing = [k for k in ("scan", "imu") if k not in recording.present_kinds]
        if missing:
            found = ", ".join(sorted(t.topic for t in recording.topics_info())) or "none"
            raise ConfigError(f"{bag}: no {' or '.join(missing)} topic (the bag has: {found})")
        with Progress(TextColumn("[bold]estimating"), BarColumn(), TaskProgressColumn(), TimeElapsedColumn(),
                      console=console) as bar:  # fmt: skip
            task = bar.add_task("run", total=1.0)
            result = run_estimator(recording, cfg, progress=lambda share: bar.update(task, completed=share))
        scenario, gnss_truth = sim_extras(recording)
    if len(result.stamps_ns) == 0:
        raise NavError(
            f"{bag}: no pose estimated from {result.stats.scans} scans over {result.duration_s:.1f} s "
            f"(initialization needs {cfg.init.window_s:g} s of sweeps with IMU; dropped: "
            f"{dict(result.stats.scans_dropped) or 'none'}; {result.stats.init_attempts} attempts"
            + (f", the last refused: {result.stats.init_failure})" if result.stats.init_failure else ")")
        )
    summary = write_outputs(result, cfg, out, alignment.value)
    summary.update(gnss_summary(result, scenario, gnss_truth))
    write_json(out / "summary.json", summary)
    _print(summary, out)


def write_outputs(result: RunResult, cfg: EstimatorConfig, out: Path, alignment: str) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    write_tum(out / "trajectory.tum", result.stamps_ns, result.T_L_B)
    write_tum(out / "trajectory_imu.tum", result.imu_stamps_ns, result.imu_T_L_B)
    write_tum(out / "trajectory_frontend.tum", result.frontend_stamps_ns, result.frontend_T_map_B)
    write_pcd(out / "map.pcd", result.map_points)
    write_rows_csv(out / "keyframes.csv", result.records)
    (out / "config.yaml").write_text(yaml.safe_dump(json.loads(cfg.model_dump_json()), sort_keys=False))
    stats = result.stats
    summary: dict[str, Any] = {
        "duration_s": result.duration_s,
        "scans": stats.scans,
        "poses": len(result.stamps_ns),  # trajectory.tum's rows: one per scan placed on the trajectory
        "states": stats.states,  # the smoother's (a state every state_interval_s, and every keyframe)
        "keyframes": stats.keyframes,
        "processing_s": stats.processing_s,
        "wall_s": result.wall_s,
        "realtime_factor": result.realtime_factor,
        "gnss_enabled": cfg.use_gnss,
        "gnss_fixes_used": stats.gnss_used,
        "gnss_fixes_rejected": sum(stats.gnss_rejected.values()),
        "gnss_rejections": dict(stats.gnss_rejected),
        "loop_closures": stats.loop_closures,
        "lidar_factors_rejected": stats.lidar_rejected,
        "scans_dropped": dict(stats.scans_dropped),
        "recoveries": stats.recoveries,
        "smoother_errors": stats.smoother_errors,
        "ahrs_factors": stats.ahrs_factors,
        "ahrs_skipped": dict(stats.ahrs_skipped),
        "extrinsics": result.extrinsics.source,
        "T_ENU_L": None if result.T_ENU_L is None else np.asarray(result.T_ENU_L).tolist(),
    }
    if len(result.truth_stamps_ns) >= 2 and len(result.stamps_ns) >= 2:
        chosen = cast(Alignment, alignment)
        try:
            error: AteResult = ate(result.stamps_ns, result.T_L_B, result.truth_stamps_ns, result.truth_T, chosen)
            summary.update({"ate_rmse_m": error.rmse_m, "ate_alignment": alignment, "ate": error.as_dict(),
                            "end_error_percent": 100 * error.end_error_m / max(error.path_length_m, 1e-9)})  # fmt: skip
        except MetricsError as err:
            summary["ate_error"] = str(err)
        # The front end's own chain under the same alignment: what the back end adds over it (or costs).
        try:
            front = ate(result.frontend_stamps_ns, result.frontend_T_map_B, result.truth_stamps_ns, result.truth_T,
                        chosen)  # fmt: skip
            summary["frontend_ate_rmse_m"] = front.rmse_m
        except MetricsError as err:
            summary["frontend_ate_error"] = str(err)
    write_json(out / "summary.json", summary)
    return summary


def gnss_summary(result: RunResult, scenario: dict[str, Any] | None, gnss_truth: dict[int, GnssFix]) -> dict[str, Any]:
    """For simulated bags: ENU error without alignment (when GNSS aligned L) and corrupted-fix rejection."""
    out: dict[str, Any] = {}
    if gnss_truth and result.gnss_decisions:
        counts = count_rejections([(fix, used) for fix, used, _ in result.gnss_decisions], gnss_truth)
        out["gnss_corruption"] = counts.as_dict()
    gnss_cfg = (scenario or {}).get("gnss")
    if (
        result.T_ENU_L is not None
        and isinstance(result.datum, Datum)
        and isinstance(gnss_cfg, dict)
        and len(result.truth_stamps_ns) >= 2
    ):
        truth_datum = Datum(gnss_cfg["datum_lat_deg"], gnss_cfg["datum_lon_deg"], gnss_cfg["datum_h_m"])
        error = enu_error(result.stamps_ns, result.T_L_B, result.T_ENU_L, result.datum, result.truth_stamps_ns,
                          result.truth_T, truth_datum)  # fmt: skip
        out["ate_enu_no_alignment_m"] = error.rmse_m
        out["ate_enu"] = error.as_dict()
    return out


def _print(summary: dict[str, Any], out: Path) -> None:
    table = Table(title="pierlio run")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key in ("duration_s", "scans", "poses", "states", "keyframes", "processing_s", "realtime_factor",
                "gnss_fixes_used", "gnss_fixes_rejected", "loop_closures", "lidar_factors_rejected", "ate_rmse_m",
                "end_error_percent", "frontend_ate_rmse_m", "ate_enu_no_alignment_m"):  # fmt: skip
        if key in summary:
            value = summary[key]
            table.add_row(key, f"{value:.3f}" if isinstance(value, float) else str(value))
    console.print(table)
    if "gnss_corruption" in summary:
        c = summary["gnss_corruption"]
        console.print(f"corrupted fixes rejected: {c['corrupted_rejected']} of {c['corrupted']}; "
                      f"good fixes used: {c['good_used']} of {c['good']}")  # fmt: skip
    console.print(
        f"wrote {out}/trajectory.tum, trajectory_imu.tum, trajectory_frontend.tum, map.pcd, keyframes.csv, "
        "summary.json, config.yaml"
    )
