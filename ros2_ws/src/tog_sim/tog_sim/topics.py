"""The tog graph's topics and their message types, in one place (ROS-free).

Nodes, the recorder and the bag tools all take topic names and types from here, so a bag
always holds the topics the graph publishes. Types are ``pkg/msg/Type`` strings, the form
rosbag2 stores and ``tog_sim.nodes`` maps to classes with importlib.
"""

from __future__ import annotations

CLOCK = "/clock"
JOINT_STATES = "/joint_states"
OBJECTS = "/objects"
EPISODE_STATUS = "/episode_status"
ARM_TWIST_CMD = "/arm/twist_cmd"
ARM_EFFORT_CMD = "/arm/effort_cmd"
HAND_SYNERGY_CMD = "/hand/synergy_cmd"
HAND_JOINT_TARGETS = "/hand/joint_targets"
INTENTION = "/intention"
TF = "/tf"
TF_STATIC = "/tf_static"
CAMERA_IMAGE = "/camera/image/compressed"
GRAPH_CONFIG = "/tog/graph_config"
ROBOT_DESCRIPTION = "/robot_description"

TOPIC_TYPES: dict[str, str] = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    OBJECTS: "tog_msgs/msg/ObjectStates",
    EPISODE_STATUS: "tog_msgs/msg/EpisodeStatus",
    ARM_TWIST_CMD: "geometry_msgs/msg/TwistStamped",
    ARM_EFFORT_CMD: "sensor_msgs/msg/JointState",
    HAND_SYNERGY_CMD: "tog_msgs/msg/SynergyCommand",
    HAND_JOINT_TARGETS: "sensor_msgs/msg/JointState",
    INTENTION: "tog_msgs/msg/GraspIntention",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    CAMERA_IMAGE: "sensor_msgs/msg/CompressedImage",
    GRAPH_CONFIG: "std_msgs/msg/String",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
}

RECORDED_TOPICS: tuple[str, ...] = (
    JOINT_STATES, OBJECTS, ARM_TWIST_CMD, ARM_EFFORT_CMD, HAND_SYNERGY_CMD, HAND_JOINT_TARGETS,
    INTENTION, EPISODE_STATUS, TF, TF_STATIC, CLOCK, CAMERA_IMAGE,
)
"""Topics every episode bag records (the camera image only has messages when the sim's
``camera_hz`` is on; /tf_static is latched and published once at start-up)."""
