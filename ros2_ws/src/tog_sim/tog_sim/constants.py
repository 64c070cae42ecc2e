"""Names and published limits of the Kinova Gen3 + Seed Robotics RH8D model.

Every index in tog is looked up by one of these names, never written as a literal integer.
Limits come from ``shared/specs/robot_model.md`` (Kinova ros2_kortex URDF, Seed Robotics
ros2_robothands URDF). Angles in radians, torques in N m, velocities in rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class JointSpec:
    """One hinge joint: its model name, position limits (rad; None = continuous)."""

    name: str
    lower_rad: float | None
    upper_rad: float | None
    velocity_limit_rad_s: float | None = None
    effort_limit_nm: float | None = None

    @property
    def limited(self) -> bool:
        return self.lower_rad is not None and self.upper_rad is not None


# Kinova Gen3 7-DoF. Joints 1, 3, 5, 7 are continuous in the URDF.
ARM_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("gen3_joint_1", None, None, 1.3963, 39.0),
    JointSpec("gen3_joint_2", -2.41, 2.41, 1.3963, 39.0),
    JointSpec("gen3_joint_3", None, None, 1.3963, 39.0),
    JointSpec("gen3_joint_4", -2.66, 2.66, 1.3963, 39.0),
    JointSpec("gen3_joint_5", None, None, 1.2218, 9.0),
    JointSpec("gen3_joint_6", -2.23, 2.23, 1.2218, 9.0),
    JointSpec("gen3_joint_7", None, None, 1.2218, 9.0),
)

# RH8D wrist: held at neutral by position control (the arm's OSC orients the hand).
WRIST_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("rh8d_wrist_rotation", -math.pi / 2, math.pi / 2),
    JointSpec("rh8d_wrist_flexion", -math.pi / 4, math.pi / 4),
    JointSpec("rh8d_wrist_adduction", -math.pi / 4, math.pi / 4),
)

# RH8D fingers: the 16 joints the synergy models control, in this order.
_FINGER_FLEX = (1.57, 1.57, 1.0)  # proximal, medial, distal upper limits (rad)
FINGER_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("rh8d_thumb_abduction", -0.6, math.pi / 4),
    JointSpec("rh8d_thumb_proximal", 0.0, 0.8),
    JointSpec("rh8d_thumb_medial", 0.0, 1.57),
    JointSpec("rh8d_thumb_distal", 0.0, 0.4),
) + tuple(
    JointSpec(f"rh8d_{finger}_{phalanx}", 0.0, upper)
    for finger in ("index", "middle", "ring", "little")
    for phalanx, upper in zip(("proximal", "medial", "distal"), _FINGER_FLEX)
)

HAND_JOINTS: tuple[JointSpec, ...] = WRIST_JOINTS + FINGER_JOINTS
ALL_JOINTS: tuple[JointSpec, ...] = ARM_JOINTS + HAND_JOINTS

ARM_JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in ARM_JOINTS)
WRIST_JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in WRIST_JOINTS)
FINGER_JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in FINGER_JOINTS)
HAND_JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in HAND_JOINTS)
ALL_JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in ALL_JOINTS)

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

INTENTS: tuple[str, ...] = ("use", "handoff")
"""Post-grasp intents, in the order of their one-hot encoding and of tog_msgs/GraspIntention."""


def joint_spec(name: str) -> JointSpec:
    """Return the JointSpec for ``name``; raise KeyError listing the valid names."""
    for spec in ALL_JOINTS:
        if spec.name == name:
            return spec
    raise KeyError(f"unknown joint {name!r}; valid joints: {', '.join(ALL_JOINT_NAMES)}")


def intent_index(intent: str) -> int:
    """Index of ``intent`` in INTENTS; raise ValueError listing the valid intents."""
    if intent not in INTENTS:
        raise ValueError(f"unknown intent {intent!r}; valid intents: {', '.join(INTENTS)}")
    return INTENTS.index(intent)


# --------------------------------------------------------------------------------------------
# Model element names (MJCF). Code looks every index up by these names (mujoco.mj_name2id).
# --------------------------------------------------------------------------------------------

ARM_BODY_NAMES: tuple[str, ...] = (
    "gen3_base",
    "gen3_shoulder",
    "gen3_half_arm_1",
    "gen3_half_arm_2",
    "gen3_forearm",
    "gen3_spherical_wrist_1",
    "gen3_spherical_wrist_2",
    "gen3_bracelet",
)
"""Kinova Gen3 links, base first; joint k moves body k (1-based)."""

ARM_LINK_MASSES_KG: dict[str, float] = {
    "gen3_base": 1.697,
    "gen3_shoulder": 1.3773,
    "gen3_half_arm_1": 1.1636,
    "gen3_half_arm_2": 1.1636,
    "gen3_forearm": 0.9302,
    "gen3_spherical_wrist_1": 0.6781,
    "gen3_spherical_wrist_2": 0.6781,
    "gen3_bracelet": 0.364,
}
"""Published link masses (kg), ``shared/specs/robot_model.md`` (bracelet without vision module)."""

FLANGE_BODY = "gen3_end_effector"
"""The tool flange frame (fixed to the bracelet); the RH8D forearm is mounted here."""

HAND_FOREARM_BODY = "rh8d_forearm"
PALM_BODY = "rh8d_palm"
FINGER_PHALANGES: tuple[str, ...] = ("proximal", "medial", "distal")

PALM_SITE = "rh8d_palm_site"
"""The controlled frame of the OSC (see ``tog_sim.scene`` for its exact placement):
origin at the grasp centre, 35 mm in front of the palm face between thumb base and finger
roots; +z is the palm normal (out of the palm face), +x points along the fingers, +y = z x x
points from the little finger to the index. "Palm down" means +z along world -z."""

FINGERTIP_SITES: tuple[str, ...] = tuple(f"rh8d_{f}_tip_site" for f in FINGERS)
"""Fingertip pad sites, in FINGERS order (thumb, index, middle, ring, little)."""

GRASP_POINT_FINGERS: tuple[str, ...] = ("thumb", "index", "middle")
"""The grasp point is the mean of these fingertips (the paper's grasp target definition)."""

ARM_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"{n}_torque" for n in ARM_JOINT_NAMES)
"""Torque motors on the arm joints (ctrl in N m, limited to the published effort limits)."""

WRIST_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"{n}_position" for n in WRIST_JOINT_NAMES)
FINGER_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"{n}_position" for n in FINGER_JOINT_NAMES)
"""Position servos on the hand joints (ctrl = joint target in rad)."""

ALL_ACTUATOR_NAMES: tuple[str, ...] = ARM_ACTUATOR_NAMES + WRIST_ACTUATOR_NAMES + FINGER_ACTUATOR_NAMES

TABLE_BODY = "table"
TABLE_GEOM = "table_top"
FLOOR_GEOM = "floor"
WORKSPACE_CAMERA = "workspace_cam"
"""Fixed camera looking at the robot, the table and the objects (used by the render script)."""

PALM_POS_SENSOR = "palm_pos"
PALM_QUAT_SENSOR = "palm_quat"
FINGERTIP_POS_SENSORS: tuple[str, ...] = tuple(f"{f}_tip_pos" for f in FINGERS)

ARM_HOME_QPOS_RAD: tuple[float, ...] = (0.0, 0.1887, 0.0, 2.0762, 0.0, -0.6941, -math.pi)
"""Arm start configuration (rad): palm site at (0.72, 0, 0.45) m, above the centre object slot, palm
down, fingers pointing away from the robot (+x). Found by damped least-squares IK on this
model (``tests/test_sim_model.py`` checks the resulting palm pose)."""

OBJECT_TOUCH_SENSOR_SUFFIX = "_hand_contact"
"""Contact sensor ``<object><suffix>``: number of contacts between the hand (palm subtree) and the object."""
DEEPEST_CONTACT_SENSOR = "deepest_contact"
"""Contact sensor: signed distance (m, < 0 = penetration) of the deepest contact in the scene."""
