"""The paper's Table II setting: an indoor pool hall with a wave generator at one end.

Layout in W (ENU, z = 0 still water): the pool's water area is [pool_x_min, pool_x_max] x [pool_y_min, pool_y_max];
a deck (the pool edge) deck_height_m above the water and deck_width_m wide runs all round; the hall walls stand
on the deck's outer edge and carry a flat ceiling wall_height_m above the water. Pillars stand against both long
(x-direction) walls, a row of wave-maker flaps closes the x_min end of the pool, and a few wall-mounted boxes
(motion-capture cameras) and a door recess break the symmetry so that scan matching has something to hold on to.
The hall is closed: every ray from inside hits something.

Walls are named by the side of the hall they stand on: south (y min), north (y max), west (x min), east (x max).
Positions along a wall (``along_m``) are measured on its inner face from its west end (south/north walls) or its
south end (west/east walls).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pydantic import Field, ValidationInfo, field_validator

from pierlio.core.model import StrictModel
from pierlio.sim.world.mesh import MeshBuilder, Part, Reflectivity
from pierlio.sim.world.scene import World

WallName = Literal["south", "north", "west", "east"]
_CAMERA_SIZE_M = (0.2, 0.25, 0.15)  # along the wall, out from it, tall


class PoolMaterials(StrictModel):
    """LiDAR reflectivity of the hall's surfaces."""

    wall: Reflectivity = 0.7  # white painted block
    ceiling: Reflectivity = 0.6  # painted steel deck
    deck: Reflectivity = 0.5  # light tiles
    floor: Reflectivity = 0.3  # pool tiles (under water: normally masked)
    pillar: Reflectivity = 0.55  # painted concrete
    wave_generator: Reflectivity = 0.2  # dark steel flaps
    camera: Reflectivity = 0.1  # black camera housings
    door: Reflectivity = 0.4  # painted steel door


class WallMount(StrictModel):
    """A box fixed to the inner face of a wall, ``along_m`` along it and centred ``z_m`` above the water."""

    wall: WallName
    along_m: float = Field(ge=0.0)
    z_m: float


def _default_cameras() -> tuple[WallMount, ...]:
    spots: list[tuple[WallName, float, float]] = [
        ("north", 5.2, 4.5), ("north", 21.0, 5.0), ("south", 8.3, 4.8),
        ("south", 19.4, 4.2), ("east", 3.0, 5.5), ("west", 10.6, 4.6),
    ]  # fmt: skip
    return tuple(WallMount(wall=wall, along_m=along, z_m=z) for wall, along, z in spots)


def _inner_lengths(data: dict[str, Any]) -> dict[str, float] | None:
    """Inner-face length of each wall, or None while an earlier field is still invalid."""
    keys = ("pool_x_min_m", "pool_x_max_m", "pool_y_min_m", "pool_y_max_m", "deck_width_m")
    if any(key not in data for key in keys):
        return None
    along_x = data["pool_x_max_m"] - data["pool_x_min_m"] + 2 * data["deck_width_m"]
    along_y = data["pool_y_max_m"] - data["pool_y_min_m"] + 2 * data["deck_width_m"]
    return {"south": along_x, "north": along_x, "west": along_y, "east": along_y}


def _pillar_spans(length_m: float, count: int, size_m: float) -> list[tuple[float, float]]:
    """(u0, u1) of the pillars along a long wall: evenly spread, centred in equal shares of the wall."""
    centres = [length_m * (k + 0.5) / count for k in range(count)]
    return [(c - size_m / 2, c + size_m / 2) for c in centres]


class PoolLayout(StrictModel):
    """Dimensions of the pool hall (defaults: the 25 m x 12 m pool of the paper's Table II runs)."""

    pool_x_min_m: float = -8.0
    pool_x_max_m: float = 17.0
    pool_y_min_m: float = -4.0
    pool_y_max_m: float = 8.0
    pool_depth_m: float = Field(default=1.5, ge=0.3, le=10.0)
    deck_height_m: float = Field(default=0.3, gt=0.0, le=2.0, description="pool edge above the water")
    deck_width_m: float = Field(default=1.5, ge=0.5, le=10.0, description="pool edge to hall wall")
    wall_height_m: float = Field(default=7.0, ge=3.0, le=30.0, description="ceiling above the water")
    wall_thickness_m: float = Field(default=0.3, ge=0.1, le=1.0)
    pillars_per_side: int = Field(default=4, ge=0, le=20)
    pillar_size_m: float = Field(default=0.5, gt=0.0, le=2.0)
    wave_flaps: int = Field(default=8, ge=1, le=64)
    wave_flap_height_m: float = Field(default=0.6, gt=0.0, le=2.0, description="flap tops above the water")
    wave_flap_thickness_m: float = Field(default=0.3, gt=0.0, le=1.0)
    wave_flap_gap_m: float = Field(default=0.05, ge=0.0, le=0.5)
    door_wall: WallName = "north"
    door_width_m: float = Field(default=1.8, ge=0.5, le=6.0)
    door_height_m: float = Field(default=2.2, ge=1.0, le=6.0)
    door_recess_m: float = Field(default=0.6, gt=0.0, le=3.0, description="door leaf behind the wall's outer face")
    door_center_m: float = 14.0
    cameras: tuple[WallMount, ...] = Field(default_factory=_default_cameras)
    materials: PoolMaterials = PoolMaterials()

    @field_validator("pool_x_max_m", "pool_y_max_m")
    @classmethod
    def _positive_extent(cls, value: float, info: ValidationInfo) -> float:
        low = info.data.get(str(info.field_name).replace("_max_", "_min_"))
        if low is not None and value < low + 3.0:
            raise ValueError(f"must be at least 3 m more than the minimum ({low})")
        return value

    @field_validator("pillar_size_m")
    @classmethod
    def _pillar_on_deck(cls, value: float, info: ValidationInfo) -> float:
        width = info.data.get("deck_width_m")
        if width is not None and value > width:
            raise ValueError(f"pillars would stand in the pool (deck_width_m is {width})")
        return value

    @field_validator("wave_flap_gap_m")
    @classmethod
    def _flaps_fit(cls, gap: float, info: ValidationInfo) -> float:
        y0, y1, n = (info.data.get(key) for key in ("pool_y_min_m", "pool_y_max_m", "wave_flaps"))
        if y0 is not None and y1 is not None and n is not None and (y1 - y0 - (n + 1) * gap) / n < 0.1:
            raise ValueError(f"{n} flaps with {gap} m gaps leave flaps under 0.1 m wide")
        return gap

    @field_validator("door_center_m")
    @classmethod
    def _door_fits(cls, centre: float, info: ValidationInfo) -> float:
        lengths, data = _inner_lengths(info.data), info.data
        needed = ("door_wall", "door_width_m", "wall_thickness_m", "pillars_per_side", "pillar_size_m")
        if lengths is None or any(key not in data for key in needed):
            return centre
        t, half = data["wall_thickness_m"], data["door_width_m"] / 2
        span = (centre - half - t, centre + half + t)
        if span[0] < 0 or span[1] > lengths[data["door_wall"]]:
            raise ValueError(f"door {span[0]:.2f}..{span[1]:.2f} m leaves the {data['door_wall']} wall")
        if data["door_wall"] in ("south", "north") and data["pillars_per_side"] > 0:
            pillars = _pillar_spans(lengths[data["door_wall"]], data["pillars_per_side"], data["pillar_size_m"])
            if any(u0 < span[1] and span[0] < u1 for u0, u1 in pillars):
                raise ValueError(f"door {span[0]:.2f}..{span[1]:.2f} m runs into a pillar")
        if "deck_height_m" in data and "wall_height_m" in data and "door_height_m" in data:
            top = data["deck_height_m"] + data["door_height_m"] + t
            if top >= data["wall_height_m"]:
                raise ValueError(f"door with its lintel ({top:.2f} m) is taller than the hall")
        return centre

    @field_validator("cameras")
    @classmethod
    def _cameras_on_walls(cls, mounts: tuple[WallMount, ...], info: ValidationInfo) -> tuple[WallMount, ...]:
        lengths, data = _inner_lengths(info.data), info.data
        for i, mount in enumerate(mounts):
            if lengths is not None and mount.along_m > lengths[mount.wall]:
                raise ValueError(f"camera {i} is {mount.along_m} m along a {lengths[mount.wall]:.1f} m wall")
            low, high = data.get("deck_height_m"), data.get("wall_height_m")
            if low is not None and high is not None and not low + 0.1 < mount.z_m < high - 0.1:
                raise ValueError(f"camera {i} at z {mount.z_m} m is not between the deck and the ceiling")
        return mounts


@dataclass(frozen=True)
class _WallFrame:
    """Local wall coordinates: u along the inner face from its start, v outward (0 = inner face), z up."""

    origin_xy: tuple[float, float]
    u_axis: int  # 0 = x, 1 = y
    v_sign: float  # +1 when outward is the +axis of the other horizontal coordinate

    def box(
        self, u: tuple[float, float], v: tuple[float, float], z: tuple[float, float]
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The world box (lo, hi) of a local box given by its u, v and z intervals."""
        v_axis = 1 - self.u_axis
        along = (self.origin_xy[self.u_axis] + u[0], self.origin_xy[self.u_axis] + u[1])
        across = sorted((self.origin_xy[v_axis] + self.v_sign * v[0], self.origin_xy[v_axis] + self.v_sign * v[1]))
        lo, hi = [0.0, 0.0, z[0]], [0.0, 0.0, z[1]]
        lo[self.u_axis], hi[self.u_axis] = along
        lo[v_axis], hi[v_axis] = across
        return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])


def _wall_frames(layout: PoolLayout) -> dict[str, tuple[_WallFrame, float]]:
    """Each wall's frame and inner-face length."""
    xw, xe = layout.pool_x_min_m - layout.deck_width_m, layout.pool_x_max_m + layout.deck_width_m
    ys, yn = layout.pool_y_min_m - layout.deck_width_m, layout.pool_y_max_m + layout.deck_width_m
    return {
        "south": (_WallFrame((xw, ys), 0, -1.0), xe - xw),
        "north": (_WallFrame((xw, yn), 0, 1.0), xe - xw),
        "west": (_WallFrame((xw, ys), 1, -1.0), yn - ys),
        "east": (_WallFrame((xe, ys), 1, 1.0), yn - ys),
    }


def _add_basin(builder: MeshBuilder, layout: PoolLayout) -> None:
    """The deck round the pool (its inner faces are the pool sides) and the pool floor."""
    w, t = layout.deck_width_m, layout.wall_thickness_m
    x0, x1, y0, y1 = layout.pool_x_min_m, layout.pool_x_max_m, layout.pool_y_min_m, layout.pool_y_max_m
    z0, z1 = -layout.pool_depth_m, layout.deck_height_m
    deck = layout.materials.deck
    builder.add_box(Part("hall/deck_south", "tile", deck), (x0 - w, y0 - w, z0), (x1 + w, y0, z1))
    builder.add_box(Part("hall/deck_north", "tile", deck), (x0 - w, y1, z0), (x1 + w, y1 + w, z1))
    builder.add_box(Part("hall/deck_west", "tile", deck), (x0 - w, y0, z0), (x0, y1, z1))
    builder.add_box(Part("hall/deck_east", "tile", deck), (x1, y0, z0), (x1 + w, y1, z1))
    builder.add_box(Part("hall/pool_floor", "tile", layout.materials.floor), (x0, y0, z0 - t), (x1, y1, z0))


def _add_walls_and_ceiling(builder: MeshBuilder, layout: PoolLayout) -> None:
    """Four walls (the door wall in three pieces round its opening), then the ceiling over everything."""
    t, z0, z1 = layout.wall_thickness_m, layout.deck_height_m, layout.wall_height_m
    for name, (frame, length) in _wall_frames(layout).items():
        part = Part(f"hall/wall_{name}", "paint", layout.materials.wall)
        if name != layout.door_wall:
            builder.add_box(part, *frame.box((-t, length + t), (0.0, t), (z0, z1)))
            continue
        d0, d1 = layout.door_center_m - layout.door_width_m / 2, layout.door_center_m + layout.door_width_m / 2
        builder.add_box(part, *frame.box((-t, d0), (0.0, t), (z0, z1)))
        rest = Part(f"{part.name}_b", "paint", part.reflectivity)
        builder.add_box(rest, *frame.box((d1, length + t), (0.0, t), (z0, z1)))
        lintel = Part(f"{part.name}_lintel", "paint", part.reflectivity)
        builder.add_box(lintel, *frame.box((d0, d1), (0.0, t), (z0 + layout.door_height_m, z1)))
        _add_door_recess(builder, layout, frame, (d0, d1))
    w = layout.deck_width_m
    xw, xe = layout.pool_x_min_m - w - t, layout.pool_x_max_m + w + t
    ys, yn = layout.pool_y_min_m - w - t, layout.pool_y_max_m + w + t
    ceiling = Part("hall/ceiling", "paint", layout.materials.ceiling)
    builder.add_box(ceiling, (xw, ys, z1), (xe, yn, z1 + t))


def _add_door_recess(builder: MeshBuilder, layout: PoolLayout, frame: _WallFrame, door: tuple[float, float]) -> None:
    """A closed box behind the door opening: floor, two sides, top and the door leaf at its back."""
    t, z0 = layout.wall_thickness_m, layout.deck_height_m
    d0, d1 = door
    back, top = t + layout.door_recess_m, z0 + layout.door_height_m
    wall, door_leaf = layout.materials.wall, Part("hall/door", "steel", layout.materials.door)
    builder.add_box(door_leaf, *frame.box((d0 - t, d1 + t), (back, back + t), (z0 - t, top + t)))
    floor = Part("hall/door_floor", "tile", layout.materials.deck)
    builder.add_box(floor, *frame.box((d0, d1), (0.0, back), (z0 - t, z0)))
    builder.add_box(Part("hall/door_side_a", "paint", wall), *frame.box((d0 - t, d0), (t, back), (z0, top + t)))
    builder.add_box(Part("hall/door_side_b", "paint", wall), *frame.box((d1, d1 + t), (t, back), (z0, top + t)))
    builder.add_box(Part("hall/door_top", "paint", wall), *frame.box((d0, d1), (t, back), (top, top + t)))


def _add_fixtures(builder: MeshBuilder, layout: PoolLayout) -> None:
    """Pillars against the long walls and the camera boxes."""
    frames = _wall_frames(layout)
    z0, z1, size = layout.deck_height_m, layout.wall_height_m, layout.pillar_size_m
    for name in ("south", "north"):
        frame, length = frames[name]
        for k, span in enumerate(_pillar_spans(length, layout.pillars_per_side, size)):
            part = Part(f"hall/pillar_{name}_{k}", "paint", layout.materials.pillar)
            builder.add_box(part, *frame.box(span, (-size, 0.0), (z0, z1)))
    along, out, tall = _CAMERA_SIZE_M
    for i, mount in enumerate(layout.cameras):
        frame, _ = frames[mount.wall]
        u, z = (mount.along_m - along / 2, mount.along_m + along / 2), (mount.z_m - tall / 2, mount.z_m + tall / 2)
        builder.add_box(Part(f"hall/camera_{i}", "plastic", layout.materials.camera), *frame.box(u, (-out, 0.0), z))


def _add_wave_generator(builder: MeshBuilder, layout: PoolLayout) -> None:
    """A row of vertical flaps across the pool at its x_min end, from the floor to above the water."""
    gap, n = layout.wave_flap_gap_m, layout.wave_flaps
    flap_width = (layout.pool_y_max_m - layout.pool_y_min_m - (n + 1) * gap) / n
    x0 = layout.pool_x_min_m
    for k in range(n):
        y0 = layout.pool_y_min_m + gap + k * (flap_width + gap)
        part = Part(f"hall/wave_flap_{k}", "steel", layout.materials.wave_generator)
        lo = (x0, y0, -layout.pool_depth_m)
        builder.add_box(part, lo, (x0 + layout.wave_flap_thickness_m, y0 + flap_width, layout.wave_flap_height_m))


def pool_hall(layout: PoolLayout | None = None) -> World:
    """The indoor pool hall of the paper's Table II runs (defaults), or of ``layout``."""
    layout = layout or PoolLayout()
    builder = MeshBuilder()
    _add_basin(builder, layout)
    _add_walls_and_ceiling(builder, layout)
    _add_fixtures(builder, layout)
    _add_wave_generator(builder, layout)
    return World.from_builder("pool_hall", builder)
