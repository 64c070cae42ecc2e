"""The Gymnasium vector-env adapter over the real grasp env (training.gym_adapter), with short episodes."""

import numpy as np
import pytest
from gymnasium.utils import env_checker
from gymnasium.utils import passive_env_checker as passive
from gymnasium.vector import AutoresetMode

from training.config import load_train_config
from training.envs import make_env
from training.gym_adapter import make_gym_env

CONFIG = "training/configs/experiments/ppo_vae_d2.yaml"
SHORT = {"episode_s": 0.4}  # 10 control steps at 25 Hz
NOMINAL = {**SHORT, "randomization": {"profile": "off"}}  # no observation noise: final obs comparable


def _rollout(env, seed: int, steps: int, action_seed: int = 0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        step = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
        out.append(step)
    return out


def test_spaces_and_the_checks_of_gymnasium_that_apply_to_a_vector_env():
    env = make_gym_env(CONFIG, 3, SHORT)
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert env.single_observation_space.shape == (env.env.obs_dim,)
    assert env.single_action_space.shape == (env.env.action_dim,)
    assert env.observation_space.shape == (3, env.env.obs_dim) and env.action_space.shape == (3, env.env.action_dim)
    assert env.single_action_space.low.min() == -1.0 and env.single_action_space.high.max() == 1.0
    passive.check_space(env.single_observation_space, "observation", passive._check_box_observation_space)
    passive.check_space(env.single_action_space, "action", passive._check_box_action_space)
    # The single-env checks whose logic holds for a batch (the step checks assume scalar flags).
    env_checker.check_reset_return_type(env)
    env_checker.check_reset_seed_determinism(env)
    env_checker.check_reset_options(env)
    env_checker.check_seed_deprecation(env)
    env.close()


def test_same_seed_same_rollout_and_seeds_map_to_the_envs_seeds():
    a, b = make_gym_env(CONFIG, 3, SHORT), make_gym_env(CONFIG, 3, SHORT)
    ra, rb = _rollout(a, 11, 12), _rollout(b, 11, 12)
    for x, y in zip(ra, rb):
        assert env_checker.data_equivalence(x, y, exact=True)
    other = _rollout(make_gym_env(CONFIG, 3, SHORT), 12, 0)
    assert not np.array_equal(ra[0], other[0])
    # reset(seed=s) seeds env i with s + i, exactly as BatchedGraspEnv.reset(seeds).
    cfg = load_train_config(CONFIG)
    raw, _, _ = make_env(cfg.env_kind, {**cfg.env, **SHORT}, 3, 1, cfg.synergy_path)
    assert np.array_equal(raw.reset(np.array([11, 12, 13])), ra[0])
    with pytest.raises(ValueError, match="3 ints"):
        a.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="unknown reset options"):
        a.reset(seed=1, options={"object": ["hammer"] * 3})


def test_autoreset_same_step_final_obs_flags_and_info():
    env = make_gym_env(CONFIG, 2, NOMINAL)
    cfg = load_train_config(CONFIG)
    overrides = {**cfg.env, **NOMINAL, "randomization": {"profile": "off"}}
    raw, _, _ = make_env(cfg.env_kind, overrides, 2, 1, cfg.synergy_path)
    raw.auto_reset = False  # the reference: left at its final state
    rng = np.random.default_rng(3)
    obs, _ = env.reset(seed=5, options={"objects": ["hammer", "light_bulb"], "intents": ["use", "handoff"]})
    assert np.array_equal(raw.reset(np.array([5, 6]), ["hammer", "light_bulb"], ["use", "handoff"]), obs)
    for t in range(10):
        action = rng.uniform(-1.0, 1.0, (2, env.env.action_dim))
        obs, reward, terminated, truncated, info = env.step(action)
        ref = raw.step(action)
        assert reward.shape == (2,) and terminated.dtype == bool and truncated.dtype == bool
        for key in ("success", "lifted", "grasping", "pressing"):
            assert info[key].shape == (2,) and info[f"_{key}"].all()
        assert set(info["reward_terms"]) == set(ref.reward_terms)
        if t < 9:
            assert not (terminated | truncated).any() and "final_obs" not in info
            assert np.array_equal(obs, ref.obs)
    # Step 10 is the time limit: truncated, not terminated; the returned obs starts the next episode,
    # final_obs is the finished one's last observation, final_info describes the finished episode.
    assert truncated.all() and not terminated.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    for i in range(2):
        np.testing.assert_array_equal(info["final_obs"][i], ref.obs[i])
        assert not np.array_equal(obs[i], ref.obs[i])
    np.testing.assert_array_equal(info["final_info"]["episode_step"], [10, 10])
    np.testing.assert_array_equal(info["final_info"]["success"], ref.info["success"])
    env.close()
