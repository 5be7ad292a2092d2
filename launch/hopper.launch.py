"""The live hopper: body_node (MuJoCo, the clock of the loop) and its muscle_node in
lockstep over /clock (docs/hopping.md): ``ros2 launch xbridge_ros hopper.launch.py
[namespace:=/hopper] [duration_s:=2.0] [record_path:=hop.mcap]``.

The muscle's parameters are those the offline hopper runs with
(:func:`xbridge_ros.body.muscles.muscle_node_parameters` of the shipped hopper muscle).
body_node ends the run after ``duration_s`` of simulated time; the launch then ends.
"""

from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

#: The loop step, s (body_node's ``loop_dt_s``; the muscle ticks once per step).
LOOP_DT_S = 0.001


def generate_launch_description():
    from xbridge_ros.body.muscles import (
        load_hopper_muscle,
        muscle_file,
        muscle_node_parameters,
    )

    muscle_params = muscle_node_parameters(load_hopper_muscle(), LOOP_DT_S, muscle_file())
    body = Node(package="xbridge_ros", executable="body_node", name="body_node",
                namespace=LaunchConfiguration("namespace"),
                parameters=[{
                    "loop_dt_s": LOOP_DT_S,
                    "duration_s": ParameterValue(LaunchConfiguration("duration_s"),
                                                 value_type=float),
                    "record_path": ParameterValue(LaunchConfiguration("record_path"),
                                                  value_type=str)}],
                output="screen")
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="hopper",
                              description="namespace of the body and its muscle"),
        DeclareLaunchArgument("duration_s", default_value="2.0",
                              description="simulated time, s; then body_node exits"),
        DeclareLaunchArgument("record_path", default_value="",
                              description="body_node's MCAP recording of the run ('' = none)"),
        Node(package="xbridge_ros", executable="muscle_node", name="muscle",
             namespace=LaunchConfiguration("namespace"), parameters=[muscle_params],
             output="screen"),
        body,
        # the run is over when the body is: stop the muscle too
        RegisterEventHandler(OnProcessExit(target_action=body,
                                           on_exit=[EmitEvent(event=Shutdown())])),
    ])
