"""The paper's reward, one small function per term, weighted from ``RewardScales``.

    r = w1 (fingertips_to_target + palm_to_target) + w2 (object_height + lifted) + w3 palm_down

(paper, "Reward function"); each term has its own weight here, defaults from the paper
authors' public code (``shared/specs/reference_setup.md``). Every term is a pure function of
the current state (no memory), returns an (N,) array, and has the documented range:

| term | formula | range (unweighted) |
|---|---|---|
| fingertips_to_target | 1 - tanh(10 * mean distance of thumb, index, middle tips to the target) | [0, 1] |
| palm_to_target | 1 - tanh(3 * distance of PALM_SITE to the target) | [0, 1] |
| object_height | clip(lift height above rest, 0, height_cap_m) in metres (0 while not touching the hand if height_requires_touch) | [0, height_cap_m] |
| lifted | 1 if lifted by lift_threshold_m while touching the hand, else 0 | {0, 1} |
| palm_down | cos(angle between the palm normal and world -z) | [-1, 1] |
| grasp | 1 while the thumb and at least one other finger touch the target object, else 0 | {0, 1} |

Gates, each off by default (the paper pays every term always): ``height_requires_touch``,
``height_requires_grasp`` and ``height_requires_clearance`` zero object_height unless the object
touches the hand / is grasped / neither it nor the hand touches the table; ``lift_requires_intent``
zeroes object_height and lifted unless the grasp point is nearest the commanded intent's target.

The target point is the intent's grasp target on the object, moving with the object.
``reward_terms`` in the env's step are the weighted terms; their sum is the reward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RewardScales:
    """Weights of the reward terms (the paper authors' values as defaults)."""

    fingertips_to_target: float = 15.0
    """Weight of 1 - tanh(10 d_fingertips) (authors: 15)."""
    palm_to_target: float = 25.0
    """Weight of 1 - tanh(3 d_palm) (authors: 25)."""
    object_height: float = 15.0
    """Weight per metre of lift height, clipped at height_cap_m (authors: 15 (z - 0.15))."""
    lifted: float = 25.0
    """Bonus while the object is lifted by lift_threshold_m and touches the hand (authors: 25)."""
    palm_down: float = 0.2
    """Weight of the palm-facing-down cosine (authors: 0.2)."""
    height_cap_m: float = 0.30
    """Lift height above which object_height stops growing (m)."""
    height_requires_touch: bool = False
    """Pay object_height only while the object touches the hand (a knocked or tipped object
    earns nothing). The authors pay it always; the training configs switch this on."""
    height_requires_grasp: bool = False
    """Pay object_height only while the hand grasps the object (thumb and at least one other
    finger in contact): stricter than height_requires_touch, so pressing or tipping the object
    with the palm earns no height reward."""
    height_requires_clearance: bool = False
    """Pay object_height only while neither the target object nor the hand touches the table, so
    that tipping the object up against the table or holding it in a claw pressed on the table
    earns no height reward; only a lift does (a PPO run got stuck there)."""
    lift_requires_intent: bool = False
    """Pay object_height and lifted only while the grasp point is nearer the commanded intent's
    target than any other intent's target (the evaluation's intent criterion), so that a lift by
    the other intent's part earns only the reach and grasp terms. Without it a lift pays ~20 per
    step whichever part is held, against under 1 per step that the reach terms tell the two
    targets of the light bulb (4 cm apart) apart by (a PPO run lifted the bulb by its
    use part for either intent)."""
    grasp: float = 0.0
    """Weight of the grasp indicator (thumb and at least one other finger touch the target
    object); 0 (default) leaves the paper's reward unchanged."""


TERM_NAMES: tuple[str, ...] = ("fingertips_to_target", "palm_to_target", "object_height", "lifted", "palm_down", "grasp")
TERM_RANGES: dict[str, tuple[float, float]] = {
    "fingertips_to_target": (0.0, 1.0),
    "palm_to_target": (0.0, 1.0),
    "object_height": (0.0, RewardScales.height_cap_m),
    "lifted": (0.0, 1.0),
    "palm_down": (-1.0, 1.0),
    "grasp": (0.0, 1.0),
}
"""Unweighted range of every term (object_height's upper end is the configured height_cap_m)."""


def fingertips_to_target(fingertip_pos: np.ndarray, target_pos: np.ndarray) -> np.ndarray:
    """1 - tanh(10 * mean fingertip distance (m)); fingertip_pos (N,K,3), target_pos (N,3)."""
    dist = np.linalg.norm(fingertip_pos - target_pos[:, None, :], axis=-1).mean(axis=1)
    return 1.0 - np.tanh(10.0 * dist)


def palm_to_target(palm_pos: np.ndarray, target_pos: np.ndarray) -> np.ndarray:
    """1 - tanh(3 * palm-to-target distance (m))."""
    return 1.0 - np.tanh(3.0 * np.linalg.norm(palm_pos - target_pos, axis=-1))


def object_height(lift_height_m: np.ndarray, height_cap_m: float) -> np.ndarray:
    """Lift height above the resting height (m), clipped to [0, height_cap_m]."""
    return np.clip(lift_height_m, 0.0, height_cap_m)


def lifted(is_lifted: np.ndarray) -> np.ndarray:
    """1.0 where the object counts as lifted (see ``is_lifted``), else 0.0."""
    return np.asarray(is_lifted, dtype=float)


def palm_down(palm_normal_world: np.ndarray) -> np.ndarray:
    """Cosine between the palm normal (N,3, unit) and world -z."""
    return -palm_normal_world[:, 2]


def grasp(grasping: np.ndarray) -> np.ndarray:
    """1.0 where the hand grasps the target object (see ``is_grasping``), else 0.0."""
    return np.asarray(grasping, dtype=float)


def is_grasping(finger_contacts: np.ndarray) -> np.ndarray:
    """(N,) bool: the thumb and at least one other finger touch the object; ``finger_contacts``
    (N, 5) bool in constants.FINGERS order (thumb first)."""
    contacts = np.asarray(finger_contacts, dtype=bool)
    return contacts[:, 0] & contacts[:, 1:].any(axis=1)


def is_lifted(lift_height_m: np.ndarray, touching_hand: np.ndarray, lift_threshold_m: float) -> np.ndarray:
    """The lift (and success) criterion: raised by lift_threshold_m and touching the hand."""
    return (lift_height_m >= lift_threshold_m) & touching_hand


def compute_reward(
    scales: RewardScales,
    fingertip_pos: np.ndarray,
    palm_pos: np.ndarray,
    palm_normal_world: np.ndarray,
    target_pos: np.ndarray,
    lift_height_m: np.ndarray,
    lifted_now: np.ndarray,
    touching_hand: np.ndarray | None = None,
    grasping: np.ndarray | None = None,
    clear_of_table: np.ndarray | None = None,
    intent_correct: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total reward (N,) and the weighted terms (name -> (N,)) whose sum it is.

    ``touching_hand`` (N,) bool is needed when ``scales.height_requires_touch`` is set;
    ``grasping`` (N,) bool when ``scales.height_requires_grasp`` is set or ``scales.grasp`` != 0;
    ``clear_of_table`` (N,) bool (neither the object nor the hand touches the table) when
    ``scales.height_requires_clearance`` is set; ``intent_correct`` (N,) bool (the grasp point is
    nearest the commanded intent's target, ``robot.intent_correct``) when
    ``scales.lift_requires_intent`` is set.
    """
    height = object_height(lift_height_m, scales.height_cap_m)
    if scales.height_requires_touch:
        if touching_hand is None:
            raise ValueError("height_requires_touch needs touching_hand")
        height = np.where(touching_hand, height, 0.0)
    if (scales.height_requires_grasp or scales.grasp) and grasping is None:
        raise ValueError("height_requires_grasp and the grasp term need grasping")
    if scales.height_requires_grasp:
        height = np.where(grasping, height, 0.0)
    if scales.height_requires_clearance:
        if clear_of_table is None:
            raise ValueError("height_requires_clearance needs clear_of_table")
        height = np.where(clear_of_table, height, 0.0)
    lift_bonus = lifted(lifted_now)
    if scales.lift_requires_intent:
        if intent_correct is None:
            raise ValueError("lift_requires_intent needs intent_correct")
        height = np.where(intent_correct, height, 0.0)
        lift_bonus = np.where(intent_correct, lift_bonus, 0.0)
    terms = {
        "fingertips_to_target": scales.fingertips_to_target * fingertips_to_target(fingertip_pos, target_pos),
        "palm_to_target": scales.palm_to_target * palm_to_target(palm_pos, target_pos),
        "object_height": scales.object_height * height,
        "lifted": scales.lifted * lift_bonus,
        "palm_down": scales.palm_down * palm_down(palm_normal_world),
        "grasp": scales.grasp * (grasp(grasping) if grasping is not None else np.zeros_like(height)),
    }
    total = np.sum(np.stack(list(terms.values())), axis=0)
    return total, terms
