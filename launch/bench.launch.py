"""Launch the bench graph on a ROS 2 install: ``ros2 launch drive_ros bench.launch.py scenario:=...``.

Starts plant, current_sensor, controller and recorder (and speed_pi when the scenario enables
speed control: pass ``speed_pi:=true``) with config/bench.params.yaml.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("drive_ros")
    params = os.path.join(share, "config", "bench.params.yaml")
    scenario = LaunchConfiguration("scenario")
    overrides = {"scenario_file": scenario}
    nodes = [Node(package="drive_ros", executable=name, name=name, output="screen",
                  parameters=[params, overrides])
             for name in ("plant", "current_sensor", "controller", "recorder")]
    nodes.append(Node(package="drive_ros", executable="speed_pi", name="speed_pi", output="screen",
                      parameters=[params, overrides],
                      condition=IfCondition(LaunchConfiguration("speed_pi"))))
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value=os.path.join(
            share, "config", "scenarios", "demo.yaml")),
        DeclareLaunchArgument("speed_pi", default_value="false"),
        *nodes,
    ])
