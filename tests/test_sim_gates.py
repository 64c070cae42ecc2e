"""The grasp and clearance gates on the height reward, the grasp term, and the table-contact flags."""

import numpy as np
import pytest

from tog_sim.env import BatchedGraspEnv, EnvConfig
from tog_sim.rewards import RewardScales, compute_reward, is_grasping

N = 4
ARGS = (np.zeros((N, 3, 3)), np.zeros((N, 3)), np.tile([0.0, 0.0, -1.0], (N, 1)), np.zeros((N, 3)),
        np.array([0.1, 0.1, 0.1, 0.5]), np.zeros(N, bool))
TOUCHING = np.array([True, True, True, True])
GRASPING = np.array([True, False, True, True])
CLEAR = np.array([True, True, False, True])


def test_each_gate_removes_the_height_reward_where_its_condition_fails():
    scales = RewardScales(object_height=100.0, height_requires_touch=True)
    _, touch_only = compute_reward(scales, *ARGS, TOUCHING, GRASPING, CLEAR)
    np.testing.assert_allclose(touch_only["object_height"], [10.0, 10.0, 10.0, 30.0])
    _, grasp = compute_reward(RewardScales(object_height=100.0, height_requires_grasp=True), *ARGS, TOUCHING,
                              GRASPING, CLEAR)
    np.testing.assert_allclose(grasp["object_height"], [10.0, 0.0, 10.0, 30.0])
    _, both = compute_reward(RewardScales(object_height=100.0, height_requires_grasp=True,
                                          height_requires_clearance=True), *ARGS, TOUCHING, GRASPING, CLEAR)
    np.testing.assert_allclose(both["object_height"], [10.0, 0.0, 0.0, 30.0])
    with pytest.raises(ValueError, match="clear_of_table"):
        compute_reward(RewardScales(height_requires_clearance=True), *ARGS, TOUCHING, GRASPING)
    with pytest.raises(ValueError, match="grasping"):
        compute_reward(RewardScales(grasp=1.0), *ARGS, TOUCHING)


def test_the_intent_gate_removes_the_lift_terms_where_the_grasp_point_is_nearer_the_other_target():
    lifted_now = np.array([True, True, False, True])
    correct = np.array([True, False, False, True])
    args = (*ARGS[:5], lifted_now)
    scales = RewardScales(object_height=100.0, lifted=10.0, lift_requires_intent=True)
    _, gated = compute_reward(scales, *args, TOUCHING, GRASPING, CLEAR, correct)
    np.testing.assert_allclose(gated["object_height"], [10.0, 0.0, 0.0, 30.0])
    np.testing.assert_allclose(gated["lifted"], [10.0, 0.0, 0.0, 10.0])
    _, free = compute_reward(RewardScales(object_height=100.0, lifted=10.0), *args, TOUCHING, GRASPING, CLEAR, correct)
    np.testing.assert_allclose(free["object_height"], [10.0, 10.0, 10.0, 30.0])
    np.testing.assert_allclose(free["lifted"], [10.0, 10.0, 0.0, 10.0])
    for name in ("fingertips_to_target", "palm_to_target", "palm_down", "grasp"):  # the gate touches the lift only
        np.testing.assert_allclose(gated[name], free[name])
    with pytest.raises(ValueError, match="intent_correct"):
        compute_reward(scales, *args, TOUCHING, GRASPING, CLEAR)


def test_the_env_gates_the_lift_on_the_intent_it_reports_in_dist_to_targets():
    """Through the env: a step pays the lift terms exactly where the grasp point it reports is
    nearest the commanded intent's target (random actions; object_height pays below the lift too)."""
    from tog_sim.config import override
    from tog_sim.robot import intent_correct

    cfg = override(EnvConfig(episode_s=0.4), {"reward": {"object_height": 100.0, "lift_requires_intent": True}})
    env = BatchedGraspEnv(cfg, 6, num_threads=1)
    env.reset(np.arange(6) + 3, intents=["use", "handoff"] * 3)
    rng = np.random.default_rng(0)
    seen_correct = seen_wrong = 0
    for _ in range(8):
        out = env.step(rng.uniform(-1.0, 1.0, (6, env.action_dim)))
        correct = intent_correct(out.info["dist_to_targets"], out.info["intent_index"])
        height = np.clip(out.info["lift_height_m"], 0.0, 0.30) * 100.0
        np.testing.assert_allclose(out.reward_terms["object_height"], np.where(correct, height, 0.0))
        seen_correct += correct.sum()
        seen_wrong += (~correct).sum()
    assert seen_correct and seen_wrong  # both branches exercised


def test_the_grasp_term_pays_its_weight_while_grasping_and_nothing_otherwise():
    total0, off = compute_reward(RewardScales(), *ARGS, TOUCHING, GRASPING)
    total2, on = compute_reward(RewardScales(grasp=2.0), *ARGS, TOUCHING, GRASPING)
    np.testing.assert_allclose(on["grasp"], [2.0, 0.0, 2.0, 2.0])
    np.testing.assert_allclose(off["grasp"], 0.0)
    np.testing.assert_allclose(total2 - total0, on["grasp"])


def test_grasping_needs_the_thumb_and_another_finger():
    contacts = np.array([[1, 1, 0, 0, 0], [0, 1, 1, 1, 1], [1, 0, 0, 0, 0], [1, 0, 0, 0, 1]], dtype=bool)
    np.testing.assert_array_equal(is_grasping(contacts), [True, False, False, True])


def test_table_contact_flags_at_the_start_of_an_episode():
    env = BatchedGraspEnv(EnvConfig(episode_s=0.2), 3, num_threads=1)
    env.reset(np.arange(3))
    info = env.step(np.zeros((3, env.action_dim))).info
    assert info["object_on_table"].all()  # resting on the table
    assert not info["hand_on_table"].any()  # the arm starts 0.26 m above the table top
    env.close()
