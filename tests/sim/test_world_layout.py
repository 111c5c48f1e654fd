"""Layouts of the worlds: validation naming the bad key, derived geometry, materials, and the mesh primitives."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from pierlio.core.errors import ConfigError, SimError
from pierlio.core.model import StrictModel, validate_mapping
from pierlio.sim.world import (
    MeshBuilder,
    Part,
    PierLayout,
    PierMaterials,
    PoolLayout,
    PortLayout,
    World,
    pool_hall,
    port,
)
from pierlio.sim.world.mesh import MAX_EDGE_M, FloatArray, IntArray, box_mesh, vertical_cylinder_mesh


def _signed_volume(vertices: FloatArray, triangles: IntArray) -> float:
    """Divergence theorem: positive exactly when a closed mesh's triangles are wound outward."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


@pytest.mark.parametrize(
    ("model", "data", "key"),
    [
        (PierLayout, {"deck_height_m": 1.5}, "deck_height_m"),
        (PierLayout, {"deck_height_m": 4.0}, "deck_height_m"),
        (PierLayout, {"pile_diameter_m": 0.2}, "pile_diameter_m"),
        (PierLayout, {"pile_diameter_m": 1.5}, "pile_diameter_m"),
        (PierLayout, {"pile_spacing_m": 1.0}, "pile_spacing_m"),
        (PierLayout, {"pile_spacing_m": 12.0}, "pile_spacing_m"),
        (PierLayout, {"length_m": 3.0}, "pile_spacing_m"),  # shorter than one pile pitch
        (PierLayout, {"pile_rows_y_m": [6.0, 2.0]}, "pile_rows_y_m"),
        (PierLayout, {"pile_rows_y_m": [2.0, 12.0]}, "pile_rows_y_m"),
        (PierLayout, {"pile_rows_y_m": []}, "pile_rows_y_m"),
        (PierLayout, {"materials": {"deck": 1.5}}, "materials.deck"),
        (PortLayout, {"quay_x_min_m": 10.0, "quay_x_max_m": 5.0}, "quay_x_max_m"),
        (PortLayout, {"fender_bottom_z_m": -5.0}, "fender_bottom_z_m"),
        (PortLayout, {"fender_bottom_z_m": 2.0}, "fender_bottom_z_m"),
        (PortLayout, {"water_depth_m": 0.0}, "water_depth_m"),
        (PoolLayout, {"pool_x_max_m": -7.0}, "pool_x_max_m"),
        (PoolLayout, {"door_center_m": 10.5}, "door_center_m"),  # into the second pillar of the north wall
        (PoolLayout, {"door_center_m": 40.0}, "door_center_m"),
        (PoolLayout, {"cameras": [{"wall": "east", "along_m": 30.0, "z_m": 4.0}]}, "cameras"),
        (PoolLayout, {"cameras": [{"wall": "roof", "along_m": 3.0, "z_m": 4.0}]}, "cameras.0.wall"),
        (PoolLayout, {"pillar_size_m": 3.0}, "pillar_size_m"),
        (PoolLayout, {"wave_flaps": 40, "wave_flap_gap_m": 0.3}, "wave_flap_gap_m"),
    ],
)
def test_invalid_layout_values_name_the_key(model: type[StrictModel], data: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        validate_mapping(model, data, "world")
    message = str(err.value)
    assert message.startswith(f"world: '{key}'")
    assert "\n" not in message


def test_a_typo_is_an_unknown_key() -> None:
    with pytest.raises(ConfigError, match="unknown key 'deck_hieght_m'"):
        validate_mapping(PierLayout, {"deck_hieght_m": 2.5}, "pier")


def test_pier_outside_the_quay_is_refused() -> None:
    with pytest.raises(ConfigError, match="x0_m"):
        port(PortLayout(quay_x_min_m=-20.0, quay_x_max_m=30.0), PierLayout())


def test_default_pier_geometry() -> None:
    pier = PierLayout()
    assert pier.lanes_y_m() == (4.0, 8.0)
    np.testing.assert_allclose(pier.pile_x_m(), np.arange(2.0, 40.0, 4.0))
    assert pier.pile_centers_xy().shape == (30, 2)
    assert pier.beam_bottom_z_m == pytest.approx(2.0)
    under = pier.is_under_deck([20.0, 20.0, -1.0, 41.0, 39.9], [6.0, 12.5, 6.0, 6.0, 11.9])
    assert list(under) == [True, False, False, False, True]


def test_lanes_and_piles_follow_the_layout() -> None:
    pier = PierLayout(x0_m=-10.0, length_m=30.0, pile_spacing_m=6.0, width_m=16.0, pile_rows_y_m=(3.0, 8.0, 15.0))
    assert pier.lanes_y_m() == (5.5, 11.5)
    np.testing.assert_allclose(pier.pile_x_m(), [-7.0, -1.0, 5.0, 11.0, 17.0])
    world = port(PortLayout(), pier)
    piles = [name for name in world.part_names if name.startswith("pier/pile_")]
    assert len(piles) == 15
    # A ray along each lane under the deck passes between the piles without hitting one.
    for lane in pier.lanes_y_m():
        hits = world.cast(np.array([-15.0, lane, 0.5]), np.array([[1.0, 0.0, 0.0]]), 100.0)
        assert np.isinf(hits.range_m[0])
    # Along a pile row it meets the first pile's surface.
    hits = world.cast(np.array([-15.0, 8.0, 0.5]), np.array([[1.0, 0.0, 0.0]]), 100.0)
    assert hits.range_m[0] == pytest.approx(8.0 - pier.pile_diameter_m / 2, abs=1e-3)


def test_overridden_materials_reach_the_hits() -> None:
    pier = PierLayout(materials=PierMaterials(deck=0.9, pile=0.05))
    world = port(PortLayout(), pier)
    up = world.cast(np.array([20.0, 4.0, 0.4]), np.array([[0.0, 0.0, 1.0]]))
    side = world.cast(np.array([20.0, 6.0, 0.4]), np.array([[1.0, 0.0, 0.0]]))
    assert up.reflectivity[0] == pytest.approx(0.9)
    assert side.reflectivity[0] == pytest.approx(0.05)
    fender = world.cast(np.array([-56.0, 5.0, 0.5]), np.array([[0.0, -1.0, 0.0]]))
    assert world.part_names[fender.part[0]].startswith("quay/fender_")
    assert fender.range_m[0] == pytest.approx(5.0 - PortLayout().fender_proud_m, abs=1e-3)
    assert fender.reflectivity[0] < up.reflectivity[0]


def test_quay_stops_rays_from_leaking_inland() -> None:
    world = port()
    rng = np.random.default_rng(2)
    azimuth = rng.uniform(-np.pi, 0.0, 2000)  # all heading towards the quay (-y)
    elevation = rng.uniform(-0.3, 0.0, 2000)
    directions = np.column_stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    hits = world.cast(np.array([-20.0, 3.0, 0.5]), directions, 500.0)
    points = np.array([-20.0, 3.0, 0.5]) + hits.range_m[hits.hit, None] * directions[hits.hit]
    assert hits.hit.mean() > 0.9  # misses only past the quay's ends
    assert np.all(points[:, 1] >= -1e-4)  # nothing is seen behind the wall face


def test_pool_hall_follows_its_layout() -> None:
    layout = PoolLayout(pool_x_max_m=27.0, wall_height_m=9.0, door_wall="east", door_center_m=7.0, pillars_per_side=2)
    hall = pool_hall(layout)
    up = hall.cast(np.array([20.0, 0.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))
    assert up.range_m[0] == pytest.approx(8.0, abs=1e-3)
    # The door recess is now in the east wall: 7 m along it from its south end at y = -5.5.
    door = hall.cast(np.array([20.0, 1.5, 1.0]), np.array([[1.0, 0.0, 0.0]]))
    assert hall.part_names[door.part[0]] == "hall/door"
    assert door.range_m[0] == pytest.approx(27.0 + 1.5 + 0.3 + 0.6 - 20.0, abs=1e-3)
    assert sum(name.startswith("hall/pillar_") for name in hall.part_names) == 4


Corner = tuple[float, float, float]


@pytest.mark.parametrize(("lo", "hi"), [((0.0, 0.0, 0.0), (1.0, 2.0, 3.0)), ((-4.0, 1.0, -2.0), (12.5, 1.3, 5.0))])
def test_box_mesh_is_closed_outward_and_finely_cut(lo: Corner, hi: Corner) -> None:
    vertices, triangles = box_mesh(lo, hi)
    assert _signed_volume(vertices, triangles) == pytest.approx(float(np.prod(np.subtract(hi, lo))))
    edges = vertices[triangles] - np.roll(vertices[triangles], 1, axis=1)
    longest = np.linalg.norm(edges, axis=2).max()
    assert longest <= MAX_EDGE_M * np.sqrt(2.0) + 1e-9
    np.testing.assert_allclose(vertices.min(axis=0), lo)
    np.testing.assert_allclose(vertices.max(axis=0), hi)


def test_cylinder_mesh_is_closed_outward_with_vertices_on_the_circle() -> None:
    center, radius, segments = (3.0, -2.0), 0.35, 48
    vertices, triangles = vertical_cylinder_mesh(center, radius, -4.0, 2.0, segments)
    prism_area = 0.5 * segments * radius**2 * np.sin(2.0 * np.pi / segments)
    assert _signed_volume(vertices, triangles) == pytest.approx(prism_area * 6.0)
    rim = vertices[np.hypot(vertices[:, 0] - center[0], vertices[:, 1] - center[1]) > 1e-9]
    np.testing.assert_allclose(np.hypot(rim[:, 0] - center[0], rim[:, 1] - center[1]), radius)
    assert len(np.unique(vertices[:, 2])) == 7  # 6 m cut into 1 m rings


def test_builder_and_world_refuse_bad_parts() -> None:
    builder = MeshBuilder()
    builder.add_box(Part("a", "concrete", 0.4), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    with pytest.raises(SimError, match="duplicate part name 'a'"):
        builder.add_box(Part("a", "concrete", 0.4), (2.0, 0.0, 0.0), (3.0, 1.0, 1.0))
    with pytest.raises(SimError, match="outside"):
        builder.add_box(Part("b", "concrete", 1.4), (2.0, 0.0, 0.0), (3.0, 1.0, 1.0))
    with pytest.raises(SimError, match="hi > lo"):
        box_mesh((0.0, 0.0, 0.0), (1.0, 0.0, 1.0))
    with pytest.raises(SimError, match="at least one part"):
        World.from_builder("empty", MeshBuilder())
    world = World.from_builder("cube", builder)
    assert world.part_id("a") == 0
    with pytest.raises(SimError, match="no part 'z'"):
        world.part_id("z")
