"""The URDF of /robot_description, parsed by yourdfpy, against the MJCF model MuJoCo simulates;
and a forward kinematics of this file's own (the URDF's joint origins and axes, nothing of
yourdfpy), which tests/test_graph.py also runs on the URDF the live graph publishes."""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
import yourdfpy

from tog_sim import constants as C
from tog_sim.scene import build_model, rpy_to_quat
from tog_sim.urdf import PALM_FRAME, ROOT_LINK, IntermediateFrames, quat_to_rpy, robot_urdf


@pytest.fixture(scope="module")
def model():
    return build_model()


@pytest.fixture(scope="module")
def urdf(model):
    return yourdfpy.URDF.load(io.StringIO(robot_urdf(model)), build_scene_graph=True, load_meshes=False,
                              build_collision_scene_graph=False)


def robot_bodies(model) -> list[int]:
    root = model.body(C.ARM_BODY_NAMES[0]).id
    return [b for b in range(model.nbody) if model.body_rootid[b] == root]


def random_poses(model, count: int, seed: int = 0) -> list[np.ndarray]:
    """Joint configurations (by ALL_JOINT_NAMES) inside the limits; continuous joints over +-pi."""
    rng = np.random.default_rng(seed)
    poses = [np.zeros(len(C.ALL_JOINT_NAMES))]
    for _ in range(count - 1):
        q = []
        for name in C.ALL_JOINT_NAMES:
            j = model.joint(name).id
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-math.pi, math.pi)
            q.append(rng.uniform(lo, hi))
        poses.append(np.array(q))
    return poses


def mujoco_at(model, q: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(model)
    for name, value in zip(C.ALL_JOINT_NAMES, q):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    return data


def _floats(text: str | None, default: tuple[float, ...]) -> np.ndarray:
    return np.array([float(x) for x in text.split()]) if text else np.array(default, dtype=float)


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation about the unit ``axis`` by ``angle`` rad."""
    k = axis / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


def urdf_link_poses(urdf_xml: str, joint_positions: dict[str, float]) -> dict[str, np.ndarray]:
    """Every link's 4x4 pose in the root link's frame: each joint's origin (xyz, rpy) and its
    rotation about its axis by the given angle (rad), chained from the root."""
    robot = ET.fromstring(urdf_xml)
    by_child = {j.find("child").get("link"): j for j in robot.findall("joint")}
    poses: dict[str, np.ndarray] = {}

    def pose(link: str) -> np.ndarray:
        if link not in poses:
            joint = by_child.get(link)
            if joint is None:
                poses[link] = np.eye(4)
                return poses[link]
            origin = joint.find("origin")
            local = np.eye(4)
            local[:3, 3] = _floats(origin.get("xyz") if origin is not None else None, (0, 0, 0))
            local[:3, :3] = _rpy_matrix(*_floats(origin.get("rpy") if origin is not None else None, (0, 0, 0)))
            if joint.get("type") in ("revolute", "continuous"):
                axis = joint.find("axis")
                motion = np.eye(4)
                motion[:3, :3] = _axis_angle_matrix(_floats(axis.get("xyz") if axis is not None else None, (1, 0, 0)),
                                                    joint_positions[joint.get("name")])
                local = local @ motion
            else:
                assert joint.get("type") == "fixed", f"{joint.get('name')}: {joint.get('type')} joints are not modelled"
            poses[link] = pose(joint.find("parent").get("link")) @ local
        return poses[link]

    for link in robot.findall("link"):
        pose(link.get("name"))
    return poses


def worst_urdf_vs_mujoco(urdf_xml: str, model: mujoco.MjModel, poses: list[np.ndarray]) -> tuple[float, float]:
    """Largest position (m) and rotation-matrix entry difference of every robot body and the palm
    frame, this file's URDF kinematics against MuJoCo's, over joint configurations ``poses``."""
    worst_m = worst_rot = 0.0
    site = model.site(C.PALM_SITE).id
    for q in poses:
        links = urdf_link_poses(urdf_xml, dict(zip(C.ALL_JOINT_NAMES, q, strict=True)))
        data = mujoco_at(model, q)
        frames = [(model.body(b).name, data.xpos[b], data.xmat[b]) for b in robot_bodies(model)]
        frames.append((PALM_FRAME, data.site_xpos[site], data.site_xmat[site]))
        for name, pos, rot in frames:
            worst_m = max(worst_m, float(np.max(np.abs(links[name][:3, 3] - pos))))
            worst_rot = max(worst_rot, float(np.max(np.abs(links[name][:3, :3] - rot.reshape(3, 3)))))
    return worst_m, worst_rot


def test_a_forward_kinematics_of_its_own_matches_mujoco_to_a_millimetre(model):
    """50 joint configurations inside the limits: every body and the palm frame within 1 mm and
    1 mrad of MuJoCo's, by a kinematics that reads only the URDF's joints."""
    worst_m, worst_rot = worst_urdf_vs_mujoco(robot_urdf(model), model, random_poses(model, 50, seed=1))
    assert worst_m < 1e-3 and worst_rot < 1e-3, (worst_m, worst_rot)


def test_it_is_valid_and_rooted_at_base_link(urdf):
    assert urdf.validate(), urdf.errors
    assert urdf.base_link == ROOT_LINK


def test_joints_axes_and_limits_match_the_mjcf(model, urdf):
    assert list(urdf.actuated_joint_names) == list(C.ALL_JOINT_NAMES)
    for name in C.ALL_JOINT_NAMES:
        joint, j = urdf.joint_map[name], model.joint(name).id
        np.testing.assert_allclose(joint.axis, model.jnt_axis[j], atol=0)
        if model.jnt_limited[j]:
            assert joint.type == "revolute"
            assert (joint.limit.lower, joint.limit.upper) == tuple(model.jnt_range[j])
        else:
            assert joint.type == "continuous" and joint.limit.lower is None and joint.limit.upper is None
        spec = C.joint_spec(name)
        if spec.effort_limit_nm is not None:  # the arm: the published limits
            assert joint.limit.effort == spec.effort_limit_nm and joint.limit.velocity == spec.velocity_limit_rad_s
        else:  # the hand: the servo's force range
            act = next(a for a in range(model.nu) if model.actuator_trnid[a, 0] == j)
            assert joint.limit.effort == max(abs(model.actuator_forcerange[act]))
    fixed = {j.name for j in urdf.robot.joints if j.type == "fixed"}
    assert fixed == {f"{ROOT_LINK}_to_gen3_base", f"gen3_bracelet_to_{C.FLANGE_BODY}", f"rh8d_palm_to_{PALM_FRAME}"}


def test_link_tree_is_the_mjcf_body_tree(model, urdf):
    """Every body is a link whose parent body (through the massless links between a body's joints)
    is its MJCF parent; masses and inertias are the bodies'."""
    parent_of = {j.child: j.parent for j in urdf.robot.joints}
    bodies = robot_bodies(model)
    names = {model.body(b).name for b in bodies}
    links = {link.name for link in urdf.robot.links}
    intermediate = links - names - {ROOT_LINK, PALM_FRAME}
    assert intermediate == {"rh8d_wrist_flexion_link", "rh8d_thumb_abduction_link"}
    for b in bodies[1:]:
        up = parent_of[model.body(b).name]
        while up in intermediate:
            up = parent_of[up]
        assert up == model.body(int(model.body_parentid[b])).name
        link = urdf.link_map[model.body(b).name]
        if model.body_mass[b] > 0:
            assert link.inertial.mass == model.body_mass[b]
            np.testing.assert_array_equal(np.diag(link.inertial.inertia), model.body_inertia[b])
    assert parent_of[C.ARM_BODY_NAMES[0]] == ROOT_LINK
    total = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)
    assert total == pytest.approx(sum(model.body_mass[b] for b in bodies), abs=1e-12)


def test_forward_kinematics_match_mujoco(model, urdf):
    """Every link frame (bodies, palm site, the links between joints) and every geom's origin at
    six poses, URDF (yourdfpy) against MuJoCo: well under 1 mm and 1 mrad."""
    worst_m, worst_rad = 0.0, 0.0
    geoms = {model.geom(g).name: g for b in robot_bodies(model) for g in range(model.ngeom)
             if model.geom_bodyid[g] == b}
    between = IntermediateFrames(model)
    for q in random_poses(model, 6):
        urdf.update_cfg(q)
        data = mujoco_at(model, q)
        frames = [(model.body(b).name, data.xpos[b], data.xmat[b].reshape(3, 3)) for b in robot_bodies(model)]
        site = model.site(C.PALM_SITE).id
        frames.append((PALM_FRAME, data.site_xpos[site], data.site_xmat[site].reshape(3, 3)))
        for name, pos, quat in between.frames(data):
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, quat)
            frames.append((name, pos, rot.reshape(3, 3)))
        for name, pos, rot in frames:
            t = urdf.get_transform(name, ROOT_LINK)
            worst_m = max(worst_m, float(np.max(np.abs(t[:3, 3] - pos))))
            worst_rad = max(worst_rad, float(np.max(np.abs(t[:3, :3] - rot))))
        for link in urdf.robot.links:
            for visual in link.visuals:
                if visual.name in geoms:  # the first shape of each geom sits at the geom's origin
                    g = geoms[visual.name]
                    t = urdf.get_transform(link.name, ROOT_LINK) @ visual.origin
                    worst_m = max(worst_m, float(np.max(np.abs(t[:3, 3] - data.geom_xpos[g]))))
                    worst_rad = max(worst_rad, float(np.max(np.abs(t[:3, :3] - data.geom_xmat[g].reshape(3, 3)))))
    assert len(frames) == len(robot_bodies(model)) + 3
    assert worst_m < 1e-6 and worst_rad < 1e-6, (worst_m, worst_rad)


def test_geometry_is_the_mjcf_primitives(model, urdf):
    """One visual per box/cylinder/sphere geom, three (cylinder + two spheres) per capsule; collision
    elements exactly for the geoms that collide in the simulation."""
    for b in robot_bodies(model):
        link = urdf.link_map[model.body(b).name]
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
        shapes = sum(3 if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 1 for g in geoms)
        colliding = sum(3 if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 1 for g in geoms
                        if model.geom_contype[g] or model.geom_conaffinity[g])
        assert (len(link.visuals), len(link.collisions)) == (shapes, colliding), link.name
    palm = urdf.link_map["rh8d_palm"].visuals[0].geometry.box
    np.testing.assert_allclose(palm.size, 2 * model.geom_size[model.geom("rh8d_palm_geom").id])


@pytest.mark.parametrize("rpy", [(0.3, -0.7, 2.9), (math.pi, 0.0, 0.0), (0.2, math.pi / 2, -0.4),
                                 (-1.0, -math.pi / 2, 0.5), (0.0, 0.0, -math.pi / 2)])
def test_rpy_round_trip(rpy):
    back = rpy_to_quat(*quat_to_rpy(rpy_to_quat(*rpy)))
    q = np.array(rpy_to_quat(*rpy))
    assert min(np.max(np.abs(q - back)), np.max(np.abs(q + back))) < 1e-12
