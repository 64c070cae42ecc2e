"""A human hand kinematic model that produces the 21 ContactPose keypoints.

Hand frame (right hand): origin at the wrist keypoint, +y from the wrist toward the middle
finger MCP (distal), +x toward the thumb (radial), +z out of the palm (palmar): the side
fingers flex toward. A left hand is the mirror image (x -> -x) of a right hand.

Segment lengths are fractions of hand length (wrist crease to middle fingertip) after
Buchholz, Armstrong and Goldstein, "Anthropometric data for describing the kinematics of the
human hand", Ergonomics 35(3), 1992 (metacarpal lengths here run from the wrist keypoint, so
they include the carpal part). Participants vary hand length, palm breadth, per-finger
segment scale, finger spread and palm arch.

Finger joints (radians): MCP flexion, PIP flexion, DIP flexion (+ = toward the palm) and MCP
abduction (+ = toward the thumb). Thumb joints: palmar abduction of the metacarpal out of the
palm plane, CMC flexion (the metacarpal swinging across the palm), MCP flexion, IP flexion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .keypoints import FINGER_KEYPOINTS, NUM_KEYPOINTS, WRIST

NOMINAL_HAND_LENGTH_M = 0.19
"""Mean adult hand length (m), wrist crease to middle fingertip."""

LONG_FINGERS: tuple[str, ...] = ("index", "middle", "ring", "little")

# (wrist-to-MCP, proximal, middle, distal) as fractions of hand length.
FINGER_SEGMENT_FRACTIONS: dict[str, tuple[float, float, float, float]] = {
    "index": (0.450, 0.265, 0.143, 0.097),
    "middle": (0.445, 0.277, 0.170, 0.108),
    "ring": (0.420, 0.259, 0.165, 0.107),
    "little": (0.390, 0.206, 0.117, 0.093),
}
# (metacarpal, proximal, distal) as fractions of hand length.
THUMB_SEGMENT_FRACTIONS: tuple[float, float, float] = (0.251, 0.196, 0.158)
THUMB_CMC_FRACTION: tuple[float, float, float] = (0.12, 0.12, 0.03)
"""Thumb CMC keypoint position in the hand frame, as fractions of hand length."""
THUMB_REST_ANGLE_RAD = 0.6
"""In-plane angle of the relaxed thumb metacarpal from +y toward the thumb side."""
_THUMB_FLEX_TOWARD = np.array([-0.7, 0.2, 0.7]) / np.linalg.norm([-0.7, 0.2, 0.7])

# MCP lateral offsets (x) as fractions of palm breadth; palm breadth as a fraction of length.
MCP_LATERAL_FRACTIONS: dict[str, float] = {"index": 0.36, "middle": 0.12, "ring": -0.11, "little": -0.32}
PALM_BREADTH_FRACTION = 0.45
FINGER_REST_SPREAD_RAD: dict[str, float] = {"index": 0.10, "middle": 0.0, "ring": -0.10, "little": -0.20}
PALM_ARCH_DEPTH_FRACTION: dict[str, float] = {"index": 0.0, "middle": 0.0, "ring": 0.045, "little": 0.09}
"""How far (fraction of hand length) each MCP moves palmar when the palm arch is fully cupped."""
PALM_THICKNESS_FRACTION = 0.065
"""Skin of the palm, palmar of the keypoint plane (fraction of hand length)."""

SEGMENT_SAMPLES: tuple[float, ...] = (0.25, 0.5, 0.75)
"""Fractions along each phalanx where collision points are sampled (besides the joints)."""


@dataclass(frozen=True)
class HandShape:
    """One participant's hand: sizes and style (all lengths in metres)."""

    hand_length_m: float
    palm_breadth_scale: float = 1.0
    finger_scales: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 1.0, 1.0)
    """Per-finger segment length scale, thumb first."""
    spread_scale: float = 1.0
    """Multiplies the rest spread of the fingers."""
    approach_pitch_rad: float = 0.0
    """This participant's habitual pitch of the hand about its radial (x) axis when approaching."""
    approach_yaw_rad: float = 0.0
    """This participant's habitual tilt of the hand about its distal (y) axis when approaching."""
    handedness: str = "right"

    @property
    def scale(self) -> float:
        return self.hand_length_m / NOMINAL_HAND_LENGTH_M


def sample_hand_shape(rng: np.random.Generator, length_mean_m: float, length_std_m: float,
                      handedness: str = "right") -> HandShape:
    """A random participant: hand length ~ N(mean, std), breadth, finger lengths, spread, approach habit."""
    length = float(np.clip(rng.normal(length_mean_m, length_std_m), 0.15, 0.23))
    return HandShape(
        hand_length_m=length,
        palm_breadth_scale=float(np.clip(rng.normal(1.0, 0.05), 0.85, 1.15)),
        finger_scales=tuple(float(v) for v in np.clip(rng.normal(1.0, 0.03, 5), 0.9, 1.1)),
        spread_scale=float(np.clip(rng.normal(1.0, 0.25), 0.4, 1.6)),
        approach_pitch_rad=float(np.clip(rng.normal(0.0, 0.07), -0.15, 0.15)),
        approach_yaw_rad=float(np.clip(rng.normal(0.0, 0.07), -0.15, 0.15)),
        handedness=handedness,
    )


def _rot_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    zero, one = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1),
                     np.stack([zero, zero, one], -1)], -2)


def finger_mcp(shape: HandShape, finger: str, palm_arch: float | np.ndarray = 0.0) -> np.ndarray:
    """MCP keypoint of a long finger in the hand frame (..., 3); palm_arch in [0, 1]."""
    arch = np.asarray(palm_arch, dtype=float)
    length = shape.hand_length_m * FINGER_SEGMENT_FRACTIONS[finger][0]
    x = MCP_LATERAL_FRACTIONS[finger] * PALM_BREADTH_FRACTION * shape.palm_breadth_scale * shape.hand_length_m
    z = PALM_ARCH_DEPTH_FRACTION[finger] * shape.hand_length_m * arch
    y = np.sqrt(np.maximum(length**2 - x**2 - z**2, 1e-6))
    return np.stack(np.broadcast_arrays(np.full_like(arch, x), y, z), -1)


def finger_chain(shape: HandShape, finger: str, angles: np.ndarray, abduction: np.ndarray | float = 0.0,
                 palm_arch: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of a long finger.

    angles: (..., 3) MCP, PIP, DIP flexion (rad). Returns the 4 keypoints (MCP, PIP, DIP, tip)
    as (..., 4, 3) and collision samples (..., 3 * len(SEGMENT_SAMPLES) + 4, 3) whose segment
    ids are given by ``chain_sample_segments``.
    """
    angles = np.asarray(angles, dtype=float)
    fi = 1 + LONG_FINGERS.index(finger)
    lengths = np.asarray(FINGER_SEGMENT_FRACTIONS[finger][1:]) * shape.hand_length_m * shape.finger_scales[fi]
    spread = FINGER_REST_SPREAD_RAD[finger] * shape.spread_scale + np.asarray(abduction, dtype=float)
    base = np.broadcast_to(finger_mcp(shape, finger, palm_arch), angles.shape[:-1] + (3,))
    rot = _rot_z(np.broadcast_to(spread, angles.shape[:-1]))
    y_dir = rot[..., :, 1]
    z_dir = np.broadcast_to(np.array([0.0, 0.0, 1.0]), y_dir.shape)
    cumulative = np.cumsum(angles, axis=-1)
    dirs = np.cos(cumulative)[..., None] * y_dir[..., None, :] + np.sin(cumulative)[..., None] * z_dir[..., None, :]
    steps = dirs * lengths[:, None]
    joints = np.concatenate([base[..., None, :], base[..., None, :] + np.cumsum(steps, axis=-2)], axis=-2)
    return joints, _samples(joints)


def thumb_chain(shape: HandShape, angles: np.ndarray,
                flex_toward: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the thumb.

    angles: (..., 4) palmar abduction, CMC flexion, MCP flexion, IP flexion (rad). The MCP and
    IP flex in the plane of the metacarpal and ``flex_toward`` (hand frame; the thumb's axial
    rotation, i.e. where the pad faces; default toward the palm's ulnar side). Returns the
    keypoints (CMC, MCP, IP, tip) (..., 4, 3) and collision samples like ``finger_chain``.
    """
    angles = np.asarray(angles, dtype=float)
    abduction, cmc_flex, mcp_flex, ip_flex = (angles[..., i] for i in range(4))
    lengths = np.asarray(THUMB_SEGMENT_FRACTIONS) * shape.hand_length_m * shape.finger_scales[0]
    cmc = np.asarray(THUMB_CMC_FRACTION) * shape.hand_length_m
    planar_angle = THUMB_REST_ANGLE_RAD - cmc_flex
    planar = np.stack([np.sin(planar_angle), np.cos(planar_angle), np.zeros_like(planar_angle)], -1)
    metacarpal = np.cos(abduction)[..., None] * planar + np.sin(abduction)[..., None] * np.array([0.0, 0.0, 1.0])
    target = _THUMB_FLEX_TOWARD if flex_toward is None else np.asarray(flex_toward, dtype=float)
    toward = target - (metacarpal @ target)[..., None] * metacarpal
    toward /= np.linalg.norm(toward, axis=-1, keepdims=True)
    dir2 = np.cos(mcp_flex)[..., None] * metacarpal + np.sin(mcp_flex)[..., None] * toward
    both = mcp_flex + ip_flex
    dir3 = np.cos(both)[..., None] * metacarpal + np.sin(both)[..., None] * toward
    p1 = np.broadcast_to(cmc, metacarpal.shape)
    p2 = p1 + lengths[0] * metacarpal
    p3 = p2 + lengths[1] * dir2
    p4 = p3 + lengths[2] * dir3
    joints = np.stack([p1, p2, p3, p4], axis=-2)
    return joints, _samples(joints)


def _samples(joints: np.ndarray) -> np.ndarray:
    """Joint points plus points along each of the three segments."""
    pieces = [joints]
    for k in range(3):
        a, b = joints[..., k, :], joints[..., k + 1, :]
        pieces.append(np.stack([a + f * (b - a) for f in SEGMENT_SAMPLES], axis=-2))
    return np.concatenate(pieces, axis=-2)


def chain_sample_segments() -> np.ndarray:
    """Segment id (0 = base joint, 1-3 = segment k, 4 = tip) of each collision sample."""
    joint_ids = [0, 1, 2, 4]  # base, end of seg 1 (counts as seg 1), end of seg 2, tip
    seg = joint_ids + [k + 1 for k in range(3) for _ in SEGMENT_SAMPLES]
    return np.asarray(seg)


def hand_keypoints(shape: HandShape, thumb_angles: np.ndarray, finger_angles: dict[str, np.ndarray],
                   finger_abduction: dict[str, float], palm_arch: float) -> np.ndarray:
    """All 21 keypoints (21, 3) of a right hand in the hand frame for one posture."""
    keypoints = np.zeros((NUM_KEYPOINTS, 3))
    keypoints[WRIST] = 0.0
    keypoints[list(FINGER_KEYPOINTS["thumb"])] = thumb_chain(shape, thumb_angles)[0]
    for finger in LONG_FINGERS:
        joints, _ = finger_chain(shape, finger, finger_angles[finger], finger_abduction[finger], palm_arch)
        keypoints[list(FINGER_KEYPOINTS[finger])] = joints
    return keypoints


def palm_points(shape: HandShape, palm_arch: float) -> np.ndarray:
    """Points on the palm skin (hand frame, (K, 3)) used for collision and placement."""
    mcps = np.stack([finger_mcp(shape, f, palm_arch) for f in LONG_FINGERS])
    cmc = np.asarray(THUMB_CMC_FRACTION) * shape.hand_length_m
    interior = [0.5 * mcps[i] for i in range(4)] + [0.8 * mcps[i] for i in range(4)] + [0.6 * cmc]
    skin = np.array([0.0, 0.0, PALM_THICKNESS_FRACTION * shape.hand_length_m])
    return np.concatenate([np.stack(interior) + skin, mcps + 0.5 * skin])


def palm_center(shape: HandShape, palm_arch: float) -> np.ndarray:
    """Centre of the palm skin (hand frame): where a power grasp presses the object."""
    mcps = np.stack([finger_mcp(shape, f, palm_arch) for f in LONG_FINGERS])
    skin = np.array([0.0, 0.0, PALM_THICKNESS_FRACTION * shape.hand_length_m])
    return 0.6 * mcps.mean(axis=0) + skin


def mirror_to_left(points: np.ndarray) -> np.ndarray:
    """Mirror points (..., 3) across the x = 0 plane of their frame (right hand <-> left hand)."""
    out = np.array(points, dtype=float, copy=True)
    out[..., 0] *= -1.0
    return out
