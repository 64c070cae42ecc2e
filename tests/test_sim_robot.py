"""The robot interface (tog_sim.robot, tog_sim.action_map) against the env that uses it.

The Observer (the policy node's path) gives exactly the env's observation for the same state;
the ActionMap's one clip counts what it changed; its finger targets are the decoder node's
(``finger_targets_from_latent`` on the float32 wire latent); the env's grasp flags mean what they
say in a scripted grasp and in a push with the open hand.
"""

import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim.action_map import ActionMap
from tog_sim.config import override
from tog_sim.decoders import (
    FINGER_LOWER_RAD,
    FINGER_UPPER_RAD,
    OPEN_HAND_RAD,
    LinearStandInDecoder,
    finger_targets_from_latent,
)
from tog_sim.env import BatchedGraspEnv, EnvConfig
from tog_sim.objects import OBJECT_NAMES
from tog_sim.observation import quat_to_matrix_batch
from tog_sim.robot import Observer
from tog_sim.scripted import ScriptedGrasp


def _joint_state(env: BatchedGraspEnv, i: int):
    m, d = env.model, env.datas[i]
    positions = {n: float(d.qpos[m.jnt_qposadr[m.joint(n).id]]) for n in C.ALL_JOINT_NAMES}
    velocities = {n: float(d.qvel[m.jnt_dofadr[m.joint(n).id]]) for n in C.ALL_JOINT_NAMES}
    poses = []
    for k in range(len(OBJECT_NAMES)):
        a = env.indices.object_q[k]
        poses.append((d.qpos[a:a + 3].copy(), d.qpos[a + 3:a + 7].copy()))
    return positions, velocities, poses


def test_the_observer_gives_exactly_the_envs_observation_for_the_same_state():
    for flags in ({}, {"observe_object_category": False, "observe_intent_target": False},
                  {"observe_object_category": False, "observe_object_height_above_rest": True}):
        cfg = override(EnvConfig(), flags)
        env = BatchedGraspEnv(cfg, 3, num_threads=1)
        obs = env.reset(np.array([4, 5, 6]), objects=["hammer", "flashlight", "light_bulb"],
                        intents=["use", "handoff", "use"])
        rng = np.random.default_rng(2)
        for _ in range(12):
            obs = env.step(rng.uniform(-1.0, 1.0, (3, env.action_dim))).obs
        observer = Observer(cfg)
        assert observer.obs_dim == env.obs_dim and observer.observation_layout == env.observation_layout
        for i in range(3):
            positions, velocities, poses = _joint_state(env, i)
            seen = observer.observe(positions, velocities, poses, int(env.object_index[i]), int(env.intent_index[i]))
            assert seen.dtype == np.float32
            np.testing.assert_array_equal(seen, obs[i])
            # and the measurements bag summaries read (fingertips, palm), from kinematics alone
            mine, envs = observer.measurements(int(env.object_index[i]), int(env.intent_index[i])), env.measurements()
            for field in ("grasp_tips", "palm_pos", "palm_quat", "object_pos", "lift_height_m"):
                np.testing.assert_array_equal(getattr(mine, field)[0], getattr(envs, field)[i], err_msg=field)
        # A different state gives a different observation (the comparison can fail).
        positions[C.ARM_JOINT_NAMES[0]] += 0.1
        moved = observer.observe(positions, velocities, poses, int(env.object_index[2]), int(env.intent_index[2]))
        assert not np.array_equal(moved, obs[2])


def test_the_observer_refuses_a_joint_state_that_lacks_joints_naming_them():
    env = BatchedGraspEnv(EnvConfig(), 1, num_threads=1)
    env.reset(np.array([1]))
    positions, velocities, poses = _joint_state(env, 0)
    observer = Observer(EnvConfig())
    for lacking in ({"positions": C.FINGER_JOINT_NAMES[0]}, {"velocities": C.ARM_JOINT_NAMES[2]}):
        p, v = dict(positions), dict(velocities)
        (p if "positions" in lacking else v).pop(next(iter(lacking.values())))
        with pytest.raises(KeyError, match=next(iter(lacking.values()))):
            observer.load(p, v, poses)


def test_lazy_measurements_describe_the_measured_state_after_the_buffers_move_on():
    """palm_normal and target are computed on first use: from the state that was measured, even
    when the env's state buffers have been overwritten by later steps since."""
    from tog_sim.observation import quat_to_matrix_batch, target_world
    from tog_sim.robot import measure

    env = BatchedGraspEnv(EnvConfig(), 2, num_threads=1)
    env.reset(np.array([7, 8]))
    ix = env.indices
    qpos, qvel, sens = env._qpos.copy(), env._qvel.copy(), env._sens.copy()
    want = measure(ix, qpos.copy(), qvel.copy(), sens.copy(), env.object_index, env.intent_index, env.targets)
    normal, target = want.palm_normal.copy(), want.target.copy()
    np.testing.assert_array_equal(normal, quat_to_matrix_batch(sens[:, ix.palm_quat])[:, :, 2])
    np.testing.assert_array_equal(target, target_world(want.object_pos, want.object_quat, want.target_in_object))
    lazy = measure(ix, qpos, qvel, sens, env.object_index, env.intent_index, env.targets)
    qpos[:] = 0.0
    sens[:] = np.nan  # the buffers move on before anyone asked
    np.testing.assert_array_equal(lazy.palm_normal, normal)
    np.testing.assert_array_equal(lazy.target, target)


def test_sanitize_counts_non_finite_and_out_of_range_entries_and_clips_once():
    amap = ActionMap("joint")
    a = np.zeros((4, amap.action_dim))
    a[0, [0, 5, 9]] = [np.nan, np.inf, -np.inf]
    a[1, [1, 2]] = [1.5, -7.0]
    a[2, 3] = 1.0  # on the bound: not clipped
    a[3, :] = np.linspace(-2.0, 2.0, amap.action_dim)
    out = amap.sanitize(a)
    assert out.invalid.tolist() == [3, 0, 0, 0]
    assert out.clipped.tolist() == [0, 2, 0, int((np.abs(a[3]) > 1.0).sum())]
    assert out.actions[0, [0, 5, 9]].tolist() == [0.0, 0.0, 0.0]
    assert out.actions[1, [1, 2]].tolist() == [1.0, -1.0]
    assert np.abs(out.actions).max() <= 1.0
    np.testing.assert_array_equal(out.actions[3], np.clip(a[3], -1.0, 1.0))
    assert np.isnan(a[0, 0])  # the input array is not modified in place


def test_finger_targets_are_the_decoder_nodes_step_on_float32_latents():
    decoder = LinearStandInDecoder(2)
    amap = ActionMap("vae", decoder)
    rng = np.random.default_rng(0)
    latents = rng.uniform(np.asarray(decoder.latent_low) - 0.5, np.asarray(decoder.latent_high) + 0.5, (64, 2))
    latents[0] = np.nan  # a NaN latent: the open hand
    targets = amap.finger_targets(latents)
    np.testing.assert_array_equal(targets, finger_targets_from_latent(decoder, latents.astype(np.float32)))
    np.testing.assert_array_equal(targets[0], OPEN_HAND_RAD)
    assert (targets >= FINGER_LOWER_RAD).all() and (targets <= FINGER_UPPER_RAD).all()
    # The float32 rounding is real: decoding the float64 latent differs somewhere.
    assert not np.array_equal(targets[1:], finger_targets_from_latent(decoder, latents[1:]))
    # The env commands exactly these targets for the same hand actions.
    env = BatchedGraspEnv(override(EnvConfig(), {"hand_action_mode": "vae"}), 1, decoder=decoder, num_threads=1)
    hand = rng.uniform(-1.0, 1.0, (5, 2))
    np.testing.assert_array_equal(env.hand_targets(hand), amap.finger_targets(amap.commands(
        np.concatenate([np.zeros((5, 6)), hand], axis=1)).hand))


def test_grasping_is_true_through_a_scripted_lift_and_false_before_contact():
    cfg = override(EnvConfig(), {"object_position_noise_m": 0.0, "object_yaw_noise_rad": 0.0})
    env = BatchedGraspEnv(cfg, 2, num_threads=2)
    obs = env.reset(np.array([0, 1]), objects=["hammer", "flashlight"], intents=["use", "handoff"])
    policy = ScriptedGrasp(env)
    grasping, lift, touching, pressing = [], [], [], []
    for _ in range(cfg.episode_steps - 1):  # the last step would auto-reset
        obs, _, _, _, info = env.step(policy.act(obs))
        grasping.append(info["grasping"])
        lift.append(info["lift_height_m"])
        touching.append(info["touching"])
        pressing.append(info["pressing"])
    grasping, lift, touching, pressing = map(np.array, (grasping, lift, touching, pressing))
    approach = int(policy.timing.pregrasp_until_s * cfg.control_hz)
    assert not grasping[:approach].any() and not touching[:approach].any()  # the hand is still in the air
    lifted = lift > 0.05
    assert lifted[-10:].all()  # both objects are up at the end
    assert grasping[lifted].all() and not pressing[lifted].any()


def test_pressing_is_the_palm_pushed_onto_the_object_with_an_open_hand():
    # The light bulb stands tall enough for the palm to reach it before the open fingers reach the
    # table; env 1 holds its open hand above the hammer.
    cfg = override(EnvConfig(), {"object_position_noise_m": 0.0, "object_yaw_noise_rad": 0.0,
                                 "start_curriculum": {"pregrasp_fraction": 1.0}})
    env = BatchedGraspEnv(cfg, 2, num_threads=1)
    env.reset(np.array([3, 4]), objects=["light_bulb", "hammer"], intents=["use", "use"])
    assert env.pregrasp_start.all()
    push = np.zeros((2, env.action_dim))
    push[:, 6:] = 2 * (OPEN_HAND_RAD - FINGER_LOWER_RAD) / (FINGER_UPPER_RAD - FINGER_LOWER_RAD) - 1  # open hand
    pressing, touching = [], []
    for _ in range(12):
        meas = env.measurements()
        # env 0: the palm over the bulb's origin, pushed down at full speed
        push[0, 0:2] = np.clip((meas.object_pos[0, :2] - meas.palm_pos[0, :2]) / cfg.action_position_scale_m, -1, 1)
        push[0, 2] = -1.0
        info = env.step(push).info
        assert not info["grasping"].any()
        pressing.append(info["pressing"])
        touching.append(info["touching"])
    pressing, touching = np.array(pressing), np.array(touching)
    assert pressing[:, 0].sum() >= 3 and not pressing[:2, 0].any()  # from above, then pressed for a while
    np.testing.assert_array_equal(pressing, touching)  # no grasp: every touch is a press
    assert not touching[:, 1].any()


def test_the_height_above_rest_layout_reads_every_category_the_same_at_rest():
    """observe_object_height_above_rest (the no-category arm): at the nominal start every object
    reads z = 0 in the renamed position field, where the table-frame z tells the categories
    apart; x, y and every other field are the default layout's; in-palm is the shifted vector."""
    objects, intents = ["hammer", "flashlight", "light_bulb"], ["use", "use", "use"]
    plain_cfg = override(EnvConfig(), {"observe_object_category": False})
    hidden_cfg = override(plain_cfg, {"observe_object_height_above_rest": True})
    plain = BatchedGraspEnv(plain_cfg, 3, num_threads=1)
    hidden = BatchedGraspEnv(hidden_cfg, 3, num_threads=1)
    a = plain.reset(np.array([1, 2, 3]), objects=objects, intents=intents)
    b = hidden.reset(np.array([1, 2, 3]), objects=objects, intents=intents)
    lp, lh = dict(plain.observation_layout), dict(hidden.observation_layout)
    assert "object_pos" not in lh and "object_pos_above_rest_in_palm" in lh and "object_pos_in_palm" not in lh
    z_plain, z_hidden = a[:, lp["object_pos"]][:, 2], b[:, lh["object_pos_above_rest"]][:, 2]
    assert np.ptp(z_plain) > 0.005, z_plain  # the categories rest at different heights ...
    np.testing.assert_allclose(z_hidden, 0.0, atol=2e-3)  # ... and read the same above their rest
    np.testing.assert_allclose(b[:, lh["object_pos_above_rest"]][:, :2], a[:, lp["object_pos"]][:, :2], atol=1e-6)
    rest_z = (z_plain - z_hidden)[:, None]
    palm_rot = quat_to_matrix_batch(a[:, lp["palm_quat"]].astype(float))
    expected = a[:, lp["object_pos_in_palm"]] - np.einsum("nji,nj->ni", palm_rot, np.pad(rest_z, ((0, 0), (2, 0))))
    np.testing.assert_allclose(b[:, lh["object_pos_above_rest_in_palm"]], expected, atol=1e-5)
    for name in ("arm_qpos", "finger_qpos", "palm_pos", "object_quat", "target_pos", "intent_onehot"):
        np.testing.assert_array_equal(b[:, lh[name]], a[:, lp[name]])
