"""Triangle-mesh worlds in W (ENU, z = 0 mean water level): the pool hall, the port with its pier, a user's mesh.

A World answers ray casts (range, normal, part, reflectivity), sky visibility for GNSS, and distances to its
surface. It has no water surface: the LiDAR model masks returns below its own wave surface.
"""

from pierlio.sim.world.loader import load_mesh
from pierlio.sim.world.mesh import MeshBuilder, Part
from pierlio.sim.world.pool import PoolLayout, PoolMaterials, WallMount, pool_hall
from pierlio.sim.world.port import PierLayout, PierMaterials, PortLayout, QuayMaterials, pier_world, port, quay_world
from pierlio.sim.world.scene import Hits, World, combine
from pierlio.sim.world.sky import SKY_BLOCKED_BELOW, SKY_OPEN_MIN, SkyView, classify_sky, sky_directions

__all__ = [
    "SKY_BLOCKED_BELOW",
    "SKY_OPEN_MIN",
    "Hits",
    "MeshBuilder",
    "Part",
    "PierLayout",
    "PierMaterials",
    "PoolLayout",
    "PoolMaterials",
    "PortLayout",
    "QuayMaterials",
    "SkyView",
    "WallMount",
    "World",
    "classify_sky",
    "combine",
    "load_mesh",
    "pier_world",
    "pool_hall",
    "port",
    "quay_world",
    "sky_directions",
]
