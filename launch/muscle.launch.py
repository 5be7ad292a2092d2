"""One muscle_node: ``ros2 launch xbridge_ros muscle.launch.py [namespace:=/arm]
[params_file:=FILE.yaml] [record_path:=run.mcap] [name:=muscle]``.

``params_file`` defaults to the installed config/muscle.yaml (every parameter at its
default); ``record_path`` non-empty records from start-up (docs/muscle_node.md).
"""

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the muscle's topics and services"),
        DeclareLaunchArgument("name", default_value="muscle", description="node name"),
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare("xbridge_ros"), "config",
                                                "muscle.yaml"]),
            description="muscle_node parameters (YAML, under /** or the node's name)"),
        DeclareLaunchArgument("record_path", default_value="",
                              description="MCAP recording from start-up ('' = none)"),
        Node(package="xbridge_ros", executable="muscle_node",
             name=LaunchConfiguration("name"), namespace=LaunchConfiguration("namespace"),
             parameters=[LaunchConfiguration("params_file"),
                         {"record_path": ParameterValue(LaunchConfiguration("record_path"),
                                                        value_type=str)}],
             output="screen"),
    ])
