"""The MJCF model matches the published robot parameters and the object module."""

import math

import mujoco
import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim import scene
from tog_sim.objects import OBJECT_NAMES


@pytest.fixture(scope="module")
def model():
    """The graph's scene (tog_sim/config/env.yaml: every object spawned in the pose it settles in)."""
    from tog_sim.config import load_config
    from tog_sim.env_config import EnvConfig

    physics = load_config(EnvConfig, "package://tog_sim/config/env.yaml").physics
    assert physics.objects_at_rest  # what the spawn test below is about
    return scene.build_model(physics)


# Published values (the project spec robot_model.md: Kinova's gen3 URDF, Seed Robotics' rh8d URDF),
# written out here rather than read from tog_sim.constants, which is what wrote the MJCF.
# joint -> (lower, upper) in rad, None for a continuous joint
PUBLISHED_JOINT_LIMITS_RAD = {
    "gen3_joint_1": None, "gen3_joint_2": (-2.41, 2.41), "gen3_joint_3": None, "gen3_joint_4": (-2.66, 2.66),
    "gen3_joint_5": None, "gen3_joint_6": (-2.23, 2.23), "gen3_joint_7": None,
    "rh8d_wrist_rotation": (-1.5708, 1.5708), "rh8d_wrist_flexion": (-0.7854, 0.7854),
    "rh8d_wrist_adduction": (-0.7854, 0.7854), "rh8d_thumb_abduction": (-0.6, 0.7854),
    "rh8d_thumb_proximal": (0.0, 0.8), "rh8d_thumb_medial": (0.0, 1.57), "rh8d_thumb_distal": (0.0, 0.4),
    **{f"rh8d_{f}_{p}": (0.0, 1.0 if p == "distal" else 1.57)
       for f in ("index", "middle", "ring", "little") for p in ("proximal", "medial", "distal")},
}
PUBLISHED_ARM_EFFORT_NM = {1: 39.0, 2: 39.0, 3: 39.0, 4: 39.0, 5: 9.0, 6: 9.0, 7: 9.0}
PUBLISHED_ARM_LINK_MASS_KG = {
    "gen3_base": 1.697, "gen3_shoulder": 1.3773, "gen3_half_arm_1": 1.1636, "gen3_half_arm_2": 1.1636,
    "gen3_forearm": 0.9302, "gen3_spherical_wrist_1": 0.6781, "gen3_spherical_wrist_2": 0.6781,
    "gen3_bracelet": 0.364,  # without the vision module
}


def test_robot_has_the_26_published_hinge_joints_plus_one_free_joint_per_object(model):
    hinge_names = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(hinge_names) == sorted(PUBLISHED_JOINT_LIMITS_RAD) and len(hinge_names) == 7 + 19
    free = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    assert len(free) == len(OBJECT_NAMES) == 3


def test_joint_limits_are_the_published_ones(model):
    for name, limits in PUBLISHED_JOINT_LIMITS_RAD.items():
        j = model.joint(name)
        if limits is None:
            assert not model.jnt_limited[j.id], f"{name} is continuous in the URDF"
        else:
            assert model.jnt_limited[j.id], name
            np.testing.assert_allclose(model.jnt_range[j.id], limits, atol=1e-4, err_msg=name)  # spec: 4 decimals


def test_arm_torque_limits_are_the_published_effort_limits(model):
    for joint, effort in PUBLISHED_ARM_EFFORT_NM.items():
        actuators = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == model.joint(f"gen3_joint_{joint}").id]
        assert len(actuators) == 1, joint
        np.testing.assert_allclose(model.actuator_ctrlrange[actuators[0]], [-effort, effort])


def test_link_and_hand_masses_match_the_spec(model):
    for body, mass in PUBLISHED_ARM_LINK_MASS_KG.items():
        assert model.body(body).mass[0] == pytest.approx(mass), body
    hand_mass = model.body_subtreemass[model.body(C.HAND_FOREARM_BODY).id]
    assert 0.9 <= hand_mass <= 1.3
    assert model.body("rh8d_forearm").mass[0] == pytest.approx(0.400)
    assert model.body("rh8d_palm").mass[0] == pytest.approx(0.300)
    assert model.body("rh8d_index_proximal").mass[0] == pytest.approx(0.046)
    assert model.body("rh8d_index_medial").mass[0] == pytest.approx(0.026)
    assert model.body("rh8d_index_distal").mass[0] == pytest.approx(0.0135)
    assert model.body("rh8d_thumb_distal").mass[0] == pytest.approx(0.0377)


def test_hand_is_mounted_at_the_flange(model):
    forearm = model.body(C.HAND_FOREARM_BODY)
    assert model.body(forearm.parentid[0]).name == C.FLANGE_BODY
    data = mujoco.MjData(model)
    data.qpos[[model.joint(n).qposadr[0] for n in C.ARM_JOINT_NAMES]] = C.ARM_HOME_QPOS_RAD
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.xpos[forearm.id], data.xpos[model.body(C.FLANGE_BODY).id], atol=1e-9)
    np.testing.assert_allclose(data.xmat[forearm.id], data.xmat[model.body(C.FLANGE_BODY).id], atol=1e-9)


def test_zero_configuration_puts_the_flange_at_the_sum_of_the_urdf_offsets(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    height = 0.15643 + 0.12838 + 0.21038 + 0.21038 + 0.20843 + 0.10593 + 0.10593 + 0.061525
    assert data.xpos[model.body(C.FLANGE_BODY).id][2] == pytest.approx(height, abs=1e-6)


def test_home_configuration_puts_the_palm_down_above_the_centre_slot(model):
    data = mujoco.MjData(model)
    data.qpos[[model.joint(n).qposadr[0] for n in C.ARM_JOINT_NAMES]] = C.ARM_HOME_QPOS_RAD
    mujoco.mj_kinematics(model, data)
    site = model.site(C.PALM_SITE).id
    np.testing.assert_allclose(data.site_xpos[site], [0.72, 0.0, 0.45], atol=2e-3)
    rot = data.site_xmat[site].reshape(3, 3)
    assert rot[:, 2] @ [0, 0, -1] > math.cos(0.01)  # palm normal down
    assert rot[:, 0] @ [1, 0, 0] > math.cos(0.01)  # fingers away from the robot


def test_arm_links_collide_with_nothing_and_hand_only_with_objects_and_table(model):
    for body in (*C.ARM_BODY_NAMES, C.HAND_FOREARM_BODY):
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == model.body(body).id:
                assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
    palm = model.geom("rh8d_palm_geom").id
    index_tip = model.geom("rh8d_index_distal_geom").id
    # No hand self-collision: neither geom's contype matches the other's conaffinity.
    assert not (model.geom_contype[palm] & model.geom_conaffinity[index_tip])
    assert not (model.geom_contype[index_tip] & model.geom_conaffinity[palm])


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_objects_rest_on_the_table_at_spawn(model, name):
    """Half a second of physics with the robot held still: the object stays where it was spawned
    (within 1 mm and 1 degree: no drop, no tipping, no sinking) and touches the table."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot_qpos = [model.joint(n).qposadr[0] for n in C.ALL_JOINT_NAMES]
    robot_dof = [model.joint(n).dofadr[0] for n in C.ALL_JOINT_NAMES]
    held = data.qpos[robot_qpos].copy()
    body = model.body(name).id
    start_pos, start_quat = data.xpos[body].copy(), data.xquat[body].copy()
    assert start_pos[2] > scene.TABLE_TOP_Z_M
    for _ in range(int(round(0.5 / model.opt.timestep))):
        mujoco.mj_step(model, data)
        data.qpos[robot_qpos] = held
        data.qvel[robot_dof] = 0.0
    np.testing.assert_allclose(data.xpos[body], start_pos, atol=1e-3, err_msg=name)
    tilt_rad = 2 * math.acos(min(1.0, abs(float(start_quat @ data.xquat[body]))))
    assert tilt_rad < math.radians(1.0), f"{name} turned {math.degrees(tilt_rad):.1f} deg"
    table = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(C.TABLE_BODY).id]
    # signed distance (m) of the object's closest geom to the table (not data.contact: a body at
    # rest may be asleep, and then has no contacts): touching, at most 1 mm in
    gap = min(mujoco.mj_geomDistance(model, data, g, t, 0.05, None)
              for g in range(model.ngeom) if model.geom_bodyid[g] == body for t in table)
    assert -1e-3 < gap < 1e-4, f"{name} is {1000 * gap:.2f} mm from the table"


def test_committed_scene_xml_is_up_to_date():
    assert scene.SCENE_XML_PATH.read_text() == scene.scene_xml(), (
        "model/scene.xml is stale: run `python -m tog_sim.scene` to regenerate it"
    )
