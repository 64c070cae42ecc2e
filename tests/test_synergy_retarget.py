"""Retargeting on known geometry: straight fingers, right-angle bends, mirror symmetry, limits."""

import numpy as np
import pytest

from tog_sim.constants import FINGER_JOINT_NAMES, FINGER_JOINTS
from tog_synergy.hand_model import HandShape, hand_keypoints, mirror_to_left
from tog_synergy.retarget import HUMAN_RANGES_RAD, human_joint_angles, retarget

LOWER = np.array([j.lower_rad for j in FINGER_JOINTS])
UPPER = np.array([j.upper_rad for j in FINGER_JOINTS])
FINGERS = ("index", "middle", "ring", "little")


def idx(name: str) -> int:
    return FINGER_JOINT_NAMES.index(name)


def flat_hand() -> np.ndarray:
    """A hand drawn by hand: palm in the x-y plane, fingers straight along +y, thumb straight."""
    kp = np.zeros((21, 3))
    for f, x in zip(FINGERS, (0.03, 0.01, -0.01, -0.03)):
        base = {"index": 5, "middle": 9, "ring": 13, "little": 17}[f]
        for k in range(4):
            kp[base + k] = [x, 0.09 + 0.03 * k, 0.0]
    for k, p in enumerate([[0.025, 0.025, 0.0], [0.05, 0.06, 0.0], [0.06, 0.085, 0.0], [0.07, 0.11, 0.0]]):
        kp[1 + k] = p
    return kp


def test_straight_fingers_give_the_lower_limit():
    q = retarget(flat_hand())
    for f in FINGERS:
        for ph in ("proximal", "medial", "distal"):
            assert q[idx(f"rh8d_{f}_{ph}")] == pytest.approx(0.0, abs=1e-9)
    # the straight thumb: MCP and IP angles 0 -> lower limits
    assert q[idx("rh8d_thumb_distal")] == pytest.approx(0.0, abs=1e-9)


def test_right_angle_bends_give_the_documented_values():
    kp = flat_hand()
    # index PIP bent 90 degrees toward the palm (+z): PIP (6) -> DIP (7) -> tip (8) along +z
    kp[7] = kp[6] + [0.0, 0.0, 0.03]
    kp[8] = kp[7] + [0.0, 0.0, 0.03]
    # middle MCP bent 90 degrees: everything after the MCP (9) goes along +z
    kp[10] = kp[9] + [0.0, 0.0, 0.03]
    kp[11] = kp[10] + [0.0, 0.0, 0.03]
    kp[12] = kp[11] + [0.0, 0.0, 0.03]
    # ring DIP bent 90 degrees
    kp[16] = kp[15] + [0.0, 0.0, 0.03]
    q = retarget(kp)
    assert q[idx("rh8d_index_medial")] == pytest.approx(1.57 * 90 / 110, abs=1e-6)  # 1.2845
    assert q[idx("rh8d_index_proximal")] == pytest.approx(0.0, abs=1e-9)
    assert q[idx("rh8d_middle_proximal")] == pytest.approx(1.57, abs=1e-6)  # upper limit
    assert q[idx("rh8d_middle_medial")] == pytest.approx(0.0, abs=1e-9)
    assert q[idx("rh8d_ring_distal")] == pytest.approx(1.0, abs=1e-9)  # 90 deg > 80 deg range: clipped
    # bending away from the palm (hyperextension) clips to the lower limit
    kp2 = flat_hand()
    kp2[7] = kp2[6] + [0.0, 0.0, -0.03]
    assert retarget(kp2)[idx("rh8d_index_medial")] == pytest.approx(0.0, abs=1e-9)


def test_hand_model_angles_are_recovered():
    shape = HandShape(0.19, spread_scale=0.0)
    fingers = {f: np.array([0.5, 0.7, 0.3]) for f in FINGERS}
    kp = hand_keypoints(shape, np.array([0.4, 0.2, 0.5, 0.6]), fingers, dict.fromkeys(FINGERS, 0.0), 0.0)
    h = human_joint_angles(kp)
    for f in FINGERS:
        np.testing.assert_allclose(h[[idx(f"rh8d_{f}_{p}") for p in ("proximal", "medial", "distal")]],
                                   [0.5, 0.7, 0.3], atol=0.03)
    assert h[idx("rh8d_thumb_abduction")] == pytest.approx(0.4, abs=0.02)
    assert h[idx("rh8d_thumb_medial")] == pytest.approx(0.5, abs=1e-6)
    assert h[idx("rh8d_thumb_distal")] == pytest.approx(0.6, abs=1e-6)


def test_left_hand_mirror_gives_the_same_joints():
    shape = HandShape(0.18)
    fingers = {f: np.array([0.9, 0.4, 0.2]) for f in FINGERS}
    kp = hand_keypoints(shape, np.array([0.7, 0.5, 0.3, 0.2]), fingers, dict.fromkeys(FINGERS, 0.05), 0.5)
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    rot *= np.sign(np.linalg.det(rot))
    right = retarget(kp @ rot.T)
    left = retarget(mirror_to_left(kp) @ rot.T, "left")
    np.testing.assert_allclose(left, right, atol=1e-9)


def test_output_always_within_limits_and_ranges_documented():
    kp = np.random.default_rng(1).normal(scale=0.05, size=(200, 21, 3))
    q = retarget(kp)
    assert (q >= LOWER - 1e-12).all() and (q <= UPPER + 1e-12).all()
    assert set(HUMAN_RANGES_RAD) == set(FINGER_JOINT_NAMES)
