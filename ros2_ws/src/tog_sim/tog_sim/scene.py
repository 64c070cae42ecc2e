"""The MJCF model: Kinova Gen3 + Seed Robotics RH8D, the table and the three objects.

The XML is generated here, in Python, from ``tog_sim.constants`` (names, limits, masses) and
``tog_sim.objects`` (object primitives), so the objects in the simulator are exactly the
ones the synergy pipeline computes its grasp targets on. ``model/scene.xml`` is the same
XML written to a file (for viewers and the ROS nodes); ``python -m tog_sim.scene`` rewrites
it and a test checks it is up to date.

Frames (metres, radians):
- World = robot base frame: origin at the Gen3 base, +x forward over the table, +z up.
- Arm joint origins follow Kinova's URDF (``shared/specs/robot_model.md``); every joint
  rotates about its child's local z. The flange ``gen3_end_effector`` carries the RH8D.
- RH8D: ``rh8d_forearm`` at the flange (wrist rotation about the flange z), ``rh8d_palm``
  0.184 m further along that axis (wrist flexion and adduction). Inside the palm body,
  coordinates are those of the RH8D URDF: +y along the fingers, +z from little finger to
  index, -x is the palm side (fingers flex towards -x).
- The OSC controls ``PALM_SITE`` (see ``constants.PALM_SITE``).

Geometry is ours: capsules and boxes. Arm links and the hand forearm collide with nothing;
contacts are only hand-object, hand-table, object-table, object-object and object-floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from . import constants as C
from . import mujoco_log  # noqa: F401  (installs the handler: MuJoCo's warnings to logging, not a file)
from .objects import OBJECT_NAMES, OBJECTS, ObjectModel

MODEL_DIR = Path(__file__).resolve().parent / "model"
SCENE_XML_PATH = MODEL_DIR / "scene.xml"

TABLE_TOP_Z_M = 0.175
"""Table top height (m), as in the paper authors' scene."""
TABLE_CENTER_XY_M = (0.70, 0.0)
TABLE_HALF_SIZE_M = (0.35, 0.55)
OBJECT_SLOTS_XY_M: tuple[tuple[float, float], ...] = ((0.72, 0.0), (0.70, 0.30), (0.70, -0.30))
"""Object slots on the table (m): the episode's target object goes to the first (centre)
slot, the other two objects to the side slots."""

# Collision bits: hand = 1, object = 2, table/floor = 4.
_HAND_BITS = (1, 6)
_OBJECT_BITS = (2, 7)
_STATIC_BITS = (4, 3)


@dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo solver settings, chosen by measurement (``benchmarks/bench_sim.py --compare``).

    Criterion: the scripted grasp lifts all six object/intent pairs 0.245 m and holds 2 s with
    penetration under 5 mm, and the step is as cheap as possible. Measured at 25 Hz control:
    dt 0.002/0.004/0.005 s pass; 0.008 s fails one pair (and penetrates ~5-6 mm); CG fails
    three to four pairs (10-20 mm); Newton + pyramidal cones is the fastest passing solver;
    island sleeping (objects at rest skip simulation) passes and saves ~10-25%.
    """

    timestep_s: float = 0.005
    """Physics timestep (s); 0.005 s = 8 substeps at 25 Hz control (0.008 s failed the scripted grasp)."""
    integrator: Literal["implicitfast", "implicit", "Euler"] = "implicitfast"
    """MuJoCo integrator; implicitfast treats actuator and joint damping implicitly."""
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    """Friction cone approximation; pyramidal measured ~30% faster with stable grasps."""
    solver: Literal["Newton", "CG", "PGS"] = "Newton"
    """Constraint solver."""
    iterations: int = 20
    """Maximum solver iterations per step."""
    ls_iterations: int = 8
    """Maximum line-search iterations per solver iteration."""
    sleep: bool = True
    """MuJoCo island sleeping: bodies at rest (the objects on the table) skip simulation until touched."""
    object_friction: float = 1.0
    """Sliding friction coefficient of the object geoms (the hand uses the same value)."""
    finger_kp_nm_per_rad: float = 3.0
    """Finger position servo stiffness (N m / rad)."""
    finger_kv_nms_per_rad: float = 0.1
    """Finger position servo damping (N m s / rad)."""
    finger_force_limit_nm: float = 1.5
    """Finger servo torque limit (N m)."""
    wrist_kp_nm_per_rad: float = 30.0
    """Wrist position servo stiffness (N m / rad), holding the wrist at neutral."""
    contact_timeconst_s: float = 0.01
    """Contact softness: solref time constant (s, >= 2 timesteps); smaller = stiffer, less penetration."""
    contact_impedance: tuple[float, float, float] = (0.95, 0.99, 0.001)
    """Contact solimp (dmin, dmax, width m): how much of the constraint force builds up with depth."""
    objects_at_rest: bool = False
    """Spawn each object in the pose it settles in (``ObjectModel.rest_pose``: the flashlight tipped
    1.7 deg onto its body, the light bulb 17 deg onto its base) instead of lying in its object frame's
    orientation, where those two tip over in the first second. It changes the MJCF, so a checkpoint
    is bound to one setting; the point-observing policy was trained with False."""

    def __post_init__(self) -> None:
        if not 0.0005 <= self.timestep_s <= 0.02:
            raise ValueError(f"timestep_s must be in [0.0005, 0.02] s, got {self.timestep_s}")
        if self.iterations < 1 or self.ls_iterations < 1:
            raise ValueError("iterations and ls_iterations must be >= 1")
        if self.contact_timeconst_s < 2 * self.timestep_s:
            raise ValueError(
                f"contact_timeconst_s {self.contact_timeconst_s} must be >= 2 * timestep_s ({2 * self.timestep_s})"
            )


def _f(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """URDF roll-pitch-yaw (fixed axes x, y, z) to a MuJoCo quaternion (w, x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _matrix_to_quat(rot: np.ndarray) -> tuple[float, float, float, float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rot, dtype=float).reshape(9))
    return tuple(float(q) for q in quat)


# Kinova Gen3 joint origins: (child body, xyz in parent, rpy), joint k moves child k.
_GEN3_CHAIN = (
    ("gen3_shoulder", (0.0, 0.0, 0.15643), (math.pi, 0.0, 0.0)),
    ("gen3_half_arm_1", (0.0, 0.005375, -0.12838), (math.pi / 2, 0.0, 0.0)),
    ("gen3_half_arm_2", (0.0, -0.21038, -0.006375), (-math.pi / 2, 0.0, 0.0)),
    ("gen3_forearm", (0.0, 0.006375, -0.21038), (math.pi / 2, 0.0, 0.0)),
    ("gen3_spherical_wrist_1", (0.0, -0.20843, -0.006375), (-math.pi / 2, 0.0, 0.0)),
    ("gen3_spherical_wrist_2", (0.0, 0.00017505, -0.10593), (math.pi / 2, 0.0, 0.0)),
    ("gen3_bracelet", (0.0, -0.10593, -0.00017505), (-math.pi / 2, 0.0, 0.0)),
)
_FLANGE_ORIGIN = ((0.0, 0.0, -0.061525), (math.pi, 0.0, 0.0))
_ARM_LINK_RADIUS_M = 0.045

# RH8D (coordinates in the palm frame of the URDF).
_WRIST_OFFSET_M = 0.184
_FINGER_MCP_M = {
    "index": (-0.0043, 0.0813, 0.0368),
    "middle": (-0.0012, 0.0829, 0.0118),
    "ring": (-0.0011, 0.0819, -0.0130),
    "little": (-0.0032, 0.0731, -0.0376),
}
_FINGER_PITCH_M = 0.025875
_FINGER_RADIUS_M = 0.0085
_FINGER_SEGMENT_MASS_KG = (0.046, 0.026, 0.0135)
_TIP_PAD_M = 0.018
_THUMB_BASE_M = (-0.0083, 0.0158, 0.0380)
_THUMB_PITCH_M = 0.02159
_THUMB_RADIUS_M = 0.009
_THUMB_PHALANX_MASS_KG = 0.0377
_HAND_FOREARM_MASS_KG = 0.400
_PALM_MASS_KG = 0.300
_PALM_HALF_M = (0.012, 0.0425, 0.048)  # box half sizes in the palm frame
_PALM_BOX_CENTER_M = (0.0, 0.0425, 0.0)
_GRASP_CENTRE_M = (-0.047, 0.048, 0.025)  # PALM_SITE origin in the palm frame (35 mm off the face)

# Palm body in the hand-forearm frame: palm +y along the forearm axis (z), palm x = x.
_PALM_QUAT = _matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
# PALM_SITE axes in the palm frame: x = fingers (+y), z = palm normal (-x), y = z cross x.
_PALM_SITE_QUAT = _matrix_to_quat(np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
# Thumb base frame in the palm frame: local x = thumb direction at abduction 0 (60 deg from
# the index side +z towards the palm normal -x; at the upper abduction limit it points 15 deg
# past -x, towards the palm centre, so that it opposes the index and middle fingers), local y = palm +y, local z = x cross y.
_THUMB_REST_ANGLE = math.radians(60.0)
_THUMB_DIR = np.array([-math.sin(_THUMB_REST_ANGLE), 0.0, math.cos(_THUMB_REST_ANGLE)])
_THUMB_QUAT = _matrix_to_quat(
    np.column_stack([_THUMB_DIR, [0.0, 1.0, 0.0], np.cross(_THUMB_DIR, [0.0, 1.0, 0.0])])
)


def _capsule_inertia(mass: float, radius: float, length: float, axis: int) -> str:
    """Approximate diagonal inertia (kg m^2) of a solid cylinder of the given size."""
    along = 0.5 * mass * radius**2
    across = mass * (3 * radius**2 + length**2) / 12.0
    diag = [across, across, across]
    diag[axis] = along
    return _f(max(d, 1e-7) for d in diag)


def _joint_xml(spec: C.JointSpec, axis: str, damping: float, armature: float, indent: str) -> str:
    limit = f' range="{spec.lower_rad:.10g} {spec.upper_rad:.10g}"' if spec.limited else ""
    return (
        f'{indent}<joint name="{spec.name}" axis="{axis}"{limit} damping="{damping:g}" '
        f'armature="{armature:g}"/>\n'
    )


def _arm_xml() -> tuple[str, str]:
    """The Gen3 chain; returns (xml up to the flange body opening, closing tags)."""
    masses = C.ARM_LINK_MASSES_KG
    xml = '    <body name="gen3_base" pos="0 0 0">\n'
    xml += f'      <inertial pos="0 0 0.07" mass="{masses["gen3_base"]}" diaginertia="0.005 0.005 0.003"/>\n'
    xml += (
        '      <geom name="gen3_base_geom" type="cylinder" size="0.05 0.078" pos="0 0 0.078" '
        'contype="0" conaffinity="0" rgba="0.25 0.25 0.28 1"/>\n'
    )
    closing = "    </body>\n"
    indent = "      "
    for k, (body, _pos, _rpy) in enumerate(_GEN3_CHAIN):
        pos, rpy = _GEN3_CHAIN[k][1], _GEN3_CHAIN[k][2]
        child = _GEN3_CHAIN[k + 1][1] if k + 1 < len(_GEN3_CHAIN) else _FLANGE_ORIGIN[0]
        spec = C.ARM_JOINTS[k]
        length = float(np.linalg.norm(child))
        xml += f'{indent}<body name="{body}" pos="{_f(pos)}" quat="{_f(rpy_to_quat(*rpy))}">\n'
        com = 0.5 * np.asarray(child)
        xml += (
            f'{indent}  <inertial pos="{_f(com)}" mass="{masses[body]}" '
            f'diaginertia="{_capsule_inertia(masses[body], _ARM_LINK_RADIUS_M, length, 2)}"/>\n'
        )
        xml += _joint_xml(spec, "0 0 1", damping=0.5, armature=0.1, indent=indent + "  ")
        xml += (
            f'{indent}  <geom name="{body}_geom" type="capsule" fromto="0 0 0 {_f(child)}" '
            f'size="{_ARM_LINK_RADIUS_M}" contype="0" conaffinity="0" rgba="0.7 0.72 0.75 1"/>\n'
        )
        closing = f"{indent}</body>\n" + closing
        indent += "  "
    fpos, frpy = _FLANGE_ORIGIN
    xml += f'{indent}<body name="{C.FLANGE_BODY}" pos="{_f(fpos)}" quat="{_f(rpy_to_quat(*frpy))}">\n'
    closing = f"{indent}</body>\n" + closing
    return xml, closing


_CONDIM = 3


def _collision_attrs(bits: tuple[int, int], friction: float) -> str:
    return f'contype="{bits[0]}" conaffinity="{bits[1]}" condim="{_CONDIM}" friction="{friction:g} 0.005 0.0001"'


def _finger_xml(finger: str, indent: str, friction: float) -> str:
    mcp = _FINGER_MCP_M[finger]
    xml = ""
    closing = ""
    for k, phalanx in enumerate(C.FINGER_PHALANGES):
        name = f"rh8d_{finger}_{phalanx}"
        pos = mcp if k == 0 else (0.0, _FINGER_PITCH_M, 0.0)
        last = k == len(C.FINGER_PHALANGES) - 1
        seg = _TIP_PAD_M - _FINGER_RADIUS_M if last else _FINGER_PITCH_M
        mass = _FINGER_SEGMENT_MASS_KG[k]
        xml += f'{indent}<body name="{name}" pos="{_f(pos)}">\n'
        xml += (
            f'{indent}  <inertial pos="0 {seg / 2:.6g} 0" mass="{mass}" '
            f'diaginertia="{_capsule_inertia(mass, _FINGER_RADIUS_M, seg, 1)}"/>\n'
        )
        xml += _joint_xml(C.joint_spec(name), "0 0 1", damping=0.02, armature=0.001, indent=indent + "  ")
        xml += (
            f'{indent}  <geom name="{name}_geom" type="capsule" fromto="0 0 0 0 {seg:.6g} 0" '
            f'size="{_FINGER_RADIUS_M}" {_collision_attrs(_HAND_BITS, friction)} rgba="0.15 0.15 0.17 1"/>\n'
        )
        if last:
            xml += (
                f'{indent}  <site name="rh8d_{finger}_tip_site" pos="-0.004 {seg:.6g} 0" size="0.004" '
                f'rgba="1 0.3 0.3 1"/>\n'
            )
        closing = f"{indent}</body>\n" + closing
        indent += "  "
    return xml + closing


def _thumb_xml(indent: str, friction: float) -> str:
    """Thumb: abduction (T0) and proximal flexion (T1) share the base body; then T2, T3.

    The thumb extends along its local +x; abduction swings it about the palm's -y from the
    index side towards the palm normal (opposition); flexion (local +z) curls it towards the
    fingers (palm +y).
    """
    spec = {s.name: s for s in C.FINGER_JOINTS}
    names = ("rh8d_thumb_proximal", "rh8d_thumb_medial", "rh8d_thumb_distal")
    xml = ""
    closing = ""
    for k, name in enumerate(names):
        last = k == len(names) - 1
        seg = _TIP_PAD_M - _THUMB_RADIUS_M if last else _THUMB_PITCH_M
        if k == 0:
            xml += f'{indent}<body name="{name}" pos="{_f(_THUMB_BASE_M)}" quat="{_f(_THUMB_QUAT)}">\n'
            xml += _joint_xml(spec["rh8d_thumb_abduction"], "0 -1 0", 0.02, 0.001, indent + "  ")
        else:
            xml += f'{indent}<body name="{name}" pos="{_THUMB_PITCH_M:.6g} 0 0">\n'
        xml += (
            f'{indent}  <inertial pos="{seg / 2:.6g} 0 0" mass="{_THUMB_PHALANX_MASS_KG}" '
            f'diaginertia="{_capsule_inertia(_THUMB_PHALANX_MASS_KG, _THUMB_RADIUS_M, seg, 0)}"/>\n'
        )
        xml += _joint_xml(spec[name], "0 0 1", 0.02, 0.001, indent + "  ")
        xml += (
            f'{indent}  <geom name="{name}_geom" type="capsule" fromto="0 0 0 {seg:.6g} 0 0" '
            f'size="{_THUMB_RADIUS_M}" {_collision_attrs(_HAND_BITS, friction)} rgba="0.15 0.15 0.17 1"/>\n'
        )
        if last:
            xml += (
                f'{indent}  <site name="rh8d_thumb_tip_site" pos="{seg:.6g} 0.004 0" size="0.004" '
                f'rgba="1 0.3 0.3 1"/>\n'
            )
        closing = f"{indent}</body>\n" + closing
        indent += "  "
    return xml + closing


def _hand_xml(indent: str, friction: float) -> str:
    wrist = {s.name: s for s in C.WRIST_JOINTS}
    xml = f'{indent}<body name="{C.HAND_FOREARM_BODY}" pos="0 0 0">\n'
    xml += (
        f'{indent}  <inertial pos="0 0 0.09" mass="{_HAND_FOREARM_MASS_KG}" '
        f'diaginertia="{_capsule_inertia(_HAND_FOREARM_MASS_KG, 0.03, 0.18, 2)}"/>\n'
    )
    xml += _joint_xml(wrist["rh8d_wrist_rotation"], "0 0 1", 0.1, 0.01, indent + "  ")
    xml += (
        f'{indent}  <geom name="rh8d_forearm_geom" type="capsule" fromto="0 0 0.01 0 0 0.165" size="0.03" '
        f'contype="0" conaffinity="0" rgba="0.15 0.15 0.17 1"/>\n'
    )
    inner = indent + "  "
    xml += f'{inner}<body name="{C.PALM_BODY}" pos="0 0 {_WRIST_OFFSET_M}" quat="{_f(_PALM_QUAT)}">\n'
    xml += (
        f'{inner}  <inertial pos="{_f(_PALM_BOX_CENTER_M)}" mass="{_PALM_MASS_KG}" '
        f'diaginertia="{_capsule_inertia(_PALM_MASS_KG, 0.03, 0.085, 1)}"/>\n'
    )
    xml += _joint_xml(wrist["rh8d_wrist_flexion"], "0 0 1", 0.1, 0.01, inner + "  ")
    xml += _joint_xml(wrist["rh8d_wrist_adduction"], "1 0 0", 0.1, 0.01, inner + "  ")
    xml += (
        f'{inner}  <geom name="rh8d_palm_geom" type="box" size="{_f(_PALM_HALF_M)}" pos="{_f(_PALM_BOX_CENTER_M)}" '
        f'{_collision_attrs(_HAND_BITS, friction)} rgba="0.2 0.2 0.22 1"/>\n'
    )
    xml += (
        f'{inner}  <site name="{C.PALM_SITE}" pos="{_f(_GRASP_CENTRE_M)}" quat="{_f(_PALM_SITE_QUAT)}" '
        f'size="0.006" rgba="0.2 0.9 0.2 0.6"/>\n'
    )
    xml += _thumb_xml(inner + "  ", friction)
    for finger in ("index", "middle", "ring", "little"):
        xml += _finger_xml(finger, inner + "  ", friction)
    xml += f"{inner}</body>\n"
    xml += f"{indent}</body>\n"
    return xml


def object_spawn_height_m(obj: ObjectModel, at_rest: bool = False) -> float:
    """World z (m) of the object-frame origin resting on the table in its spawn tilt
    (``object_spawn_tilt_quat``)."""
    return TABLE_TOP_Z_M + (obj.rest_pose.height_m if at_rest else obj.rest_height_m)


def object_spawn_tilt_quat(obj: ObjectModel, at_rest: bool = False) -> tuple[float, float, float, float]:
    """The object's orientation on the table before the spawn yaw (w, x, y, z): its settled tilt
    with ``at_rest`` (``PhysicsConfig.objects_at_rest``), else the identity."""
    return obj.rest_pose.quat if at_rest else (1.0, 0.0, 0.0, 0.0)


def _object_xml(obj: ObjectModel, slot_xy: tuple[float, float], friction: float, at_rest: bool) -> str:
    z = object_spawn_height_m(obj, at_rest)
    quat = f' quat="{_f(object_spawn_tilt_quat(obj, at_rest))}"' if at_rest else ""
    xml = f'    <body name="{obj.name}" pos="{slot_xy[0]:.6g} {slot_xy[1]:.6g} {z:.6g}"{quat}>\n'
    xml += f'      <freejoint name="{obj.name}_free"/>\n'
    colors = ("0.80 0.45 0.15 1", "0.55 0.55 0.60 1", "0.95 0.90 0.55 1")
    for k, prim in enumerate(obj.primitives):
        xml += (
            f'      <geom name="{prim.name}" type="{prim.kind}" size="{_f(prim.size)}" pos="{_f(prim.pos)}" '
            f'quat="{_f(prim.quat)}" mass="{prim.mass_kg:g}" {_collision_attrs(_OBJECT_BITS, friction)} '
            f'rgba="{colors[k % len(colors)]}"/>\n'
        )
    xml += "    </body>\n"
    return xml


def scene_xml(physics: PhysicsConfig | None = None) -> str:
    """The complete MJCF scene (robot, table, three free objects in their slots) as a string."""
    p = physics or PhysicsConfig()
    friction = p.object_friction
    arm_open, arm_close = _arm_xml()
    flange_indent = " " * (6 + 2 * len(_GEN3_CHAIN) + 2)
    tx, ty = TABLE_CENTER_XY_M
    hx, hy = TABLE_HALF_SIZE_M
    half_h = TABLE_TOP_Z_M / 2
    objects = "".join(
        _object_xml(OBJECTS[name], OBJECT_SLOTS_XY_M[k], friction, p.objects_at_rest) for k, name in enumerate(OBJECT_NAMES)
    )
    arm_actuators = "".join(
        f'    <motor name="{a}" joint="{j.name}" ctrllimited="true" ctrlrange="{-j.effort_limit_nm:g} '
        f'{j.effort_limit_nm:g}"/>\n'
        for a, j in zip(C.ARM_ACTUATOR_NAMES, C.ARM_JOINTS)
    )
    wrist_actuators = "".join(
        f'    <position name="{a}" joint="{j.name}" kp="{p.wrist_kp_nm_per_rad:g}" kv="1" '
        f'ctrlrange="{j.lower_rad:.10g} {j.upper_rad:.10g}" forcerange="-5 5"/>\n'
        for a, j in zip(C.WRIST_ACTUATOR_NAMES, C.WRIST_JOINTS)
    )
    finger_actuators = "".join(
        f'    <position name="{a}" joint="{j.name}" kp="{p.finger_kp_nm_per_rad:g}" '
        f'kv="{p.finger_kv_nms_per_rad:g}" ctrlrange="{j.lower_rad:.10g} {j.upper_rad:.10g}" '
        f'forcerange="{-p.finger_force_limit_nm:g} {p.finger_force_limit_nm:g}"/>\n'
        for a, j in zip(C.FINGER_ACTUATOR_NAMES, C.FINGER_JOINTS)
    )
    tip_sensors = "".join(
        f'    <framepos name="{s}" objtype="site" objname="{site}"/>\n'
        for s, site in zip(C.FINGERTIP_POS_SENSORS, C.FINGERTIP_SITES)
    )
    touch_sensors = "".join(
        f'    <contact name="{name}{C.OBJECT_TOUCH_SENSOR_SUFFIX}" subtree1="{C.PALM_BODY}" body2="{name}" '
        f'data="found" num="1"/>\n'
        for name in OBJECT_NAMES
    )
    return f"""<!-- Generated by tog_sim.scene from tog_sim.constants and tog_sim.objects: do not edit. -->
<mujoco model="tog_gen3_rh8d_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{p.timestep_s:g}" integrator="{p.integrator}" cone="{p.cone}" solver="{p.solver}"
          iterations="{p.iterations}" ls_iterations="{p.ls_iterations}">
    <flag sleep="{"enable" if p.sleep else "disable"}"/>
  </option>
  <size memory="4M"/>
  <default>
    <geom solref="{p.contact_timeconst_s:g} 1" solimp="{_f(p.contact_impedance)}"/>
  </default>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.74 0.76 0.78"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="6 6" reflectance="0.05"/>
    <material name="wood" rgba="0.62 0.48 0.34 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -0.6 2.2" dir="-0.1 0.3 -1" directional="false" castshadow="true"/>
    <light name="fill" pos="-0.8 0.8 2.0" dir="0.5 -0.3 -1" castshadow="false" diffuse="0.4 0.4 0.4"/>
    <geom name="{C.FLOOR_GEOM}" type="plane" size="3 3 0.05" material="grid" contype="{_STATIC_BITS[0]}"
          conaffinity="{_STATIC_BITS[1]}"/>
    <camera name="{C.WORKSPACE_CAMERA}" pos="1.55 -1.05 0.95" xyaxes="0.56 0.83 0 -0.34 0.23 0.91" fovy="50"/>
    <body name="{C.TABLE_BODY}" pos="{tx:g} {ty:g} {half_h:g}">
      <geom name="{C.TABLE_GEOM}" type="box" size="{hx:g} {hy:g} {half_h:g}" material="wood"
            contype="{_STATIC_BITS[0]}" conaffinity="{_STATIC_BITS[1]}" friction="{friction:g} 0.005 0.0001"/>
    </body>
{arm_open}{_hand_xml(flange_indent + "  ", friction)}{arm_close}{objects}  </worldbody>
  <actuator>
{arm_actuators}{wrist_actuators}{finger_actuators}  </actuator>
  <sensor>
    <framepos name="{C.PALM_POS_SENSOR}" objtype="site" objname="{C.PALM_SITE}"/>
    <framequat name="{C.PALM_QUAT_SENSOR}" objtype="site" objname="{C.PALM_SITE}"/>
{tip_sensors}{touch_sensors}    <contact name="{C.DEEPEST_CONTACT_SENSOR}" data="dist" num="1" reduce="mindist"/>
  </sensor>
</mujoco>
"""


def build_model(physics: PhysicsConfig | None = None) -> mujoco.MjModel:
    """Compile the scene into an MjModel."""
    return mujoco.MjModel.from_xml_string(scene_xml(physics))


def write_scene_file(path: Path = SCENE_XML_PATH) -> Path:
    """Write the default-physics scene XML to ``path`` (the committed ``model/scene.xml``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(scene_xml())
    return path


def main() -> None:
    """Regenerate ``model/scene.xml``."""
    print(write_scene_file())


if __name__ == "__main__":
    main()
