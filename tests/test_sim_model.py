"""The MJCF model matches the published robot parameters and the object module."""

import math

import mujoco
import numpy as np
import pytest

from tog_sim import constants as C
from tog_sim import scene
from tog_sim.objects import OBJECT_NAMES, OBJECTS


@pytest.fixture(scope="module")
def model():
    return scene.build_model()


def test_robot_has_the_26_named_hinge_joints_plus_one_free_joint_per_object(model):
    hinge_names = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert hinge_names == list(C.ALL_JOINT_NAMES)
    assert len(hinge_names) == 26
    free = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    assert free == [f"{o}_free" for o in OBJECT_NAMES]


def test_joint_limits_match_the_spec(model):
    for spec in C.ALL_JOINTS:
        j = model.joint(spec.name)
        if spec.limited:
            assert model.jnt_limited[j.id]
            np.testing.assert_allclose(model.jnt_range[j.id], [spec.lower_rad, spec.upper_rad], atol=1e-6)
        else:
            assert not model.jnt_limited[j.id], f"{spec.name} is continuous in the URDF"


def test_arm_torque_limits_are_the_published_effort_limits(model):
    for name, spec in zip(C.ARM_ACTUATOR_NAMES, C.ARM_JOINTS):
        np.testing.assert_allclose(model.actuator(name).ctrlrange, [-spec.effort_limit_nm, spec.effort_limit_nm])


def test_link_and_hand_masses_match_the_spec(model):
    for body, mass in C.ARM_LINK_MASSES_KG.items():
        assert model.body(body).mass[0] == pytest.approx(mass)
    hand_mass = model.body_subtreemass[model.body(C.HAND_FOREARM_BODY).id]
    assert 0.9 <= hand_mass <= 1.3
    assert model.body("rh8d_index_proximal").mass[0] == pytest.approx(0.046)
    assert model.body("rh8d_index_distal").mass[0] == pytest.approx(0.0135)
    assert model.body("rh8d_thumb_distal").mass[0] == pytest.approx(0.0377)


def test_object_bodies_are_built_from_the_object_module(model):
    for name in OBJECT_NAMES:
        obj = OBJECTS[name]
        assert model.body(name).mass[0] == pytest.approx(obj.mass_kg)
        geoms = [model.geom(g).name for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(name).id]
        assert geoms == [p.name for p in obj.primitives]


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


def test_every_named_element_exists(model):
    for name in C.ALL_ACTUATOR_NAMES:
        model.actuator(name)
    for name in (C.PALM_SITE, *C.FINGERTIP_SITES):
        model.site(name)
    for name in (C.PALM_POS_SENSOR, C.PALM_QUAT_SENSOR, *C.FINGERTIP_POS_SENSORS):
        model.sensor(name)
    for name in (*C.ARM_BODY_NAMES, C.FLANGE_BODY, C.HAND_FOREARM_BODY, C.PALM_BODY, C.TABLE_BODY):
        model.body(name)
    model.camera(C.WORKSPACE_CAMERA)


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


def test_objects_rest_on_the_table_at_spawn(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for name in OBJECT_NAMES:
        z = data.xpos[model.body(name).id][2]
        assert z == pytest.approx(scene.object_spawn_height_m(OBJECTS[name]), abs=1e-6)
        assert z > scene.TABLE_TOP_Z_M


def test_committed_scene_xml_is_up_to_date():
    assert scene.SCENE_XML_PATH.read_text() == scene.scene_xml(), (
        "model/scene.xml is stale: run `python -m tog_sim.scene` to regenerate it"
    )
