"""``ros2 launch tog_bringup tog.launch.py``: the tog graph on a ROS 2 install with launch_ros.

Starts the same nodes as ``ros2 run tog_bringup bringup``: the sim and the osc (tog_sim) and
the synergy decoder (tog_synergy), each with this package's ``config/graph.yaml`` (or
``params_file:=...``) and ``use_sim_time``, each respawned one second after it dies. With
``serve:=true`` it also starts the grasp policy serving the Grasp action (``/grasp``) with the
default intent ``intention:=use|handoff``. Every one is a managed (lifecycle) node that drives
itself to active; ``autostart:=false`` leaves them unconfigured for a lifecycle manager.

    ros2 launch tog_bringup tog.launch.py
    ros2 launch tog_bringup tog.launch.py mode:=realtime serve:=true intention:=handoff
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory("tog_bringup"), "config", "graph.yaml")
    params_file = LaunchConfiguration("params_file")
    respawn = {"respawn": True, "respawn_delay": 1.0, "output": "screen"}
    autostart = LaunchConfiguration("autostart")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS parameters YAML of the graph's nodes"),
        DeclareLaunchArgument("mode", default_value="lockstep",
                              description="sim mode: lockstep (deterministic) or realtime"),
        DeclareLaunchArgument("serve", default_value="false",
                              description="also start the grasp policy serving the Grasp action on /grasp"),
        DeclareLaunchArgument("intention", default_value="use",
                              description="the serving policy's default intent: use or handoff"),
        DeclareLaunchArgument("autostart", default_value="true",
                              description="configure and activate every node at start-up (false: wait for a "
                                          "lifecycle manager)"),
        Node(package="tog_sim", executable="sim", name="sim",
             parameters=[params_file, {"use_sim_time": True, "mode": LaunchConfiguration("mode"),
                                       "autostart": autostart}], **respawn),
        Node(package="tog_sim", executable="osc", name="osc",
             parameters=[params_file, {"use_sim_time": True, "autostart": autostart}], **respawn),
        Node(package="tog_synergy", executable="decoder", name="synergy_decoder",
             parameters=[params_file, {"use_sim_time": True, "autostart": autostart}], **respawn),
        # No use_sim_time for the policy: every command copies the stamp of the state it answers.
        # No name either: a __node remap would rename both of its nodes (grasp_policy, grasp_policy_action).
        Node(package="tog_policy", executable="grasp",
             arguments=["--serve", "--intention", LaunchConfiguration("intention")],
             ros_arguments=["-p", ["autostart:=", autostart]],
             condition=IfCondition(LaunchConfiguration("serve")), **respawn),
    ])
