"""The estimator's configuration: the front end, the back end, and the orchestration between them."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from pierlio.core.model import StrictModel
from pierlio.fusion.params import FusionParams
from pierlio.lio.registration import FrontendParams


class InitParams(StrictModel):
    """Initialization in motion: LiDAR odometry over a short window, then gravity, velocities and gyro bias
    from the IMU against it. No static period is needed; the boat may be rolling."""

    window_s: float = Field(2.0, ge=0.5, le=30.0)
    min_scans: int = Field(10, ge=4)
    # |g| from the fit must lie this close to the configured gravity, or the window is retried.
    gravity_tolerance_m_s2: float = Field(0.3, gt=0.0)
    # The fitted motion must explain the LiDAR positions this well (RMS), or a registration in the window
    # went wrong (waves, a degenerate scene): the window slides on.
    max_fit_rms_m: float = Field(0.05, gt=0.0)
    # ...and pin gravity's direction this well (1 sigma, from the fit's own information), or an axis the
    # LiDAR did not constrain left roll or pitch to chance.
    max_gravity_tilt_sigma_deg: float = Field(0.1, gt=0.0)
    # A consistent window that does not yet pin the tilt grows up to this long before it slides.
    max_window_s: float = Field(6.0, ge=0.5, le=60.0)
    # Registration passes over the accepted window with the IMU's prediction (see Initializer._refine).
    refine_passes: int = Field(1, ge=0, le=3)


class LoopParams(StrictModel):
    """Loop closure: candidates by distance and time gap, verified by registration against a submap."""

    enabled: bool = True
    search_radius_m: float = Field(4.0, gt=0.0)
    min_time_gap_s: float = Field(20.0, ge=0.0)
    min_path_m: float = Field(8.0, ge=0.0)  # travelled since the candidate (see lio/loop_closure.py)
    path_step_m: float = Field(1.0, gt=0.0)  # the path grows in steps of at least this (wave jitter is not travel)
    submap_keyframes: int = Field(6, ge=1)  # on each side of the candidate
    min_inlier_share: float = Field(0.7, gt=0.0, le=1.0)
    max_correction_m: float = Field(1.5, gt=0.0)
    every_n_keyframes: int = Field(5, ge=1)
    sigma_scale: float = Field(2.0, gt=0.0)  # loop covariance = scale^2 x registration covariance


class KeyframeParams(StrictModel):
    """Map keyframes (kept for loop closure and the output map): a new one after this much motion or time.
    Every keyframe is also a state of the smoother (loop closures tie states)."""

    distance_m: float = Field(1.0, gt=0.0)
    rotation_deg: float = Field(15.0, gt=0.0)
    time_s: float = Field(5.0, gt=0.0)
    map_voxel_m: float = Field(0.2, gt=0.0)


class HealthParams(StrictModel):
    """When a scan's registration is not trusted, and when the estimate has diverged."""

    min_inlier_share: float = Field(0.3, ge=0.0, le=1.0)
    max_correction_m: float = Field(1.0, gt=0.0)  # registration moved the IMU prediction this far: suspicious
    max_speed_m_s: float = Field(5.0, gt=0.0)  # a small USV never goes this fast: the state has diverged
    # The registration's covariance (from its point-to-plane matches, each point taken as independent) is
    # overconfident: at the smoothed estimate of an under-pier run in 20 cm waves the LiDAR factors' whitened
    # residuals had an RMS of 4.2 in pitch and 0.6-1.6 in the rest, and the graph paid for them with a 0.22 m
    # slip along the pier (front end: 0.02). Its sigmas are scaled by this. First-pose ATE, GNSS off, mean
    # over 11 bags (calm, waves, under the pier, mixed, pool): 0.062 m at 1, 0.047 at 2, 0.047 at 3 (worse in
    # calm water), 0.051 at 4; on 6 bags not used to choose it, 0.50 -> 0.095 (worse on one, calm, by 9 mm).
    lidar_sigma_scale: float = Field(2.0, gt=0.0)


class GnssUseParams(StrictModel):
    """Which fixes are worth offering to the graph at all. A fix far less precise than the current estimate
    cannot improve it, and that is where multipath lives: under a deck the receiver still claims 0.5-2 m
    while being metres off, which a chi-square gate alone lets through when the claim is generous."""

    max_sigma_ratio: float = Field(5.0, gt=1.0)  # fix sigma / estimate sigma above this: not used
    estimate_sigma_floor_m: float = Field(0.05, gt=0.0)


class SurfaceParams(StrictModel):
    """A boat floats: its height stays within a wave of the water level it started on. A weak prior on every
    state's height (in L, whose z is up) keeps a vertically degenerate scene (water below, nothing close
    above) from letting the IMU's double integration carry the height away; the LiDAR, where it sees the
    deck or the quay, outweighs it by orders of magnitude."""

    enabled: bool = True
    # A wave's crest is half its height above the mean level: 0.15 m is the reach of a 30 cm wave. At 0.3 the
    # prior let the height ramp away for the first seconds in open water (where heave is degenerate) and stay
    # offset: on 26 simulated runs (first-pose ATE, GNSS off) the mean went 0.088 -> 0.062 m at 0.15, an open-sea
    # run in 30 cm / 2.5 s waves from 60 deg 0.664 -> 0.057 and a JONSWAP one 0.313 -> 0.168; the worst loss
    # was a 20 cm wave run under the pier, 0.112 -> 0.128.
    height_sigma_m: float = Field(0.15, gt=0.0)
    # The level itself is estimated (see fusion/surface.py), one per state, wandering this fast.
    level_walk_m_per_sqrt_s: float = Field(0.005, gt=0.0)  # 0.3 m in an hour: tides


class MapAnchorParams(StrictModel):
    """Every state's registered position as a measurement in the front end's map, a frame the graph
    estimates (fusion/map_frame.py): scan-to-map errors do not add up from scan to scan, and the relative
    factor alone let the IMU bend a calm-water trajectory away from a better registration chain."""

    enabled: bool = True
    tilt_sigma_rad: float = Field(0.01, gt=0.0, le=0.5)
    # Per square root of the distance moved (fusion/map_frame.py): 0.01 m and 0.5 mrad per sqrt s at 0.4 m/s.
    walk_m_per_sqrt_m: float = Field(0.016, gt=0.0)
    walk_rad_per_sqrt_m: float = Field(0.0008, gt=0.0)
    # Scan-to-map position errors 0.2 s apart are far from independent: on 8 simulated runs (calm quay, pool,
    # under the pier, open sea in waves) the sum 1 + 2 sum(rho) of their autocorrelation at 0.2 s lags was
    # 1.2-8.3 per axis (30 along one run's unconstrained height), median 4.2, so an anchor every 0.2 s
    # carries about a quarter of what it claims. 0: each anchor independent.
    correlation_time_s: float = Field(0.8, ge=0.0)


class AhrsParams(StrictModel):
    """The optional AHRS roll/pitch factor (fusion/attitude.py): off by default, since a 6-axis IMU is
    enough and the graph's gravity already pins roll and pitch; on, it bounds a slow tilt drift where the
    LiDAR constrains attitude weakly. The sigma is the AHRS's dynamic roll/pitch accuracy (3DM-GX5-25:
    0.25 deg static, under 1 deg dynamic), its error correlated over ``correlation_time_s``."""

    enabled: bool = False
    roll_pitch_sigma_rad: float = Field(math.radians(0.5), gt=0.0, le=0.5)
    correlation_time_s: float = Field(30.0, ge=0.0)
    max_offset_s: float = Field(0.02, gt=0.0, le=1.0)  # an AHRS sample this far from the state at most


class EstimatorConfig(StrictModel):
    frontend: FrontendParams = FrontendParams()
    fusion: FusionParams = FusionParams()
    init: InitParams = InitParams()
    keyframes: KeyframeParams = KeyframeParams()
    loops: LoopParams = LoopParams()
    health: HealthParams = HealthParams()
    gnss: GnssUseParams = GnssUseParams()
    surface: SurfaceParams = SurfaceParams()
    map_anchor: MapAnchorParams = MapAnchorParams()
    ahrs: AhrsParams = AhrsParams()
    deskew: Literal["imu", "none"] = "imu"
    # A scan becomes a smoother state this often (and at every keyframe and untrusted registration); the
    # scans between hang from the state before them (see scan_chain.py). 0: every scan is a state. At 0.3 s
    # the live drivers' path (host-stamped packets and IMU) came out 0.21-0.24 m ATE against 0.05-0.08 m at
    # 0.2 s and 0.075 m at 0, while offline on the same bag 0.3 s was as good: not understood yet, hence 0.2.
    state_interval_s: float = Field(0.2, ge=0.0, le=5.0)
    use_gnss: bool = True
    # IMU history kept behind the latest state (a live node runs for hours); None keeps it all, which the
    # offline IMU-rate trajectory (trajectory_imu.tum) needs from start to end.
    imu_history_s: float | None = Field(None, gt=1.0)
