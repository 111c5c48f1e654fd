"""The open sea beside a quay, with an open-pile wharf (the pier) standing out from the quay wall.

Layout in W (ENU, z = 0 mean water level): the quay wall is the plane y = 0 facing +y, water at y > 0, solid
land behind it (y < 0) so no ray leaks under or through the quay. The pier deck covers x in [x0, x0 + length],
y in [0, width]; beams hang under it, transverse at every pile x and longitudinal over every pile row, and the
piles stand from the seabed to the beam bottoms. The seaward edge y = width is open. There is no seabed mesh
and no far shore: away from the quay and the pier a ray meets nothing.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, ValidationInfo, field_validator

from pierlio.core.errors import ConfigError
from pierlio.core.model import StrictModel
from pierlio.sim.world.mesh import FloatArray, MeshBuilder, Part, Reflectivity
from pierlio.sim.world.scene import World, combine

_BOLLARD_SEGMENTS = 16
_EPS = 1e-9


class QuayMaterials(StrictModel):
    """LiDAR reflectivity of the quay's surfaces (Lambertian share returned at normal incidence)."""

    quay: Reflectivity = 0.4  # weathered concrete
    fender: Reflectivity = 0.08  # black rubber on a dark steel panel
    bollard: Reflectivity = 0.15  # painted cast steel, weathered


class PierMaterials(StrictModel):
    """LiDAR reflectivity of the pier's surfaces."""

    deck: Reflectivity = 0.35  # concrete slab underside, often damp
    pile: Reflectivity = 0.3  # concrete, darkened by marine growth near the water
    beam: Reflectivity = 0.35  # concrete


class PortLayout(StrictModel):
    """The quay: wall, land behind it, fender panels on its face and bollards on its top."""

    quay_x_min_m: float = -60.0
    quay_x_max_m: float = 60.0
    quay_top_m: float = Field(default=3.0, gt=0.0, le=10.0)
    water_depth_m: float = Field(default=4.0, gt=0.0, le=50.0)
    land_depth_m: float = Field(default=30.0, ge=2.0, le=500.0, description="land box behind the wall (-y)")
    fender_spacing_m: float = Field(default=8.0, gt=0.0)
    fender_width_m: float = Field(default=1.0, gt=0.0)
    fender_height_m: float = Field(default=1.5, gt=0.0)
    fender_proud_m: float = Field(default=0.25, gt=0.0, le=2.0)
    fender_bottom_z_m: float = -0.25
    bollard_spacing_m: float = Field(default=10.0, gt=0.0)
    bollard_diameter_m: float = Field(default=0.35, gt=0.0, le=1.5)
    bollard_height_m: float = Field(default=0.45, gt=0.0, le=2.0)
    bollard_setback_m: float = Field(default=0.8, gt=0.0, description="bollard axis behind the wall face")
    materials: QuayMaterials = QuayMaterials()

    @field_validator("quay_x_max_m")
    @classmethod
    def _span(cls, value: float, info: ValidationInfo) -> float:
        low = info.data.get("quay_x_min_m")
        if low is not None and value < low + 10.0:
            raise ValueError(f"must be at least 10 m beyond quay_x_min_m ({low})")
        return value

    @field_validator("fender_width_m")
    @classmethod
    def _fender_fits(cls, value: float, info: ValidationInfo) -> float:
        spacing = info.data.get("fender_spacing_m")
        if spacing is not None and value >= spacing:
            raise ValueError(f"must be less than fender_spacing_m ({spacing})")
        return value

    @field_validator("fender_bottom_z_m")
    @classmethod
    def _fender_on_wall(cls, value: float, info: ValidationInfo) -> float:
        depth, top, height = (info.data.get(key) for key in ("water_depth_m", "quay_top_m", "fender_height_m"))
        if depth is not None and value < -depth:
            raise ValueError(f"fender would reach below the seabed (-{depth} m)")
        if top is not None and height is not None and value + height > top:
            raise ValueError(f"fender top {value + height} m would stand above the quay top ({top} m)")
        return value

    @field_validator("bollard_setback_m")
    @classmethod
    def _bollard_on_land(cls, value: float, info: ValidationInfo) -> float:
        diameter, land = info.data.get("bollard_diameter_m"), info.data.get("land_depth_m")
        if diameter is not None and value < diameter / 2.0:
            raise ValueError(f"bollard (diameter {diameter} m) would overhang the wall face")
        if land is not None and value > land - 1.0:
            raise ValueError(f"bollard would stand off the back of the land ({land} m deep)")
        return value


class PierLayout(StrictModel):
    """An open-pile wharf: deck slab on a beam grid on piles, from the quay wall (y = 0) to y = width_m."""

    x0_m: float = 0.0
    length_m: float = Field(default=40.0, gt=0.0, le=1000.0)
    width_m: float = Field(default=12.0, gt=0.0, le=200.0)
    deck_height_m: float = Field(default=2.5, ge=2.0, le=3.5, description="slab underside above mean water")
    deck_thickness_m: float = Field(default=0.5, gt=0.0, le=2.0)
    beam_depth_m: float = Field(default=0.5, gt=0.0, le=1.0)
    beam_width_m: float = Field(default=0.4, gt=0.0, le=1.5)
    pile_diameter_m: float = Field(default=0.7, ge=0.3, le=1.2)
    pile_spacing_m: float = Field(default=4.0, ge=2.0, le=10.0, description="pile pitch along x")
    pile_rows_y_m: tuple[float, ...] = (2.0, 6.0, 10.0)
    pile_segments: int = Field(default=48, ge=8, le=256, description="prism sides approximating each pile")
    materials: PierMaterials = PierMaterials()

    @field_validator("pile_spacing_m")
    @classmethod
    def _one_pile_at_least(cls, value: float, info: ValidationInfo) -> float:
        length = info.data.get("length_m")
        if length is not None and value > length:
            raise ValueError(f"must not exceed length_m ({length}): the pier would have no piles")
        return value

    @field_validator("pile_rows_y_m")
    @classmethod
    def _rows_under_deck(cls, rows: tuple[float, ...], info: ValidationInfo) -> tuple[float, ...]:
        width, diameter = info.data.get("width_m"), info.data.get("pile_diameter_m")
        if not rows:
            raise ValueError("needs at least one pile row")
        if any(b - a <= (diameter or 0.0) for a, b in itertools.pairwise(rows)):
            raise ValueError("rows must increase by more than pile_diameter_m")
        if diameter is not None and width is not None and (rows[0] < diameter / 2 or rows[-1] > width - diameter / 2):
            raise ValueError(f"every pile must stand under the deck (y in [0, {width}])")
        return rows

    @property
    def beam_bottom_z_m(self) -> float:
        """Height of the beam soffits (the lowest structure) above mean water."""
        return self.deck_height_m - self.beam_depth_m

    def pile_x_m(self) -> FloatArray:
        """x of each pile column: pile_spacing/2 from the pier's x0 end, then every pile_spacing."""
        count = int(np.floor(self.length_m / self.pile_spacing_m + _EPS))
        return self.x0_m + self.pile_spacing_m * (np.arange(count, dtype=np.float64) + 0.5)

    def pile_centers_xy(self) -> FloatArray:
        """(k, 2) pile axes, row by row (all x of the first row, then the next row)."""
        xs = self.pile_x_m()
        rows = np.asarray(self.pile_rows_y_m, dtype=np.float64)
        return np.column_stack([np.tile(xs, len(rows)), np.repeat(rows, len(xs))])

    def lanes_y_m(self) -> tuple[float, ...]:
        """y of the middle of each clear lane between neighbouring pile rows."""
        rows = self.pile_rows_y_m
        return tuple((a + b) / 2.0 for a, b in itertools.pairwise(rows))

    def is_under_deck(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.bool_]:
        """True where the horizontal position (x, y) lies under the deck slab's footprint."""
        x, y = np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64)
        inside_x = (x >= self.x0_m) & (x <= self.x0_m + self.length_m)
        return np.asarray(inside_x & (y >= 0.0) & (y <= self.width_m))


def quay_world(layout: PortLayout) -> World:
    """The quay wall with the land behind it, fender panels on its face and bollards on its top."""
    mats = layout.materials
    builder = MeshBuilder()
    lo = (layout.quay_x_min_m, -layout.land_depth_m, -layout.water_depth_m)
    builder.add_box(Part("quay", "concrete", mats.quay), lo, (layout.quay_x_max_m, 0.0, layout.quay_top_m))
    span = layout.quay_x_max_m - layout.quay_x_min_m
    fender_count = int(np.floor(span / layout.fender_spacing_m + _EPS))
    for k in range(fender_count):
        x = layout.quay_x_min_m + layout.fender_spacing_m * (k + 0.5)
        z0 = layout.fender_bottom_z_m
        builder.add_box(
            Part(f"quay/fender_{k:02d}", "rubber", mats.fender),
            (x - layout.fender_width_m / 2, 0.0, z0),
            (x + layout.fender_width_m / 2, layout.fender_proud_m, z0 + layout.fender_height_m),
        )
    bollard_count = int(np.floor(span / layout.bollard_spacing_m + _EPS))
    for k in range(bollard_count):
        x = layout.quay_x_min_m + layout.bollard_spacing_m * (k + 0.5)
        top = layout.quay_top_m
        builder.add_cylinder(
            Part(f"quay/bollard_{k:02d}", "steel", mats.bollard),
            (x, -layout.bollard_setback_m),
            layout.bollard_diameter_m / 2,
            (top, top + layout.bollard_height_m),
            _BOLLARD_SEGMENTS,
        )
    return World.from_builder("quay", builder)


def pier_world(layout: PierLayout, water_depth_m: float) -> World:
    """The pier's deck, beam grid and piles; piles stand on a seabed ``water_depth_m`` below mean water."""
    if not water_depth_m > 0:
        raise ConfigError(f"pier: water_depth_m must be > 0, got {water_depth_m}")
    mats = layout.materials
    x0, x1, width = layout.x0_m, layout.x0_m + layout.length_m, layout.width_m
    soffit, bottom = layout.deck_height_m, layout.beam_bottom_z_m
    half_beam = layout.beam_width_m / 2
    builder = MeshBuilder()
    deck = Part("pier/deck", "concrete", mats.deck)
    builder.add_box(deck, (x0, 0.0, soffit), (x1, width, soffit + layout.deck_thickness_m))
    for k, x in enumerate(layout.pile_x_m()):
        part = Part(f"pier/beam_t{k:02d}", "concrete", mats.beam)
        builder.add_box(part, (x - half_beam, 0.0, bottom), (x + half_beam, width, soffit))
    for row, y in enumerate(layout.pile_rows_y_m):
        part = Part(f"pier/beam_l{row}", "concrete", mats.beam)
        builder.add_box(part, (x0, y - half_beam, bottom), (x1, y + half_beam, soffit))
    columns = len(layout.pile_x_m())
    for index, (x, y) in enumerate(layout.pile_centers_xy()):
        part = Part(f"pier/pile_r{index // columns}_{index % columns:02d}", "concrete", mats.pile)
        radius = layout.pile_diameter_m / 2
        builder.add_cylinder(part, (float(x), float(y)), radius, (-water_depth_m, bottom), layout.pile_segments)
    return World.from_builder("pier", builder)


def port(port_layout: PortLayout | None = None, pier_layout: PierLayout | None = None) -> World:
    """The quay and the pier as one world; the pier must stand along the quay's x span."""
    port_layout = port_layout or PortLayout()
    pier_layout = pier_layout or PierLayout()
    x1 = pier_layout.x0_m + pier_layout.length_m
    if pier_layout.x0_m < port_layout.quay_x_min_m or x1 > port_layout.quay_x_max_m:
        raise ConfigError(
            f"pier: x0_m..x0_m+length_m = {pier_layout.x0_m}..{x1} must lie within the quay's "
            f"quay_x_min_m..quay_x_max_m = {port_layout.quay_x_min_m}..{port_layout.quay_x_max_m}"
        )
    return combine("port", [quay_world(port_layout), pier_world(pier_layout, port_layout.water_depth_m)])
