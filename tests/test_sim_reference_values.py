"""The observation and the reward's intent gate against values worked out here by hand, from a
known state, rather than by the functions under test (``build_observation``, ``intent_correct``).

The observation: a state put into the graph's observer (the policy node's path) and one read
from the trainer's env after a step, each checked field by field: the layout's slices as
literals, joint values as set, the palm pose from MuJoCo's own frame of the palm site, the object
pose as placed (the quaternion's sign flipped to w >= 0), the object in the palm frame and the
intent's target by plain rotation matrices, the one-hots as literals.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from tog_sim import constants as C
from tog_sim.env import BatchedGraspEnv, EnvConfig
from tog_sim.objects import OBJECT_NAMES
from tog_sim.rewards import RewardScales, compute_reward
from tog_sim.robot import Observer, distances_to_targets, intent_correct

LAYOUT = {  # EnvConfig defaults: category and intent target observed; 58 entries
    "arm_qpos": (0, 7), "arm_qvel": (7, 14), "finger_qpos": (14, 30), "palm_pos": (30, 33), "palm_quat": (33, 37),
    "object_pos": (37, 40), "object_quat": (40, 44), "object_pos_in_palm": (44, 47), "target_pos": (47, 50),
    "target_rel_palm": (50, 53), "object_onehot": (53, 56), "intent_onehot": (56, 58),
}
TARGETS = np.array([[[0.01, 0.02, 0.03], [-0.04, 0.05, 0.06]],   # hammer: use, handoff (object frame, m)
                    [[0.07, -0.08, 0.09], [0.10, 0.11, -0.12]],  # flashlight
                    [[0.0, 0.0, 0.05], [0.0, 0.03, 0.0]]])       # light_bulb


def _field(obs: np.ndarray, name: str) -> np.ndarray:
    start, stop = LAYOUT[name]
    return obs[start:stop]


def _palm_frame(model: mujoco.MjModel, q_by_name: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """The palm site's position and rotation matrix by MuJoCo's kinematics on a data of its own."""
    data = mujoco.MjData(model)
    for name, value in q_by_name.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    site = model.site(C.PALM_SITE).id
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()


def _quat_of(rot: np.ndarray) -> np.ndarray:
    """w-x-y-z of a rotation matrix (MuJoCo's conversion), the sign taken with w >= 0."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.reshape(-1))
    return q if q[0] >= 0 else -q


def test_the_observation_of_a_known_state_is_the_hand_computed_vector():
    """The flashlight yawed 90 degrees (given as the negative quaternion), intent handoff: every
    field where the table in tog_sim.observation puts it, with the values worked out here."""
    observer = Observer(EnvConfig(), targets=TARGETS)
    assert observer.obs_dim == 58 and {n: (s.start, s.stop) for n, s in observer.observation_layout} == LAYOUT
    arm = np.array([0.1, 0.3, -0.2, 1.9, 0.15, -0.5, -3.0])
    arm_vel = np.array([0.5, -0.4, 0.3, -0.2, 0.1, 0.0, -0.1])
    fingers = np.array([0.05 * (k % 5) for k in range(16)])
    wrist = np.array([0.2, -0.3, 0.1])  # moves the palm, observed only through it
    positions = (dict(zip(C.ARM_JOINT_NAMES, arm)) | dict(zip(C.WRIST_JOINT_NAMES, wrist))
                 | dict(zip(C.FINGER_JOINT_NAMES, fingers)))
    velocities = (dict(zip(C.ARM_JOINT_NAMES, arm_vel)) | dict.fromkeys(C.WRIST_JOINT_NAMES, 0.0)
                  | dict.fromkeys(C.FINGER_JOINT_NAMES, 0.7))
    half = math.sqrt(0.5)
    flashlight_pos = np.array([0.62, -0.05, 0.21])
    poses = [(np.array([0.6, 0.3, 0.2]), np.array([1.0, 0.0, 0.0, 0.0])),
             (flashlight_pos, np.array([-half, 0.0, 0.0, -half])),  # 90 deg about z, w < 0
             (np.array([0.6, -0.3, 0.2]), np.array([1.0, 0.0, 0.0, 0.0]))]
    obs = observer.observe(positions, velocities, poses, OBJECT_NAMES.index("flashlight"), C.intent_index("handoff"))

    palm_pos, palm_rot = _palm_frame(observer.model, positions)
    yaw90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    target = flashlight_pos + yaw90 @ np.array([0.10, 0.11, -0.12])  # = (0.62 - 0.11, -0.05 + 0.10, 0.21 - 0.12)
    np.testing.assert_allclose(target, [0.51, 0.05, 0.09], atol=1e-12)
    expected = {
        "arm_qpos": arm, "arm_qvel": arm_vel, "finger_qpos": fingers, "palm_pos": palm_pos,
        "palm_quat": _quat_of(palm_rot), "object_pos": flashlight_pos, "object_quat": [half, 0.0, 0.0, half],
        "object_pos_in_palm": palm_rot.T @ (flashlight_pos - palm_pos), "target_pos": target,
        "target_rel_palm": target - palm_pos, "object_onehot": [0.0, 1.0, 0.0], "intent_onehot": [0.0, 1.0],
    }
    assert obs.dtype == np.float32 and obs.shape == (58,)
    for name, value in expected.items():
        np.testing.assert_allclose(_field(obs, name), np.asarray(value, dtype=float), atol=2e-6, err_msg=name)


def test_the_trainer_envs_observation_is_the_hand_computed_vector_of_its_state():
    """The env after a reset and a step: its observation rebuilt from its MjData by the same hand
    computation (joint values read by name, the palm site's frame, rotation matrices)."""
    env = BatchedGraspEnv(EnvConfig(episode_s=0.2), 1, num_threads=1)
    env.reset(np.array([4]), objects=["light_bulb"], intents=["use"])
    obs = env.step(np.full((1, env.action_dim), 0.2)).obs[0]
    m, d = env.model, env.datas[0]
    assert {n: (s.start, s.stop) for n, s in env.observation_layout} == LAYOUT
    q = {n: d.qpos[m.jnt_qposadr[m.joint(n).id]] for n in C.ALL_JOINT_NAMES}
    site = m.site(C.PALM_SITE).id
    palm_pos, palm_rot = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
    adr = m.jnt_qposadr[m.joint("light_bulb_free").id]
    obj_pos, obj_quat = d.qpos[adr:adr + 3], d.qpos[adr + 3:adr + 7]
    obj_rot = np.zeros(9)
    mujoco.mju_quat2Mat(obj_rot, obj_quat)
    target = obj_pos + obj_rot.reshape(3, 3) @ env.intent_target_in_object()[0]
    expected = {
        "arm_qpos": [q[n] for n in C.ARM_JOINT_NAMES],
        "arm_qvel": [d.qvel[m.jnt_dofadr[m.joint(n).id]] for n in C.ARM_JOINT_NAMES],
        "finger_qpos": [q[n] for n in C.FINGER_JOINT_NAMES], "palm_pos": palm_pos, "palm_quat": _quat_of(palm_rot),
        "object_pos": obj_pos, "object_quat": obj_quat if obj_quat[0] >= 0 else -obj_quat,
        "object_pos_in_palm": palm_rot.T @ (obj_pos - palm_pos), "target_pos": target,
        "target_rel_palm": target - palm_pos, "object_onehot": [0.0, 0.0, 1.0], "intent_onehot": [1.0, 0.0],
    }
    for name, value in expected.items():
        np.testing.assert_allclose(_field(obs, name), np.asarray(value, dtype=float), atol=2e-6, err_msg=name)
    env.close()


def test_the_intent_gate_on_a_hand_worked_case():
    """Two grasp points in the hammer's frame, each 1 cm from one target and sqrt(0.04^2 + 0.02^2)
    = 4.47 cm from the other, each commanded once to either intent: the gate pays the lift terms
    (object height 100 x lift, lifted bonus 10) exactly where the commanded intent's target is the
    nearer one, worked out here: envs 0 and 3."""
    use, handoff = [0.0, 0.0, 0.02], [0.05, 0.0, 0.0]
    targets = np.array([[use, handoff]] * len(OBJECT_NAMES))
    grasp_points = np.array([[0.01, 0.0, 0.02], [0.01, 0.0, 0.02], [0.04, 0.0, 0.0], [0.04, 0.0, 0.0]])
    intents = np.array([0, 1, 0, 1])  # use, handoff, use, handoff
    far = math.hypot(0.04, 0.02)
    dist = distances_to_targets(grasp_points, targets, np.zeros(4, dtype=int))
    np.testing.assert_allclose(dist, [[0.01, far], [0.01, far], [far, 0.01], [far, 0.01]], atol=1e-12)
    correct = intent_correct(dist, intents)
    np.testing.assert_array_equal(correct, [True, False, False, True])
    lift = np.array([0.10, 0.12, 0.05, 0.20])
    scales = RewardScales(object_height=100.0, lifted=10.0, lift_requires_intent=True)
    n = len(lift)
    _, terms = compute_reward(scales, np.zeros((n, 3, 3)), np.zeros((n, 3)), np.tile([0.0, 0.0, -1.0], (n, 1)),
                              np.zeros((n, 3)), lift, np.ones(n, bool), np.ones(n, bool), np.ones(n, bool),
                              np.ones(n, bool), correct)
    np.testing.assert_allclose(terms["object_height"], [10.0, 0.0, 0.0, 20.0])
    np.testing.assert_allclose(terms["lifted"], [10.0, 0.0, 0.0, 10.0])
