"""A user's own port as the world: a PLY or OBJ triangle mesh in W (ENU metres, z = 0 mean water level).

The file carries no parts or materials, so the whole mesh is one part with one reflectivity. Saved worlds
reload the same way: ``World.save`` adds reflectivity as grey vertex colour, which this loader ignores.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import open3d as o3d

from pierlio.core.errors import SimError
from pierlio.sim.world.mesh import Part
from pierlio.sim.world.scene import World

MESH_SUFFIXES = (".ply", ".obj")


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence file descriptor 2 itself: RPly (open3d's PLY reader) writes complaints there from C."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _has_ply_magic(path: Path) -> bool:
    try:
        with path.open("rb") as file:
            return file.read(4) in (b"ply\n", b"ply\r")
    except OSError as err:
        raise SimError(f"{path}: cannot read mesh file: {err.strerror or err}") from err


def load_mesh(path: Path, reflectivity: float = 0.4, name: str | None = None) -> World:
    """Read ``path`` as a one-part World (named ``name`` or the file's stem) of the given reflectivity."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise SimError(f"{path}: not a mesh file this can read (expected {' or '.join(MESH_SUFFIXES)})")
    if not path.is_file():
        raise SimError(f"{path}: no such mesh file")
    if not 0.0 <= reflectivity <= 1.0:
        raise SimError(f"{path}: reflectivity {reflectivity} is outside [0, 1]")
    # Not even a PLY header: say so (open3d would only return an empty mesh).
    if path.suffix.lower() == ".ply" and not _has_ply_magic(path):
        raise SimError(f"{path}: not a PLY file (it does not start with 'ply')")
    # open3d and RPly report unreadable files on stdout / stderr and return an empty mesh: silence both and
    # judge the result, which the errors below then name.
    with _quiet_stderr(), o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh = o3d.io.read_triangle_mesh(path)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = np.asarray(mesh.triangles, dtype=np.int64)
    if len(vertices) == 0:
        raise SimError(f"{path}: no vertices read (not a valid {path.suffix[1:].upper()} file, or empty)")
    if len(triangles) == 0:
        raise SimError(f"{path}: {len(vertices)} vertices but no triangles (a point cloud, not a mesh)")
    if not np.all(np.isfinite(vertices)):
        raise SimError(f"{path}: mesh has non-finite vertex coordinates")
    part = Part(name or path.stem, "unknown", reflectivity)
    return World(name or path.stem, vertices, triangles, np.zeros(len(triangles), dtype=np.int64), [part])
