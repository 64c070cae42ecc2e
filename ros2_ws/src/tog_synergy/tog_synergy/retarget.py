"""Retargeting human keypoints to the RH8D's 16 finger joints (the paper's fixed mapping).

For each robot joint, an angle is measured between adjacent human keypoint segments and
remapped linearly from a human range [human_low, human_high] onto the joint's limits
[lower, upper] (clipped). The wrist joints stay at neutral (0 rad): the arm orients the hand.

| RH8D joint | human angle | keypoints | human range (rad) |
|---|---|---|---|
| thumb_abduction | palmar abduction: elevation of the thumb metacarpal 1->2 out of the palm plane (toward the palm side) | 1, 2 vs palm plane (0, 5, 17) | -0.2 .. 1.3 |
| thumb_proximal | CMC angle between 0->1 and 1->2 | 0, 1, 2 | 0.25 .. 1.4 |
| thumb_medial | thumb MCP angle between 1->2 and 2->3 | 1, 2, 3 | 0 .. 1.2 |
| thumb_distal | thumb IP angle between 2->3 and 3->4 | 2, 3, 4 | 0 .. 1.4 |
| {finger}_proximal | MCP flexion between 0->MCP and MCP->PIP | 0, 5, 6 (index) | 0 .. pi/2 |
| {finger}_medial | PIP flexion between MCP->PIP and PIP->DIP | 5, 6, 7 | 0 .. 1.92 (110 deg) |
| {finger}_distal | DIP flexion between PIP->DIP and DIP->tip | 6, 7, 8 | 0 .. 1.40 (80 deg) |

(middle 9-12, ring 13-16, little 17-20 as index.) Finger angles are signed flexion: the
angle from one segment to the next in the finger's flexion plane, whose normal is the palm's
lateral axis (index MCP minus little MCP, made orthogonal to wrist -> middle MCP), positive
toward the palm, so a straight finger gives 0 -> the lower limit and a
hyperextended one clips to it; the finger's abduction (not actuated on the RH8D) is dropped.
A right-angle bend gives: MCP -> 1.57 (the upper limit), PIP -> 1.57 * 90/110 = 1.2845,
DIP -> 1.0 (clipped at the upper limit). Thumb angles are unsigned (the thumb flexes in its
own plane). Thumb abduction is a documented choice: the RH8D's T0 swings the thumb in front of
the palm, which is what the metacarpal's elevation out of the palm plane measures; its range
maps the flat hand (-0.2 .. 0) to the lower part of T0 and full opposition (1.3) to the top.
Left hands are handled by orienting the palm normal with the handedness.
"""

from __future__ import annotations

import numpy as np

from tog_sim.constants import FINGER_JOINT_NAMES, FINGER_JOINTS

from .keypoints import FINGER_KEYPOINTS, WRIST

HUMAN_RANGES_RAD: dict[str, tuple[float, float]] = {
    "rh8d_thumb_abduction": (-0.2, 1.3),
    "rh8d_thumb_proximal": (0.25, 1.4),
    "rh8d_thumb_medial": (0.0, 1.2),
    "rh8d_thumb_distal": (0.0, 1.4),
    **{
        f"rh8d_{finger}_{phalanx}": (0.0, high)
        for finger in ("index", "middle", "ring", "little")
        for phalanx, high in (("proximal", np.pi / 2), ("medial", np.deg2rad(110.0)), ("distal", np.deg2rad(80.0)))
    },
}
"""Human angle range (rad) mapped onto each RH8D joint's limits, FINGER_JOINT_NAMES keys."""

_LOWER = np.array([j.lower_rad for j in FINGER_JOINTS])
_UPPER = np.array([j.upper_rad for j in FINGER_JOINTS])
_HUMAN = np.array([HUMAN_RANGES_RAD[name] for name in FINGER_JOINT_NAMES])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _unsigned_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between segment vectors a and b (..., 3)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def _signed_flexion(a: np.ndarray, b: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """Angle (rad) from segment a to b in the flexion plane (normal: the lateral axis); + = toward the palm."""
    a_p = a - np.sum(a * lateral, axis=-1, keepdims=True) * lateral
    b_p = b - np.sum(b * lateral, axis=-1, keepdims=True) * lateral
    return np.arctan2(np.sum(np.cross(a, b) * lateral, axis=-1), np.sum(a_p * b_p, axis=-1))


def human_joint_angles(keypoints: np.ndarray, hand: str | np.ndarray = "right") -> np.ndarray:
    """The 16 human angles (rad), FINGER_JOINT_NAMES order, of keypoints (..., 21, 3).

    ``hand`` is 'left' or 'right' (or an array of those per grasp); it orients the palm normal.
    """
    kp = np.asarray(keypoints, dtype=float)
    sign = np.where(np.asarray(hand) == "left", -1.0, 1.0)
    wrist = kp[..., WRIST, :]
    index_mcp, little_mcp = kp[..., 5, :], kp[..., 17, :]
    distal = _unit(kp[..., 9, :] - wrist)
    across = index_mcp - little_mcp
    across = across - np.sum(across * distal, axis=-1, keepdims=True) * distal
    lateral = _unit(across) * np.asarray(sign)[..., None]  # mirrored for a left hand
    palm_normal = _unit(np.cross(index_mcp - wrist, little_mcp - wrist)) * np.asarray(sign)[..., None]
    t1, t2, t3, t4 = (kp[..., i, :] for i in FINGER_KEYPOINTS["thumb"])
    metacarpal = _unit(t2 - t1)
    angles = [
        np.arcsin(np.clip(np.sum(metacarpal * palm_normal, axis=-1), -1.0, 1.0)),
        _unsigned_angle(t1 - wrist, t2 - t1),
        _unsigned_angle(t2 - t1, t3 - t2),
        _unsigned_angle(t3 - t2, t4 - t3),
    ]
    for finger in ("index", "middle", "ring", "little"):
        mcp, pip, dip, tip = (kp[..., i, :] for i in FINGER_KEYPOINTS[finger])
        angles += [
            _signed_flexion(mcp - wrist, pip - mcp, lateral),
            _signed_flexion(pip - mcp, dip - pip, lateral),
            _signed_flexion(dip - pip, tip - dip, lateral),
        ]
    return np.stack(angles, axis=-1)


def remap_to_limits(human_angles: np.ndarray) -> np.ndarray:
    """Linear map of human angles (..., 16) from HUMAN_RANGES_RAD onto the RH8D limits, clipped."""
    fraction = (np.asarray(human_angles) - _HUMAN[:, 0]) / (_HUMAN[:, 1] - _HUMAN[:, 0])
    return _LOWER + (_UPPER - _LOWER) * np.clip(fraction, 0.0, 1.0)


def retarget(keypoints: np.ndarray, hand: str | np.ndarray = "right") -> np.ndarray:
    """RH8D finger joint targets (..., 16) in rad, FINGER_JOINT_NAMES order, from keypoints (..., 21, 3)."""
    return remap_to_limits(human_joint_angles(keypoints, hand))


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper limits (rad) of the 16 finger joints, FINGER_JOINT_NAMES order."""
    return _LOWER.copy(), _UPPER.copy()
