"""The paper's setup in the sim: objects at rest at spawn, the paper's observation (no grasp point),
and the camera-grade object pose estimate (``tog_sim.randomization.PerceptionModel``)."""

import math

import mujoco
import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim import scene
from tog_sim.env import BatchedGraspEnv, EnvConfig
from tog_sim.objects import OBJECT_NAMES, OBJECTS
from tog_sim.randomization import PERCEPTION, PerceptionModel, RandomizationConfig

AT_REST = scene.PhysicsConfig(objects_at_rest=True)


def _tilt_deg(q0: np.ndarray, q1: np.ndarray) -> float:
    return math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(q0, q1))))))


# --------------------------------------------------------------------------- objects at rest

def test_rest_tilts_are_the_hand_worked_ones():
    """Worked from the primitives' sizes (objects.py), not from the search that finds them.
    Flashlight: body r 0.019 ending at y = -0.12, head r 0.025 starting at y = 0.08: it pivots on the
    head's inner rim until the body's far rim touches: tan t = (0.025 - 0.019) / 0.20.
    Light bulb: glass sphere r 0.03 at y = 0.02, base r 0.013 ending at y = -0.04: sphere bottom and
    base rim level when 0.02 sin t - 0.03 = -0.013 cos t - 0.04 sin t, i.e. 0.06 sin t + 0.013 cos t = 0.03.
    Hammer: the handle (r 0.014) lies along its length, the head (half height 0.0125) clear: no tilt."""
    flashlight = math.atan(0.006 / 0.20)
    r = math.hypot(0.06, 0.013)
    bulb = math.asin(0.03 / r) - math.atan2(0.013, 0.06)
    assert OBJECTS["hammer"].rest_pose.tilt_rad == 0.0
    assert OBJECTS["flashlight"].rest_pose.tilt_rad == pytest.approx(flashlight, abs=1e-6)
    assert OBJECTS["light_bulb"].rest_pose.tilt_rad == pytest.approx(bulb, abs=1e-6)
    assert math.degrees(bulb) == pytest.approx(17.03, abs=0.01)
    # resting heights: flashlight origin = head bottom raised by the tilt; bulb = sphere bottom
    t = flashlight
    assert OBJECTS["flashlight"].rest_pose.height_m == pytest.approx(0.025 * math.cos(t) - 0.08 * math.sin(t), abs=1e-9)
    assert OBJECTS["light_bulb"].rest_pose.height_m == pytest.approx(0.03 - 0.02 * math.sin(bulb), abs=1e-9)
    assert OBJECTS["hammer"].rest_pose.height_m == pytest.approx(0.014, abs=1e-12)


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_objects_spawned_at_rest_stay_put_for_a_second(name):
    """The scene with objects_at_rest: one second of physics with the robot held still moves every
    object less than 2 mm and 0.5 deg, and it touches the table."""
    model = scene.build_model(AT_REST)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot_q = [model.joint(n).qposadr[0] for n in C.ALL_JOINT_NAMES]
    robot_v = [model.joint(n).dofadr[0] for n in C.ALL_JOINT_NAMES]
    held = data.qpos[robot_q].copy()
    body = model.body(name).id
    start_pos, start_quat = data.xpos[body].copy(), data.xquat[body].copy()
    for _ in range(int(round(1.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
        data.qpos[robot_q] = held
        data.qvel[robot_v] = 0.0
    assert np.linalg.norm(data.xpos[body] - start_pos) < 2e-3, name
    assert _tilt_deg(start_quat, data.xquat[body]) < 0.5, name
    table = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(C.TABLE_BODY).id]
    gap = min(mujoco.mj_geomDistance(model, data, g, t, 0.05, None)
              for g in range(model.ngeom) if model.geom_bodyid[g] == body for t in table)
    assert -1e-3 < gap < 1e-4, f"{name} is {1000 * gap:.2f} mm from the table"


def test_after_an_env_reset_every_object_rests_for_a_second():
    """Env resets compose the spawn yaw (and the randomized spawn) with each object's rest tilt: with
    the arm holding still (zero actions), no object moves 2 mm or turns 0.5 deg in the first second,
    over every object as the target and both intents."""
    cfg = EnvConfig(physics=AT_REST, randomization=RandomizationConfig(profile="custom", spawn_xy_range_m=0.1,
                                                                        spawn_yaw_range_rad=0.2))
    n = 6
    env = BatchedGraspEnv(cfg, n, num_threads=1)
    objects = [o for o in OBJECT_NAMES for _ in C.INTENTS]
    intents = [i for _ in OBJECT_NAMES for i in C.INTENTS]
    env.reset(np.arange(n) + 11, objects=objects, intents=intents)
    ix = env.indices
    start = env._qpos[:, np.concatenate([ix.object_q[k] + np.arange(7) for k in range(len(OBJECT_NAMES))])].copy()
    for _ in range(int(cfg.control_hz)):
        env.step(np.zeros((n, env.action_dim), np.float32))
    end = env._qpos[:, np.concatenate([ix.object_q[k] + np.arange(7) for k in range(len(OBJECT_NAMES))])]
    for i in range(n):
        for k in range(len(OBJECT_NAMES)):
            p0, q0 = start[i, 7 * k:7 * k + 3], start[i, 7 * k + 3:7 * k + 7]
            p1, q1 = end[i, 7 * k:7 * k + 3], end[i, 7 * k + 3:7 * k + 7]
            assert np.linalg.norm(p1 - p0) < 2e-3, (i, OBJECT_NAMES[k], p1 - p0)
            assert _tilt_deg(q0, q1) < 0.5, (i, OBJECT_NAMES[k])
    # lift is measured from the settled height: about zero on the table
    assert np.all(np.abs(env.measurements().lift_height_m) < 2e-3)


def test_the_at_rest_scene_is_another_model_and_the_default_scene_is_unchanged():
    """objects_at_rest changes the MJCF (so a checkpoint's fingerprint tells the scenes apart); the
    default scene is the committed model/scene.xml."""
    assert scene.scene_xml(AT_REST) != scene.scene_xml()
    assert scene.SCENE_XML_PATH.read_text() == scene.scene_xml()
    from tog_sim.graph import graph_fingerprint

    assert graph_fingerprint(EnvConfig(physics=AT_REST)) != graph_fingerprint(EnvConfig())


# --------------------------------------------------------------------------- the paper's observation

def test_the_paper_observation_has_no_grasp_point_and_the_critic_reads_it():
    env = BatchedGraspEnv(EnvConfig(observation="paper", physics=AT_REST), 3, num_threads=1)
    names = [n for n, _ in env.observation_layout]
    assert names == ["arm_qpos", "arm_qvel", "finger_qpos", "palm_pos", "palm_quat", "object_pos", "object_quat",
                     "object_pos_in_palm", "object_onehot", "intent_onehot"]
    assert env.obs_dim == 7 + 7 + 16 + 3 + 4 + 3 + 4 + 3 + 3 + 2
    env.reset(np.arange(3))
    priv = env.privileged_observation()
    assert priv.shape == (3, 29) and env.privileged_dim == 29
    layout = dict(env.privileged_layout)
    m = env.measurements()
    target = m.target
    np.testing.assert_allclose(priv[:, layout["target_pos"]], target, atol=1e-6)
    np.testing.assert_allclose(priv[:, layout["target_rel_palm"]], target - m.palm_pos, atol=1e-6)
    # the point-observing layout is still there by name, with the 23-wide privileged state
    point = BatchedGraspEnv(EnvConfig(), 1, num_threads=1)
    assert "target_pos" in dict(point.observation_layout) and point.privileged_dim == 23


def test_unknown_observation_profile_is_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="valid: point, paper"):
        EnvConfig(observation="camera")


# --------------------------------------------------------------------------- perception

def _still(n: int, value: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    return np.full((n, 3), value), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))


def test_latency_reports_the_pose_of_that_many_steps_ago():
    cfg = RandomizationConfig(profile="custom", perception_max_latency_steps=4)
    model = PerceptionModel(cfg, 50, episode_steps=20)
    rng = np.random.default_rng(0)
    for i in range(50):
        model.reset_env(i, rng)
    lag = model.state_dict()["latency"]
    assert set(lag) == {0, 1, 2, 3, 4}  # drawn per episode, uniform over 0..4
    for t in range(12):
        pos, _ = model.observe(*_still(50, float(t)))
        np.testing.assert_array_equal(pos[:, 0], np.maximum(t - lag, 0))


def test_a_dropout_holds_the_last_estimate():
    cfg = RandomizationConfig(profile="custom", perception_dropout_rate=0.3, perception_dropout_max_steps=3,
                              perception_position_noise_m=0.01)
    model = PerceptionModel(cfg, 1, episode_steps=200)
    model.reset_env(0, np.random.default_rng(4))
    held = model.state_dict()["held"][0]
    assert 0.15 < held.mean() < 0.6 and not held[0]
    last = None
    for t in range(200):
        pos, _ = model.observe(*_still(1, float(t)))
        if held[t]:
            np.testing.assert_array_equal(pos, last)
        else:
            assert abs(pos[0, 0] - t) < 0.1  # a fresh estimate: the pose now plus noise
        last = pos


def test_bias_is_fixed_per_episode_and_noise_per_step_with_the_configured_spread():
    cfg = RandomizationConfig(profile="custom", **PERCEPTION)
    n = 4000
    model = PerceptionModel(cfg, n, episode_steps=5)
    rng = np.random.default_rng(1)
    for i in range(n):
        model.reset_env(i, rng)
    state = model.state_dict()
    assert np.std(state["bias_pos"]) == pytest.approx(0.005, rel=0.05)
    assert np.std(state["noise_pos"]) == pytest.approx(0.005, rel=0.05)
    bias_angle = 2 * np.arccos(np.clip(state["bias_quat"][:, 0], -1, 1))
    # |rotation vector| of a 3-D Gaussian with 2 deg per axis: median 1.538 x 2 deg
    assert np.degrees(np.median(bias_angle)) == pytest.approx(1.538 * 2.0, rel=0.05)
    noise_angle = 2 * np.arccos(np.clip(state["noise_quat"][..., 0], -1, 1))
    assert np.degrees(np.median(noise_angle)) == pytest.approx(1.538 * 3.0, rel=0.05)


def test_perception_moves_every_object_field_of_the_observation_and_nothing_else():
    """Against the same env without it: the object fields differ, the robot fields and the reward,
    verdicts and privileged state (the true pose) are the same to the bit."""
    base = EnvConfig(observation="paper", physics=AT_REST)
    seen = EnvConfig(observation="paper", physics=AT_REST,
                     randomization=RandomizationConfig(profile="custom", **PERCEPTION))
    a, b = BatchedGraspEnv(base, 4, num_threads=1), BatchedGraspEnv(seen, 4, num_threads=1)
    a.reset(np.arange(4))
    b.reset(np.arange(4))
    layout = dict(a.observation_layout)
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 4, a.action_dim)).astype(np.float32)
    for act in actions:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra.reward, rb.reward)
        np.testing.assert_array_equal(a.privileged_observation(), b.privileged_observation())
        for name in ("arm_qpos", "finger_qpos", "palm_pos", "object_onehot", "intent_onehot"):
            np.testing.assert_array_equal(ra.obs[:, layout[name]], rb.obs[:, layout[name]])
        for name in ("object_pos", "object_quat", "object_pos_in_palm"):
            assert not np.array_equal(ra.obs[:, layout[name]], rb.obs[:, layout[name]]), name


def test_an_env_with_perception_resumes_bit_for_bit():
    cfg = EnvConfig(observation="paper", physics=AT_REST,
                    randomization=RandomizationConfig(profile="robust_perception"))
    env = BatchedGraspEnv(cfg, 3, num_threads=1)
    env.reset(np.arange(3) + 5)
    actions = np.random.default_rng(2).uniform(-1, 1, (40, 3, env.action_dim)).astype(np.float32)
    for act in actions[:20]:
        env.step(act)
    state = env.state_dict()
    first = [env.step(act).obs for act in actions[20:]]
    again = BatchedGraspEnv(cfg, 3, num_threads=1)
    again.load_state_dict(state)
    second = [again.step(act).obs for act in actions[20:]]
    for x, y in zip(first, second):
        np.testing.assert_array_equal(x, y)


def test_perception_fields_are_validated():
    with pytest.raises(ValueError, match="perception_max_latency_steps"):
        RandomizationConfig(profile="custom", perception_max_latency_steps=-1)
    with pytest.raises(ValueError, match="perception_dropout_rate"):
        RandomizationConfig(profile="custom", perception_dropout_rate=1.5)
    with pytest.raises(ValueError, match="perception_dropout_max_steps"):
        RandomizationConfig(profile="custom", perception_dropout_rate=0.1)
    assert not RandomizationConfig(profile="robust").perception_enabled
    assert RandomizationConfig(profile="robust_perception").perception_enabled


def test_the_robustness_conditions_include_perception_alone_and_in_all_at_once():
    from training import robust

    assert robust.CONDITIONS["perception"]["randomization"] == {"profile": "custom", **PERCEPTION}
    assert PERCEPTION.items() <= robust.CONDITIONS["all_at_once"]["randomization"].items()
    assert "perception" in robust.SINGLE_CHANGE
