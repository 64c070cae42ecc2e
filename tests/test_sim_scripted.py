"""The sim's acceptance test: a scripted grasp lifts every object at both intent points."""

import numpy as np
import pytest

from tog_sim.config import override
from tog_sim.env import BatchedGraspEnv, EnvConfig
from tog_sim.scene import PhysicsConfig
from tog_sim.scripted import ScriptedGrasp, acceptance_check

MAX_PENETRATION_MM = 5.0


@pytest.fixture(scope="module")
def joint_mode_results():
    return acceptance_check(EnvConfig(), episode_s=7.0, hold_s=2.0)


@pytest.mark.parametrize("index", range(6))
def test_scripted_grasp_lifts_by_the_threshold_and_holds_2s(joint_mode_results, index):
    row = joint_mode_results[index]
    assert row["success"], row
    assert row["min_lift_last_hold_m"] >= EnvConfig().lift_threshold_m, row
    assert row["max_penetration_mm"] < MAX_PENETRATION_MM, row
    assert not row["diverged"], row


def test_every_object_and_intent_is_covered(joint_mode_results):
    pairs = {(r["object"], r["intent"]) for r in joint_mode_results}
    assert pairs == {(o, i) for o in ("hammer", "flashlight", "light_bulb") for i in ("use", "handoff")}


def test_scripted_grasp_also_lifts_through_the_stand_in_synergy_decoder():
    results = acceptance_check(override(EnvConfig(), {"hand_action_mode": "pca"}), episode_s=7.0, hold_s=2.0)
    assert sum(r["success"] for r in results) >= 4, results


def test_scripted_grasp_lifts_through_the_shipped_vae_synergy():
    """The default graph runs the VAE d2 synergy: the scripted grasp must work there too."""
    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    cfg = override(EnvConfig(), {"hand_action_mode": "vae"})  # placeholder targets: the script's offsets fit them
    results = acceptance_check(cfg, episode_s=5.0, hold_s=0.5, decoder=load_synergy(default_path("vae", 2)))
    assert sum(r["success"] for r in results) >= 4, results


def test_scripted_grasp_lifts_every_object_at_both_intents_in_the_scene_at_rest():
    """The graph's scene: every object spawned in the pose it settles in (the bulb tilted 17 deg)."""
    results = acceptance_check(EnvConfig(physics=PhysicsConfig(objects_at_rest=True)), episode_s=7.0, hold_s=2.0)
    assert all(r["success"] and not r["diverged"] for r in results), results


def test_scripted_grasp_holds_the_resting_bulb_by_its_base_from_seeded_spawns():
    """The tilted base is held only from a narrow band of grasp heights: from 16 seeded spawns
    (spawn noise on), the bulb's handoff grasp lifts it by the base in at least 14."""
    env = BatchedGraspEnv(EnvConfig(physics=PhysicsConfig(objects_at_rest=True)), 16, num_threads=1)
    obs = env.reset(np.arange(7000, 7016), objects=["light_bulb"] * 16, intents=["handoff"] * 16)
    policy = ScriptedGrasp(env)
    by_base = np.zeros(16, dtype=bool)
    for _ in range(env.config.episode_steps):
        out = env.step(policy.act(obs))
        obs = out.obs
        by_base |= out.done & out.info["success"] & (out.info["dist_to_targets"].argmin(axis=1) == env.intent_index)
    assert by_base.sum() >= 14, by_base


def test_scripted_actions_are_valid_env_actions():
    env = BatchedGraspEnv(EnvConfig(), 4, num_threads=1)
    policy = ScriptedGrasp(env)
    obs = env.reset(np.arange(4))
    for _ in range(5):
        actions = policy.act(obs)
        assert actions.shape == (4, env.action_dim)
        assert np.all(np.abs(actions) <= 1.0)
        obs, *_ = env.step(actions)


def test_the_demonstrator_is_privileged_when_the_policy_does_not_observe_the_target():
    """observe_intent_target=false removes the target from the observation, not from the script:
    it then reads the env's targets table, and acts as it does with the target observed (up to
    the float32 rounding of the observed target)."""
    envs = [BatchedGraspEnv(override(EnvConfig(), {"observe_intent_target": seen}), 6, num_threads=1)
            for seen in (True, False)]
    assert "target_pos" not in dict(envs[1].observation_layout)
    policies = [ScriptedGrasp(env) for env in envs]
    obs = [env.reset(np.arange(6)) for env in envs]
    for _ in range(40):
        actions = [policy.act(o) for policy, o in zip(policies, obs)]
        np.testing.assert_allclose(actions[1], actions[0], atol=1e-4)
        obs = [env.step(a)[0] for env, a in zip(envs, actions)]


def test_close_latents_set_each_envs_closing_hand_action():
    """Synergy mode: the hand action moves from the open latent to each env's given close latent
    (reached once the closing phase ends); refused in joint mode and in the wrong shape."""
    env = BatchedGraspEnv(override(EnvConfig(), {"hand_action_mode": "pca"}), 2, num_threads=1)
    close = np.array([[0.5, -0.25], [-0.75, 0.1]])
    policy = ScriptedGrasp(env, close_latents=close)
    obs = env.reset(np.arange(2))
    for _ in range(env.config.episode_steps):
        actions = policy.act(obs)
        if env.episode_step[0] / env.config.control_hz >= policy.timing.close_until_s:
            break
        obs, *_ = env.step(actions)
    np.testing.assert_allclose(actions[:, 6:], close)
    with pytest.raises(ValueError, match="close_latents must be"):
        ScriptedGrasp(env, close_latents=close[:1])
    joint = BatchedGraspEnv(EnvConfig(), 2, num_threads=1)
    with pytest.raises(ValueError, match="in joint mode"):
        ScriptedGrasp(joint, close_latents=np.zeros((2, joint.action_dim - 6)))
