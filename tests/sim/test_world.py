"""Ray casting, sky visibility and surface distances in the port, pool-hall and loaded-mesh worlds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pierlio.core.errors import SimError
from pierlio.sim.world import (
    PierLayout,
    PortLayout,
    SkyView,
    World,
    combine,
    load_mesh,
    pier_world,
    pool_hall,
    port,
    quay_world,
    sky_directions,
)
from pierlio.sim.world.mesh import FloatArray

UP = np.array([[0.0, 0.0, 1.0]])
SENSOR_Z_M = 0.4
# Two pier layouts that differ in every dimension the tests depend on.
PIERS = [
    PierLayout(),
    PierLayout(
        deck_height_m=3.2, pile_spacing_m=6.0, pile_diameter_m=1.0, width_m=15.0, pile_rows_y_m=(2.5, 7.5, 12.5)
    ),
]


def _between_piles(pier: PierLayout) -> tuple[float, float]:
    """(x, y) in the middle of the pier, half-way between pile columns, in the first lane."""
    xs = pier.pile_x_m()
    k = len(xs) // 2
    return float((xs[k - 1] + xs[k]) / 2), pier.lanes_y_m()[0]


@pytest.fixture(scope="module", params=range(len(PIERS)), ids=["default_pier", "tall_wide_pier"])
def pier_and_world(request: pytest.FixtureRequest) -> tuple[PierLayout, World]:
    pier = PIERS[request.param]
    return pier, port(PortLayout(), pier)


@pytest.fixture(scope="module")
def hall() -> World:
    return pool_hall()


def _unit_rays(rng: np.random.Generator, n: int) -> FloatArray:
    directions = rng.normal(size=(n, 3))
    return np.asarray(directions / np.linalg.norm(directions, axis=1, keepdims=True), dtype=np.float64)


def test_ray_up_under_deck_hits_underside(pier_and_world: tuple[PierLayout, World]) -> None:
    pier, world = pier_and_world
    x, y = _between_piles(pier)
    hits = world.cast(np.array([[x, y, SENSOR_Z_M]]), UP, 50.0)
    assert hits.range_m[0] == pytest.approx(pier.deck_height_m - SENSOR_Z_M, abs=1e-3)
    assert world.part_names[hits.part[0]] == "pier/deck"
    np.testing.assert_allclose(hits.normal_W[0], [0.0, 0.0, -1.0], atol=1e-6)  # turned to face the sensor
    assert hits.cos_incidence[0] == pytest.approx(1.0)
    assert hits.reflectivity[0] == pytest.approx(pier.materials.deck)


def test_horizontal_ray_hits_pile_surface(pier_and_world: tuple[PierLayout, World]) -> None:
    pier, world = pier_and_world
    pile_x, row_y, radius = float(pier.pile_x_m()[3]), pier.pile_rows_y_m[1], pier.pile_diameter_m / 2
    standoff = 1.7
    hits = world.cast(np.array([[pile_x - standoff, row_y, SENSOR_Z_M]]), np.array([[1.0, 0.0, 0.0]]), 50.0)
    assert hits.range_m[0] == pytest.approx(standoff - radius, abs=1e-3)
    assert world.part_names[hits.part[0]].startswith("pier/pile_r1_")
    # From other bearings the facets are nearer than the true circle by at most the sagitta.
    bearing = np.radians(np.arange(0.0, 360.0, 7.3))
    directions = np.column_stack([np.cos(bearing), np.sin(bearing), np.zeros_like(bearing)])
    origins = np.array([pile_x, row_y, SENSOR_Z_M]) - standoff * directions
    ranges = world.cast(origins, directions, 50.0).range_m
    sagitta = radius * (1.0 - np.cos(np.pi / pier.pile_segments))
    assert np.all(ranges >= standoff - radius - 1e-4)
    assert np.all(ranges <= standoff - radius * np.cos(np.pi / pier.pile_segments) + 1e-4)
    assert sagitta < 2e-3


def test_ray_up_in_open_water_misses() -> None:
    world = port()
    hits = world.cast(np.array([[-30.0, 40.0, SENSOR_Z_M], [25.0, 20.0, SENSOR_Z_M]]), np.repeat(UP, 2, axis=0))
    assert np.all(np.isinf(hits.range_m))
    assert np.all(hits.part == -1)
    assert np.all(hits.normal_W == 0.0)
    assert np.all(hits.reflectivity == 0.0)
    assert not hits.hit.any()


def test_max_range_turns_far_hits_into_misses() -> None:
    pier = PierLayout()
    x, y = _between_piles(pier)
    world = port(PortLayout(), pier)
    gap = pier.deck_height_m - SENSOR_Z_M
    assert np.isfinite(world.cast(np.array([[x, y, SENSOR_Z_M]]), UP, gap + 0.01).range_m[0])
    assert np.isinf(world.cast(np.array([[x, y, SENSOR_Z_M]]), UP, gap - 0.01).range_m[0])


def test_sky_visibility_open_under_and_at_the_edge(pier_and_world: tuple[PierLayout, World]) -> None:
    pier, world = pier_and_world
    x_mid, lane = _between_piles(pier)
    points = np.array(
        [
            [pier.x0_m - 45.0, 45.0, 0.6],  # open water, far from the pier and the quay
            [x_mid, lane, 0.6],  # under the deck's middle
            [x_mid, pier.width_m + 0.05, 0.6],  # just outside the seaward edge
        ]
    )
    visibility = world.sky_visibility(points)
    assert visibility[0] >= 0.9
    assert visibility[1] < 0.1
    assert 0.3 < visibility[2] < 0.75
    assert list(world.sky_view(points)) == [SkyView.OPEN, SkyView.BLOCKED, SkyView.PARTIAL]


def test_sky_visibility_falls_as_the_mask_drops() -> None:
    world = port()
    near_quay = np.array([[-30.0, 8.0, 0.6]])  # the quay top stands ~20 deg above the horizon here
    low_mask, high_mask = world.sky_visibility(near_quay, 5.0)[0], world.sky_visibility(near_quay, 25.0)[0]
    assert low_mask < high_mask
    assert high_mask == pytest.approx(1.0)


def test_sky_directions_cover_the_cap_evenly() -> None:
    directions = sky_directions(10.0)
    z_min = np.sin(np.radians(10.0))
    assert directions.shape == (256, 3)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-12)
    assert directions[:, 2].min() > z_min
    # Equal solid angle on the cap means z is uniform on [z_min, 1]: mean and spread match the uniform law.
    assert directions[:, 2].mean() == pytest.approx((1.0 + z_min) / 2, abs=1e-3)
    assert directions[:, 2].std() == pytest.approx((1.0 - z_min) / np.sqrt(12.0), abs=2e-3)
    # Horizontally the golden-angle spiral is balanced: no side of the sky is favoured.
    assert np.linalg.norm(directions[:, :2].mean(axis=0)) < 0.02
    np.testing.assert_array_equal(directions, sky_directions(10.0))


def test_hit_points_lie_on_the_surface(hall: World) -> None:
    rng = np.random.default_rng(7)
    world = port()
    for where, origin in ((world, [20.0, 4.0, 0.5]), (world, [10.0, 25.0, 1.0]), (hall, [2.5, 2.5, 0.5])):
        directions = _unit_rays(rng, 4000)
        hits = where.cast(np.array(origin), directions, 200.0)
        points = np.array(origin) + hits.range_m[hits.hit, None] * directions[hits.hit]
        assert hits.hit.sum() > 100
        assert np.max(where.distance_to_surface(points)) < 1e-4


def test_distance_to_surface_of_a_known_point() -> None:
    pier = PierLayout()
    x, y = _between_piles(pier)
    # 1 m under the slab; beams and piles are all farther (about 1.9 m and 2.5 m).
    assert port(PortLayout(), pier).distance_to_surface(np.array([[x, y, pier.deck_height_m - 1.0]]))[0] == (
        pytest.approx(1.0, abs=1e-4)
    )


def test_normals_face_the_rays_and_incidence_matches() -> None:
    rng = np.random.default_rng(3)
    world = port()
    directions = _unit_rays(rng, 5000)
    hits = world.cast(np.array([20.0, 4.0, 0.5]), directions, 100.0)
    dots = np.einsum("ij,ij->i", hits.normal_W[hits.hit], directions[hits.hit])
    assert np.all(dots <= 1e-9)
    np.testing.assert_allclose(hits.cos_incidence[hits.hit], -dots, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(hits.normal_W[hits.hit], axis=1), 1.0, atol=1e-5)
    table = np.array([part.reflectivity for part in world.parts])
    np.testing.assert_array_equal(hits.reflectivity[hits.hit], table[hits.part[hits.hit]])


def test_normals_face_the_ray_whatever_the_winding() -> None:
    # A user's mesh may be wound either way (or be seen from inside): normals still turn towards the sensor.
    hall = pool_hall()
    reversed_hall = World("reversed", hall.vertices_W, hall.triangles[:, ::-1], hall.triangle_part, hall.parts)
    directions = _unit_rays(np.random.default_rng(4), 2000)
    for world in (hall, reversed_hall):
        hits = world.cast(np.array([0.0, 0.0, 1.0]), directions)
        assert np.all(np.einsum("ij,ij->i", hits.normal_W, directions) < 0.0)


def test_pool_hall_is_closed_and_has_its_landmarks(hall: World) -> None:
    rng = np.random.default_rng(11)
    for start in ([0.0, 0.0, 0.5], [5.0, 5.0, 0.3], [-7.0, 7.5, 1.0]):
        assert hall.cast(np.array(start), _unit_rays(rng, 20000)).hit.all()  # no ray leaves the hall
    origin = np.array([0.0, 0.0, 1.0])
    cases = [
        ([0.0, -1.0, 0.0], 5.5, "hall/wall_south"),  # pool edge at y = -4, deck 1.5 m wide
        ([0.0, 0.0, 1.0], 6.0, "hall/ceiling"),  # 7 m above the water
        ([-1.0, 0.0, 0.0], 9.5, "hall/wall_west"),  # passes over the 0.6 m wave flaps
    ]
    for direction, expected, part in cases:
        hits = hall.cast(origin, np.array([direction]))
        assert hits.range_m[0] == pytest.approx(expected, abs=1e-3)
        assert hall.part_names[hits.part[0]] == part
    low = hall.cast(np.array([0.0, 0.0, 0.4]), np.array([[-1.0, 0.0, 0.0]]))
    assert hall.part_names[low.part[0]].startswith("hall/wave_flap_")
    assert low.range_m[0] == pytest.approx(8.0 - 0.3, abs=1e-3)
    door = hall.cast(np.array([4.5, 0.0, 1.0]), np.array([[0.0, 1.0, 0.0]]))  # door centre 14 m along the north wall
    assert hall.part_names[door.part[0]] == "hall/door"
    assert door.range_m[0] == pytest.approx(9.5 + 0.3 + 0.6, abs=1e-3)


def test_combine_keeps_every_part_and_refuses_duplicates() -> None:
    quay, pier = quay_world(PortLayout()), pier_world(PierLayout(), 4.0)
    both = combine("port", [quay, pier])
    assert both.part_names == quay.part_names + pier.part_names
    assert len(both.triangles) == len(quay.triangles) + len(pier.triangles)
    assert sum(name.startswith("pier/pile_") for name in both.part_names) == 3 * 10
    with pytest.raises(SimError, match="not unique"):
        combine("twice", [pier, pier])


@pytest.mark.parametrize(
    ("origins", "directions", "max_range", "message"),
    [
        (np.zeros(3), np.array([[0.0, 0.0, 2.0]]), 10.0, "unit vectors"),
        (np.zeros((2, 3)), np.array([[0.0, 0.0, 1.0]]), 10.0, "differ in shape"),
        (np.zeros(3), np.array([[0.0, 1.0]]), 10.0, r"shape \(n, 3\)"),
        (np.zeros(3), np.array([[0.0, 0.0, 1.0]]), 0.0, "max_range_m"),
        (np.array([np.nan, 0.0, 0.0]), np.array([[0.0, 0.0, 1.0]]), 10.0, "non-finite"),
    ],
)
def test_cast_refuses_bad_input(origins: np.ndarray, directions: np.ndarray, max_range: float, message: str) -> None:
    with pytest.raises(SimError, match=message):
        port().cast(origins, directions, max_range)


# PLY stores doubles; open3d writes OBJ coordinates with 6 significant digits (0.1 mm at 60 m).
@pytest.mark.parametrize(("suffix", "tolerance_m"), [(".ply", 1e-5), (".obj", 2e-3)])
def test_save_and_load_round_trip(tmp_path: Path, suffix: str, tolerance_m: float) -> None:
    rng = np.random.default_rng(5)
    world = port()
    path = tmp_path / f"port{suffix}"
    world.save(path)
    loaded = load_mesh(path, reflectivity=0.25)
    assert loaded.part_names == ("port",)
    assert len(loaded.triangles) == len(world.triangles)
    origin, directions = np.array([20.0, 4.0, 0.5]), _unit_rays(rng, 3000)
    before, after = world.cast(origin, directions, 100.0), loaded.cast(origin, directions, 100.0)
    np.testing.assert_array_equal(before.hit, after.hit)
    np.testing.assert_allclose(after.range_m[after.hit], before.range_m[before.hit], atol=tolerance_m)
    assert np.all(after.reflectivity[after.hit] == 0.25)


def _write_ply(path: Path, vertices: int) -> Path:
    header = f"ply\nformat ascii 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\n"
    body = "".join(f"{k} 0 0\n" for k in range(vertices))
    path.write_text(header + "element face 0\nproperty list uchar int vertex_indices\nend_header\n" + body)
    return path


def test_load_mesh_refuses_bad_files(tmp_path: Path) -> None:
    noise = bytes(range(256)) * 4
    (tmp_path / "noise.ply").write_bytes(noise)
    (tmp_path / "noise.obj").write_bytes(noise)
    (tmp_path / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex lots\nend_header\n1 2 3\n")
    cases = [
        (tmp_path / "noise.ply", "not a PLY file"),
        (tmp_path / "noise.obj", "no vertices"),
        (tmp_path / "broken.ply", "no vertices"),
        (_write_ply(tmp_path / "empty.ply", 0), "no vertices"),
        (_write_ply(tmp_path / "cloud.ply", 3), "no triangles"),
        (tmp_path / "missing.obj", "no such mesh file"),
        (tmp_path / "model.stl", "expected .ply or .obj"),
    ]
    for path, message in cases:
        with pytest.raises(SimError, match=message) as err:
            load_mesh(path)
        assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_save_refuses_unknown_suffix_and_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="can only save"):
        port().save(tmp_path / "port.stl")
    with pytest.raises(SimError, match="does not exist"):
        port().save(tmp_path / "nowhere" / "port.ply")
