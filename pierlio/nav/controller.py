"""One controller step: pose, velocity and body rates in; four thruster forces out.

The paper's path follower (eq. 21-23) and sway suppression (eq. 6-8) with its two switches, made robust
where the paper is silent: the guidance force is capped; an optional world-frame integral (K_I, 0 turns it
off) removes the steady offset that a wave drift force or a current leaves under pure PD, which would
otherwise keep the boat short of a corner for ever; yaw-rate damping steadies the heading loop; waypoints
switch when reached; the allocation respects the T200 limits without changing the command's direction.
While following a path, an optional disturbance observer (``observer.gain``, 0 turns it off) cancels the
external horizontal force it estimates, wave force included (see ``observer.py`` and docs/path-following.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pierlio.nav.allocation import Allocator
from pierlio.nav.geometry import FloatArray, rot2, wrap_angle
from pierlio.nav.mission import Mission
from pierlio.nav.observer import DisturbanceObserver
from pierlio.nav.params import ControllerGains
from pierlio.nav.path_follow import Case, direction, segment_geometry
from pierlio.nav.sway import suppress_sway

STALL_SPEED_M_S = 0.1


@dataclass(frozen=True)
class Switches:
    """The two things the paper's Table II toggles."""

    sway_suppression: bool
    path_following: bool


@dataclass(frozen=True)
class ControlOutput:
    """What one step decided (world-frame d, body-frame forces, thruster forces)."""

    d_m: FloatArray
    case: Case | None
    f_R_cmd: FloatArray
    f_R: FloatArray
    forces_n: FloatArray
    scale: float
    segment: int
    done: bool
    compensation_B_n: FloatArray = field(default_factory=lambda: np.zeros(2))


@dataclass
class MissionState:
    """Progress along the mission: which segment is active and the cross-track integral."""

    segment: int = 0
    integral_xy_m_s: FloatArray = field(default_factory=lambda: np.zeros(2))
    heading_ref_rad: float | None = None
    reached_ns: list[int] = field(default_factory=list)


class Controller:
    """The paper's controller, one ``step`` per control period, in the start frame S."""

    def __init__(self, gains: ControllerGains, allocator: Allocator, mission: Mission, switches: Switches) -> None:
        self.gains = gains
        self.allocator = allocator
        self.points = mission.points()
        self.heading_mode = mission.heading
        self.switches = switches
        self.state = MissionState()
        # Heading straight for the corner (Table II's 1-x and 2-x) is the paper's baseline and stays its law;
        # holding a path against a push is the path follower's job, so the observer belongs to it.
        use_observer = switches.path_following and gains.observer.gain > 0
        self.observer = DisturbanceObserver(gains.observer) if use_observer else None

    @property
    def done(self) -> bool:
        return self.state.segment >= len(self.points) - 1

    def step(
        self,
        stamp_ns: int,
        pose_S: npt.ArrayLike,
        vel_S: npt.ArrayLike,
        body_rates: npt.ArrayLike,
        dt_s: float,
    ) -> ControlOutput:
        """pose_S = [x, y, theta] and vel_S = [vx, vy] in S; body_rates = [w_r, w_p, w_y] from the IMU."""
        x, y, theta = np.asarray(pose_S, dtype=np.float64)
        p_R, v = np.array([x, y]), np.asarray(vel_S, dtype=np.float64)
        if self.state.heading_ref_rad is None:
            self.state.heading_ref_rad = float(theta)
        self._advance(stamp_ns, p_R)
        case: Case | None = Case.TO_END
        if self.done:
            d = self.points[-1] - p_R
        else:
            d, case = self._guidance(p_R, v, dt_s)
        R_T = rot2(theta).T
        f_xy = R_T @ (self.gains.K_P * d + self.gains.K_I * self.state.integral_xy_m_s - self.gains.K_D * v)
        norm = float(np.hypot(*f_xy))
        if norm > self.gains.max_force_n:
            f_xy *= self.gains.max_force_n / norm
        w_y = float(np.asarray(body_rates, dtype=np.float64)[2])
        comp = np.zeros(2)
        if self.observer is not None:
            self.observer.update(v, float(theta), w_y, dt_s)
            comp = self.observer.compensation_B_n(float(theta), self._along_line(case))
            f_xy = f_xy + comp
        m_z = self.gains.K_theta * wrap_angle(self._heading_target() - theta) - self.gains.K_theta_d * w_y
        f_R_cmd = np.array([f_xy[0], f_xy[1], m_z])
        f_R = suppress_sway(f_R_cmd, body_rates, self.gains) if self.switches.sway_suppression else f_R_cmd
        alloc = self.allocator.allocate(f_R)
        if self.observer is not None:
            self.observer.applied(self.allocator.A @ alloc.forces_n)
        return ControlOutput(d, case, f_R_cmd, f_R, alloc.forces_n, alloc.scale, self.state.segment, self.done, comp)

    def _advance(self, stamp_ns: int, p_R: FloatArray) -> None:
        # A waypoint is reached inside the reach radius, or inside the correction circle once past its end.
        while not self.done:
            p1, p2 = self.points[self.state.segment], self.points[self.state.segment + 1]
            g = segment_geometry(p_R, p1, p2)
            dist = float(np.hypot(*g.d2))
            past_end = dist < self.gains.circle_radius_m and g.n > g.length_m
            if dist > self.gains.reach_radius_m and not past_end:
                return
            self.state.segment += 1
            self.state.reached_ns.append(stamp_ns)

    def _guidance(self, p_R: FloatArray, v: FloatArray, dt_s: float) -> tuple[FloatArray, Case | None]:
        p1, p2 = self.points[self.state.segment], self.points[self.state.segment + 1]
        r = self.gains.circle_radius_m
        if not self.switches.path_following:
            # Cases 1-x and 2-x of Table II: head straight for the next corner.
            d = p2 - p_R
            self._integrate(d if self._stalled_near(d, v) else np.zeros(2), dt_s)
            return d, None
        d, case = direction(p_R, p1, p2, r)
        if case in (Case.ALONG_LINE, Case.TO_LINE):
            g = segment_geometry(p_R, p1, p2)
            left = np.array([-g.u[1], g.u[0]])
            self._integrate(float(g.d0 @ left) * left, dt_s)  # cross-track only: never fight progress
        elif case is Case.TO_END and self._stalled_near(d, v):
            self._integrate(d, dt_s)
        return d, case

    def _along_line(self, case: Case | None) -> FloatArray | None:
        """The active segment's direction while on its line (k2, d0 cases), else None."""
        if self.done or case not in (Case.ALONG_LINE, Case.TO_LINE):
            return None
        seg = self.points[self.state.segment + 1] - self.points[self.state.segment]
        return np.asarray(seg / np.hypot(*seg), dtype=np.float64)

    def _stalled_near(self, d: FloatArray, v: FloatArray) -> bool:
        # Integrating the whole error while still approaching would wind up and overshoot the corner; only a
        # boat held short of its waypoint (by drift or current) needs the integral to get there.
        return bool(np.hypot(*d) < self.gains.circle_radius_m and np.hypot(*v) < STALL_SPEED_M_S)

    def _integrate(self, error_m: FloatArray, dt_s: float) -> None:
        # A world-frame integral is an estimate of the steady push (wave drift, current, wind), which does
        # not turn with the path, so it is kept across segments and bounded against wind-up.
        if self.gains.K_I <= 0:
            return
        acc = self.state.integral_xy_m_s + error_m * dt_s
        norm = float(np.hypot(*acc))
        limit = self.gains.integral_limit_m_s
        self.state.integral_xy_m_s = acc * (limit / norm) if norm > limit else acc

    def _heading_target(self) -> float:
        assert self.state.heading_ref_rad is not None
        if self.heading_mode == "hold" or self.done:
            return self.state.heading_ref_rad
        p1, p2 = self.points[self.state.segment], self.points[self.state.segment + 1]
        return math.atan2(p2[1] - p1[1], p2[0] - p1[0])
