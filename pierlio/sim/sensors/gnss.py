"""A simulated ZED-F9P class RTK receiver: fixes whose quality follows the antenna's view of the sky.

The lead computes the antenna's sky visibility from the world model (1 = open sky, < ~0.35 under the
deck). That visibility picks an environment per epoch, and a seeded, time-correlated state machine turns
it into what the receiver does (design section 5):
- open sky: RTK fixed (cm), but only after a re-convergence of 5-15 s in float once the sky opens again;
- partial sky (near structures): float or single, alternating with dwell times;
- blocked (under the deck): either no fix at all or a corrupted fix, alternating with dwell times; a
  corrupted fix is off by a multipath jump of metres that persists for a few seconds and then changes
  abruptly, while the receiver claims modest accuracy (hAcc 0.5-2 m, single/DGNSS/float, few satellites).
Honest solutions carry time-correlated (Gauss-Markov) errors of the configured per-axis sigma; their
reported hAcc is the 2-D RMS (sqrt 2 sigma_h) and vAcc is sigma_v. Every epoch, including a no-fix one
(fixType 0, the last position held, as a receiver does), also comes out as the UBX bytes a receiver sends.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydantic import Field, field_validator, model_validator

from pierlio.core.errors import SimError
from pierlio.core.geodesy import Datum, enu_to_geodetic
from pierlio.core.model import StrictModel
from pierlio.core.timebase import NS_PER_S
from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.drivers.ubx.decode import accuracy_covariance_enu
from pierlio.drivers.ubx.synth import SolutionTruth, epoch_burst
from pierlio.sim.motion import BodyMotion
from pierlio.sim.sensors.allan import GaussMarkov

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
Range = tuple[float, float]
# The messages synth can build, at the boat receiver's default rates (solutions per message).
UBX_MESSAGES = {"NAV-PVT": 1, "NAV-HPPOSLLH": 1, "NAV-COV": 1, "NAV-SAT": 5, "NAV-EOE": 1}
# u-blox flags per reported quality: fixType, carrSoln, diffSoln, gnssFixOk.
_UBX_FLAGS = {
    FixQuality.NO_FIX: (0, 0, False, False), FixQuality.SINGLE: (3, 0, False, True),
    FixQuality.DGNSS: (3, 0, True, True), FixQuality.RTK_FLOAT: (3, 1, True, True),
    FixQuality.RTK_FIXED: (3, 2, True, True),
}  # fmt: skip
_CORRUPTED_QUALITIES = (FixQuality.SINGLE, FixQuality.DGNSS, FixQuality.RTK_FLOAT)


def _ordered(value: Range) -> Range:
    if not 0.0 <= value[0] <= value[1]:
        raise ValueError(f"must be (low, high) with 0 <= low <= high, got {value}")
    return value


class GnssSpec(StrictModel):
    """The receiver, its antenna on the boat, the datum of the world frame, and its behaviour by sky view.

    Sigmas are 1-sigma per axis of the true error (horizontal: each of east and north)."""

    rate_hz: float = Field(5.0, ge=1.0, le=20.0)
    antenna_p_B_m: tuple[float, float, float] = (-0.2, 0.0, 0.8)
    datum_lat_deg: float = Field(35.1, ge=-90.0, le=90.0)
    datum_lon_deg: float = Field(129.04, ge=-180.0, le=180.0)
    datum_h_m: float = 30.0  # ellipsoidal
    open_sky_visibility: float = Field(0.7, gt=0.0, le=1.0)  # at or above: open sky
    blocked_visibility: float = Field(0.35, ge=0.0, le=1.0)  # below: under the deck
    fixed_sigma_h_m: float = Field(0.01, gt=0.0)
    fixed_sigma_v_m: float = Field(0.02, gt=0.0)
    fixed_corr_time_s: float = Field(5.0, gt=0.0)
    float_sigma_h_m: float = Field(0.3, gt=0.0)
    float_sigma_v_m: float = Field(0.5, gt=0.0)
    float_corr_time_s: float = Field(20.0, gt=0.0)
    single_sigma_h_m: float = Field(1.5, gt=0.0)
    single_sigma_v_m: float = Field(3.0, gt=0.0)
    single_corr_time_s: float = Field(60.0, gt=0.0)
    rtk_convergence_s: Range = (5.0, 15.0)  # float before fixed again, uniform in the range
    start_rtk_fixed: bool = True  # the run starts with the receiver already converged
    partial_float_probability: float = Field(0.6, ge=0.0, le=1.0)  # else single
    partial_dwell_mean_s: float = Field(4.0, gt=0.0)
    blocked_no_fix_probability: float = Field(0.5, ge=0.0, le=1.0)  # else a corrupted fix
    blocked_dwell_mean_s: float = Field(4.0, gt=0.0)
    multipath_offset_h_m: Range = (2.0, 10.0)
    multipath_offset_v_max_m: float = Field(4.0, ge=0.0)
    multipath_dwell_mean_s: float = Field(3.0, gt=0.0)
    multipath_jitter_m: float = Field(0.3, ge=0.0)
    corrupted_h_acc_m: Range = (0.5, 2.0)
    corrupted_quality_weights: tuple[float, float, float] = (0.5, 0.3, 0.2)  # single, DGNSS, float
    num_sv_open: tuple[int, int] = (18, 28)
    num_sv_partial: tuple[int, int] = (10, 17)
    num_sv_blocked: tuple[int, int] = (4, 9)
    no_fix_acc_m: float = Field(500.0, gt=0.0)  # the hAcc a receiver reports with nothing to go on
    ubx_messages: dict[str, int] = Field(default_factory=lambda: dict(UBX_MESSAGES))

    _ranges = field_validator("rtk_convergence_s", "multipath_offset_h_m", "corrupted_h_acc_m")(_ordered)

    @field_validator("num_sv_open", "num_sv_partial", "num_sv_blocked")
    @classmethod
    def _sv_range(cls, value: tuple[int, int]) -> tuple[int, int]:
        if not 0 <= value[0] <= value[1] <= 60:
            raise ValueError(f"must be (low, high) satellite counts with 0 <= low <= high <= 60, got {value}")
        return value

    @field_validator("corrupted_quality_weights")
    @classmethod
    def _weights(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(value) < 0.0 or sum(value) <= 0.0:
            raise ValueError(f"must be non-negative with a positive sum, got {value}")
        return value

    @field_validator("ubx_messages")
    @classmethod
    def _messages(cls, value: dict[str, int]) -> dict[str, int]:
        unknown = sorted(set(value) - set(UBX_MESSAGES))
        if unknown:
            raise ValueError(f"cannot synthesize {unknown}; known: {sorted(UBX_MESSAGES)}")
        if value.get("NAV-PVT") != 1 or min(value.values()) < 0:
            raise ValueError("NAV-PVT must go out every epoch (rate 1), other rates must be >= 0")
        return value

    @model_validator(mode="after")
    def _thresholds(self) -> GnssSpec:
        if self.blocked_visibility >= self.open_sky_visibility:
            raise ValueError(f"blocked_visibility {self.blocked_visibility} must be below "
                             f"open_sky_visibility {self.open_sky_visibility}")  # fmt: skip
        return self

    @property
    def period_ns(self) -> int:
        return round(NS_PER_S / self.rate_hz)

    @property
    def datum(self) -> Datum:
        return Datum(self.datum_lat_deg, self.datum_lon_deg, self.datum_h_m)


class Mode(enum.IntEnum):
    """What the receiver is doing at an epoch (the honest modes report what they are)."""

    NO_FIX = 0
    SINGLE = 1
    FLOAT = 2
    FIXED = 3
    CORRUPTED = 4


class _Env(enum.IntEnum):
    OPEN = 0
    PARTIAL = 1
    BLOCKED = 2


def _honest_sigmas_hv_m(spec: GnssSpec) -> dict[Mode, tuple[float, float]]:
    """Per-axis (horizontal, vertical) 1-sigma of each honest mode's error."""
    return {
        Mode.FIXED: (spec.fixed_sigma_h_m, spec.fixed_sigma_v_m),
        Mode.FLOAT: (spec.float_sigma_h_m, spec.float_sigma_v_m),
        Mode.SINGLE: (spec.single_sigma_h_m, spec.single_sigma_v_m),
    }


@dataclass(frozen=True, slots=True)
class _Decision:
    mode: Mode
    quality: FixQuality
    num_sv: int
    offset_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    h_acc_m: float = 0.0  # only for a corrupted fix: the receiver's (wrong) claim
    v_acc_m: float = 0.0


class _Receiver:
    """The quality state machine, one step per epoch; it draws from its own generator only on events, so
    its sequence does not depend on how epochs are chunked."""

    def __init__(self, spec: GnssSpec, rng: np.random.Generator) -> None:
        self._spec, self._rng = spec, rng
        self._dt_s = spec.period_ns / NS_PER_S
        self._env: _Env | None = None
        self._converge_left_s = 0.0 if spec.start_rtk_fixed else self._uniform(spec.rtk_convergence_s)
        self._sub: _Decision | None = None  # the partial/blocked sub-mode in force
        self._sub_left_s = 0.0
        self._multipath: _Decision | None = None
        self._multipath_left_s = 0.0
        self._num_sv = self._sats(spec.num_sv_open)

    def _uniform(self, bounds: Range) -> float:
        return float(self._rng.uniform(bounds[0], bounds[1]))

    def _sats(self, bounds: tuple[int, int]) -> int:
        return int(self._rng.integers(bounds[0], bounds[1], endpoint=True))

    def _dwell(self, mean_s: float) -> float:
        return float(self._rng.exponential(mean_s))

    def step(self, env: _Env) -> _Decision:
        if env != self._env:
            self._enter(env)
        self._env = env
        if env == _Env.OPEN:
            return self._open()
        self._sub_left_s -= self._dt_s
        if self._sub_left_s <= 0.0:
            self._draw_sub(env)
        assert self._sub is not None
        if self._sub.mode == Mode.CORRUPTED:
            return self._corrupted()
        return self._sub

    def _enter(self, env: _Env) -> None:
        spec = self._spec
        if env == _Env.OPEN:
            if self._env is not None:  # the sky opened again: carrier ambiguities must be re-solved
                self._converge_left_s = self._uniform(spec.rtk_convergence_s)
            self._num_sv = self._sats(spec.num_sv_open)
        else:
            self._draw_sub(env)

    def _open(self) -> _Decision:
        if self._converge_left_s > 0.0:
            self._converge_left_s -= self._dt_s
            return _Decision(Mode.FLOAT, FixQuality.RTK_FLOAT, self._num_sv)
        return _Decision(Mode.FIXED, FixQuality.RTK_FIXED, self._num_sv)

    def _draw_sub(self, env: _Env) -> None:
        spec = self._spec
        if env == _Env.PARTIAL:
            is_float = self._rng.random() < spec.partial_float_probability
            mode, quality = (Mode.FLOAT, FixQuality.RTK_FLOAT) if is_float else (Mode.SINGLE, FixQuality.SINGLE)
            self._sub = _Decision(mode, quality, self._sats(spec.num_sv_partial))
            self._sub_left_s = self._dwell(spec.partial_dwell_mean_s)
            return
        if self._rng.random() < spec.blocked_no_fix_probability:
            self._sub = _Decision(Mode.NO_FIX, FixQuality.NO_FIX, self._sats((0, 3)))
        else:
            self._sub = _Decision(Mode.CORRUPTED, FixQuality.SINGLE, 0)
            self._multipath_left_s = 0.0  # a new corrupted spell starts with a new jump
        self._sub_left_s = self._dwell(spec.blocked_dwell_mean_s)

    def _corrupted(self) -> _Decision:
        self._multipath_left_s -= self._dt_s
        if self._multipath is None or self._multipath_left_s <= 0.0:
            self._multipath = self._draw_multipath()
            self._multipath_left_s = self._dwell(self._spec.multipath_dwell_mean_s)
        return self._multipath

    def _draw_multipath(self) -> _Decision:
        spec = self._spec
        magnitude = self._uniform(spec.multipath_offset_h_m)
        bearing = float(self._rng.uniform(0.0, 2.0 * math.pi))
        up = float(self._rng.uniform(-spec.multipath_offset_v_max_m, spec.multipath_offset_v_max_m))
        weights = np.asarray(spec.corrupted_quality_weights) / sum(spec.corrupted_quality_weights)
        quality = _CORRUPTED_QUALITIES[int(self._rng.choice(3, p=weights))]
        h_acc = self._uniform(spec.corrupted_h_acc_m)
        v_acc = h_acc * self._uniform((1.2, 2.0))
        offset = (magnitude * math.cos(bearing), magnitude * math.sin(bearing), up)
        return _Decision(Mode.CORRUPTED, quality, self._sats(spec.num_sv_blocked), offset, h_acc, v_acc)


@dataclass(frozen=True, slots=True)
class GnssBatch:
    """n consecutive epochs: the reported fixes and bytes, and the truth they came from."""

    stamp_ns: IntArray  # (n,) simulation clock
    fixes: tuple[GnssFix, ...]  # what the receiver reports (positions in its own units: 1e-9 deg, 0.1 mm)
    mode: npt.NDArray[np.int8]  # (n,) Mode: what the receiver is really doing
    corrupted: npt.NDArray[np.bool_]  # (n,) a fix claiming modest accuracy while metres off
    reported_enu_m: FloatArray  # (n, 3) the reported position in the world frame W
    antenna_enu_m: FloatArray  # (n, 3) the true antenna position in W
    antenna_lat_lon_h: FloatArray  # (n, 3) the same in (lat_deg, lon_deg, h_m)
    ubx: tuple[bytes, ...]  # each epoch's UBX burst

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


class GnssModel:
    """Stateful receiver emulation over consecutive chunks; the same seed gives the same epochs however the
    run is chunked (the state machine and each error process own a child generator of ``rng``)."""

    def __init__(self, spec: GnssSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        events, fixed, floating, single, jitter = rng.spawn(5)
        dt_s = spec.period_ns / NS_PER_S
        self._receiver = _Receiver(spec, events)
        self._errors = {
            Mode.FIXED: GaussMarkov(1.0, spec.fixed_corr_time_s, dt_s, 3, fixed),
            Mode.FLOAT: GaussMarkov(1.0, spec.float_corr_time_s, dt_s, 3, floating),
            Mode.SINGLE: GaussMarkov(1.0, spec.single_corr_time_s, dt_s, 3, single),
            Mode.CORRUPTED: GaussMarkov(1.0, 2.0, dt_s, 3, jitter),
        }
        self._last_reported_enu = np.zeros(3)  # before any fix a receiver has only its datum to hold
        self._epoch_index = 0
        self._last_ns: int | None = None

    def sample_times_ns(self, t0_ns: int, t1_ns: int) -> IntArray:
        """The fix epochs in [t0, t1): multiples of the period, so consecutive spans concatenate."""
        period = self.spec.period_ns
        return np.arange(-(-t0_ns // period) * period, t1_ns, period, dtype=np.int64)

    def sample(self, motion: BodyMotion, sky_visibility: npt.ArrayLike, utc_ns: npt.ArrayLike) -> GnssBatch:
        """The receiver's epochs at ``motion``'s instants, given the antenna's sky view and UTC at each."""
        visibility, utc = self._check_inputs(motion, sky_visibility, utc_ns)
        n = len(motion)
        env = np.where(visibility >= self.spec.open_sky_visibility, _Env.OPEN, _Env.PARTIAL)
        env = np.where(visibility < self.spec.blocked_visibility, _Env.BLOCKED, env)
        # Sequential by nature (each epoch's mode depends on the last), at <= 20 Hz: a loop over epochs.
        decisions = [self._receiver.step(_Env(int(e))) for e in env]
        mode = np.array([d.mode for d in decisions], dtype=np.int8)
        antenna = motion.p_W + np.einsum("nij,j->ni", motion.R_W_B, np.asarray(self.spec.antenna_p_B_m))
        reported = antenna + self._errors_enu(mode, decisions, n)
        reported = self._hold_when_no_fix(reported, mode)
        truth_llh = enu_to_geodetic(antenna, self.spec.datum).reshape(n, 3)
        fixes, ubx = self._report(motion.time_ns, utc, reported, decisions)
        return GnssBatch(motion.time_ns.copy(), fixes, mode, mode == Mode.CORRUPTED, reported, antenna, truth_llh, ubx)

    def _errors_enu(self, mode: npt.NDArray[np.int8], decisions: list[_Decision], n: int) -> FloatArray:
        """Every error process advances every epoch (so chunking cannot shift them); each epoch takes its
        mode's. A corrupted fix is its jump plus jitter, never closer than the smallest jump horizontally."""
        draws = {m: gm.next(n) for m, gm in self._errors.items()}
        error = np.zeros((n, 3))
        for m, (h, v) in _honest_sigmas_hv_m(self.spec).items():
            error = np.where((mode == m)[:, None], draws[m] * np.array([h, h, v]), error)
        offset = np.array([d.offset_enu_m for d in decisions]).reshape(n, 3)
        corrupt = offset + self.spec.multipath_jitter_m * draws[Mode.CORRUPTED]
        horizontal = np.hypot(corrupt[:, 0], corrupt[:, 1])
        floor = self.spec.multipath_offset_h_m[0]
        corrupt[:, :2] *= (np.maximum(horizontal, floor) / np.maximum(horizontal, 1e-12))[:, None]
        return np.where((mode == Mode.CORRUPTED)[:, None], corrupt, error)

    def _hold_when_no_fix(self, reported: FloatArray, mode: npt.NDArray[np.int8]) -> FloatArray:
        """No-fix epochs repeat the last reported position (from an earlier chunk if need be)."""
        has_fix = mode != Mode.NO_FIX
        source = np.maximum.accumulate(np.where(has_fix, np.arange(len(mode)), -1))
        held = np.asarray(np.vstack((self._last_reported_enu[None, :], reported))[source + 1], dtype=np.float64)
        if len(mode):
            self._last_reported_enu = held[-1].copy()
        return held

    def _report(
        self, stamp_ns: IntArray, utc: IntArray, reported: FloatArray, decisions: list[_Decision]
    ) -> tuple[tuple[GnssFix, ...], tuple[bytes, ...]]:
        """Fixes and UBX bytes; positions are rounded to the receiver's units first so both say the same."""
        llh = enu_to_geodetic(reported, self.spec.datum).reshape(-1, 3)
        lat_e9 = np.round(llh[:, 0] * 1e9).astype(np.int64)
        lon_e9 = np.round(llh[:, 1] * 1e9).astype(np.int64)
        height_e4 = np.round(llh[:, 2] * 1e4).astype(np.int64)
        fixes: list[GnssFix] = []
        ubx: list[bytes] = []
        for k, decision in enumerate(decisions):
            h_acc_mm, v_acc_mm = self._accuracy_mm(decision)
            fix_type, carr, diff, ok = _UBX_FLAGS[decision.quality]
            h_acc, v_acc = h_acc_mm / 1000.0, v_acc_mm / 1000.0
            solution = SolutionTruth(
                utc_ns=int(utc[k]), lat_e9=int(lat_e9[k]), lon_e9=int(lon_e9[k]), height_e4=int(height_e4[k]),
                fix_type=fix_type, carr_soln=carr, diff_soln=diff, gnss_fix_ok=ok, num_sv=decision.num_sv,
                h_acc_mm=h_acc_mm, v_acc_mm=v_acc_mm, cov_ned_m2=(h_acc**2, 0.0, 0.0, h_acc**2, 0.0, v_acc**2),
            )  # fmt: skip
            ubx.append(epoch_burst(solution, self.spec.ubx_messages, self._epoch_index))
            self._epoch_index += 1
            fixes.append(GnssFix(
                stamp_ns=int(stamp_ns[k]), lat_deg=int(lat_e9[k]) / 1e9, lon_deg=int(lon_e9[k]) / 1e9,
                height_m=int(height_e4[k]) / 1e4, quality=decision.quality, num_sv=decision.num_sv,
                cov_enu_m2=accuracy_covariance_enu(h_acc, v_acc), h_acc_m=h_acc, v_acc_m=v_acc,
                time_utc_ns=int(utc[k]),
            ))  # fmt: skip
        return tuple(fixes), tuple(ubx)

    def _accuracy_mm(self, decision: _Decision) -> tuple[int, int]:
        """The receiver's claimed (hAcc, vAcc): honest for honest modes, the multipath spell's for corrupted."""
        if decision.mode == Mode.NO_FIX:
            h, v = self.spec.no_fix_acc_m, 1.5 * self.spec.no_fix_acc_m
        elif decision.mode == Mode.CORRUPTED:
            h, v = decision.h_acc_m, decision.v_acc_m
        else:
            sigma_h, v = _honest_sigmas_hv_m(self.spec)[decision.mode]
            h = math.sqrt(2.0) * sigma_h  # hAcc is a 2-D figure
        return max(1, round(h * 1000.0)), max(1, round(v * 1000.0))

    def _check_inputs(
        self, motion: BodyMotion, sky_visibility: npt.ArrayLike, utc_ns: npt.ArrayLike
    ) -> tuple[FloatArray, IntArray]:
        n, period = len(motion), self.spec.period_ns
        visibility = np.asarray(sky_visibility, dtype=np.float64)
        utc = np.asarray(utc_ns)
        if visibility.shape != (n,) or utc.shape != (n,):
            raise SimError(f"GNSS: sky_visibility {visibility.shape} and utc_ns {utc.shape} must be ({n},)")
        if not np.all((visibility >= 0.0) & (visibility <= 1.0)):
            raise SimError("GNSS: sky_visibility must lie in [0, 1]")
        if not np.issubdtype(utc.dtype, np.integer):
            raise SimError(f"GNSS: utc_ns must be integer nanoseconds, got {utc.dtype}")
        steps = np.diff(motion.time_ns)
        if steps.size and not np.all(steps == period):
            raise SimError(f"GNSS epochs must be {period} ns apart (sample at GnssModel.sample_times_ns)")
        if n and self._last_ns is not None and int(motion.time_ns[0]) != self._last_ns + period:
            raise SimError(f"GNSS chunk starts at {int(motion.time_ns[0])} ns, expected {self._last_ns + period}")
        if n:
            self._last_ns = int(motion.time_ns[-1])
        return visibility, utc.astype(np.int64)
