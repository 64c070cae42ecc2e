"""The policy observation, built from raw state: one function for the trainer and the ROS graph.

``build_observation`` takes arrays that a ROS node can decode from messages (joint states,
the palm pose from forward kinematics, the object pose, the intent target) and returns the
same vector the trainer's env returns, by construction: the env calls exactly this function.

All positions in the robot base frame (= MuJoCo world frame, origin at the Gen3 base, +z up),
metres; quaternions (w, x, y, z) with w >= 0; angles in rad, velocities in rad/s.

Layout (``observation_layout``), in order:

| name | size | content |
|---|---|---|
| arm_qpos | 7 | Gen3 joint positions (rad), ARM_JOINT_NAMES order |
| arm_qvel | 7 | Gen3 joint velocities (rad/s) |
| finger_qpos | 16 | RH8D finger joint positions (rad), FINGER_JOINT_NAMES order |
| palm_pos | 3 | PALM_SITE position (m) |
| palm_quat | 4 | PALM_SITE orientation |
| object_pos | 3 | target object frame origin (m) |
| object_quat | 4 | target object orientation |
| object_pos_in_palm | 3 | object origin expressed in the palm frame (m) |
| target_pos | 3 | the intent's grasp target point (m), moves with the object (absent if not observed) |
| target_rel_palm | 3 | target_pos - palm_pos (m), base frame (absent if not observed) |
| object_onehot | 3 | object category, OBJECT_NAMES order (absent if not observed) |
| intent_onehot | 2 | intent, INTENTS order |

With ``object_height_above_rest`` (the no-category arm's switch: each object rests at its own
height, so the resting z would tell the category the arm hides) the two object position fields
are renamed ``object_pos_above_rest`` and ``object_pos_above_rest_in_palm`` and computed from the
object origin with z measured from the object's own resting height (0 on the table, the lift
above it in the air): every category reads the same at rest. A checkpoint's fingerprint tells the
two layouts apart by these names.
"""

from __future__ import annotations

import numpy as np

from .constants import ARM_JOINT_NAMES, FINGER_JOINT_NAMES, INTENTS
from .objects import OBJECT_NAMES


def observation_layout(observe_object_category: bool = True, observe_intent_target: bool = True,
                       object_height_above_rest: bool = False) -> list[tuple[str, slice]]:
    """(name, slice) of every observation field, in order (the checkpoint carries this)."""
    pos = "object_pos_above_rest" if object_height_above_rest else "object_pos"
    sizes = [
        ("arm_qpos", len(ARM_JOINT_NAMES)),
        ("arm_qvel", len(ARM_JOINT_NAMES)),
        ("finger_qpos", len(FINGER_JOINT_NAMES)),
        ("palm_pos", 3),
        ("palm_quat", 4),
        (pos, 3),
        ("object_quat", 4),
        (f"{pos}_in_palm", 3),
    ]
    if observe_intent_target:
        sizes += [("target_pos", 3), ("target_rel_palm", 3)]
    if observe_object_category:
        sizes.append(("object_onehot", len(OBJECT_NAMES)))
    sizes.append(("intent_onehot", len(INTENTS)))
    layout, start = [], 0
    for name, size in sizes:
        layout.append((name, slice(start, start + size)))
        start += size
    return layout


# quat_to_matrix_batch: entry k of the row-major 3x3 matrix is [1 -] 2 (q_a q_b +/- q_c q_d)
# (w, x, y, z = 0, 1, 2, 3); one ufunc call per operation over all nine entries instead of ~35
# calls on (N,) columns (5x faster at batch size 1), the same products, sums and scalings.
_ROT_A = (np.array([2, 1, 1, 1, 1, 2, 1, 2, 1]), np.array([2, 2, 3, 2, 1, 3, 3, 3, 1]))
_ROT_B = (np.array([3, 0, 0, 0, 3, 0, 0, 0, 2]), np.array([3, 3, 2, 3, 3, 1, 2, 1, 2]))
_ROT_SIGN = np.array([1.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0])
_ROT_DIAGONAL = np.array([True, False, False, False, True, False, False, False, True])
_ROT_GATHER = np.concatenate([_ROT_A[0], _ROT_A[1], _ROT_B[0], _ROT_B[1]])
"""The four factor columns of every entry, gathered in one indexing call (then split as (N, 4, 9))."""


def _unit(quat: np.ndarray) -> np.ndarray:
    """Rows of ``quat`` divided by their Euclidean norm: np.linalg.norm(axis=-1)'s own arithmetic
    (sqrt of the sum of squares), without its Python-level dispatch."""
    q = np.asarray(quat, dtype=float)
    return q / np.sqrt(np.add.reduce(q * q, axis=-1, keepdims=True))


def quat_to_matrix_batch(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (N,3,3) of unit quaternions (N,4) in (w, x, y, z) order."""
    f = _unit(quat)[:, _ROT_GATHER].reshape(-1, 4, 9)
    twice = 2 * (f[:, 0] * f[:, 1] + _ROT_SIGN * (f[:, 2] * f[:, 3]))
    return np.where(_ROT_DIAGONAL, 1 - twice, twice).reshape(-1, 3, 3)


def canonical_quat(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions (N,4) with w >= 0 (q and -q are the same rotation)."""
    q = _unit(quat)
    return np.where(q[:, :1] < 0, -q, q)


def target_world(object_pos: np.ndarray, object_quat: np.ndarray, target_in_object: np.ndarray) -> np.ndarray:
    """Grasp target points (N,3) in the base frame from object poses and object-frame targets."""
    rot = quat_to_matrix_batch(object_quat)
    return object_pos + np.einsum("nij,nj->ni", rot, target_in_object)


def build_observation(
    arm_qpos: np.ndarray,
    arm_qvel: np.ndarray,
    finger_qpos: np.ndarray,
    palm_pos: np.ndarray,
    palm_quat: np.ndarray,
    object_pos: np.ndarray,
    object_quat: np.ndarray,
    target_in_object: np.ndarray,
    object_index: np.ndarray,
    intent_index: np.ndarray,
    observe_object_category: bool = True,
    observe_intent_target: bool = True,
    object_rest_z: np.ndarray | None = None,
) -> np.ndarray:
    """Observations (N, obs_dim) float32 from raw state; layout in ``observation_layout``.

    Shapes: arm_qpos, arm_qvel (N,7); finger_qpos (N,16); palm_pos, object_pos (N,3);
    palm_quat, object_quat (N,4) w-first; target_in_object (N,3) the intent's grasp target
    in the object frame (m); object_index, intent_index (N,) ints into OBJECT_NAMES, INTENTS.
    ``object_rest_z`` (N,): each object's resting height (m), given for the layout with
    ``object_height_above_rest``: the object position fields then measure z from it.
    A single env passes N = 1.
    """
    n = np.asarray(arm_qpos).shape[0]
    palm_rot = quat_to_matrix_batch(palm_quat)
    object_pos = np.asarray(object_pos, dtype=float)
    palm_pos = np.asarray(palm_pos, dtype=float)
    target = target_world(object_pos, object_quat, np.asarray(target_in_object, dtype=float))
    seen_pos = object_pos
    if object_rest_z is not None:
        seen_pos = object_pos.copy()
        seen_pos[:, 2] -= np.asarray(object_rest_z, dtype=float).reshape(n)
    object_in_palm = np.einsum("nji,nj->ni", palm_rot, seen_pos - palm_pos)
    parts = [
        np.asarray(arm_qpos, dtype=float),
        np.asarray(arm_qvel, dtype=float),
        np.asarray(finger_qpos, dtype=float),
        palm_pos,
        canonical_quat(palm_quat),
        seen_pos,
        canonical_quat(object_quat),
        object_in_palm,
    ]
    if observe_intent_target:
        parts += [target, target - palm_pos]
    if observe_object_category:
        parts.append(np.eye(len(OBJECT_NAMES))[np.asarray(object_index, dtype=int)])
    parts.append(np.eye(len(INTENTS))[np.asarray(intent_index, dtype=int)])
    obs = np.concatenate([p.reshape(n, -1) for p in parts], axis=1)
    return obs.astype(np.float32)
