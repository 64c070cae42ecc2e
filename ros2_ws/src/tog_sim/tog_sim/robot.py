"""The robot interface, usable without the env: model indices, named measurements, the observer.

ROS-free and thread-free. The batched env, the policy node and the sim node all build the
policy's observation through this module, so they see the same vector by construction:

    indices = RobotIndices.from_model(model)               # every address looked up by name
    m = measure(indices, qpos, qvel, sensordata, object_index, intent_index, targets)
    obs = observation_from_measurements(m, object_index, intent_index, flags)

    observer = Observer(env_config)                        # MuJoCo kinematics only, batch size 1
    obs = observer.observe(joint_positions, joint_velocities, object_poses, object_index, intent_index)

The observer runs forward kinematics and the position-stage sensors on its own MjData: no
controller gather, no noise, no reward, no threads. Training-only observation noise is added by
the env, never here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np
import yaml

from . import constants as C
from .arrays import nan_to_num
from .config import resolve_resource
from .objects import OBJECT_NAMES, OBJECTS, get_object
from .observation import build_observation, observation_layout, quat_to_matrix_batch, target_world
from .scene import build_model, object_spawn_height_m, object_spawn_tilt_quat

HAND_PARTS: tuple[str, ...] = C.FINGERS + ("palm",)
"""Hand parts whose contacts with the objects are tracked, in this order (fingers, then the palm)."""


def load_targets(path: str) -> np.ndarray:
    """Grasp targets (num_objects, num_intents, 3) in object frames (m); "" = placeholders.

    Accepts the synergy pipeline's targets artifact (``{"objects": {object: {"use": [x, y, z],
    "handoff": [...], ...}}, ...}``, other keys ignored) or a plain ``{object: {intent: [x, y, z]}}``,
    as JSON or YAML. Objects or intents the file omits keep their placeholder targets.
    """
    targets = np.array([[OBJECTS[o].placeholder_targets[i] for i in C.INTENTS] for o in OBJECT_NAMES], dtype=float)
    if not path:
        return targets
    file = resolve_resource(path)
    if not file.is_file():
        raise FileNotFoundError(f"targets file {file} does not exist (targets_path='' uses the placeholders)")
    data = json.loads(file.read_text()) if file.suffix == ".json" else yaml.safe_load(file.read_text())
    per_object = data.get("objects", data) if isinstance(data, dict) else None
    if not isinstance(per_object, dict):
        raise ValueError(f"{file}: expected a mapping of objects to intent targets")
    for obj, per_intent in per_object.items():
        o = OBJECT_NAMES.index(get_object(obj).name)
        for intent in C.INTENTS:
            if intent in per_intent:
                targets[o, C.intent_index(intent)] = np.asarray(per_intent[intent], dtype=float).reshape(3)
    return targets


@dataclass(frozen=True)
class RobotIndices:
    """qpos / dof / actuator / sensor addresses of the scene, looked up by name."""

    arm_q: np.ndarray
    arm_v: np.ndarray
    finger_q: np.ndarray
    wrist_q: np.ndarray
    object_q: np.ndarray
    """qpos address of each object's free joint (OBJECT_NAMES order)."""
    object_v: np.ndarray
    arm_act: np.ndarray
    wrist_act: np.ndarray
    finger_act: np.ndarray
    palm_pos: slice
    palm_quat: slice
    grasp_tips: np.ndarray
    """(3 fingertips of GRASP_POINT_FINGERS, 3) sensordata addresses."""
    touch: np.ndarray
    """Per object, the address of its palm-subtree contact sensor."""
    deepest_contact: int
    geom_hand_part: np.ndarray
    """(ngeom,) index into HAND_PARTS, -1 for geoms not on the hand."""
    geom_object: np.ndarray
    """(ngeom,) object index, -1 for geoms not on an object."""
    rest_z: np.ndarray
    """Per object, the world z (m) of its origin resting on the table."""
    rest_quat: np.ndarray
    """(objects, 4): each object's orientation on the table before its spawn yaw (w, x, y, z)."""
    table_geom: int
    """The table top's geom id."""

    @classmethod
    def from_model(cls, m: mujoco.MjModel, objects_at_rest: bool = False) -> RobotIndices:
        """Look every address up by the names in ``tog_sim.constants``; ``objects_at_rest``: the
        model's ``PhysicsConfig.objects_at_rest`` (the objects' spawn heights and tilts)."""

        def qadr(name: str) -> int:
            return int(m.jnt_qposadr[m.joint(name).id])

        def vadr(name: str) -> int:
            return int(m.jnt_dofadr[m.joint(name).id])

        def sensor(name: str) -> slice:
            s = m.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        tips = [C.FINGERS.index(f) for f in C.GRASP_POINT_FINGERS]
        geom_part = np.full(m.ngeom, -1, dtype=int)
        geom_object = np.full(m.ngeom, -1, dtype=int)
        object_body = {m.body(o).id: k for k, o in enumerate(OBJECT_NAMES)}
        prefixes = [f"rh8d_{f}_" for f in C.FINGERS]
        for g in range(m.ngeom):
            body = int(m.geom_bodyid[g])
            name = m.body(body).name
            if body in object_body:
                geom_object[g] = object_body[body]
            elif name == C.PALM_BODY:
                geom_part[g] = HAND_PARTS.index("palm")
            else:
                for k, prefix in enumerate(prefixes):
                    if name.startswith(prefix):
                        geom_part[g] = k
        return cls(
            arm_q=np.array([qadr(n) for n in C.ARM_JOINT_NAMES]),
            arm_v=np.array([vadr(n) for n in C.ARM_JOINT_NAMES]),
            finger_q=np.array([qadr(n) for n in C.FINGER_JOINT_NAMES]),
            wrist_q=np.array([qadr(n) for n in C.WRIST_JOINT_NAMES]),
            object_q=np.array([qadr(f"{o}_free") for o in OBJECT_NAMES]),
            object_v=np.array([vadr(f"{o}_free") for o in OBJECT_NAMES]),
            arm_act=np.array([m.actuator(n).id for n in C.ARM_ACTUATOR_NAMES]),
            wrist_act=np.array([m.actuator(n).id for n in C.WRIST_ACTUATOR_NAMES]),
            finger_act=np.array([m.actuator(n).id for n in C.FINGER_ACTUATOR_NAMES]),
            palm_pos=sensor(C.PALM_POS_SENSOR),
            palm_quat=sensor(C.PALM_QUAT_SENSOR),
            grasp_tips=np.array([sensor(C.FINGERTIP_POS_SENSORS[k]).start + np.arange(3) for k in tips]),
            touch=np.array([sensor(f"{o}{C.OBJECT_TOUCH_SENSOR_SUFFIX}").start for o in OBJECT_NAMES]),
            deepest_contact=sensor(C.DEEPEST_CONTACT_SENSOR).start,
            geom_hand_part=geom_part,
            geom_object=geom_object,
            rest_z=np.array([object_spawn_height_m(OBJECTS[o], objects_at_rest) for o in OBJECT_NAMES]),
            rest_quat=np.array([object_spawn_tilt_quat(OBJECTS[o], objects_at_rest) for o in OBJECT_NAMES]),
            table_geom=int(m.geom(C.TABLE_GEOM).id),
        )


@dataclass(frozen=True)
class Measurements:
    """Task quantities of N envs from their state (base frame, metres, quaternions w-x-y-z)."""

    arm_qpos: np.ndarray
    arm_qvel: np.ndarray
    finger_qpos: np.ndarray
    object_pos: np.ndarray
    """(N, 3) the target object's origin."""
    object_quat: np.ndarray
    palm_pos: np.ndarray
    palm_quat: np.ndarray
    grasp_tips: np.ndarray
    """(N, 3 fingertips, 3) thumb, index and middle fingertip positions."""
    target_in_object: np.ndarray
    """(N, 3) the commanded intent's grasp target in the object frame."""
    lift_height_m: np.ndarray
    """(N,) the object's origin height above its resting height."""

    # Computed on first use: only the reward and the start states read them, not the observation,
    # the verdicts or the graph's unscored step (two rotations of N quaternions saved per step there).
    @cached_property
    def palm_normal(self) -> np.ndarray:
        """(N, 3) the palm site's +z axis (the palm normal) in the world."""
        return quat_to_matrix_batch(nan_to_num(self.palm_quat, nan=1.0))[:, :, 2]

    @cached_property
    def target(self) -> np.ndarray:
        """(N, 3) the commanded intent's grasp target in the world (moves with the object)."""
        return target_world(self.object_pos, nan_to_num(self.object_quat, nan=1.0), self.target_in_object)

    def grasp_point_in_object(self) -> np.ndarray:
        """(N, 3) mean of the grasp fingertips, in the object frame (the paper's grasp point)."""
        rot = quat_to_matrix_batch(nan_to_num(self.object_quat, nan=1.0))
        return np.einsum("nji,nj->ni", rot, self.grasp_tips.mean(axis=1) - self.object_pos)


def measure(ix: RobotIndices, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray,
            object_index: np.ndarray, intent_index: np.ndarray, targets: np.ndarray) -> Measurements:
    """Measurements of N envs from their state buffers (N, nq), (N, nv), (N, nsensordata);
    ``targets`` (objects, intents, 3): grasp targets in object frames."""
    rows = np.arange(qpos.shape[0])
    q_adr = ix.object_q[object_index]
    object_pos = qpos[rows[:, None], q_adr[:, None] + np.arange(3)]
    object_quat = qpos[rows[:, None], q_adr[:, None] + 3 + np.arange(4)]
    target_obj = targets[object_index, intent_index]
    return Measurements(
        arm_qpos=qpos[:, ix.arm_q],
        arm_qvel=qvel[:, ix.arm_v],
        finger_qpos=qpos[:, ix.finger_q],
        object_pos=object_pos,
        object_quat=object_quat,
        palm_pos=sensordata[:, ix.palm_pos],
        palm_quat=sensordata[:, ix.palm_quat].copy(),  # palm_normal reads it later: not a view of the live buffer
        grasp_tips=sensordata[:, ix.grasp_tips],
        target_in_object=target_obj,
        lift_height_m=object_pos[:, 2] - ix.rest_z[object_index],
    )


def distances_to_targets(grasp_point_obj: np.ndarray, targets: np.ndarray, object_index: np.ndarray) -> np.ndarray:
    """(N, intents) distance (m) of each env's grasp point (object frame) to each intent's target."""
    return np.linalg.norm(grasp_point_obj[:, None, :] - targets[object_index], axis=-1)


def intent_correct(dist_to_targets: np.ndarray, intent_index: np.ndarray) -> np.ndarray:
    """(N,) bool: the grasp point is closer to the commanded intent's target than to any other
    (``dist_to_targets``: (N, intents), from :func:`distances_to_targets`)."""
    rows = np.arange(len(intent_index))
    own = dist_to_targets[rows, intent_index]
    others = np.ones(dist_to_targets.shape, dtype=bool)
    others[rows, intent_index] = False
    return own < np.where(others, dist_to_targets, np.inf).min(axis=1)


def observation_switches(config) -> dict[str, bool]:
    """An EnvConfig's observation switches, as ``observation_layout`` and
    ``observation_from_measurements`` take them (``**observation_switches(config)``): a new switch
    is added here, not at every call site."""
    return {"observe_object_category": config.observe_object_category,
            "observe_intent_target": config.observe_intent_target,
            "object_height_above_rest": config.observe_object_height_above_rest}


def observation_from_measurements(m: Measurements, object_index: np.ndarray, intent_index: np.ndarray,
                                  observe_object_category: bool, observe_intent_target: bool,
                                  object_height_above_rest: bool = False) -> np.ndarray:
    """The policy observation (N, obs_dim) float32 (``tog_sim.observation`` layout), noise-free."""
    rest_z = m.object_pos[:, 2] - m.lift_height_m if object_height_above_rest else None
    return build_observation(m.arm_qpos, m.arm_qvel, m.finger_qpos, m.palm_pos, m.palm_quat, m.object_pos,
                             m.object_quat, m.target_in_object, object_index, intent_index,
                             observe_object_category, observe_intent_target, object_rest_z=rest_z)


def hand_contacts(ix: RobotIndices, data: mujoco.MjData, out: np.ndarray) -> None:
    """Fill ``out`` (hand parts, objects) bool: which hand part touches which object in ``data`` now."""
    out[:] = False
    if data.ncon == 0:
        return
    geoms = data.contact.geom[: data.ncon]
    part, obj = ix.geom_hand_part[geoms], ix.geom_object[geoms]
    for a, b in ((0, 1), (1, 0)):
        hit = (part[:, a] >= 0) & (obj[:, b] >= 0)
        if hit.any():
            out[part[hit, a], obj[hit, b]] = True


def table_contacts(ix: RobotIndices, data: mujoco.MjData, out: np.ndarray) -> None:
    """Fill ``out`` (1 + objects,) bool: [any hand part touches the table, object k touches the table]."""
    out[:] = False
    if data.ncon == 0:
        return
    geoms = data.contact.geom[: data.ncon]
    on_table = geoms == ix.table_geom
    for a, b in ((0, 1), (1, 0)):
        rows = on_table[:, a]
        if not rows.any():
            continue
        other = geoms[rows, b]
        out[0] |= bool((ix.geom_hand_part[other] >= 0).any())
        objects = ix.geom_object[other]
        out[1 + objects[objects >= 0]] = True


class Observer:
    """Observation from a decoded robot state (the policy node's path): kinematics only, batch size 1."""

    def __init__(self, config, model: mujoco.MjModel | None = None, targets: np.ndarray | None = None):
        """``config``: an EnvConfig (physics, observation switches, targets_path)."""
        self.config = config
        self.model = model if model is not None else build_model(config.physics)
        self.data = mujoco.MjData(self.model)
        self.indices = RobotIndices.from_model(self.model, config.physics.objects_at_rest)
        self.targets = targets if targets is not None else load_targets(config.targets_path)
        self.observation_layout = observation_layout(**observation_switches(config))
        self.obs_dim = self.observation_layout[-1][1].stop
        joints = [self.model.joint(n).id for n in C.ALL_JOINT_NAMES]
        self._q_index = self.model.jnt_qposadr[joints]  # ALL_JOINT_NAMES order
        self._v_index = self.model.jnt_dofadr[joints]

    def load(self, joint_positions: dict, joint_velocities: dict, object_poses) -> None:
        """Put a state into the observer's data and run forward kinematics + position sensors.

        ``joint_positions`` / ``joint_velocities``: joint name -> rad, rad/s for every robot joint
        (missing ones raise KeyError naming them); ``object_poses``: per object in OBJECT_NAMES
        order, (position (3,) m, quaternion w-x-y-z).
        """
        m, d, ix = self.model, self.data, self.indices
        try:  # one indexed write each (a write per joint was ~4% of a one-process lockstep step)
            positions = [joint_positions[n] for n in C.ALL_JOINT_NAMES]
            velocities = [joint_velocities[n] for n in C.ALL_JOINT_NAMES]
        except KeyError:
            missing = [n for n in C.ALL_JOINT_NAMES if n not in joint_positions or n not in joint_velocities]
            raise KeyError(f"joint state lacks {', '.join(missing[:4])}{'...' if len(missing) > 4 else ''}") from None
        d.qpos[self._q_index] = positions
        d.qvel[self._v_index] = velocities
        for k, (pos, quat) in enumerate(object_poses):
            a, v = ix.object_q[k], ix.object_v[k]
            d.qpos[a:a + 3] = pos
            d.qpos[a + 3:a + 7] = quat
            d.qvel[v:v + 6] = 0.0
        # Kinematics alone: the frame sensors the measurements read (palm, fingertips) need nothing
        # more, and their values are those of a whole mj_fwdPosition to the bit; collision, which
        # that adds, was 40 of its 47 us. The contact sensors, which nothing here reads,
        # then count no contacts.
        mujoco.mj_kinematics(m, d)
        mujoco.mj_sensorPos(m, d)

    def measurements(self, object_index: int, intent_index: int) -> Measurements:
        """Measurements (batch 1) of the loaded state."""
        d = self.data
        return measure(self.indices, d.qpos[None], d.qvel[None], d.sensordata[None], np.array([object_index]),
                       np.array([intent_index]), self.targets)

    def observe(self, joint_positions: dict, joint_velocities: dict, object_poses, object_index: int,
                intent_index: int) -> np.ndarray:
        """Observation (obs_dim,) float32 of a decoded state (see ``load``)."""
        self.load(joint_positions, joint_velocities, object_poses)
        m = self.measurements(object_index, intent_index)
        return observation_from_measurements(m, np.array([object_index]), np.array([intent_index]),
                                             **observation_switches(self.config))[0]
