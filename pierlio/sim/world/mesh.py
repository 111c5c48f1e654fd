"""Triangle primitives (axis-aligned boxes, vertical cylinders) and the builder that collects them into parts.

Every world here is made of boxes and vertical cylinders: quay walls, decks, beams, pool walls and piles are all
one or the other. Faces are cut into cells no longer than MAX_EDGE_M: open3d's closest-point query
(``compute_distance``) works in float32 and its error grows with long thin triangles (measured: up to 3 mm on
a 6 m x 5 cm pile facet, 1e-5 m once the facet is cut into 1 m rings). Ray casting does not need it, but the
surface-distance checks of deskewed points do. Each primitive gets its own vertices, so a triangle belongs to
exactly one part and vertex colours can show parts without bleeding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from pierlio.core.errors import SimError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Reflectivity = Annotated[float, Field(ge=0.0, le=1.0)]
"""A layout field: the share of LiDAR power a surface returns at normal incidence (Lambertian), in [0, 1]."""

MAX_EDGE_M = 1.0


@dataclass(frozen=True)
class Part:
    """A named piece of a world and what its surface is made of (reflectivity in [0, 1])."""

    name: str
    material: str
    reflectivity: float


def _cells(length_m: float) -> int:
    return max(1, math.ceil(length_m / MAX_EDGE_M - 1e-9))


def _grid_triangles(rows: int, cols: int, outward: bool, wrap: bool = False) -> IntArray:
    """Triangles of a (rows+1) x cols vertex grid (row-major); ``wrap`` joins the last column to the first.

    With ``outward`` the triangles are wound counter-clockwise seen along +row x +col; otherwise reversed.
    """
    width = cols if wrap else cols + 1
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    v00 = i * width + j
    v01 = i * width + (j + 1) % width
    v10, v11 = v00 + width, v01 + width
    first = np.stack([v00, v10, v11], axis=-1) if outward else np.stack([v00, v11, v10], axis=-1)
    second = np.stack([v00, v11, v01], axis=-1) if outward else np.stack([v00, v01, v11], axis=-1)
    return np.concatenate([first.reshape(-1, 3), second.reshape(-1, 3)]).astype(np.int64)


def box_mesh(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> tuple[FloatArray, IntArray]:
    """Vertices and outward-wound triangles of the axis-aligned box [lo, hi], faces cut into <= 1 m cells."""
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if not np.all(hi_a > lo_a):
        raise SimError(f"box needs hi > lo on every axis, got lo={tuple(lo)} hi={tuple(hi)}")
    vertices: list[FloatArray] = []
    triangles: list[IntArray] = []
    count = 0
    for axis in range(3):
        # (row, col) axes ordered so that row x col = +axis: then "outward" winding faces +axis.
        row, col = (axis + 1) % 3, (axis + 2) % 3
        u = np.linspace(lo_a[row], hi_a[row], _cells(hi_a[row] - lo_a[row]) + 1)
        v = np.linspace(lo_a[col], hi_a[col], _cells(hi_a[col] - lo_a[col]) + 1)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        for value, outward in ((lo_a[axis], False), (hi_a[axis], True)):
            face = np.empty((uu.size, 3))
            face[:, row], face[:, col], face[:, axis] = uu.ravel(), vv.ravel(), value
            vertices.append(face)
            triangles.append(_grid_triangles(len(u) - 1, len(v) - 1, outward) + count)
            count += len(face)
    return np.vstack(vertices), np.vstack(triangles)


def vertical_cylinder_mesh(
    center_xy: tuple[float, float], radius_m: float, z_bottom_m: float, z_top_m: float, segments: int
) -> tuple[FloatArray, IntArray]:
    """A closed vertical cylinder as a prism with ``segments`` sides (in <= 1 m rings); vertices lie on the circle.

    Vertex k sits at azimuth 2*pi*k/segments, so a ray along -x or +x towards the axis meets a vertex and sees
    exactly ``radius_m``; elsewhere the facet is nearer by at most radius*(1 - cos(pi/segments)).
    """
    if radius_m <= 0 or z_top_m <= z_bottom_m or segments < 3:
        raise SimError(f"cylinder needs radius > 0, top > bottom, >= 3 sides (got {radius_m}, {z_top_m}, {segments})")
    azimuth = 2.0 * np.pi * np.arange(segments) / segments
    ring = np.column_stack([center_xy[0] + radius_m * np.cos(azimuth), center_xy[1] + radius_m * np.sin(azimuth)])
    z = np.linspace(z_bottom_m, z_top_m, _cells(z_top_m - z_bottom_m) + 1)
    side = np.column_stack([np.tile(ring, (len(z), 1)), np.repeat(z, segments)])
    # Rows go up (+z), columns go round counter-clockwise: z x tangent points inward, so wind the other way.
    side_triangles = _grid_triangles(len(z) - 1, segments, outward=False, wrap=True)
    n_side = len(side)
    centers = np.array([[center_xy[0], center_xy[1], z_bottom_m], [center_xy[0], center_xy[1], z_top_m]])
    k = np.arange(segments)
    k1 = (k + 1) % segments
    top_row = n_side - segments
    bottom_cap = np.column_stack([np.full(segments, n_side), k1, k])
    top_cap = np.column_stack([np.full(segments, n_side + 1), top_row + k, top_row + k1])
    vertices = np.vstack([side, centers])
    return vertices, np.vstack([side_triangles, bottom_cap, top_cap]).astype(np.int64)


@dataclass
class MeshBuilder:
    """Collects primitives part by part; ``arrays()`` gives the concatenated mesh and the part of each triangle."""

    parts: list[Part] = field(default_factory=list)
    _vertices: list[FloatArray] = field(default_factory=list)
    _triangles: list[IntArray] = field(default_factory=list)
    _triangle_part: list[IntArray] = field(default_factory=list)
    _vertex_count: int = 0

    def add(self, part: Part, vertices: FloatArray, triangles: IntArray) -> int:
        """Register ``part`` with its own mesh; returns its part id. Part names must be unique."""
        if any(existing.name == part.name for existing in self.parts):
            raise SimError(f"duplicate part name '{part.name}'")
        if not 0.0 <= part.reflectivity <= 1.0:
            raise SimError(f"part '{part.name}': reflectivity {part.reflectivity} is outside [0, 1]")
        part_id = len(self.parts)
        self.parts.append(part)
        self._vertices.append(np.asarray(vertices, dtype=np.float64))
        self._triangles.append(np.asarray(triangles, dtype=np.int64) + self._vertex_count)
        self._triangle_part.append(np.full(len(triangles), part_id, dtype=np.int64))
        self._vertex_count += len(vertices)
        return part_id

    def add_box(self, part: Part, lo: tuple[float, float, float], hi: tuple[float, float, float]) -> int:
        """Register ``part`` as the axis-aligned box [lo, hi]."""
        return self.add(part, *box_mesh(lo, hi))

    def add_cylinder(
        self, part: Part, center_xy: tuple[float, float], radius_m: float, z_m: tuple[float, float], segments: int
    ) -> int:
        """Register ``part`` as a closed vertical cylinder from z_m[0] up to z_m[1]."""
        return self.add(part, *vertical_cylinder_mesh(center_xy, radius_m, z_m[0], z_m[1], segments))

    def arrays(self) -> tuple[FloatArray, IntArray, IntArray]:
        """(vertices (V,3), triangles (T,3), triangle_part (T,)) of everything added so far."""
        if not self.parts:
            raise SimError("a world needs at least one part")
        return np.vstack(self._vertices), np.vstack(self._triangles), np.concatenate(self._triangle_part)
