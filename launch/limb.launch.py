"""A limb: several muscles in one muscle_node (one clock, one dt_s, stamped set topics):
``ros2 launch xbridge_ros limb.launch.py [namespace:=/leg]
[muscles:="[soleus, gastrocnemius, tibialis_anterior]"] [per_muscle_topics:=true]
[params_file:=FILE.yaml] [record_path:=run.mcap]``.

Each muscle takes the per-muscle parameters as ``<muscle>.<parameter>`` in the params
file (docs/muscle_node.md), e.g. ``soleus.cross_section_area_m2: 1.0e-4`` for its
``force`` topic in N (``muscle_states``' effort is in N for every muscle anyway).
"""

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

#: The default limb's muscles.
MUSCLES = ("soleus", "gastrocnemius", "tibialis_anterior")


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="limb",
                              description="namespace of the limb's topics"),
        DeclareLaunchArgument("muscles", default_value="[" + ", ".join(MUSCLES) + "]",
                              description="the muscles, a YAML list of names"),
        DeclareLaunchArgument("per_muscle_topics", default_value="true",
                              description="also each muscle's std_msgs topics (false for "
                                          "hundreds of muscles)"),
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare("xbridge_ros"), "config",
                                                "muscle.yaml"]),
            description="muscle_node parameters (YAML; <muscle>.<parameter> per muscle)"),
        DeclareLaunchArgument("record_path", default_value="",
                              description="MCAP recording from start-up ('' = none)"),
        Node(package="xbridge_ros", executable="muscle_node", name="muscle",
             namespace=LaunchConfiguration("namespace"),
             parameters=[LaunchConfiguration("params_file"), {
                 "muscles": ParameterValue(LaunchConfiguration("muscles")),
                 "per_muscle_topics": ParameterValue(LaunchConfiguration("per_muscle_topics"),
                                                     value_type=bool),
                 "record_path": ParameterValue(LaunchConfiguration("record_path"),
                                               value_type=str)}],
             output="screen"),
    ])
