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
