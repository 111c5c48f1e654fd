"""Writing an estimator run to disk: TUM trajectories, the map as PCD, per-keyframe CSV, a summary JSON.

TUM lines are ``t x y z qx qy qz qw`` with t in seconds (nine decimals: the stamps stay exact to the
nanosecond) and the quaternion in xyzw order, as evo and the TUM tools read them.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from pierlio.core.errors import PierlioError

FloatArray = npt.NDArray[np.float64]


class OutputError(PierlioError):
    """A result could not be written."""


def write_tum(path: Path, time_ns: npt.NDArray[np.int64], T: FloatArray) -> None:
    """One pose per line; an empty trajectory writes an empty file (a run may produce no pose)."""
    lines = []
    if len(time_ns):
        xyzw = Rotation.from_matrix(np.asarray(T)[:, :3, :3]).as_quat()
        for stamp, pose, q in zip(np.asarray(time_ns).tolist(), T, xyzw, strict=True):
            sec, nsec = divmod(int(stamp), 1_000_000_000)
            x, y, z = pose[:3, 3]
            lines.append(f"{sec}.{nsec:09d} {x:.6f} {y:.6f} {z:.6f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n")
    _write_text(path, "".join(lines))


def read_tum(path: Path) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """Stamps (ns) and poses (n, 4, 4) of a TUM file; a malformed line is an error naming it."""
    stamps, poses = [], []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split()
        try:
            sec, _, frac = parts[0].partition(".")
            stamps.append(int(sec) * 1_000_000_000 + int((frac + "000000000")[:9]))
            x, y, z, qx, qy, qz, qw = (float(v) for v in parts[1:8])
        except (ValueError, IndexError) as err:
            raise OutputError(f"{path}:{number}: not a TUM pose line") from err
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()
        T[:3, 3] = x, y, z
        poses.append(T)
    return np.array(stamps, dtype=np.int64), np.array(poses).reshape(-1, 4, 4)


def write_pcd(path: Path, points: FloatArray) -> None:
    """The map as an ASCII-free binary PCD (open3d writes it; every point cloud tool reads it)."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64).reshape(-1, 3)))
    path.parent.mkdir(parents=True, exist_ok=True)
    if not o3d.io.write_point_cloud(path, cloud, write_ascii=False):
        raise OutputError(f"{path}: open3d could not write the map")


def write_rows_csv(path: Path, rows: Iterable[Any]) -> None:
    """Dataclass rows as CSV with a header from the first row's fields."""
    items = list(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        if not items:
            return
        if not is_dataclass(items[0]):
            raise OutputError(f"{path}: rows must be dataclasses")
        names = [f.name for f in fields(items[0])]
        writer = csv.writer(handle)
        writer.writerow(names)
        for item in items:
            writer.writerow([_cell(getattr(item, name)) for name in names])


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    _write_text(path, json.dumps(_jsonable(data), indent=2, sort_keys=True) + "\n")


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return f"{value:.6f}" if abs(value) >= 1e5 else f"{value:.6g}"  # stamps keep their microseconds
    return value


def _jsonable(value: Any) -> Any:
    if is_dataclass(value) and not isinstance(value, type):
        return _jsonable(asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_text(path: Path, text: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as err:
        raise OutputError(f"{path}: cannot write: {err.strerror or err}") from err
