"""`ros2 launch pierlio pierlio.launch.py [params_file:=FILE]`: the pierlio node (`pierlio live`).

The node reads its parameters itself (`pierlio live --config FILE`, the `pierlio: ros__parameters:` section),
so the file is passed as an argument rather than as launch_ros parameters.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = Path(get_package_share_directory("pierlio")) / "config" / "pierlio.params.yaml"
    params_file = LaunchConfiguration("params_file")
    return LaunchDescription(
        [
            DeclareLaunchArgument("params_file", default_value=str(default_params), description="node parameters"),
            Node(
                package="pierlio",
                executable="pierlio",
                arguments=["live", "--config", params_file],
                output="screen",
                emulate_tty=True,
            ),
        ]
    )
