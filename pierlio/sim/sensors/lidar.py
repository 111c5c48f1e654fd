"""A simulated VLP-16: every laser firing is a ray cast from the LiDAR's pose at that firing's own instant.

The head spins continuously, so a sweep is 0.1 s of a moving, rolling boat: the distortion that waves cause
comes out of the geometry, not out of a noise term. Output is what the sensor sends: 1206-byte data packets
(through the driver's encoder), with microseconds-past-the-hour stamps, in strongest, last or dual mode.

Timing follows the driver's tables (2.304 us between lasers, 55.296 us per firing sequence), so the driver's
decode of these packets puts every point back at the instant its ray was cast. Each firing casts two rays:
the beam's centre and a ray half a beam-width aside, which is where a real beam splits into two returns on
an edge (a pile's silhouette, the deck's rim); returns farther apart than the sensor can separate are
reported as two. Water absorbs the 905 nm beam: hits below the wave surface are lost, and a ray that reaches
the water returns only rarely (spray and foam), weakly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt
from pydantic import Field

from pierlio.core.errors import SimError
from pierlio.core.model import StrictModel
from pierlio.drivers.vlp16.calibration import default_calibration
from pierlio.drivers.vlp16.encode import MAX_DISTANCE_M, encode_packets
from pierlio.drivers.vlp16.packet import (
    BLOCKS_PER_PACKET,
    CHANNEL_TIME_NS,
    CHANNELS_PER_BLOCK,
    LASERS,
    MICROSECONDS_PER_HOUR,
    SEQUENCE_PERIOD_NS,
    ReturnMode,
)
from pierlio.sim.motion import FloatArray
from pierlio.sim.sensors.mount import Mount
from pierlio.sim.track import MotionTrack
from pierlio.sim.waves import WaveField

_MODES = {"strongest": ReturnMode.STRONGEST, "last": ReturnMode.LAST, "dual": ReturnMode.DUAL}
_SEPARATION_M = 1.0  # two echoes closer than this merge into one (the VLP-16's pulse cannot tell them apart)
_CENTRE_SHARE = 0.7  # of the beam's energy in its core; the rest in the aside ray's half


class Vlp16Spec(StrictModel):
    """The LiDAR's settings; ``mount`` is the LiDAR frame in the base frame (the paper's sits on a mast)."""

    rpm: float = Field(600.0, ge=300.0, le=1200.0)
    return_mode: Literal["strongest", "last", "dual"] = "strongest"
    # Velodyne quotes +-3 cm "typical" accuracy; read as about two standard deviations.
    range_noise_m: float = Field(0.015, ge=0.0, le=0.5)
    min_range_m: float = Field(0.5, ge=0.0, le=5.0)
    max_range_m: float = Field(100.0, gt=1.0, le=MAX_DISTANCE_M)
    beam_divergence_mrad: float = Field(3.0, ge=0.0, le=20.0)
    water_return_probability: float = Field(0.002, ge=0.0, le=1.0)
    latency_us: float = Field(300.0, ge=0.0, le=100_000.0)
    mount: Mount = Mount(translation_m=(0.0, 0.0, 0.6))


class RayCaster(Protocol):
    """What the LiDAR needs of a world (sim.world.World provides it)."""

    def cast(
        self, origins_W: FloatArray, directions_W: FloatArray, max_range_m: float, checked: bool = True
    ) -> _HitsLike: ...


class _HitsLike(Protocol):
    @property
    def range_m(self) -> FloatArray: ...
    @property
    def reflectivity(self) -> FloatArray: ...
    @property
    def cos_incidence(self) -> FloatArray: ...


@dataclass(frozen=True)
class PacketBatch:
    """Consecutive data packets: the bytes, the host's receive stamps and each packet's first firing."""

    raw: npt.NDArray[np.uint8]  # (n, 1206)
    stamp_ns: npt.NDArray[np.int64]  # (n,) receive time (last firing + latency)
    first_firing_ns: npt.NDArray[np.int64]  # (n,)

    def __len__(self) -> int:
        return int(self.raw.shape[0])


class Vlp16Sim:
    """Packets for any stretch of a run; the packet schedule is fixed from ``start_ns`` so chunks join up."""

    def __init__(
        self, spec: Vlp16Spec, world: RayCaster, waves: WaveField, rng: np.random.Generator, start_ns: int
    ) -> None:
        self.spec, self.world, self.waves, self.rng = spec, world, waves, rng
        self.dual = spec.return_mode == "dual"
        self.mode = _MODES[spec.return_mode]
        # A single-return packet holds 24 firing sequences; a dual one 12 (each block pair repeats one).
        sequences = 12 if self.dual else 24
        self.packet_period_ns = sequences * SEQUENCE_PERIOD_NS
        self.omega_rad_s = spec.rpm / 60.0 * 2 * np.pi
        self.start_ns = int(start_ns)
        self._azimuth0 = float(rng.uniform(0.0, 2 * np.pi))
        cal = default_calibration()
        self._cos_el, self._sin_el = np.cos(cal.elevation_rad), np.sin(cal.elevation_rad)
        times = CHANNEL_TIME_NS[self.dual]  # (12, 32) after the packet's first firing
        # The distinct firings of a packet: all 12 blocks, or the even block of each dual pair.
        self._fire_blocks = np.arange(0, BLOCKS_PER_PACKET, 2) if self.dual else np.arange(BLOCKS_PER_PACKET)
        self._fire_offset_ns = times[self._fire_blocks]  # (b, 32)
        self._laser = np.arange(CHANNELS_PER_BLOCK) % LASERS
        self._wave_bound_m = float(np.sum(waves.amplitude_m)) + 0.05
        self._R_B_L, self._t_B_L = spec.mount.rotation(), np.asarray(spec.mount.translation_m)
        self._mount_is_identity = bool(np.allclose(self._R_B_L, np.eye(3)))

    def packet_starts_ns(self, t0_ns: int, t1_ns: int) -> npt.NDArray[np.int64]:
        """First-firing times of the packets starting in [t0, t1), whole microseconds (the stamp's unit)."""
        k0 = -(-(t0_ns - self.start_ns) // self.packet_period_ns)
        k1 = -(-(t1_ns - self.start_ns) // self.packet_period_ns)
        starts = self.start_ns + np.arange(max(k0, 0), max(k1, 0), dtype=np.int64) * self.packet_period_ns
        return (starts + 500) // 1000 * 1000

    def packets(self, track: MotionTrack, t0_ns: int, t1_ns: int) -> PacketBatch:
        """The packets whose first firing lies in [t0, t1); the last firing must lie inside the track."""
        starts = self.packet_starts_ns(t0_ns, t1_ns)
        n = starts.size
        if n == 0:
            empty = np.zeros(0, dtype=np.int64)
            return PacketBatch(np.zeros((0, 1206), np.uint8), empty, empty)
        fire_ns = starts[:, None, None] + self._fire_offset_ns[None]  # (n, b, 32)
        dist, inten = self._fire(track, fire_ns.reshape(-1))
        dist, inten = dist.reshape(*fire_ns.shape, 2), inten.reshape(*fire_ns.shape, 2)
        distance, intensity = self._arrange(dist, inten, n)
        block_first_ns = starts[:, None] + CHANNEL_TIME_NS[self.dual][None, :, 0]
        azimuth = self._azimuth(block_first_ns)
        toh_us = (starts // 1000) % MICROSECONDS_PER_HOUR
        raw = encode_packets(distance, intensity, azimuth, self.mode, toh_us)
        last_ns = starts + int(CHANNEL_TIME_NS[self.dual].max())
        stamps = last_ns + round(self.spec.latency_us * 1000)
        return PacketBatch(raw, stamps, starts)

    def _azimuth(self, time_ns: npt.NDArray[np.int64]) -> FloatArray:
        # Azimuth grows clockwise seen from above; in the driver's convention that turns x toward -y.
        return np.asarray(self._azimuth0 + self.omega_rad_s * (time_ns - self.start_ns) / 1e9, dtype=np.float64)

    def _rays_L(self, time_ns: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        """(S, 16, 3) unit rays in the LiDAR frame of the beams' centres and of their aside halves.

        The aside ray alternates left and right of the centre by half the beam's divergence; its direction
        comes from the centre's by the angle-sum identities, so a sweep costs one cosine and one sine per firing.
        """
        az = self._azimuth(time_ns).reshape(-1, LASERS)
        ca, sa = np.cos(az), np.sin(az)
        half = self.spec.beam_divergence_mrad / 2000.0
        side = np.where(np.arange(LASERS) % 2 == 0, 1.0, -1.0) * math.sin(half)
        ch = math.cos(half)
        ca2, sa2 = ca * ch - sa * side, sa * ch + ca * side
        cos_el, sin_el = self._cos_el[None, :], self._sin_el[None, :]
        sin_b = np.broadcast_to(sin_el, ca.shape)
        centre = np.stack([cos_el * ca, -cos_el * sa, sin_b], axis=-1)
        aside = np.stack([cos_el * ca2, -cos_el * sa2, sin_b], axis=-1)
        return centre, aside

    def _fire(self, track: MotionTrack, time_ns: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        """(m, 2) ranges (0 = none) and intensities of the centre and aside rays of m firings.

        Firings come in sequences of 16 lasers (35 us): one pose per sequence, carried to each laser's own
        instant to first order in its velocity and angular rate (the second-order term is below 1e-9 m).
        """
        m = time_ns.size
        seq_ns = time_ns[::LASERS]
        if seq_ns[0] < track.start_ns or time_ns.max() > track.end_ns:
            raise SimError("LiDAR firings outside the simulated run")
        motion = track.sample(seq_ns, with_alpha=False)
        dt = ((time_ns.reshape(-1, LASERS) - seq_ns[:, None]) / 1e9)[..., None]  # (S, 16, 1)
        omega = motion.omega_B[:, None, :]
        R = motion.R_W_B
        t_B = np.broadcast_to(self._t_B_L, (seq_ns.size, LASERS, 3))
        origin_W = _rotate(R, t_B + dt * _cross(omega, t_B)) + motion.p_W[:, None, :] + motion.v_W[:, None, :] * dt
        rays = []
        for d_L in self._rays_L(time_ns):
            d_B = d_L if self._mount_is_identity else d_L @ self._R_B_L.T
            rays.append(_rotate(R, d_B + dt * _cross(omega, d_B)).reshape(m, 3))
        origins = origin_W.reshape(m, 3)
        ranges, inten = np.zeros((m, 2)), np.zeros((m, 2))
        ranges[:, 0], inten[:, 0] = self._echo(origins, rays[0], time_ns)
        # A beam splits only where the scene has an edge inside its footprint, and there the neighbouring
        # firings of the same laser (0.2 deg apart, about one beam width) see different ranges: cast the
        # aside ray only for those firings. Elsewhere its echo would merge with the centre's anyway.
        edge = np.flatnonzero(_near_edges(ranges[:, 0]))
        ranges[edge, 1], inten[edge, 1] = self._echo(origins[edge], rays[1][edge], time_ns[edge])
        inten[:, 0] *= _CENTRE_SHARE / 0.7
        inten[:, 1] *= (1 - _CENTRE_SHARE) / 0.7
        return ranges, inten

    def _echo(
        self, origin_W: FloatArray, d_W: FloatArray, time_ns: npt.NDArray[np.int64]
    ) -> tuple[FloatArray, FloatArray]:
        """Range (0 = no return) and full-beam intensity of each ray, after water, noise and range limits."""
        spec = self.spec
        hits = self.world.cast(origin_W, d_W, spec.max_range_m, checked=False)
        r = hits.range_m
        hit = np.isfinite(r)
        inten = 100.0 * hits.reflectivity * np.maximum(hits.cos_incidence, 0.05)
        z_hit = origin_W[:, 2] + np.where(hit, r, 0.0) * d_W[:, 2]
        near = np.flatnonzero(hit & (z_hit < self._wave_bound_m))
        if near.size:
            t_s = (time_ns[near] - self.start_ns) / 1e9
            x = origin_W[near, 0] + r[near] * d_W[near, 0]
            y = origin_W[near, 1] + r[near] * d_W[near, 1]
            hit[near[z_hit[near] < self.waves.elevation_at(x, y, t_s)]] = False
        r = np.where(hit, r, np.inf)
        self._water_spray(r, hit, origin_W, d_W, inten)
        hit = np.isfinite(r)
        r[hit] += self.rng.normal(0.0, spec.range_noise_m, int(hit.sum()))
        keep = hit & (r >= spec.min_range_m) & (r <= spec.max_range_m)
        return np.where(keep, r, 0.0), np.where(keep, inten, 0.0)

    def _water_spray(
        self, r: FloatArray, hit: npt.NDArray[np.bool_], origin_W: FloatArray, d_W: FloatArray, inten: FloatArray
    ) -> None:
        """Rays that reach the water mostly vanish; a rare one comes back weakly from the surface (in place)."""
        down = np.flatnonzero(~hit & (d_W[:, 2] < -0.05))
        chosen = down[self.rng.random(down.size) < self.spec.water_return_probability]
        to_water = origin_W[chosen, 2] / -d_W[chosen, 2]
        chosen, to_water = chosen[to_water < self.spec.max_range_m], to_water[to_water < self.spec.max_range_m]
        r[chosen] = to_water
        inten[chosen] = self.rng.uniform(1.0, 6.0, chosen.size)

    def _arrange(self, dist: FloatArray, inten: FloatArray, n: int) -> tuple[FloatArray, npt.NDArray[np.uint8]]:
        """From the two echoes of every firing to the (n, 12, 32) channels of the chosen return mode."""
        centre, aside = dist[..., 0], dist[..., 1]
        ic, ia = inten[..., 0], inten[..., 1]
        both = (centre > 0) & (aside > 0)
        split = both & (np.abs(centre - aside) > _SEPARATION_M)
        merged = both & ~split
        # Echoes too close to separate are one return, at the centre's range, with both shares of energy.
        ic = np.where(merged, ic + ia, ic)
        ia = np.where(merged, 0.0, ia)
        aside = np.where(merged, 0.0, aside)
        only_aside = (centre == 0) & (aside > 0)
        strong_d = np.where(only_aside | (split & (ia > ic)), aside, centre)
        strong_i = np.where(only_aside | (split & (ia > ic)), ia, ic)
        far = split & (aside > centre)
        last_d = np.where(only_aside | far, aside, centre)
        last_i = np.where(only_aside | far, ia, ic)
        grid = (n, BLOCKS_PER_PACKET, CHANNELS_PER_BLOCK)
        if self.mode == ReturnMode.STRONGEST:
            return strong_d.reshape(grid), _u8(strong_i).reshape(grid)
        if self.mode == ReturnMode.LAST:
            return last_d.reshape(grid), _u8(last_i).reshape(grid)
        # Dual: even block = last, odd block = strongest; with two returns the strongest slot holds the
        # other one when the last is also the strongest (the sensor's rule); with one, both repeat it.
        near_d = np.where(split, np.minimum(centre, aside), last_d)
        near_i = np.where(split, np.where(aside < centre, ia, ic), last_i)
        distance = np.empty(grid)
        intensity = np.empty(grid, dtype=np.uint8)
        distance[:, 0::2], intensity[:, 0::2] = last_d, _u8(last_i)
        distance[:, 1::2], intensity[:, 1::2] = near_d, _u8(near_i)
        return distance, intensity


def _near_edges(ranges: FloatArray) -> npt.NDArray[np.bool_]:
    """Firings whose previous or next firing of the same laser differs by more than the split distance."""
    per_laser = ranges.reshape(-1, LASERS)
    jump = np.abs(np.diff(per_laser, axis=0)) > _SEPARATION_M / 2  # a miss (0) next to a hit counts too
    edge = np.zeros(per_laser.shape, dtype=bool)
    edge[1:] |= jump
    edge[:-1] |= jump
    return edge.reshape(-1)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """a x b over the last axis, broadcasting (numpy's cross is several times slower on small last axes)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _rotate(R: FloatArray, v: FloatArray) -> FloatArray:
    """R (S, 3, 3) applied to v (S, k, 3), written out: batched 3x3 matmuls are slow in numpy."""
    r = R[:, None, :, :]
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([r[..., i, 0] * x + r[..., i, 1] * y + r[..., i, 2] * z for i in range(3)], axis=-1)


def _u8(values: FloatArray) -> npt.NDArray[np.uint8]:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)
