"""Which backend runs the node: rclpy where a ROS 2 installation is sourced, the DDS backend elsewhere."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Literal

from pierlio.core.errors import ConfigError, TransportError
from pierlio.ros.interface import Backend, ParameterValue

BackendChoice = Literal["auto", "rclpy", "dds"]


def rclpy_available() -> bool:
    """True when ``import rclpy`` works (a sourced ROS 2); a broken installation counts as absent."""
    try:
        importlib.import_module("rclpy")
    except Exception:  # ImportError, or a ROS built for another Python failing inside its extension
        return False
    return True


def open_backend(
    node_name: str,
    namespace: str = "/",
    parameters: Mapping[str, ParameterValue] | None = None,
    prefer: BackendChoice = "auto",
) -> Backend:
    """A node on the chosen backend; "auto" takes rclpy when it imports, else the DDS backend."""
    if prefer not in ("auto", "rclpy", "dds"):
        raise ConfigError(f"backend must be auto, rclpy or dds, not '{prefer}'")
    if prefer == "rclpy" or (prefer == "auto" and rclpy_available()):
        if not rclpy_available():
            raise TransportError("the rclpy backend needs a sourced ROS 2 Jazzy installation (import rclpy failed)")
        from pierlio.ros.rclpy_backend import RclpyBackend

        return RclpyBackend(node_name, namespace, parameters)
    from pierlio.ros.dds_backend import DdsBackend

    return DdsBackend(node_name, namespace, parameters)
