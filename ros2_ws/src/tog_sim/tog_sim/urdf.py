"""The robot as URDF (``/robot_description``), generated from the compiled MJCF model.

``tog_sim.scene`` writes the MJCF from ``tog_sim.constants``; this module reads the compiled
``MjModel`` of that MJCF, so the URDF cannot drift from the simulated robot: the same link
frames, joint axes and limits, masses and inertias, and the same primitive geometry. Only the
joint velocity and effort limits, which MJCF does not carry, come from ``tog_sim.constants``
(arm) and the hand servos' force range (hand).

Mapping (MJCF -> URDF):
- root link ``base_link`` (the frame of ``/joint_states``, ``/objects`` and ``/tf``), fixed to
  ``gen3_base``; one link per robot body, named as the body (so ``/tf`` names the same frames);
- a body without a joint -> a fixed joint; one hinge -> a revolute joint (continuous where the
  MJCF joint is unlimited); a body with two hinges (``rh8d_palm``, ``rh8d_thumb_proximal``) ->
  the first joint ends on a massless link ``<joint>_link`` that the second starts from
  (MuJoCo applies a body's joints in order; ``IntermediateFrames`` gives those links' poses
  for ``/tf``);
- the OSC's palm site -> a fixed link ``palm`` (the ``palm`` frame of ``/tf``);
- geoms -> visuals (boxes, cylinders, spheres; a capsule is a cylinder and two spheres);
  geoms that collide in the simulation also become collision elements.

``python -m tog_sim.urdf`` prints it.
"""

from __future__ import annotations

import math
import sys
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from . import constants as C

ROBOT_NAME = "tog_gen3_rh8d"
ROOT_LINK = "base_link"
PALM_FRAME = "palm"
"""The palm site's frame, as ``/tf`` names it (``GraphSimulation.frames``)."""
ROBOT_ROOT_BODY = C.ARM_BODY_NAMES[0]


def quat_to_rpy(quat_wxyz) -> tuple[float, float, float]:
    """MuJoCo quaternion (w, x, y, z) -> URDF roll, pitch, yaw (rad; R = Rz(yaw) Ry(pitch) Rx(roll))."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat_wxyz, dtype=float))
    r = rot.reshape(3, 3)
    if abs(r[2, 0]) < 1.0 - 1e-12:
        pitch = -math.asin(r[2, 0])
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: pitch = +-pi/2, roll folded into yaw
        pitch = math.copysign(math.pi / 2, -r[2, 0])
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def _r(value) -> str:
    """A float written so that it reads back exactly."""
    return repr(float(value))


def _num(values) -> str:
    return " ".join(_r(v) for v in values)


def _origin(pos, quat) -> str:
    return f'<origin xyz="{_num(pos)}" rpy="{_num(quat_to_rpy(quat))}"/>'


def _robot_bodies(model: mujoco.MjModel) -> list[int]:
    root = model.body(ROBOT_ROOT_BODY).id
    return [b for b in range(model.nbody) if model.body_rootid[b] == root]


def _body_joints(model: mujoco.MjModel, body: int) -> list[int]:
    first = int(model.body_jntadr[body])
    joints = list(range(first, first + int(model.body_jntnum[body]))) if first >= 0 else []
    for j in joints:
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"joint {model.joint(j).name!r}: only hinge joints map to this URDF")
        if np.any(model.jnt_pos[j] != 0.0) or model.qpos0[model.jnt_qposadr[j]] != 0.0:
            raise ValueError(f"joint {model.joint(j).name!r}: the URDF expects joints at the body origin with ref 0")
    return joints


def _limits(model: mujoco.MjModel, joint: int) -> tuple[float, float]:
    """(effort N m, velocity rad/s) of a joint: constants for the arm, the servo's force range for the hand."""
    name = model.joint(joint).name
    spec = C.joint_spec(name)
    effort, velocity = spec.effort_limit_nm, spec.velocity_limit_rad_s
    if effort is None:
        act = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == joint]
        effort = float(np.max(np.abs(model.actuator_forcerange[act[0]]))) if act else 0.0
    # The RH8D publishes no joint velocity limits: 0 here means "not specified".
    return float(effort), float(velocity or 0.0)


def _joint_xml(model: mujoco.MjModel, joint: int, parent: str, child: str, origin: str) -> str:
    name = model.joint(joint).name
    effort, velocity = _limits(model, joint)
    axis = _num(model.jnt_axis[joint])
    if model.jnt_limited[joint]:
        lo, hi = model.jnt_range[joint]
        kind, limit = "revolute", f'<limit lower="{_r(lo)}" upper="{_r(hi)}" effort="{_r(effort)}" velocity="{_r(velocity)}"/>'
    else:
        kind, limit = "continuous", f'<limit effort="{_r(effort)}" velocity="{_r(velocity)}"/>'
    return (f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    {origin}\n    <axis xyz="{axis}"/>\n    {limit}\n  </joint>\n')


def _fixed_xml(parent: str, child: str, origin: str) -> str:
    return (f'  <joint name="{parent}_to_{child}" type="fixed">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    {origin}\n  </joint>\n')


def _shapes(model: mujoco.MjModel, geom: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(URDF geometry element, position, quaternion) of one geom, in its body frame."""
    kind, size = int(model.geom_type[geom]), model.geom_size[geom]
    pos, quat = model.geom_pos[geom], model.geom_quat[geom]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return [(f'<box size="{_num(2 * size)}"/>', pos, quat)]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return [(f'<sphere radius="{_r(size[0])}"/>', pos, quat)]
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return [(f'<cylinder radius="{_r(size[0])}" length="{_r(2 * size[1])}"/>', pos, quat)]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        axis = np.zeros(3)
        mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, size[1]]), quat)
        return [(f'<cylinder radius="{_r(size[0])}" length="{_r(2 * size[1])}"/>', pos, quat),
                (f'<sphere radius="{_r(size[0])}"/>', pos + axis, quat),
                (f'<sphere radius="{_r(size[0])}"/>', pos - axis, quat)]
    raise ValueError(f"geom {model.geom(geom).name!r}: type {kind} has no URDF primitive")


def _link_xml(model: mujoco.MjModel, body: int) -> str:
    name = model.body(body).name
    xml = f'  <link name="{name}">\n'
    if model.body_mass[body] > 0:
        i = model.body_inertia[body]
        xml += (f'    <inertial>\n      {_origin(model.body_ipos[body], model.body_iquat[body])}\n'
                f'      <mass value="{_r(model.body_mass[body])}"/>\n'
                f'      <inertia ixx="{_r(i[0])}" ixy="0.0" ixz="0.0" iyy="{_r(i[1])}" iyz="0.0" izz="{_r(i[2])}"/>\n'
                f'    </inertial>\n')
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        geom_name = model.geom(g).name
        collides = bool(model.geom_contype[g] or model.geom_conaffinity[g])
        rgba = " ".join(f"{float(c):.6g}" for c in model.geom_rgba[g])  # float32 in MuJoCo
        for k, (shape, pos, quat) in enumerate(_shapes(model, g)):
            part = quoteattr(f"{geom_name}_{k}" if k else geom_name)
            xml += (f'    <visual name={part}>\n      {_origin(pos, quat)}\n      <geometry>{shape}</geometry>\n'
                    f'      <material name={quoteattr(geom_name)}><color rgba="{rgba}"/></material>\n'
                    f'    </visual>\n')
            if collides:
                xml += (f'    <collision name={part}>\n      {_origin(pos, quat)}\n'
                        f'      <geometry>{shape}</geometry>\n    </collision>\n')
    return xml + "  </link>\n"


def robot_urdf(model: mujoco.MjModel | None = None) -> str:
    """The URDF of the robot in ``model`` (default: the scene of ``tog_sim.scene``), as a string."""
    if model is None:
        from .scene import build_model

        model = build_model()
    bodies = _robot_bodies(model)
    xml = [f'<?xml version="1.0"?>\n<!-- Generated by tog_sim.urdf from the tog MJCF model: do not edit. -->\n'
           f'<robot name="{ROBOT_NAME}">\n  <link name="{ROOT_LINK}"/>\n']
    identity = _origin((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    for b in bodies:
        xml.append(_link_xml(model, b))
        name = model.body(b).name
        origin = _origin(model.body_pos[b], model.body_quat[b])
        parent = ROOT_LINK if b == bodies[0] else model.body(int(model.body_parentid[b])).name
        joints = _body_joints(model, b)
        if not joints:
            xml.append(_fixed_xml(parent, name, origin))
            continue
        for k, j in enumerate(joints):
            last = k == len(joints) - 1
            child = name if last else f"{model.joint(j).name}_link"
            if not last:
                xml.append(f'  <link name="{child}"/>\n')
            xml.append(_joint_xml(model, j, parent, child, origin if k == 0 else identity))
            parent = child
    palm = model.site(C.PALM_SITE).id
    xml.append(f'  <link name="{PALM_FRAME}"/>\n')
    xml.append(_fixed_xml(model.body(int(model.site_bodyid[palm])).name, PALM_FRAME,
                          _origin(model.site_pos[palm], model.site_quat[palm])))
    xml.append("</robot>\n")
    return "".join(xml)


class IntermediateFrames:
    """Poses of the massless links ``robot_urdf`` puts between the joints of a body with several
    joints (``/tf`` needs them for a URDF viewer): ``frames(data)`` -> [(link name, position m,
    quaternion w-x-y-z)] in the world (= base) frame."""

    def __init__(self, model: mujoco.MjModel):
        self._model = model
        self._bodies = [(b, joints) for b in _robot_bodies(model) if len(joints := _body_joints(model, b)) > 1]

    def frames(self, data: mujoco.MjData) -> list[tuple[str, np.ndarray, np.ndarray]]:
        m, out = self._model, []
        for b, joints in self._bodies:
            quat = data.xquat[b].copy()
            # xquat = parent * body_quat * rot(j1) * ... * rot(jn): undo the later joints, last first.
            for k in range(len(joints) - 1, 0, -1):
                j = joints[k]
                undo = np.zeros(4)
                mujoco.mju_axisAngle2Quat(undo, m.jnt_axis[j], -float(data.qpos[m.jnt_qposadr[j]]))
                mujoco.mju_mulQuat(quat, quat.copy(), undo)
                out.append((f"{m.joint(joints[k - 1]).name}_link", data.xpos[b].copy(), quat.copy()))
        return out


def main() -> None:
    """Print the URDF."""
    sys.stdout.write(robot_urdf())


if __name__ == "__main__":
    main()
