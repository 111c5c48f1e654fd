"""Does the boat stay clear of the world? The dynamics have no contact forces, so a boat pushed onto a quay or
a pile would sail on through it, and every sensor would then sample the inside of a solid: a bag that
describes nothing a boat can see. The run is refused instead.

The test is geometric and needs no closed mesh: points on the rim of the hull's footprint at the still
waterline, at every control step, must stay a margin away from every surface. A boat that crosses a face
comes within the margin of it on the way (at a few centimetres per control step), so it is caught where it
enters; the part it meets is named.
"""

from __future__ import annotations

import numpy as np

from pierlio.core.errors import SimError
from pierlio.sim.closed_loop import Trajectory
from pierlio.sim.params import HullParams
from pierlio.sim.world.mesh import FloatArray
from pierlio.sim.world.scene import World

CONTACT_MARGIN_M = 0.05  # nearer than this to a surface: the hull touches it


def footprint_rim_B(hull: HullParams, per_side: int = 4) -> FloatArray:
    """(m, 3) points on the rectangle of the hull's length and beam, at the waterline, in the body frame."""
    half_l, half_b = hull.length_m / 2.0, hull.beam_m / 2.0
    s = np.linspace(-1.0, 1.0, per_side + 1)[:-1]  # each side's start corner and the points along it
    sides = [
        np.stack([s * half_l, np.full_like(s, -half_b)], axis=1),
        np.stack([np.full_like(s, half_l), s * half_b], axis=1),
        np.stack([-s * half_l, np.full_like(s, half_b)], axis=1),
        np.stack([np.full_like(s, -half_l), -s * half_b], axis=1),
    ]
    xy = np.concatenate(sides)
    return np.column_stack([xy, np.zeros(len(xy))])


def first_contact(world: World, pose_xy_psi: FloatArray, rim_B: FloatArray) -> tuple[int, str] | None:
    """(the index of the pose, the part touched) where the hull's rim (``footprint_rim_B``) first comes within
    ``CONTACT_MARGIN_M`` of the world, for (n, 3) poses [x, y, psi] or one (3,) pose; None when clear."""
    pose = np.asarray(pose_xy_psi, dtype=np.float64).reshape(-1, 3)
    c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
    x = pose[:, 0:1] + c * rim_B[None, :, 0] - s * rim_B[None, :, 1]
    y = pose[:, 1:2] + s * rim_B[None, :, 0] + c * rim_B[None, :, 1]
    points = np.stack([x, y, np.zeros_like(x)], axis=-1).reshape(-1, 3)
    near = np.flatnonzero(world.distance_to_surface(points) < CONTACT_MARGIN_M)
    if near.size == 0:
        return None
    first = int(near[0])
    return first // len(rim_B), world.closest_part(points[first])


def contact_error(part: str, t_s: float, x_m: float, y_m: float) -> SimError:
    """The one message for a hull touching the world."""
    return SimError(
        f"the boat runs into '{part}' at t = {t_s:.1f} s (x {x_m:.1f} m, y {y_m:.1f} m): the simulator has no "
        "contact forces, so the rest of the run would be inside a solid; change the start, the mission, the current "
        "or the duration"
    )


def check_clearance(world: World, trajectory: Trajectory, hull: HullParams) -> None:
    """Raise a SimError naming the time, the place and the part where the hull first touches the world."""
    contact = first_contact(world, trajectory.pose_xy_psi, footprint_rim_B(hull))
    if contact is None:
        return
    step, part = contact
    t_s = (int(trajectory.time_ns[step]) - int(trajectory.time_ns[0])) / 1e9
    x, y, _ = trajectory.pose_xy_psi[step]
    raise contact_error(part, t_s, float(x), float(y))
