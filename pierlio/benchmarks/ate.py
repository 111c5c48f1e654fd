"""Trajectory error against ground truth, through evo (design section 6: ATE with its alignment named).

The truth is interpolated at the estimate's stamps (linear in position, slerp in rotation) rather than
associated by nearest stamp, so a 10 Hz estimate against 100 Hz truth carries no up-to-5 ms timing error.

Alignments: ``none``; ``first-pose`` (the estimate's first pose put on the truth's, all six degrees of
freedom, as the issue's bounds are stated); ``first-pose-yaw`` (only its position and heading: the four
degrees of freedom a gravity-aware estimator cannot observe, as VIO evaluations align "posyaw"); ``se3``
(Umeyama over the whole trajectory). With ``first-pose`` a small tilt error of the first pose alone turns
into a height error growing with the distance travelled (0.2 deg over 15 m: 0.05 m), although every later
pose may be right; ``first-pose-yaw`` keeps that tilt error out and every later one in.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from evo.core import metrics
from evo.core.geometry import GeometryException
from evo.core.trajectory import PoseTrajectory3D
from scipy.spatial.transform import Rotation, Slerp

from pierlio.core.errors import PierlioError

Alignment = Literal["none", "first-pose", "first-pose-yaw", "se3"]
FloatArray = npt.NDArray[np.float64]


class MetricsError(PierlioError):
    """The trajectories cannot be compared (no overlap, too few poses)."""


@dataclass(frozen=True)
class AteResult:
    alignment: Alignment
    poses: int
    rmse_m: float
    mean_m: float
    max_m: float
    end_error_m: float  # after the same alignment
    path_length_m: float  # of the truth over the compared span

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def _position_and_heading(T: FloatArray) -> FloatArray:
    """(4, 4) the pose's position and the heading of its x axis, with no roll or pitch."""
    heading = float(np.arctan2(T[1, 0], T[0, 0]))
    out = np.eye(4)
    out[:2, :2] = [[np.cos(heading), -np.sin(heading)], [np.sin(heading), np.cos(heading)]]
    out[:3, 3] = T[:3, 3]
    return out


def interpolate_poses(
    time_ns: npt.NDArray[np.int64], ref_time_ns: npt.NDArray[np.int64], ref_T: FloatArray
) -> FloatArray:
    """(n, 4, 4) the reference poses at ``time_ns`` (which must lie inside the reference's span)."""
    t = (np.asarray(time_ns) - ref_time_ns[0]) / 1e9
    tr = (ref_time_ns - ref_time_ns[0]) / 1e9
    out = np.tile(np.eye(4), (t.size, 1, 1))
    for axis in range(3):
        out[:, axis, 3] = np.interp(t, tr, ref_T[:, axis, 3])
    out[:, :3, :3] = Slerp(tr, Rotation.from_matrix(ref_T[:, :3, :3]))(t).as_matrix()
    return out


def ate(
    est_time_ns: npt.NDArray[np.int64],
    est_T: FloatArray,
    ref_time_ns: npt.NDArray[np.int64],
    ref_T: FloatArray,
    alignment: Alignment = "first-pose",
) -> AteResult:
    """Absolute trajectory error of the estimate's positions over the span both trajectories cover."""
    est_time_ns, ref_time_ns = np.asarray(est_time_ns, np.int64), np.asarray(ref_time_ns, np.int64)
    order = np.argsort(ref_time_ns, kind="stable")
    ref_time_ns, ref_T = ref_time_ns[order], np.asarray(ref_T)[order]
    inside = (est_time_ns >= ref_time_ns[0]) & (est_time_ns <= ref_time_ns[-1])
    if inside.sum() < 2:
        raise MetricsError("the estimate and the ground truth do not overlap in time")
    stamps, est = est_time_ns[inside], np.asarray(est_T)[inside]
    ref = interpolate_poses(stamps, ref_time_ns, ref_T)
    seconds = stamps / 1e9
    traj_ref = PoseTrajectory3D(poses_se3=list(ref), timestamps=seconds)
    traj_est = PoseTrajectory3D(poses_se3=list(est), timestamps=seconds)
    if alignment == "first-pose":
        traj_est.align_origin(traj_ref)
    elif alignment == "first-pose-yaw":
        traj_est.transform(_position_and_heading(ref[0]) @ np.linalg.inv(_position_and_heading(est[0])))
    elif alignment == "se3":
        try:
            traj_est.align(traj_ref, correct_scale=False)
        except GeometryException as err:  # a straight line leaves the rotation about it undetermined
            raise MetricsError(f"SE(3) alignment is not possible on this trajectory: {err}") from err
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    stats = ape.get_all_statistics()
    end = float(np.linalg.norm(traj_est.positions_xyz[-1] - traj_ref.positions_xyz[-1]))
    return AteResult(
        alignment=alignment,
        poses=int(stamps.size),
        rmse_m=float(stats["rmse"]),
        mean_m=float(stats["mean"]),
        max_m=float(stats["max"]),
        end_error_m=end,
        path_length_m=float(traj_ref.path_length),
    )
