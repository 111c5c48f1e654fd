"""pierlio: LiDAR-inertial localization and i-Boat2 navigation for small USVs under port piers."""

from pierlio.core.errors import PierlioError

__all__ = ["PierlioError", "__version__"]
__version__ = "0.1.0"
