"""`pierlio live --config FILE [--backend auto|dds|rclpy]`: the ROS 2 node (estimator, mission, thrusters).

The parameters come from the file's ``pierlio: ros__parameters:`` section (ros2/config/pierlio.params.yaml).
SIGINT and SIGTERM put the thrusters to neutral at once, then stop the node; the exit status is 0. Prints
``pierlio live: running`` once every publisher and subscription exists (tests and launch scripts wait on it).
Registered on the app by cli.py (``app.command()(live)``).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from types import FrameType
from typing import Annotated

import typer

from pierlio.node.live import LiveNode
from pierlio.node.params import NODE_NAME, load_node_params
from pierlio.ros.choose import open_backend


class BackendOption(str, Enum):
    auto = "auto"
    dds = "dds"
    rclpy = "rclpy"


def live(
    config: Annotated[Path, typer.Option("--config", help="ROS 2 parameter file with a 'pierlio' section")],
    backend: Annotated[BackendOption, typer.Option(help="rclpy, the built-in DDS backend, or auto")] = (
        BackendOption.auto
    ),
) -> None:
    """Run the live node: LiDAR-inertial odometry, diagnostics, missions and the thruster output."""
    params, flat = load_node_params(config)
    node_backend = open_backend(NODE_NAME, "/", flat, backend.value)
    node: LiveNode | None = None
    try:
        node = LiveNode(node_backend, params)
        _install_signals(node, node_backend.shutdown)
        node.start()
        print("pierlio live: running", flush=True)
        node_backend.spin()
    finally:
        if node is not None:
            node.close()
        node_backend.shutdown()
    print("pierlio live: stopped, thrusters neutral", flush=True)


def _install_signals(node: LiveNode, shutdown: Callable[[], None]) -> None:
    """SIGINT/SIGTERM: neutral first (from the handler itself), then wake the spinner to leave."""
    if threading.current_thread() is not threading.main_thread():
        return  # signal handlers can only be set from the main thread (tests may run the command in one)

    def handler(signum: int, _frame: FrameType | None) -> None:
        node.emergency_neutral(f"signal {signal.Signals(signum).name}")
        shutdown()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
