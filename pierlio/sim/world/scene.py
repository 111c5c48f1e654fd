"""A world: a triangle mesh in W (ENU, metres, z = 0 the mean water level) with named parts, cast against.

The world has no water surface. Water returns almost nothing to a 905 nm LiDAR, and the surface moves with the
waves, so the LiDAR model masks returns below its own wave surface; here rays simply pass through z = 0.

The open3d ``RaycastingScene`` (an Embree BVH) is built once per World; every query is one vectorised call on
float32 tensors, which is plenty at port scale (float32 spacing at 100 m is 8 um).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
from numpy.typing import NDArray

from pierlio.core.errors import SimError
from pierlio.sim.world.mesh import FloatArray, IntArray, MeshBuilder, Part
from pierlio.sim.world.sky import classify_sky, sky_directions

_MISS = np.uint32(o3d.t.geometry.RaycastingScene.INVALID_ID)
_RAYS_PER_CALL = 1 << 21  # bounds the ray buffer of a huge sky query to ~50 MB
_UNIT_TOLERANCE = 1e-4  # a float32 direction normalised elsewhere is off by ~1e-7
SAVE_SUFFIXES = (".ply", ".obj")


@dataclass(frozen=True)
class Hits:
    """First intersections of n rays. A miss (nothing hit, or farther than the max range) has ``range_m`` inf,
    ``part`` -1 and zeros in ``normal_W``, ``reflectivity`` and ``cos_incidence``.

    ``normal_W`` is the hit triangle's unit normal turned to face the ray's origin; ``cos_incidence`` is
    |normal . direction|, 1 for a head-on hit.
    """

    range_m: FloatArray
    normal_W: FloatArray
    part: IntArray
    reflectivity: FloatArray
    cos_incidence: FloatArray

    @property
    def hit(self) -> NDArray[np.bool_]:
        """True where the ray hit something within range."""
        return np.isfinite(self.range_m)


def _points(array: object, what: str) -> FloatArray:
    points = np.asarray(array, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise SimError(f"{what} must have shape (n, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise SimError(f"{what} contains non-finite values")
    return points


def _rays32(origins: FloatArray, directions: FloatArray) -> NDArray[np.float32]:
    """Contiguous (n, 6) float32 rays [origin, direction] from arrays that broadcast to a common (..., 3)."""
    shape = np.broadcast_shapes(origins.shape, directions.shape)
    rays = np.empty((*shape[:-1], 6), dtype=np.float32)
    rays[..., :3] = origins
    rays[..., 3:] = directions
    return rays.reshape(-1, 6)


class World:
    """A named triangle mesh in W whose triangles each belong to one ``Part`` (name, material, reflectivity)."""

    def __init__(
        self, name: str, vertices_W: FloatArray, triangles: IntArray, triangle_part: IntArray, parts: Sequence[Part]
    ) -> None:
        # Own copies: they are frozen below, and the caller's arrays must stay theirs.
        vertices_W = _points(vertices_W, f"world '{name}': vertices").copy()
        triangles = np.array(triangles, dtype=np.int64)
        triangle_part = np.array(triangle_part, dtype=np.int64)
        if triangles.ndim != 2 or triangles.shape[1] != 3 or len(triangles) == 0:
            raise SimError(f"world '{name}': needs a non-empty (T, 3) triangle array, got {triangles.shape}")
        if triangles.min() < 0 or triangles.max() >= len(vertices_W):
            raise SimError(f"world '{name}': triangle vertex indices outside [0, {len(vertices_W)})")
        if triangle_part.shape != (len(triangles),) or triangle_part.min() < 0 or triangle_part.max() >= len(parts):
            raise SimError(f"world '{name}': triangle_part must give a part id in [0, {len(parts)}) per triangle")
        self.name = name
        self.parts: tuple[Part, ...] = tuple(parts)
        self.part_names: tuple[str, ...] = tuple(part.name for part in self.parts)
        if len(set(self.part_names)) != len(self.part_names):
            raise SimError(f"world '{name}': part names are not unique")
        self.vertices_W = vertices_W
        self.triangles = triangles
        self.triangle_part = triangle_part
        for array in (self.vertices_W, self.triangles, self.triangle_part):
            array.flags.writeable = False  # the scene below was built from them
        self._part_reflectivity = np.array([part.reflectivity for part in self.parts], dtype=np.float64)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor.from_numpy(vertices_W.astype(np.float32)),
            o3d.core.Tensor.from_numpy(triangles.astype(np.uint32)),
        )

    @classmethod
    def from_builder(cls, name: str, builder: MeshBuilder) -> World:
        """The world of everything a MeshBuilder collected."""
        vertices, triangles, triangle_part = builder.arrays()
        return cls(name, vertices, triangles, triangle_part, builder.parts)

    def __repr__(self) -> str:
        return f"World({self.name!r}, {len(self.parts)} parts, {len(self.triangles)} triangles)"

    def part_id(self, name: str) -> int:
        """The id of the part called ``name``."""
        try:
            return self.part_names.index(name)
        except ValueError:
            raise SimError(f"world '{self.name}' has no part '{name}'") from None

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """(lo, hi) corners of the axis-aligned box around every vertex."""
        return self.vertices_W.min(axis=0), self.vertices_W.max(axis=0)

    def cast(
        self, origins_W: FloatArray, directions_W: FloatArray, max_range_m: float = math.inf, checked: bool = True
    ) -> Hits:
        """First hits of rays from ``origins_W`` ((n, 3), or (3,) for one origin) along unit ``directions_W``.

        ``checked=False`` skips the input checks (finite values, unit directions): for callers that build the
        rays themselves by construction, such as the LiDAR model casting half a million rays per second.
        """
        if not checked:
            return self._hits(origins_W, directions_W, max_range_m)
        directions = _points(directions_W, "directions_W")
        origins = np.asarray(origins_W, dtype=np.float64)
        if origins.shape == (3,):
            origins = np.broadcast_to(origins, directions.shape)
        origins = _points(origins, "origins_W")
        if origins.shape != directions.shape:
            raise SimError(f"origins_W {origins.shape} and directions_W {directions.shape} differ in shape")
        squared_norm = np.einsum("ij,ij->i", directions, directions)
        if np.any(np.abs(squared_norm - 1.0) > 2.0 * _UNIT_TOLERANCE):
            raise SimError("directions_W must be unit vectors (ranges are measured in direction lengths)")
        if not max_range_m > 0:
            raise SimError(f"max_range_m must be > 0, got {max_range_m}")
        return self._hits(origins, directions, max_range_m)

    def _hits(self, origins: FloatArray, directions: FloatArray, max_range_m: float) -> Hits:
        t_hit, primitive, normal = self._cast_raw(_rays32(origins, directions))
        miss = ~(np.isfinite(t_hit) & (t_hit <= max_range_m))
        part = self.triangle_part[primitive]
        cos_signed = np.einsum("ij,ij->i", normal, directions)
        # Turn normals towards the origin; the mesh winding is only a convention of whoever built it.
        normal *= np.where(cos_signed > 0.0, -1.0, 1.0)[:, None]
        reflectivity = self._part_reflectivity[part]
        cos_incidence = np.abs(cos_signed)
        for array, empty in ((t_hit, np.inf), (part, -1), (normal, 0.0), (reflectivity, 0.0), (cos_incidence, 0.0)):
            array[miss] = empty
        return Hits(t_hit, normal, part, reflectivity, cos_incidence)

    def _cast_raw(self, rays: NDArray[np.float32]) -> tuple[FloatArray, IntArray, FloatArray]:
        """(t_hit, triangle index, triangle normal) of (n, 6) float32 rays; triangle index 0 on a miss."""
        result = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        primitive = result["primitive_ids"].numpy()
        return (
            result["t_hit"].numpy().astype(np.float64),
            np.where(primitive == _MISS, 0, primitive).astype(np.int64),
            result["primitive_normals"].numpy().astype(np.float64),
        )

    def sky_visibility(self, points_W: FloatArray, elevation_mask_deg: float = 10.0) -> FloatArray:
        """Share in [0, 1] of the sky above the elevation mask (by solid angle) seen unobstructed from each point."""
        points = _points(points_W, "points_W")
        directions = sky_directions(elevation_mask_deg)
        visibility = np.empty(len(points), dtype=np.float64)
        block = max(1, _RAYS_PER_CALL // len(directions))  # points per cast, bounding the ray buffer
        for start in range(0, len(points), block):
            chunk = points[start : start + block]
            t_hit, _, _ = self._cast_raw(_rays32(chunk[:, None, :], directions[None, :, :]))
            visibility[start : start + block] = np.isinf(t_hit).reshape(len(chunk), len(directions)).mean(axis=1)
        return visibility

    def sky_view(self, points_W: FloatArray, elevation_mask_deg: float = 10.0) -> NDArray[np.int8]:
        """SkyView class (OPEN / PARTIAL / BLOCKED, as int8 values) of each point; thresholds in ``sky``."""
        return classify_sky(self.sky_visibility(points_W, elevation_mask_deg))

    def is_under_structure(self, points_W: FloatArray, max_height_m: float = math.inf) -> NDArray[np.bool_]:
        """True where a ray straight up from the point hits the world within ``max_height_m``."""
        points = _points(points_W, "points_W")
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), points.shape)
        return self.cast(points, up, max_height_m).hit

    def distance_to_surface(self, points_W: FloatArray) -> FloatArray:
        """Unsigned distance from each point to the nearest triangle (m).

        open3d computes it in float32, and its error grows with long thin triangles: about 1e-5 m on the
        built-in worlds (faces cut into <= 1 m cells), but millimetres on a loaded mesh with metres-long slivers.
        """
        points = _points(points_W, "points_W")
        query = o3d.core.Tensor.from_numpy(points.astype(np.float32))
        return np.asarray(self._scene.compute_distance(query).numpy(), dtype=np.float64)

    def closest_part(self, point_W: FloatArray) -> str:
        """The name of the part nearest to one point."""
        query = o3d.core.Tensor.from_numpy(_points(np.reshape(point_W, (1, 3)), "point_W").astype(np.float32))
        triangle = int(self._scene.compute_closest_points(query)["primitive_ids"].numpy()[0])
        return self.part_names[int(self.triangle_part[triangle])]

    def triangle_mesh(self) -> o3d.geometry.TriangleMesh:
        """A legacy open3d mesh for saving or plotting; vertex grey level is the part's reflectivity."""
        vertices = o3d.utility.Vector3dVector(self.vertices_W.copy())  # open3d refuses read-only buffers
        mesh = o3d.geometry.TriangleMesh(vertices, o3d.utility.Vector3iVector(self.triangles.astype(np.int32)))
        grey = np.zeros(len(self.vertices_W))
        grey[self.triangles.ravel()] = np.repeat(self._part_reflectivity[self.triangle_part], 3)
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.repeat(grey[:, None], 3, axis=1))
        mesh.compute_triangle_normals()
        return mesh

    def save(self, path: Path) -> None:
        """Write the mesh as PLY (doubles) or OBJ (6 significant digits), by suffix, with reflectivity as grey
        vertex colour. Parts are not stored: a reloaded mesh is one part."""
        path = Path(path)
        if path.suffix.lower() not in SAVE_SUFFIXES:
            raise SimError(f"{path}: can only save a world as {' or '.join(SAVE_SUFFIXES)}")
        if not path.parent.is_dir():
            raise SimError(f"{path}: folder {path.parent} does not exist")
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            written = o3d.io.write_triangle_mesh(path, self.triangle_mesh())
        if not written:
            raise SimError(f"{path}: open3d could not write the mesh")


def combine(name: str, worlds: Sequence[World]) -> World:
    """One world holding every part of ``worlds`` (part names must stay unique); part ids follow the order given."""
    if not worlds:
        raise SimError(f"world '{name}': nothing to combine")
    vertices: list[FloatArray] = []
    triangles: list[IntArray] = []
    triangle_part: list[IntArray] = []
    parts: list[Part] = []
    vertex_offset = 0
    for world in worlds:
        vertices.append(world.vertices_W)
        triangles.append(world.triangles + vertex_offset)
        triangle_part.append(world.triangle_part + len(parts))
        parts.extend(world.parts)
        vertex_offset += len(world.vertices_W)
    return World(name, np.vstack(vertices), np.vstack(triangles), np.concatenate(triangle_part), parts)
