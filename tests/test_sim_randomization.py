"""Per-env domain randomization and the start-state curriculum of the grasp env.

Profile ``off`` is bit-identical to the env before randomization existed (a frozen rollout
hash); a seed gives one randomized physics and one trajectory; every range is respected and
covered over many resets; profiles fill their fields; the curriculum's pre-grasp starts are where
they should be, at the scheduled share. Exact resume of the randomized env (``state_dict``) is in
tests/test_train_grasp_resume.py, with the randomized checkpoint that loads in the nominal graph.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim.config import ConfigError, load_config, override
from tog_sim.env import OBJECT_NOMINAL_YAW_RAD, BatchedGraspEnv, EnvConfig
from tog_sim.objects import OBJECT_NAMES
from tog_sim.observation import quat_to_matrix_batch
from tog_sim.randomization import PROFILES, RandomizationConfig, footprint_radius_m
from tog_sim.robot import observation_from_measurements
from tog_sim.scene import OBJECT_SLOTS_XY_M, TABLE_CENTER_XY_M, TABLE_HALF_SIZE_M, build_model

REFERENCE_ROLLOUT = Path(__file__).resolve().parent / "fixtures" / "reference_rollout.npz"
"""Observations and rewards of ``_rollout(EnvConfig(episode_s=1.0))``, recorded from the env whose
trajectory sha256 matched the one of the env before randomization existed (02784b1). Compared
within a tolerance: the last bits depend on the SIMD paths numpy and MuJoCo dispatch to on the CPU
at hand. If you change the nominal env on purpose (physics, observation, reward), record it again
with ``python tests/test_sim_randomization.py --record`` and say so in the commit."""
ROLLOUT_OBS_ATOL = 1e-4
"""Observation entries (m, rad, rad/s) may differ by this much from the recording: SIMD rounding,
grown through 100 steps of contact dynamics, stays orders of magnitude below it (a changed step is
off by more in its first contact)."""

SCALE_FIELDS = ("object_mass_scale", "friction_scale", "finger_kp_scale", "finger_damping_scale", "arm_damping_scale")


def _rollout(cfg: EnvConfig, n: int = 4, steps: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """(steps + 1, n, obs_dim) observations and (steps, n) rewards of a seeded random-action rollout
    (4 auto-resets per env)."""
    env = BatchedGraspEnv(cfg, n, num_threads=2)
    obs = [env.reset(np.arange(n) + 7)]
    rewards = []
    rng = np.random.default_rng(3)
    for _ in range(steps):
        out = env.step(rng.uniform(-1.0, 1.0, (n, env.action_dim)))
        obs.append(out.obs)
        rewards.append(np.asarray(out.reward))
    env.close()
    return np.stack(obs), np.stack(rewards)


def _robust(**changes) -> EnvConfig:
    return override(EnvConfig(episode_s=0.4), {"randomization": {"profile": "robust", **changes}})


def test_profile_off_is_bit_identical_to_the_env_before_randomization_and_shares_one_model():
    plain = EnvConfig(episode_s=1.0)
    off = load_config(EnvConfig, {"episode_s": 1.0, "randomization": {"profile": "off"}})
    assert off == plain and not off.randomization.enabled
    obs, rewards = _rollout(plain)
    reference = np.load(REFERENCE_ROLLOUT)
    np.testing.assert_allclose(obs, reference["obs"], rtol=0, atol=ROLLOUT_OBS_ATOL)
    np.testing.assert_allclose(rewards, reference["rewards"], rtol=1e-5, atol=1e-4)
    off_obs, off_rewards = _rollout(off)
    np.testing.assert_array_equal(off_obs, obs)  # profile off: the same env, bit for bit
    np.testing.assert_array_equal(off_rewards, rewards)
    env = BatchedGraspEnv(off, 3, num_threads=1)
    assert all(m is env.model for m in env.models)  # one shared model: no copies without physics changes
    noise_only = BatchedGraspEnv(override(off, {"randomization": {"profile": "custom", "observation_noise_std": 0.01}}),
                                 2, num_threads=1)
    assert all(m is noise_only.model for m in noise_only.models)
    robust = BatchedGraspEnv(_robust(), 3, num_threads=1)
    assert len({id(m) for m in robust.models}) == 3 and all(m is not robust.model for m in robust.models)


def _physics_params(env: BatchedGraspEnv) -> dict[str, np.ndarray]:
    return {name: np.stack([getattr(m, name).copy() for m in env.models]) for name in
            ("body_mass", "body_inertia", "geom_friction", "actuator_gainprm", "actuator_biasprm", "dof_damping",
             "body_subtreemass", "dof_invweight0")}


def _randomized_run(seeds):
    env = BatchedGraspEnv(_robust(), len(seeds), num_threads=2)
    obs = [env.reset(np.asarray(seeds))]
    factors, params = [env.physics_factors.copy()], [_physics_params(env)]
    rng = np.random.default_rng(11)
    for _ in range(14):  # across the auto-reset at step 10: a second draw
        out = env.step(rng.uniform(-1.0, 1.0, (len(seeds), env.action_dim)))
        obs.append(out.obs)
        obs.append(out.reward[:, None].astype(np.float32))
    factors.append(env.physics_factors.copy())
    params.append(_physics_params(env))
    env.close()
    return np.concatenate(obs, axis=1), factors, params


def test_the_same_seed_gives_the_same_randomized_physics_and_trajectory_another_seed_others():
    obs_a, factors_a, params_a = _randomized_run([5, 6, 7])
    obs_b, factors_b, params_b = _randomized_run([5, 6, 7])
    np.testing.assert_array_equal(obs_a, obs_b)
    for fa, fb, pa, pb in zip(factors_a, factors_b, params_a, params_b):
        np.testing.assert_array_equal(fa, fb)
        for name in pa:
            np.testing.assert_array_equal(pa[name], pb[name], err_msg=name)
    assert not np.array_equal(factors_a[0], factors_a[1])  # a new draw at the reset
    obs_c, factors_c, params_c = _randomized_run([8, 6, 7])
    assert not np.any(factors_c[0][0] == factors_a[0][0])  # env 0: every factor drawn anew
    np.testing.assert_array_equal(factors_c[0][1:], factors_a[0][1:])  # envs 1, 2: their own streams
    assert not np.array_equal(params_c[0]["body_mass"][0], params_a[0]["body_mass"][0])
    assert not np.array_equal(obs_c[0], obs_a[0])


def _yaw(quat: np.ndarray) -> np.ndarray:
    return 2.0 * np.arctan2(quat[:, 3], quat[:, 0])


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _on_table(env: BatchedGraspEnv) -> None:
    """Every object's footprint disc lies on the table top."""
    for d in env.datas:
        for k, name in enumerate(OBJECT_NAMES):
            a = env.indices.object_q[k]
            r = footprint_radius_m(name)
            for axis in range(2):
                lo = TABLE_CENTER_XY_M[axis] - TABLE_HALF_SIZE_M[axis] + r
                hi = TABLE_CENTER_XY_M[axis] + TABLE_HALF_SIZE_M[axis] - r
                assert lo - 1e-9 <= d.qpos[a + axis] <= hi + 1e-9, (name, axis, d.qpos[a + axis])


def _object_object_contacts(env: BatchedGraspEnv) -> int:
    ix, count = env.indices, 0
    for d in env.datas:
        g = d.contact.geom[: d.ncon]
        count += int(((ix.geom_object[g[:, 0]] >= 0) & (ix.geom_object[g[:, 1]] >= 0)).any())
    return count


def test_every_range_is_respected_and_covered_over_200_episodes():
    # Gaussian spawn noise off, so the target object's offsets are the uniform draws alone.
    cfg = override(_robust(), {"object_position_noise_m": 0.0, "object_yaw_noise_rad": 0.0})
    rand = cfg.randomization
    env = BatchedGraspEnv(cfg, 8, num_threads=1)
    nominal = build_model(cfg.physics)
    ix = env.indices
    obj_bodies = [nominal.body(o).id for o in OBJECT_NAMES]
    obj_geoms = np.flatnonzero(ix.geom_object >= 0)
    finger_act = [nominal.actuator(n).id for n in C.FINGER_ACTUATOR_NAMES]
    finger_dof = [nominal.jnt_dofadr[nominal.joint(n).id] for n in C.FINGER_JOINT_NAMES]
    arm_dof = [nominal.jnt_dofadr[nominal.joint(n).id] for n in C.ARM_JOINT_NAMES]
    factors, offsets, yaws, arm_noise = [], [], [], []
    for batch in range(25):
        env.reset(np.arange(8) + 1000 * batch)
        factors.append(env.physics_factors.copy())
        for i, m in enumerate(env.models):
            mass, friction, kp, kv, arm = env.physics_factors[i]
            np.testing.assert_array_equal(m.body_mass[obj_bodies], nominal.body_mass[obj_bodies] * mass)
            np.testing.assert_array_equal(m.body_inertia[obj_bodies], nominal.body_inertia[obj_bodies] * mass)
            np.testing.assert_array_equal(m.geom_friction[obj_geoms, 0], nominal.geom_friction[obj_geoms, 0] * friction)
            np.testing.assert_array_equal(m.actuator_gainprm[finger_act, 0], nominal.actuator_gainprm[finger_act, 0] * kp)
            np.testing.assert_array_equal(m.actuator_biasprm[finger_act, 2], nominal.actuator_biasprm[finger_act, 2] * kv)
            np.testing.assert_array_equal(m.dof_damping[finger_dof], nominal.dof_damping[finger_dof] * kv)
            np.testing.assert_array_equal(m.dof_damping[arm_dof], nominal.dof_damping[arm_dof] * arm)
        meas = env.measurements()
        offsets.append(meas.object_pos[:, :2] - np.asarray(OBJECT_SLOTS_XY_M[0]))
        nominal_yaw = np.array([OBJECT_NOMINAL_YAW_RAD[OBJECT_NAMES[k]] for k in env.object_index])
        yaws.append(_wrap(_yaw(meas.object_quat) - nominal_yaw))
        arm_noise.append(meas.arm_qpos - np.asarray(C.ARM_HOME_QPOS_RAD))
        _on_table(env)
        assert _object_object_contacts(env) == 0
    factors = np.concatenate(factors)
    assert factors.shape == (200, 5)
    for k, name in enumerate(SCALE_FIELDS):
        low, high = getattr(rand, name)
        assert low <= factors[:, k].min() and factors[:, k].max() <= high, name
        unit = (np.log(factors[:, k]) - math.log(low)) / (math.log(high) - math.log(low))  # log-uniform in [0, 1]
        assert unit.min() < 0.05 and unit.max() > 0.95, (name, unit.min(), unit.max())
    offsets, yaws, arm_noise = np.concatenate(offsets), np.concatenate(yaws), np.concatenate(arm_noise)
    assert np.abs(offsets).max() <= rand.spawn_xy_range_m + 1e-9
    assert (np.abs(offsets).max(axis=0) > 0.9 * rand.spawn_xy_range_m).all()
    assert (offsets.min(axis=0) < -0.9 * rand.spawn_xy_range_m).all()
    assert np.abs(yaws).max() <= rand.spawn_yaw_range_rad + 1e-9
    assert yaws.min() < -0.9 * rand.spawn_yaw_range_rad and yaws.max() > 0.9 * rand.spawn_yaw_range_rad
    assert arm_noise.min() >= -1e-12 and arm_noise.max() <= rand.arm_start_noise_rad + 1e-12
    assert arm_noise.min() < 0.05 * rand.arm_start_noise_rad and arm_noise.max() > 0.95 * rand.arm_start_noise_rad


def test_wide_spawn_ranges_stay_on_the_table_and_move_side_objects_aside():
    wide = BatchedGraspEnv(_robust(spawn_xy_range_m=0.3), 8, num_threads=1)  # beyond the table: clipped
    limits = wide._placer._spawn_limits
    reached = np.zeros((len(OBJECT_NAMES), 2))
    for batch in range(12):
        wide.reset(np.arange(8) + 500 * batch)
        _on_table(wide)
        offset = np.abs(wide.measurements().object_pos[:, :2] - np.asarray(OBJECT_SLOTS_XY_M[0]))
        for k, o in zip(wide.object_index, offset):
            assert (o <= limits[k] + 1e-9).all()
            reached[k] = np.maximum(reached[k], o)
    assert (reached >= 0.9 * np.minimum(limits, 0.3)).all(), reached  # the clip limits are reached
    # Up to 0.2 m (wider than either profile), the side objects make room: no object starts touching another.
    aside = BatchedGraspEnv(override(_robust(spawn_xy_range_m=0.2), {"object_position_noise_m": 0.0}), 8, num_threads=1)
    moved = 0.0
    for batch in range(12):
        aside.reset(np.arange(8) + 700 * batch)
        assert _object_object_contacts(aside) == 0
        for i, d in enumerate(aside.datas):
            for k in range(len(OBJECT_NAMES)):
                if k != aside.object_index[i]:
                    moved = max(moved, abs(d.qpos[aside.indices.object_q[k] + 1]) - 0.30)
    assert moved > 0.05  # side objects were really moved outwards (by up to the target's shift)


def test_observation_noise_has_its_std_and_never_reaches_the_measurements():
    env = BatchedGraspEnv(_robust(), 8, num_threads=1)
    obs = env.reset(np.arange(8))
    cfg = env.config
    clean = observation_from_measurements(env.measurements(), env.object_index, env.intent_index,
                                          cfg.observe_object_category, cfg.observe_intent_target)
    noise = (obs.astype(np.float64) - clean).reshape(-1)
    assert abs(noise.std() - 0.002) < 0.0002 and abs(noise.mean()) < 0.0003
    plain = BatchedGraspEnv(EnvConfig(episode_s=0.4), 8, num_threads=1)
    obs = plain.reset(np.arange(8))
    clean = observation_from_measurements(plain.measurements(), plain.object_index, plain.intent_index, True, True)
    np.testing.assert_array_equal(obs, clean)


def test_profiles_fill_their_fields_explicit_fields_win_and_bad_ranges_name_the_field():
    for profile in ("paper", "robust"):
        rand = load_config(EnvConfig, {"randomization": {"profile": profile}}).randomization
        for name, value in PROFILES[profile].items():
            assert getattr(rand, name) == value, (profile, name)
        assert rand.enabled and rand.physics_randomized
    mixed = load_config(EnvConfig, {"randomization": {"profile": "robust", "friction_scale": [0.8, 1.1],
                                                      "spawn_xy_range_m": 0.05}}).randomization
    assert mixed.friction_scale == (0.8, 1.1) and mixed.spawn_xy_range_m == 0.05
    assert mixed.object_mass_scale == PROFILES["robust"]["object_mass_scale"]
    custom = RandomizationConfig(profile="custom", observation_noise_std=0.01)
    assert custom.enabled and not custom.physics_randomized and custom.object_mass_scale == (1.0, 1.0)
    for field, value in (("object_mass_scale", [1.5, 1.0]), ("friction_scale", [0.0, 1.0]),
                         ("arm_damping_scale", [-1.0, 2.0]), ("spawn_xy_range_m", -0.01),
                         ("action_noise_std", -0.1)):
        with pytest.raises(ConfigError, match=field):
            load_config(EnvConfig, {"randomization": {"profile": "custom", field: value}})
    with pytest.raises(ConfigError, match="randomization.profile: 'wild' is not one of 'off', 'paper', 'robust'"):
        load_config(EnvConfig, {"randomization": {"profile": "wild"}})
    with pytest.raises(ConfigError, match="unknown key"):
        load_config(EnvConfig, {"randomization": {"mass_scale": [0.5, 2.0]}})


def _curriculum(fraction: float, anneal: int = 0) -> EnvConfig:
    return override(EnvConfig(episode_s=0.4), {"start_curriculum": {"pregrasp_fraction": fraction,
                                                                     "anneal_env_steps": anneal}})


def _replayed_goal(env: BatchedGraspEnv, i: int, target: np.ndarray) -> np.ndarray:
    """The IK goal of env i's pre-grasp start, from the curriculum's documented stream of the episode seed."""
    cur = env.config.start_curriculum
    rng = np.random.default_rng([int(env._episode_seed[i]), 1])
    rng.random()  # the share draw
    rng.normal(0.0, cur.yaw_noise_rad)
    return target + np.array([*rng.normal(0.0, cur.position_noise_m, 2), rng.uniform(*cur.height_range_m)])


def test_curriculum_fraction_one_starts_at_the_pregrasp_pose_fraction_zero_never():
    env = BatchedGraspEnv(_curriculum(1.0), 8, num_threads=1)
    assert env.pregrasp_fraction == 1.0
    starts = 0
    for batch in range(5):
        env.reset(np.arange(8) + 100 * batch)
        meas = env.measurements()
        for i, d in enumerate(env.datas):
            hand_contact = (env.indices.geom_hand_part[d.contact.geom[: d.ncon]] >= 0).any()
            assert not hand_contact
            if env.pregrasp_start[i]:
                starts += 1
                goal = _replayed_goal(env, i, meas.target[i])
                assert np.linalg.norm(meas.palm_pos[i] - goal) < 0.015
                assert meas.palm_normal[i, 2] < -0.99  # palm down
            else:  # IK failed or the hand would touch something: the nominal start
                np.testing.assert_allclose(meas.arm_qpos[i], C.ARM_HOME_QPOS_RAD, atol=1e-12)
    assert starts >= 36, starts  # 40 episodes; IK rarely fails (measured 39 of 40)
    never = BatchedGraspEnv(_curriculum(0.0), 8, num_threads=1)
    for batch in range(3):
        never.reset(np.arange(8) + 100 * batch)
        assert not never.pregrasp_start.any()
        np.testing.assert_allclose(never.measurements().arm_qpos, np.tile(C.ARM_HOME_QPOS_RAD, (8, 1)), atol=1e-12)


def test_the_annealed_share_follows_fraction_at_and_training_progress():
    env = BatchedGraspEnv(_curriculum(0.8, anneal=1000), 8, num_threads=1)
    cur = env.config.start_curriculum
    env.set_training_progress(500)
    assert env.pregrasp_fraction == cur.fraction_at(500) == pytest.approx(0.4)
    started = []
    for batch in range(25):
        env.reset(np.arange(8) + 10_000 + 100 * batch)
        started.append(env.pregrasp_start.copy())
    share = np.mean(started)
    assert abs(share - 0.4) < 0.1, share  # 200 episodes: binomial std 0.035, minus rare IK failures
    env.step(np.zeros((8, env.action_dim)))  # every env step counts towards the schedule
    assert env.pregrasp_fraction == pytest.approx(cur.fraction_at(508))
    env.set_training_progress(1000)
    assert env.pregrasp_fraction == 0.0
    for batch in range(3):
        env.reset(np.arange(8) + 100 * batch)
        assert not env.pregrasp_start.any()
    constant = _curriculum(0.3).start_curriculum
    assert constant.fraction_at(0) == constant.fraction_at(10**9) == 0.3


def test_the_curriculum_can_aim_at_one_intent_of_an_object():
    """cell_scale multiplies the share for one object and intent on top of object_scale (capped at
    1): pre-grasp starts for the bulb's handoff only, every other cell nominal."""
    cur = load_config(EnvConfig, {"start_curriculum": {
        "pregrasp_fraction": 0.5, "object_scale": {"light_bulb": 1.5},
        "cell_scale": {"light_bulb/handoff": 2.0, "light_bulb/use": 0.5}}}).start_curriculum
    assert cur.fraction_at(0, "light_bulb", "handoff") == 1.0  # 0.5 x 1.5 x 2, capped
    assert cur.fraction_at(0, "light_bulb", "use") == pytest.approx(0.375)
    assert cur.fraction_at(0, "light_bulb") == pytest.approx(0.75) and cur.fraction_at(0, "hammer", "use") == 0.5
    env = BatchedGraspEnv(override(EnvConfig(episode_s=0.4), {"start_curriculum": {
        "pregrasp_fraction": 1.0, "cell_scale": {f"{o}/{i}": 0.0 for o in ("hammer", "flashlight", "light_bulb")
                                                 for i in ("use", "handoff") if (o, i) != ("light_bulb", "handoff")}}}),
                          4, num_threads=1)
    aimed = 0
    for batch in range(3):
        env.reset(np.arange(4) + 100 * batch, objects=["light_bulb", "light_bulb", "hammer", "flashlight"],
                  intents=["handoff", "use", "handoff", "handoff"])
        assert not env.pregrasp_start[1:].any()  # factor 0: nominal starts
        aimed += int(env.pregrasp_start[0])
    assert aimed >= 2  # share 1 (IK rarely fails)


def test_cell_weights_draw_a_lagging_cell_more_often_and_leave_pinned_cells_alone():
    """cell_weights {"light_bulb/handoff": 3}: over many unpinned episodes that cell is drawn 3/8 of
    the time (the others 1/8 each); with the intent pinned to use it is never drawn, and the bulb's
    use cell keeps weight 1 among the three use cells. No weights: the draws are the uniform ones,
    unchanged."""
    from tog_sim.constants import INTENTS
    from tog_sim.objects import OBJECT_NAMES

    def cells(weights, intents=None, n=8, episodes=600):
        env = BatchedGraspEnv(override(EnvConfig(episode_s=0.04), {"start_curriculum": {"cell_weights": weights}}),
                              n, num_threads=1)
        env.reset(np.arange(n), intents=intents)
        drawn = []
        for _ in range(episodes // n):
            drawn += [(OBJECT_NAMES[o], INTENTS[i]) for o, i in zip(env.object_index, env.intent_index)]
            for k in range(n):
                env._reset_env(k)
        env.close()
        return drawn

    drawn = cells({"light_bulb/handoff": 3.0})
    share = drawn.count(("light_bulb", "handoff")) / len(drawn)
    assert 0.375 - 0.06 < share < 0.375 + 0.06, share  # 3/8; binomial std 0.02 over 600
    assert all(0.125 - 0.05 < drawn.count((o, i)) / len(drawn) < 0.125 + 0.05
               for o in OBJECT_NAMES for i in INTENTS if (o, i) != ("light_bulb", "handoff"))
    pinned = cells({"light_bulb/handoff": 3.0}, intents=["use"] * 8)
    assert {i for _, i in pinned} == {"use"} and 0.33 - 0.07 < pinned.count(("light_bulb", "use")) / len(pinned) < 0.33 + 0.07
    uniform = BatchedGraspEnv(EnvConfig(episode_s=0.04), 8, num_threads=1)
    unweighted = BatchedGraspEnv(override(EnvConfig(episode_s=0.04), {"start_curriculum": {"cell_weights": {}}}),
                                 8, num_threads=1)
    uniform.reset(np.arange(8)), unweighted.reset(np.arange(8))
    assert (uniform.object_index == unweighted.object_index).all() and (uniform.intent_index == unweighted.intent_index).all()
    uniform.close(), unweighted.close()
    for bad, match in (({"light_bulb/throw": 1.0}, "unknown cell 'light_bulb/throw'"),
                       ({"hammer/use": -1.0}, "finite number >= 0"), ({"hammer/use": float("inf")}, "finite number >= 0"),
                       ({f"{o}/{i}": 0.0 for o in OBJECT_NAMES for i in INTENTS}, "no cell to draw")):
        with pytest.raises(ConfigError, match=match):
            load_config(EnvConfig, {"start_curriculum": {"cell_weights": bad}})


def test_a_later_stage_restarts_the_schedule_and_aims_it_per_object():
    cur = load_config(EnvConfig, {"start_curriculum": {
        "pregrasp_fraction": 0.6, "anneal_env_steps": 1000, "anneal_start_env_steps": 5000,
        "object_scale": {"hammer": 0.0, "flashlight": 1.5}}}).start_curriculum
    assert cur.fraction_at(0) == cur.fraction_at(5000) == 0.6  # held up to the stage's start
    assert cur.fraction_at(5500) == pytest.approx(0.3) and cur.fraction_at(6000) == 0.0
    assert cur.fraction_at(5500, "flashlight") == pytest.approx(0.45)
    assert cur.fraction_at(0, "flashlight") == pytest.approx(0.9) and cur.fraction_at(0, "light_bulb") == 0.6
    assert cur.fraction_at(0, "hammer") == 0.0
    env = BatchedGraspEnv(override(EnvConfig(episode_s=0.4), {"start_curriculum": {
        "pregrasp_fraction": 1.0, "object_scale": {"hammer": 0.0}}}), 6, num_threads=1)
    for batch in range(3):
        env.reset(np.arange(6) + 100 * batch, objects=["hammer", "flashlight", "light_bulb"] * 2)
        assert not env.pregrasp_start[[0, 3]].any()  # factor 0: the hammer always starts nominal
        assert env.pregrasp_start[[1, 2, 4, 5]].sum() >= 3  # share 1 (IK rarely fails)
    for bad, match in (({"object_scale": {"spoon": 1.0}}, "unknown object 'spoon'"),
                       ({"object_scale": {"hammer": -1.0}}, "must be >= 0"),
                       ({"cell_scale": {"light_bulb/throw": 1.0}}, "unknown cell 'light_bulb/throw'"),
                       ({"cell_scale": {"hammer/use": float("nan")}}, "must be >= 0"),
                       ({"anneal_start_env_steps": -1}, "anneal_start_env_steps")):
        with pytest.raises(ConfigError, match=match):
            load_config(EnvConfig, {"start_curriculum": bad})


def test_the_paper_profile_holds_the_authors_ranges_written_out_here():
    """``profile: paper`` against the paper authors' values as literals, not against PROFILES:
    their config (cfg/task/TaskGraspMulti.yaml of el-cangrejo/IsaacGymEnvs: the hand's dof damping
    x0.3-3.0 and stiffness x0.75-1.5, rigid-body mass x0.5-2.0 and shape friction x0.2-1.2, all
    scalings; observation noise 0.002 and action noise 0.05, additive) and their env's reset
    (object x/y +-12.5 cm and yaw +-0.2 rad around its slot, each arm joint +0.05 U(0, 1) rad).
    The dof damping range is applied to the Gen3's joints too (the project's reading of it)."""
    rand = load_config(EnvConfig, {"randomization": {"profile": "paper"}}).randomization
    assert rand.object_mass_scale == (0.5, 2.0)
    assert rand.friction_scale == (0.2, 1.2)
    assert rand.finger_kp_scale == (0.75, 1.5)
    assert rand.finger_damping_scale == (0.3, 3.0)
    assert rand.arm_damping_scale == (0.3, 3.0)
    assert rand.spawn_xy_range_m == 0.125
    assert rand.spawn_yaw_range_rad == 0.2
    assert rand.arm_start_noise_rad == 0.05
    assert rand.observation_noise_std == 0.002
    assert rand.action_noise_std == 0.05
    assert rand.physics_randomized


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    _obs, _rewards = _rollout(EnvConfig(episode_s=1.0))
    np.savez_compressed(REFERENCE_ROLLOUT, obs=_obs, rewards=_rewards)
    print(f"recorded {REFERENCE_ROLLOUT}: obs {_obs.shape}, rewards {_rewards.shape}")


def test_the_curriculum_aimed_at_the_part_grasp_starts_above_the_scripted_grasps_centre():
    """aim part_grasp shifts the start in the palm plane by the scripted grasp's offsets for the
    part (flashlight: 1 cm along the body's axis, away from the head; the bulb's base 2 cm); aim target does not."""
    from tog_sim.scripted import PART_GRASPS

    exact = {"pregrasp_fraction": 1.0, "height_range_m": [0.05, 0.05], "position_noise_m": 0.0, "yaw_noise_rad": 0.0}
    starts = {}
    for aim in ("target", "part_grasp"):
        env = BatchedGraspEnv(override(EnvConfig(episode_s=0.4), {"start_curriculum": {**exact, "aim": aim}}), 2,
                              num_threads=1)
        env.reset(np.array([5, 6]), objects=["flashlight", "light_bulb"], intents=["use", "use"])
        assert env.pregrasp_start.all()
        meas = env.measurements()
        starts[aim] = meas
    for i, cell in enumerate((("flashlight", "use"), ("light_bulb", "use"))):
        meas = starts["part_grasp"]
        palm_rot = quat_to_matrix_batch(meas.palm_quat[i : i + 1])[0]
        part = PART_GRASPS[cell]
        expected = (meas.target[i] - palm_rot[:, 0] * part.offset_along_fingers_m - palm_rot[:, 1] * part.offset_across_m
                    + np.array([0.0, 0.0, 0.05]))
        assert np.linalg.norm(meas.palm_pos[i] - expected) < 0.003, cell
        shift = np.linalg.norm((meas.palm_pos[i] - starts["target"].palm_pos[i])[:2])
        assert abs(shift - np.hypot(part.offset_along_fingers_m, part.offset_across_m)) < 0.003, cell
    for bad, match in (({"aim": "sideways"}, "aim must be one of target, part_grasp"),
                       ({"height_range_m": [-0.03, 0.02]}, "height_range_m must satisfy -0.02 <= low <= high")):
        with pytest.raises(ConfigError, match=match):
            load_config(EnvConfig, {"start_curriculum": bad})
    assert load_config(EnvConfig, {"start_curriculum": {"height_range_m": [-0.01, 0.0]}}).start_curriculum.height_range_m \
        == (-0.01, 0.0)
