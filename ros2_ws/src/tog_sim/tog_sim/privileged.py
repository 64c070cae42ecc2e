"""The privileged state a training critic reads beside the policy observation (never the actor).

Plain functions of the env's measurements and contact flags, so a critic's inputs are defined in
one place for every env that offers them.
"""

from __future__ import annotations

import numpy as np

from .arrays import nan_to_num
from .robot import Measurements

BASE_LAYOUT: list[tuple[str, slice]] = [
    ("object_linear_velocity", slice(0, 3)),
    ("object_angular_velocity", slice(3, 6)),
    ("hand_part_contacts", slice(6, 12)),
    ("grasping", slice(12, 13)),
    ("lift_height_m", slice(13, 14)),
    ("fingertip_distances_to_target_m", slice(14, 17)),
    ("palm_distance_to_target_m", slice(17, 18)),
    ("physics_factors", slice(18, 23)),
]
"""Object twist (m/s, rad/s, world frame), contacts of thumb, index, middle, ring, little and palm
with the target object, the grasp flag, the lift height (m), the grasp fingertips' and the palm
site's distances to the intent's target (m), and the episode's drawn physics factors
(``randomization.PhysicsDraw``; 1 = nominal)."""

TARGET_LAYOUT: list[tuple[str, slice]] = [("target_pos", slice(23, 26)), ("target_rel_palm", slice(26, 29))]
"""Appended when the actor does not observe the grasp point (the ``paper`` observation): the
critic, a training-only network, still reads it."""


def privileged_layout(observe_intent_target: bool) -> list[tuple[str, slice]]:
    """(name, slice) of every privileged field: 23 wide, 29 when the actor lacks the grasp point."""
    return list(BASE_LAYOUT) if observe_intent_target else BASE_LAYOUT + TARGET_LAYOUT


def privileged_state(meas: Measurements, object_twist: np.ndarray, hand_contacts: np.ndarray,
                     grasping: np.ndarray, physics_factors: np.ndarray, with_target: bool) -> np.ndarray:
    """(N, privileged dim) float32, non-finite entries zeroed. ``object_twist`` (N, 6),
    ``hand_contacts`` (N, 6) bool, ``grasping`` (N,) bool, ``physics_factors`` (N, 5)."""
    tips = np.linalg.norm(meas.grasp_tips - meas.target[:, None, :], axis=-1)
    palm = np.linalg.norm(meas.palm_pos - meas.target, axis=-1)
    parts = [object_twist, hand_contacts, grasping[:, None], meas.lift_height_m[:, None], tips, palm[:, None],
             physics_factors]
    if with_target:
        parts += [meas.target, meas.target - meas.palm_pos]
    out = np.concatenate(parts, axis=1)
    return nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
