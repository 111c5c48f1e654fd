"""The simulated VLP-16: rays cast per firing from the moving boat, packets the drivers decode, return modes."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pierlio.drivers.t200 import T200Model
from pierlio.drivers.vlp16 import ScanAssembler, decode_packets
from pierlio.drivers.vlp16.packet import NS_PER_HOUR, PACKET_DTYPE, ReturnMode
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.scenario import WaveSpec, builtin_scenario
from pierlio.sim.scenario_run import ScenarioRun, run_scenario
from pierlio.sim.sensors.deskew_check import share_on_surface, sweep_in_world
from pierlio.sim.sensors.lidar import PacketBatch, Vlp16Sim, Vlp16Spec
from pierlio.sim.world import World
from pierlio.sim.worlds import build_world
from tests.support.vlp16_reference import decode_with_velodyne_decoder

vd = pytest.importorskip("velodyne_decoder", reason="velodyne-decoder (a dev dependency) is not installed")
SECOND_NS = 1_000_000_000


@cache
def _run(wave_height_m: float) -> tuple[ScenarioRun, World]:
    """4 s of the under-pier scenario, 3 s in under the deck, in calm water or 30 cm / 2 s waves."""
    base = builtin_scenario("under-pier")
    scenario = base.model_copy(
        update={
            "duration_s": 4.0,
            "start": base.start.model_copy(update={"x_m": 3.0}),
            "waves": WaveSpec(height_m=wave_height_m, period_s=2.0, heading_deg=-60.0),
        }
    )
    return run_scenario(scenario, load_boat_config(), T200Model.default()), build_world(scenario)


def _packets(mode: str, wave_height_m: float, seconds: float = 1.0) -> tuple[PacketBatch, Vlp16Spec, ScenarioRun]:
    run, world = _run(wave_height_m)
    spec = Vlp16Spec(return_mode=mode)
    sim = Vlp16Sim(spec, world, run.wave_field, np.random.default_rng(7), run.track.start_ns)
    t0 = run.track.start_ns + SECOND_NS
    return sim.packets(run.track, t0, t0 + round(seconds * SECOND_NS)), spec, run


def _sweeps(batch: PacketBatch) -> list:  # type: ignore[type-arg]
    assembler = ScanAssembler()
    return [s for s in assembler.push(decode_packets(batch.raw, batch.stamp_ns)) if s.complete]


@pytest.mark.parametrize(("mode", "per_second"), [("strongest", 754), ("last", 754), ("dual", 1508)])
def test_packet_rate_and_stamps(mode: str, per_second: int) -> None:
    batch, _, _ = _packets(mode, 0.0)
    assert abs(len(batch) - per_second) <= 1
    pk = batch.raw.view(PACKET_DTYPE)[:, 0]
    assert set(pk["return_mode"].tolist()) == {int(ReturnMode[mode.upper()])}
    # Top-of-hour stamps are the first firing's microseconds past the hour; receive stamps come after it.
    np.testing.assert_array_equal(pk["toh_us"].astype(np.int64) * 1000, batch.first_firing_ns % NS_PER_HOUR)
    assert np.all(batch.stamp_ns > batch.first_firing_ns)
    spin_deg = np.diff(pk["blocks"]["azimuth"][:, 0].astype(float)) % 36000 / 100
    assert np.median(spin_deg) == pytest.approx(360 * 10 * 1 / per_second, rel=0.01)


def test_deskewed_points_lie_on_the_mesh_and_rigid_ones_do_not_in_waves() -> None:
    shares = {}
    for height in (0.0, 0.3):
        batch, spec, run = _packets("strongest", height, seconds=1.0)
        _, world = _run(height)
        sweeps = _sweeps(batch)
        assert len(sweeps) >= 8
        on = [share_on_surface(s.cloud, run.track, spec.mount, world, deskew=True) for s in sweeps]
        off = [share_on_surface(s.cloud, run.track, spec.mount, world, deskew=False) for s in sweeps]
        shares[height] = (min(on), float(np.mean(off)))
        assert min(on) >= 0.95, f"deskewed sweeps in {height} m waves: {on}"
    # In 30 cm / 2 s waves the boat rolls through the 0.1 s sweep: placed rigidly, far points leave the mesh.
    assert shares[0.3][1] < shares[0.3][0] - 0.03, shares
    assert shares[0.3][1] < shares[0.0][1], shares


def test_no_point_comes_from_under_the_water() -> None:
    batch, spec, run = _packets("strongest", 0.3)
    for sweep in _sweeps(batch)[:3]:
        xyz_W = sweep_in_world(sweep.cloud, run.track, spec.mount, deskew=True)
        t_s = (sweep.cloud.time_ns - run.track.start_ns) / 1e9
        surface = run.wave_field.elevation_at(xyz_W[:, 0], xyz_W[:, 1], t_s)
        # Spray returns sit on the water; range noise (1.5 cm) is the only way below it.
        assert np.mean(xyz_W[:, 2] < surface - 0.1) < 1e-3


def test_dual_mode_holds_last_and_strongest_and_splits_on_edges() -> None:
    batch, _, _ = _packets("dual", 0.0)
    blocks = batch.raw.view(PACKET_DTYPE)[:, 0]["blocks"]
    last, strongest = blocks[:, 0::2]["channels"]["distance"], blocks[:, 1::2]["channels"]["distance"]
    np.testing.assert_array_equal(blocks[:, 0::2]["azimuth"], blocks[:, 1::2]["azimuth"])
    both = (last > 0) & (strongest > 0)
    split = both & (last != strongest)
    # Piles and beams have edges: some beams split in two returns, never with the last one nearer.
    assert 0.001 < split.sum() / both.sum() < 0.2
    assert np.all(last[split] > strongest[split])


def test_velodyne_decoder_reads_the_simulated_packets_as_we_do(tmp_path: Path) -> None:
    batch, _, _ = _packets("dual", 0.3, seconds=0.3)
    ours = decode_packets(batch.raw, batch.stamp_ns)
    device_s, theirs = decode_with_velodyne_decoder(vd, (r.tobytes() for r in batch.raw), batch.stamp_ns, tmp_path)
    assert len(theirs) == len(ours) > 10_000
    their_time = device_s + theirs[:, 4].astype(np.float64) - ours.time_ns.min() / 1e9
    our_time = (ours.time_ns - ours.time_ns.min()) / 1e9
    _, match = cKDTree(np.column_stack([theirs[:, :3], their_time * 1e3])).query(
        np.column_stack([ours.xyz_m, our_time * 1e3])
    )
    assert len(np.unique(match)) == len(ours)
    assert np.max(np.linalg.norm(ours.xyz_m - theirs[match, :3], axis=1)) < 0.001
    assert np.array_equal(ours.ring, theirs[match, 6].astype(np.uint16))
