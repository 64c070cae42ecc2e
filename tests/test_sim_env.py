"""The batched grasp env: batched == single, determinism, reward ranges, robustness."""

import json

import mujoco
import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim.config import ConfigError, load_config, override
from tog_sim.decoders import LinearStandInDecoder
from tog_sim.env import BatchedGraspEnv, EnvConfig, GraspEnv
from tog_sim.objects import OBJECT_NAMES, get_object
from tog_sim.observation import build_observation
from tog_sim.rewards import TERM_NAMES, TERM_RANGES, RewardScales

SHORT = EnvConfig(episode_s=0.4)  # 10 control steps: auto-reset happens inside a short test


def _random_actions(rng, n, dim):
    return rng.uniform(-1.0, 1.0, (n, dim))


def test_layouts_cover_obs_and_action_vectors():
    env = BatchedGraspEnv(SHORT, 2, num_threads=1)
    assert env.observation_layout[-1][1].stop == env.obs_dim
    sizes = dict((name, s.stop - s.start) for name, s in env.observation_layout)
    assert sizes["arm_qpos"] == 7 and sizes["finger_qpos"] == 16 and sizes["object_onehot"] == 3
    assert env.action_dim == 6 + 16
    obs = env.reset(np.array([0, 1]))
    assert obs.shape == (2, env.obs_dim) and obs.dtype == np.float32
    no_category = BatchedGraspEnv(override(SHORT, {"observe_object_category": False}), 1, num_threads=1)
    assert "object_onehot" not in dict(no_category.observation_layout)
    assert no_category.obs_dim == env.obs_dim - len(OBJECT_NAMES)
    no_target = BatchedGraspEnv(override(SHORT, {"observe_intent_target": False}), 1, num_threads=1)
    assert not {"target_pos", "target_rel_palm"} & set(dict(no_target.observation_layout))
    assert no_target.obs_dim == env.obs_dim - 6
    # The fields left are the same values in the same order.
    full, cut = dict(env.observation_layout), dict(no_target.observation_layout)
    obs_full, obs_cut = env.reset(np.array([5, 5]))[0], no_target.reset(np.array([5]))[0]
    for name, field in cut.items():
        np.testing.assert_array_equal(obs_cut[field], obs_full[full[name]], err_msg=name)


def test_batched_env_equals_single_envs_across_an_auto_reset():
    seeds = np.array([3, 11, 42])
    batched = BatchedGraspEnv(SHORT, 3, num_threads=2)
    singles = [GraspEnv(SHORT) for _ in seeds]
    obs_b = batched.reset(seeds)
    obs_s = np.stack([env.reset(int(s)) for env, s in zip(singles, seeds)])
    np.testing.assert_allclose(obs_b, obs_s, atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(15):
        actions = _random_actions(rng, 3, batched.action_dim)
        obs_b, rew_b, _, done_b, info_b = batched.step(actions)
        results = [env.step(a) for env, a in zip(singles, actions)]
        np.testing.assert_allclose(obs_b, np.stack([r[0] for r in results]), atol=1e-6)
        np.testing.assert_allclose(rew_b, [r[1] for r in results], atol=1e-6)
        assert list(done_b) == [r[3] for r in results]
        assert list(info_b["episode_id"]) == [r[4]["episode_id"] for r in results]
    assert batched.episode_id.min() >= 1  # every env went through an auto-reset


def test_same_seed_gives_the_same_trajectory():
    def rollout():
        env = BatchedGraspEnv(SHORT, 4, num_threads=2)
        obs = [env.reset(np.arange(4) + 100)]
        rng = np.random.default_rng(7)
        rewards = []
        for _ in range(12):
            o, r, _, _, _ = env.step(_random_actions(rng, 4, env.action_dim))
            obs.append(o)
            rewards.append(r)
        state = np.stack([d.qpos.copy() for d in env.datas])
        return np.stack(obs), np.stack(rewards), state

    a, b = rollout(), rollout()
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_unscored_steps_give_the_scored_steps_verdicts_and_state_without_a_reward():
    """step(score=False) (step_commands' as the graph's sim calls it): the same physics, verdicts and info, bit for
    bit, as the scored step; zero reward and no terms. A run long enough to lift and succeed."""
    from tog_sim.scripted import ScriptedGrasp

    def rollout(score: bool):
        env = BatchedGraspEnv(EnvConfig(), 2, num_threads=1)
        obs = env.reset(np.array([4, 5]))
        policy = ScriptedGrasp(env)
        steps = []
        for _ in range(env.config.episode_steps):
            out = env.step(policy.act(obs), score=score)
            obs = out.obs
            steps.append(out)
        return env, steps

    scored_env, scored = rollout(True)
    unscored_env, unscored = rollout(False)
    assert any(s.info["success"].any() for s in scored), "the run never succeeded: the test checks nothing"
    for a, b in zip(scored, unscored):
        assert a.reward.any() and not b.reward.any() and a.reward_terms and b.reward_terms == {}
        np.testing.assert_array_equal(a.done, b.done)
        assert a.info.keys() == b.info.keys()
        for key in a.info:
            np.testing.assert_array_equal(a.info[key], b.info[key], err_msg=key)
    for da, db in zip(scored_env.datas, unscored_env.datas):
        np.testing.assert_array_equal(da.qpos, db.qpos)


def test_an_env_without_its_own_osc_steps_commands_alone_and_the_same_physics():
    """own_osc=False (the graph's sim: torques come from the OSC node): step() is refused naming
    step_commands; under the same commands its state is bit for bit an own-OSC env's."""
    rng = np.random.default_rng(3)
    own, commanded = (BatchedGraspEnv(SHORT, 1, num_threads=1, auto_reset=False, own_osc=flag) for flag in (True, False))
    for env in (own, commanded):
        env.reset(np.array([21]))
    with pytest.raises(RuntimeError, match="step_commands"):
        commanded.step(np.zeros((1, commanded.action_dim)))
    fingers = own.current_finger_targets(0)[None]
    for _ in range(8):
        torques = rng.uniform(-5.0, 5.0, (1, len(C.ARM_JOINT_NAMES)))
        a, b = own.step_commands(torques, fingers), commanded.step_commands(torques, fingers)
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(own.datas[0].qpos, commanded.datas[0].qpos)
    np.testing.assert_array_equal(own.datas[0].qvel, commanded.datas[0].qvel)


def test_a_step_in_two_halves_is_the_step_and_the_halves_come_in_order():
    """advance_commands then conclude_step (the graph's sim publishes the joint states in between)
    is step_commands to the bit; each half out of turn is refused, and a reset ends a half step."""
    from tog_sim.graph import GraphSimulation

    rng = np.random.default_rng(4)
    whole, halves = (BatchedGraspEnv(SHORT, 1, num_threads=1, auto_reset=False) for _ in range(2))
    for env in (whole, halves):
        env.reset(np.array([22]))
    fingers = whole.current_finger_targets(0)[None]
    for _ in range(6):
        torques = rng.uniform(-5.0, 5.0, (1, len(C.ARM_JOINT_NAMES)))
        a = whole.step_commands(torques, fingers)
        halves.advance_commands(torques, fingers)
        np.testing.assert_array_equal(halves.datas[0].qpos, whole.datas[0].qpos)  # the new state, before the verdicts
        b = halves.conclude_step()
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.reward, b.reward)
        assert a.info.keys() == b.info.keys() and all(np.array_equal(a.info[k], b.info[k]) for k in a.info)
    with pytest.raises(RuntimeError, match="advance first"):
        halves.conclude_step()
    halves.advance_commands(torques, fingers)
    with pytest.raises(RuntimeError, match="conclude the step first"):
        halves.advance_commands(torques, fingers)
    halves.reset(np.array([22]))  # a reset ends the half step: advancing works again
    halves.advance_commands(torques, fingers)
    sim = GraphSimulation(SHORT)
    sim.reset("hammer", "use", 0)
    sim.advance(np.zeros(7), sim.finger_targets)
    with pytest.raises(RuntimeError, match="conclude the step first"):
        sim.advance(np.zeros(7), sim.finger_targets)
    sim.conclude()
    with pytest.raises(RuntimeError, match="without advance"):
        sim.conclude()


def test_different_seeds_randomize_the_object_pose():
    env = BatchedGraspEnv(EnvConfig(), 2, num_threads=1)
    obs = env.reset(np.array([1, 2]), objects=["hammer", "hammer"])
    pos = dict(env.observation_layout)["object_pos"]
    assert not np.allclose(obs[0, pos], obs[1, pos])


def test_reward_terms_stay_in_their_documented_ranges_and_sum_to_the_reward():
    scales = RewardScales()
    env = BatchedGraspEnv(EnvConfig(episode_s=1.0), 8, num_threads=2)
    env.reset(np.arange(8))
    rng = np.random.default_rng(1)
    for _ in range(30):
        _, reward, terms, _, _ = env.step(_random_actions(rng, 8, env.action_dim))
        assert set(terms) == set(TERM_NAMES)
        np.testing.assert_allclose(sum(terms.values()), reward, atol=1e-9)
        for name, values in terms.items():
            lo, hi = TERM_RANGES[name]
            if name == "object_height":
                hi = scales.height_cap_m
            weight = getattr(scales, name)
            assert np.all(values >= weight * lo - 1e-9) and np.all(values <= weight * hi + 1e-9), name


def test_height_reward_can_require_the_object_to_touch_the_hand():
    from tog_sim.rewards import compute_reward

    n = 3
    args = (np.zeros((n, 3, 3)), np.zeros((n, 3)), np.tile([0.0, 0.0, -1.0], (n, 1)), np.zeros((n, 3)),
            np.array([0.1, 0.1, 0.5]), np.zeros(n, bool))
    touching = np.array([True, False, True])
    _, free = compute_reward(RewardScales(object_height=100.0), *args, touching)
    _, gated = compute_reward(RewardScales(object_height=100.0, height_requires_touch=True), *args, touching)
    np.testing.assert_allclose(free["object_height"], [10.0, 10.0, 30.0])  # capped at height_cap_m 0.3
    np.testing.assert_allclose(gated["object_height"], [10.0, 0.0, 30.0])
    with pytest.raises(ValueError, match="touching_hand"):
        compute_reward(RewardScales(height_requires_touch=True), *args)


def test_nan_inf_and_out_of_range_actions_are_clipped_counted_and_never_propagated():
    env = BatchedGraspEnv(SHORT, 3, num_threads=1)
    env.reset(np.arange(3))
    actions = np.zeros((3, env.action_dim))
    actions[0, 0] = np.nan
    actions[0, 7] = np.inf
    actions[1, :] = 5.0
    obs, reward, _, _, info = env.step(actions)
    assert list(info["invalid_actions"]) == [2, 0, 0]
    assert list(info["clipped_actions"]) == [0, env.action_dim, 0]  # non-finite entries count as invalid only
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    assert not info["diverged"].any()
    with pytest.raises(ValueError, match="actions must have shape"):
        env.step(np.zeros((3, env.action_dim + 1)))


def test_unknown_object_or_intent_raises_listing_the_valid_names():
    env = BatchedGraspEnv(SHORT, 1, num_threads=1)
    with pytest.raises(ValueError, match="valid objects: hammer, flashlight, light_bulb"):
        env.reset(np.array([0]), objects=["wrench"])
    with pytest.raises(ValueError, match="valid intents: use, handoff"):
        env.reset(np.array([0]), intents=["throw"])


def test_a_diverged_env_is_flagged_and_reset_while_the_others_continue(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its instability warning to ./MUJOCO_LOG.TXT
    env = BatchedGraspEnv(EnvConfig(), 2, num_threads=1)
    env.reset(np.array([0, 1]))
    env.datas[0].qvel[:] = np.nan  # blow up env 0
    obs, reward, _, done, info = env.step(np.zeros((2, env.action_dim)))
    assert list(info["diverged"]) == [True, False]
    assert list(done) == [True, False]
    assert reward[0] == 0.0 and not info["success"][0]
    assert env.episode_id[0] == 1 and env.episode_step[0] == 0
    assert np.isfinite(obs).all()


def test_terminal_info_describes_the_finished_episode_and_obs_the_new_one():
    env = BatchedGraspEnv(SHORT, 1, num_threads=1)
    env.reset(np.array([5]))
    first_episode = (env.episode_id[0], env.object_index[0], env.intent_index[0])
    for step in range(SHORT.episode_steps):
        obs, _, _, done, info = env.step(np.zeros((1, env.action_dim)))
        assert done[0] == (step == SHORT.episode_steps - 1)
    assert info["time_limit"][0]
    assert (info["episode_id"][0], info["object_index"][0], info["intent_index"][0]) == first_episode
    assert env.episode_id[0] == first_episode[0] + 1 and env.episode_step[0] == 0
    # The returned obs is the new episode's first one: the arm is back at home.
    arm = dict(env.observation_layout)["arm_qpos"]
    np.testing.assert_allclose(obs[0, arm], C.ARM_HOME_QPOS_RAD, atol=1e-5)
    for key in ("success", "lifted", "grasp_point_obj", "dist_to_targets", "lift_height_m", "finger_qpos"):
        assert key in info
    assert info["grasp_point_obj"].shape == (1, 3) and info["dist_to_targets"].shape == (1, 2)
    assert info["finger_qpos"].shape == (1, 16)


def test_build_observation_from_raw_state_equals_the_env_observation():
    """The ROS policy node rebuilds the observation from decoded state with this function."""
    env = BatchedGraspEnv(SHORT, 1, num_threads=1)
    env.reset(np.array([9]), objects=["flashlight"], intents=["handoff"])
    obs, *_ = env.step(np.full((1, env.action_dim), 0.3))
    m, d = env.model, env.datas[0]
    qpos = lambda names: d.qpos[[m.joint(n).qposadr[0] for n in names]]  # noqa: E731
    qvel = d.qvel[[m.joint(n).dofadr[0] for n in C.ARM_JOINT_NAMES]]
    site = m.site(C.PALM_SITE).id
    palm_quat = np.zeros(4)
    mujoco.mju_mat2Quat(palm_quat, d.site_xmat[site])
    obj = m.joint("flashlight_free").qposadr[0]
    rebuilt = build_observation(
        qpos(C.ARM_JOINT_NAMES)[None],
        qvel[None],
        qpos(C.FINGER_JOINT_NAMES)[None],
        d.site_xpos[site][None],
        palm_quat[None],
        d.qpos[obj : obj + 3][None],
        d.qpos[obj + 3 : obj + 7][None],
        np.array([get_object("flashlight").placeholder_targets["handoff"]]),
        np.array([OBJECT_NAMES.index("flashlight")]),
        np.array([C.intent_index("handoff")]),
    )
    np.testing.assert_allclose(rebuilt, obs, atol=1e-5)


def test_synergy_modes_use_the_stand_in_decoder_or_a_given_one():
    env = BatchedGraspEnv(override(SHORT, {"hand_action_mode": "pca"}), 2, num_threads=1)
    assert isinstance(env.decoder, LinearStandInDecoder)
    assert env.action_dim == 6 + 2
    open_hand = env.hand_targets(np.full((1, 2), -1.0))
    closed = env.hand_targets(np.full((1, 2), 1.0))
    assert np.all(closed >= open_hand) and np.any(closed > open_hand + 0.5)
    env.reset(np.arange(2))
    obs, *_ = env.step(np.zeros((2, env.action_dim)))
    assert np.isfinite(obs).all()

    class Broken:
        latent_dim = 3
        latent_low = np.zeros(3)
        latent_high = np.ones(3)

        def decode_numpy(self, z):
            return np.zeros((len(z), 5))

    with pytest.raises(ValueError, match="decode_numpy must return"):
        BatchedGraspEnv(override(SHORT, {"hand_action_mode": "vae"}), 1, decoder=Broken())


def test_targets_file_overrides_the_placeholders(tmp_path):
    path = tmp_path / "targets.json"
    path.write_text(json.dumps({"hammer": {"use": [0.0, -0.08, 0.01]}}))
    env = BatchedGraspEnv(override(SHORT, {"targets_path": str(path)}), 1, num_threads=1)
    obs = env.reset(np.array([0]), objects=["hammer"], intents=["use"])
    layout = dict(env.observation_layout)
    from tog_sim.observation import target_world

    expected = target_world(obs[:, layout["object_pos"]], obs[:, layout["object_quat"]], np.array([[0.0, -0.08, 0.01]]))
    np.testing.assert_allclose(obs[:, layout["target_pos"]], expected, atol=1e-5)


def test_the_synergy_pipelines_targets_artifact_loads(tmp_path):
    from tog_sim.env import load_targets

    artifact = {
        "frame": "object frame of tog_sim.objects, metres",
        "objects": {"flashlight": {"use": [0.0, -0.04, 0.0], "handoff": [0.0, 0.07, 0.0], "n_grasps": 100}},
    }
    path = tmp_path / "targets.json"
    path.write_text(json.dumps(artifact))
    targets = load_targets(str(path))
    f = OBJECT_NAMES.index("flashlight")
    np.testing.assert_allclose(targets[f], [[0.0, -0.04, 0.0], [0.0, 0.07, 0.0]])
    h = OBJECT_NAMES.index("hammer")
    np.testing.assert_allclose(targets[h, 0], get_object("hammer").placeholder_targets["use"])


def test_env_config_loads_nested_yaml_values_and_rejects_bad_ones():
    cfg = load_config(EnvConfig, {"control_hz": 50.0, "physics": {"timestep_s": 0.002}, "osc": {"kp_position": 200.0}})
    assert cfg.substeps == 10 and cfg.osc.kp_position == 200.0
    with pytest.raises(ConfigError, match="whole number of substeps"):
        load_config(EnvConfig, {"control_hz": 30.0})
    with pytest.raises(ConfigError, match="control_hz must be in"):
        load_config(EnvConfig, {"control_hz": 100.0, "physics": {"timestep_s": 0.001}})
    with pytest.raises(ConfigError, match="unknown key"):
        load_config(EnvConfig, {"contrl_hz": 25.0})
