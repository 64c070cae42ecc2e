"""The operational space controller tracks commanded palm displacements in free space."""

import mujoco
import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim import osc, scene

CONTROL_DT_S = 0.04
POSITION_TOLERANCE_M = 0.005
ROTATION_TOLERANCE_RAD = 0.02


@pytest.fixture(scope="module")
def model():
    return scene.build_model()


def _home_data(model):
    data = mujoco.MjData(model)
    data.qpos[[model.joint(n).qposadr[0] for n in C.ARM_JOINT_NAMES]] = C.ARM_HOME_QPOS_RAD
    mujoco.mj_forward(model, data)
    return data


def _track(model, data, controller, goal_pos, goal_rot, seconds):
    substeps = int(round(CONTROL_DT_S / model.opt.timestep))
    buffers = osc.OSCBuffers(1)
    site = controller.site_id
    for _ in range(int(round(seconds / CONTROL_DT_S))):
        controller.gather(data, 0, buffers)
        pos = data.site_xpos[site]
        rot = data.site_xmat[site].reshape(1, 3, 3)
        displacement = np.concatenate(
            [np.clip(goal_pos - pos, -0.05, 0.05), np.clip(osc.rotation_error_axis_angle(goal_rot[None], rot)[0], -0.25, 0.25)]
        )
        data.ctrl[controller.actuator_index] = controller.torques(buffers, displacement[None])[0]
        mujoco.mj_step(model, data, nstep=substeps)
    pos_err = np.linalg.norm(goal_pos - data.site_xpos[site])
    rot_err = np.linalg.norm(osc.rotation_error_axis_angle(goal_rot[None], data.site_xmat[site].reshape(1, 3, 3)))
    return pos_err, rot_err


@pytest.mark.parametrize(
    "offset_m, yaw_rad",
    [((0.10, 0.0, 0.0), 0.0), ((0.0, 0.12, -0.10), 0.0), ((-0.05, -0.08, 0.05), 0.4)],
)
def test_commanded_displacement_is_tracked_within_5mm_and_0p02rad_in_2s(model, offset_m, yaw_rad):
    data = _home_data(model)
    controller = osc.OperationalSpaceController(model)
    site = controller.site_id
    start_rot = data.site_xmat[site].reshape(3, 3).copy()
    yaw = osc.axis_angle_to_matrix(np.array([[0.0, 0.0, yaw_rad]]))[0]
    goal_pos = data.site_xpos[site] + np.asarray(offset_m)
    pos_err, rot_err = _track(model, data, controller, goal_pos, yaw @ start_rot, seconds=2.0)
    assert pos_err < POSITION_TOLERANCE_M
    assert rot_err < ROTATION_TOLERANCE_RAD


def test_zero_displacement_holds_the_pose_against_gravity(model):
    data = _home_data(model)
    controller = osc.OperationalSpaceController(model)
    site = controller.site_id
    start = data.site_xpos[site].copy()
    buffers = osc.OSCBuffers(1)
    for _ in range(50):
        controller.gather(data, 0, buffers)
        data.ctrl[controller.actuator_index] = controller.torques(buffers, np.zeros((1, 6)))[0]
        mujoco.mj_step(model, data, nstep=10)
    assert np.linalg.norm(data.site_xpos[site] - start) < 0.01


def test_batched_torques_equal_single_env_torques(model):
    controller = osc.OperationalSpaceController(model)
    rng = np.random.default_rng(0)
    datas = []
    for _ in range(3):
        data = _home_data(model)
        data.qpos[controller.qpos_index] += rng.normal(0, 0.1, 7)
        data.qvel[controller.dof_index] = rng.normal(0, 0.2, 7)
        mujoco.mj_forward(model, data)
        datas.append(data)
    displacement = rng.uniform(-0.05, 0.05, (3, 6))
    buffers = osc.OSCBuffers(3)
    for k, data in enumerate(datas):
        controller.gather(data, k, buffers)
    batched = controller.torques(buffers, displacement)
    for k, data in enumerate(datas):
        np.testing.assert_allclose(batched[k], controller.torques_for_data(data, displacement[k]), atol=1e-10)


def _law_before_the_split(jacobian, mass, bias, qpos, qvel, displacement, kp, kd, kp_null, kd_null, home_qpos,
                          torque_limit, regularization):
    """The OSC law as one function (osc_torques), as it was before its state/command split."""
    mass_inv = np.linalg.inv(mass)
    jt = np.swapaxes(jacobian, 1, 2)
    lam = np.linalg.inv(jacobian @ mass_inv @ jt + regularization * np.eye(6))
    twist = np.einsum("nij,nj->ni", jacobian, qvel)
    wrench = np.einsum("nij,nj->ni", lam, kp * displacement - kd * twist)
    tau = np.einsum("nij,nj->ni", jt, wrench)
    jbar = mass_inv @ jt @ lam
    null_proj_t = np.eye(jacobian.shape[2]) - jt @ np.swapaxes(jbar, 1, 2)
    posture = np.einsum("nij,nj->ni", mass, kp_null * (home_qpos - qpos) - kd_null * qvel)
    tau = tau + np.einsum("nij,nj->ni", null_proj_t, posture) + bias
    return np.clip(tau, -torque_limit, torque_limit)


@pytest.mark.parametrize("num_envs", [1, 5])
def test_the_state_terms_then_the_command_are_bit_for_bit_the_whole_law(model, num_envs):
    """The OSC node computes a state's terms when it arrives and the command's part when the twist
    follows: the same torques, bit for bit, as the law in one piece (the env's), and as before."""
    controller = osc.OperationalSpaceController(model)
    rng = np.random.default_rng(num_envs)
    buffers = osc.OSCBuffers(num_envs)
    datas = []
    for k in range(num_envs):
        data = _home_data(model)
        data.qpos[controller.qpos_index] += rng.normal(0, 0.2, 7)
        data.qvel[controller.dof_index] = rng.normal(0, 0.5, 7)
        mujoco.mj_forward(model, data)
        controller.gather(data, k, buffers)
        datas.append(data)
    for scale in (0.01, 0.05, 5.0):  # inside the limits and clipped
        displacement = rng.uniform(-scale, scale, (num_envs, 6))
        whole = controller.torques(buffers, displacement)
        before = _law_before_the_split(buffers.jacobian, buffers.mass, buffers.bias, buffers.arm_qpos,
                                       buffers.arm_qvel, displacement, controller.kp, controller.kd,
                                       controller.config.kp_null, controller.kd_null, controller.home_qpos,
                                       controller.torque_limit, controller.config.lambda_regularization)
        assert np.array_equal(whole, before)
        for k, data in enumerate(datas):
            terms = controller.state_terms_for_data(data)
            single = controller.torques_for_terms(terms, displacement[k])
            assert np.array_equal(single, controller.torques_for_data(data, displacement[k]))
            np.testing.assert_allclose(single, whole[k], rtol=0, atol=1e-10)
        assert not np.array_equal(controller.torques(buffers, -displacement), whole)  # the check can fail


def test_torques_respect_the_effort_limits(model):
    controller = osc.OperationalSpaceController(model)
    data = _home_data(model)
    torques = controller.torques_for_data(data, np.array([5.0, -5.0, 5.0, 3.0, -3.0, 3.0]))
    assert np.all(np.abs(torques) <= controller.torque_limit + 1e-12)


def test_axis_angle_round_trip():
    rng = np.random.default_rng(1)
    vec = rng.normal(size=(20, 3))
    vec *= (rng.uniform(0.0, 3.0, 20) / np.linalg.norm(vec, axis=1))[:, None]
    np.testing.assert_allclose(osc.matrix_to_axis_angle(osc.axis_angle_to_matrix(vec)), vec, atol=1e-9)


def test_forward_for_osc_gathers_what_mj_forward_gathers_bit_for_bit(model):
    """The OSC node forwards only what the controller reads (forward_for_osc): over random arm and
    finger states, the gathered Jacobian, inertia, bias and state equal mj_forward's exactly (the
    graph's lockstep parity with the trainer's env rests on it)."""
    from tog_sim.env import EnvConfig

    controller = osc.OperationalSpaceController(model, EnvConfig().osc)
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    qpos_adr, dof_adr = model.jnt_qposadr[hinges], model.jnt_dofadr[hinges]
    rng = np.random.default_rng(0)
    full, part = mujoco.MjData(model), mujoco.MjData(model)
    for _ in range(100):
        q, v = rng.uniform(-1.5, 1.5, len(hinges)), rng.normal(0.0, 1.0, len(hinges))
        gathered = []
        for data, forward in ((full, mujoco.mj_forward), (part, osc.forward_for_osc)):
            data.qpos[qpos_adr], data.qvel[dof_adr] = q, v
            forward(model, data)
            buffers = osc.OSCBuffers(1, len(controller.dof_index))
            controller.gather(data, 0, buffers)
            gathered.append(buffers)
        for field in ("jacobian", "mass", "bias", "arm_qpos", "arm_qvel"):
            np.testing.assert_array_equal(getattr(gathered[0], field), getattr(gathered[1], field), err_msg=field)
        assert np.abs(gathered[0].bias).max() > 0.0
