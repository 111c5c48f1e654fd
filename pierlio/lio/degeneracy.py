"""How well a registration constrains each direction of the pose, from its point-to-plane correspondences.

Information: H = share * sum_i w_i J_i^T J_i / sigma^2 with the rows J_i = [(p_i x n_i)^T, n_i^T] of
``planes`` (xi = [omega, t], gtsam Pose3 tangent order, body frame). ``share`` accounts for residuals not
being independent (the map, the deskew and the voxelization move neighbouring points together).

Degeneracy is decided by localizability, not by eigenvalue ratios. Eigenvalues mix units (rotation is
worth more the farther the points) and the normals' own noise (a PCA normal of 8 neighbours tilts by a few
degrees) gives every direction a small but confident-looking information, so a long wall never looks
exactly degenerate. Instead, for the principal directions d of the translation block H_tt and of the
rotation block H_rr, count the correspondences that really act along d: the weighted sum of |c_i . d|
over the points whose |c_i . d| exceeds ``alignment_min`` (c_i = n_i for translation, the unit moment
(p_i x n_i) / |p_i x n_i| for rotation). A direction with fewer such points than ``min_localizability``,
or than ``min_localizability_share`` of all the matches, is degenerate (the idea of X-ICP, Tuna et al. 2023).

A horizontal translation (within 15 deg of the body's horizontal plane) needs only
``min_localizability_horizontal`` aligned points: beside a quay wall the few fenders and bollards are the
only thing that sees along it, and that weak but real information is worth keeping. Discarding it (a bar of 5
there, as for the other directions) let the drift along the wall build into the map unseen: in calm open
water the estimator could not initialize at all (kiss-icp: 0.33 m ATE on the same bag; with the lower bar
0.067 m), and on another run the first scan that passed the bar moved the pose 0.18 m with a 2 cm sigma and
the run diverged (0.064 m with the lower bar). Heave and rotation keep the higher bar, and so does a
translation axis that leans toward the vertical (under the deck the weakest one mixes heave and sway: at
45 deg instead of 15 the filtered, live estimate drifted 0.7 m in height that only smoothing removed).
Measured on nine simulated runs (calm, 15 and 30 cm waves; quay and pier): the lower bar turned the calm
open-sea run from no pose into 0.067 m and one divergence into 0.064 m, and cost 0.02-0.07 m ATE on four
others (worst 0.015 -> 0.086 m): a trade for never losing the along-wall direction.

The covariance for a graph factor gives a degenerate direction exactly the weak floor information
(sigma ``max_sigma_m``) and every other direction at least it, so the graph is never singular and never
trusts the scan where its planes saw nothing (``keep_prior_along_degenerate``: off, the report is only
reported). Eigenvalues, the condition number and the floor are taken in scaled coordinates
u = [lever * omega, t] (metres; ``lever`` the matched points' median range).

Along a degenerate horizontal translation (``degenerate_pose: registration``) the pose stays where
kiss-icp's point-to-point ICP put it, with the weak floor of ``max_sigma_m`` 0.3 m; along every other
degenerate direction (heave, rotations) it keeps the IMU's prediction. Too few planes see along a quay wall,
but ICP's points on the fenders' edges and the bollards do; with the prediction kept there (and a 2 m
floor, as before) the graph had no along-wall information at all, and an along-wall velocity wrong from the
start (the initialization cannot see it either) ran on, fed by a pitch error that nothing observes either.
Measured on six calm open-sea runs beside the quay (seeds 3-7 for 45 s, seed 9 for 74 s; a state every
0.2 s): with the prediction 0.07-17.7 m ATE (3.1, 8.2, 17.7, 0.09, 10.5, 0.07), with ICP's answer
0.58-1.7 m (1.1, 0.58, 1.5, 1.0, 1.7, 0.76), and 0.44-1.52 m once the deskew moved to 5 ms knots
(0.60, 0.67, 1.04, 0.95, 1.52, 0.44): bounded, yet worse than kiss-icp itself (0.23-0.45 m). On five bags
in waves or under the pier: 0.034-0.051 m against 0.036-0.051 m with the prediction (0.036-0.057 m with
the knots).
Keeping ICP's answer in heave and rotation too (under the deck the weakest direction mixes heave and sway)
took the IMU-predicted registration chain in waves 0.31 m off instead of under 0.1.

That 0.3 m floor threw ICP's along-wall answer away: a boat that starts moving along the wall cannot learn
its speed there from anything else (the IMU sees no acceleration in calm water), and the velocity error the
initialization leaves (the boat registered at 60 % of its speed in the first seconds) stayed. ICP's answer
along the wall gets its own sigma, ``max_sigma_horizontal_m`` (0.03 m, a good point match's): on a map fed
at ``frame_voxel_share`` 0.2 the fenders and bollards pin it to centimetres per scan. On 18 calm runs beside
the quay (seeds 3-7, 9 and 12-21) the mean ATE went from 0.22 m to 0.085 (worst 0.76 -> 0.135; kiss-icp
0.31, worst 0.45); sigma 0.015 gave 0.26, 0.02 0.14, 0.05 and 0.08 0.125; on six held-out runs (other
seeds, starts and headings, away from the wall and toward it) 5 of 6 came out below kiss-icp (0.05-0.17 m
against 0.27-1.69), the sixth 0.21 against 0.06 (heading straight at the wall). On a map fed at 0.5 a tight
sigma was worse (0.05: 0.77 m mean over eight of the calm runs): there ICP's answer along the wall is off.
It is only for the registration's answer, and only along a wall (one horizontal direction free, the other
pinned): under ``degenerate_pose: prediction`` the pose along the wall is the IMU's, which must not come back
as a measurement, and with both horizontal directions free (a floor, a deck, the first scan) ICP's answer is
its guess.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field

from pierlio.core.model import StrictModel
from pierlio.lio import fixed_size, kernels, so3
from pierlio.lio.planes import PlaneMatches, PlaneParams

FloatArray = npt.NDArray[np.float64]


class DegeneracyParams(StrictModel):
    planes: PlaneParams = PlaneParams()
    share: float = Field(0.5, gt=0.0, le=1.0)  # the independent share of the correspondences
    alignment_min: float = Field(0.2, gt=0.0, lt=1.0)  # |c . d| below this does not constrain d
    min_localizability: float = Field(5.0, ge=0.0)  # aligned points (weighted) a direction needs...
    min_localizability_share: float = Field(0.01, ge=0.0, lt=1.0)  # ...and this share of all the matches
    # A horizontal translation needs fewer: see the module's docstring.
    min_localizability_horizontal: float = Field(1.0, ge=0.0)
    max_sigma_m: float = Field(0.3, gt=0.0)  # the sigma of a degenerate direction (in u: metres)...
    # ...except a horizontal translation where the pose is ICP's answer (see the module's docstring)
    max_sigma_horizontal_m: float = Field(0.03, gt=0.0)
    keep_prior_along_degenerate: bool = True  # act on the report (see the module's docstring)
    # Along a degenerate horizontal translation the pose is point-to-point ICP's answer, or the IMU's
    # prediction; along every other degenerate direction it is the prediction (see the module's docstring).
    degenerate_pose: Literal["registration", "prediction"] = "registration"


@dataclass(frozen=True, slots=True)
class DegeneracyReport:
    """Per-scan conditioning. Directions are unit 6-vectors in xi = [omega, t]; eigenvalues in u (1/m^2)."""

    information: FloatArray  # (6, 6) H in xi
    eigenvalues: FloatArray  # (6,) of H in u, ascending
    lever_m: float
    directions: FloatArray  # (6, 6) columns: the rotation block's then the translation block's principal axes
    localizability: FloatArray  # (6,) aligned points per direction
    degenerate_mask: npt.NDArray[np.bool_]  # (6,)

    @property
    def degenerate(self) -> bool:
        return bool(self.degenerate_mask.any())

    @property
    def degenerate_count(self) -> int:
        return int(self.degenerate_mask.sum())

    @property
    def degenerate_directions(self) -> FloatArray:
        """(6, k) the degenerate directions, orthonormal."""
        return np.asarray(self.directions[:, self.degenerate_mask], dtype=np.float64)

    @property
    def min_eigenvalue(self) -> float:
        return float(self.eigenvalues[0])

    @property
    def max_eigenvalue(self) -> float:
        return float(self.eigenvalues[-1])

    @property
    def condition_number(self) -> float:
        return self.max_eigenvalue / self.min_eigenvalue if self.min_eigenvalue > 0 else float("inf")

    @property
    def min_localizability(self) -> float:
        return float(self.localizability.min())

    @property
    def weakest_direction(self) -> FloatArray:
        """(6,) the least localizable direction, sign fixed so its largest entry is positive."""
        v = self.directions[:, int(np.argmin(self.localizability))]
        return np.asarray(v if v[int(np.argmax(np.abs(v)))] >= 0 else -v, dtype=np.float64)

    def scaling(self) -> FloatArray:
        """(6,) S with xi = S * u."""
        return np.array([1.0 / self.lever_m] * 3 + [1.0] * 3)


_HORIZONTAL_COS = 0.25  # a translation axis within 15 deg of the body's horizontal plane


def information_matrix(matches: PlaneMatches, params: DegeneracyParams) -> FloatArray:
    """(6, 6) H in the xi = [omega, t] order, body frame, as a gtsam Pose3 noise model wants it."""
    return np.asarray(params.share * matches.hessian_w / params.planes.point_sigma_m**2, dtype=np.float64)


def analyse(matches: PlaneMatches, params: DegeneracyParams) -> DegeneracyReport:
    """The information, its scaled eigenvalues, and the localizability of each principal direction."""
    H = information_matrix(matches, params)
    lever = matches.lever_m
    S = np.array([1.0 / lever] * 3 + [1.0] * 3)
    evals = np.maximum(fixed_size.eigvalsh(H * S[:, None] * S[None, :]), 0.0)
    directions = np.zeros((6, 6))
    directions[:3, :3] = fixed_size.eigh(H[:3, :3])[1]
    directions[3:, 3:] = fixed_size.eigh(H[3:, 3:])[1]
    localizability = kernels.localizability(
        matches.points_B, matches.normal_L, matches.R_L_B, matches.weight, np.ascontiguousarray(directions[:3, :3]),
        np.ascontiguousarray(directions[3:, 3:]), params.alignment_min,
    )  # fmt: skip
    share_bar = params.min_localizability_share * float(matches.weight.sum())
    needed = np.full(6, max(params.min_localizability, share_bar))
    needed[3:][_horizontal_translations(directions)] = max(params.min_localizability_horizontal, share_bar)
    mask = localizability < needed
    return DegeneracyReport(H, evals, lever, directions, localizability, mask)


def acting(report: DegeneracyReport, params: DegeneracyParams) -> DegeneracyReport:
    """The report the registration and the factor act on: as found, or with no direction treated as
    degenerate when the parameters say not to act on degeneracy."""
    if params.keep_prior_along_degenerate or not report.degenerate:
        return report
    return replace(report, degenerate_mask=np.zeros(6, dtype=bool))


def except_horizontal(report: DegeneracyReport) -> DegeneracyReport:
    """The report with its degenerate horizontal translations (within 15 deg of the body's horizontal plane)
    no longer flagged: the rest (heave, rotations) as found."""
    horizontal = np.zeros(6, dtype=bool)
    horizontal[3:] = _horizontal_translations(report.directions)
    return replace(report, degenerate_mask=report.degenerate_mask & ~horizontal)


def _horizontal_translations(directions: FloatArray) -> npt.NDArray[np.bool_]:
    """(3,) which of the translation block's principal axes lie mostly across body z."""
    return np.asarray(np.abs(directions[5, 3:]) < _HORIZONTAL_COS, dtype=bool)


def covariance(report: DegeneracyReport, params: DegeneracyParams) -> FloatArray:
    """(6, 6) the factor covariance in xi: degenerate directions at the floor information (the one free
    horizontal translation along a wall, where the pose is ICP's answer, at ``max_sigma_horizontal_m``), every
    other eigenvalue (in u) raised to at least the floor."""
    floor = 1.0 / params.max_sigma_m**2
    S = report.scaling()
    H_u = report.information * S[:, None] * S[None, :]
    D = report.degenerate_directions  # block-pure, so the same unit vectors in u
    P = np.eye(6) - D @ D.T
    floors = np.full(D.shape[1], floor)
    horizontal = np.zeros(6, dtype=bool)
    horizontal[3:] = _horizontal_translations(report.directions)
    # ICP's answer is a measurement along a wall: one horizontal direction free, the other pinned. With both
    # free (a floor, a deck, nothing at all) ICP had nothing to slide against, and its answer is the guess.
    if params.degenerate_pose == "registration" and np.count_nonzero(horizontal & report.degenerate_mask) == 1:
        floors[horizontal[report.degenerate_mask]] = 1.0 / params.max_sigma_horizontal_m**2
    H_u = P @ H_u @ P + (D * floors[None, :]) @ D.T
    evals, V = fixed_size.eigh((H_u + H_u.T) / 2)
    cov_u = (V / np.maximum(evals, floor)[None, :]) @ V.T
    return np.asarray(cov_u * S[:, None] * S[None, :], dtype=np.float64)


def subspace_step(matches: PlaneMatches, report: DegeneracyReport) -> FloatArray:
    """(6,) the Gauss-Newton update xi of the point-to-plane residuals, confined to the directions the
    report found localizable (along a degenerate direction the pose keeps its prior value)."""
    if len(matches) == 0 or report.degenerate_count == 6:
        return np.zeros(6)
    S = report.scaling()
    # The normal equations in u (xi = S u), confined to the localizable subspace's basis B when there is one.
    H_z = matches.hessian_w * S[:, None] * S[None, :]
    g_z = S * matches.gradient_w
    B = None
    if report.degenerate:
        D = report.degenerate_directions
        evals, V = fixed_size.eigh(np.eye(6) - D @ D.T)
        B = V[:, evals > 0.5]  # orthonormal basis of the localizable subspace
        H_z, g_z = B.T @ H_z @ B, B.T @ g_z
    h = fixed_size.eigvalsh(H_z)  # symmetric: its condition number from the eigenvalues, not an SVD
    if not h[0] > h[-1] * 1e-12:
        return np.zeros(6)
    step_z = np.linalg.solve(H_z, -g_z)
    return np.asarray(S * (step_z if B is None else B @ step_z), dtype=np.float64)


def keep_prior_along(report: DegeneracyReport, T_L_B: FloatArray, T_L_B_prior: FloatArray) -> FloatArray:
    """(4, 4) T_L_B with its component along the degenerate directions replaced by the prior's."""
    if not report.degenerate:
        return T_L_B
    D = report.degenerate_directions
    delta = so3.log_se3(so3.inverse(T_L_B) @ T_L_B_prior)
    return np.asarray(T_L_B @ so3.exp_se3(D @ (D.T @ delta)), dtype=np.float64)
