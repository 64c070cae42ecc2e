"""The simulator behind the ROS graph: the trainer's env at batch size 1, driven by commands.

ROS-free. ``GraphSimulation`` wraps ``BatchedGraspEnv(config, 1)`` so the sim node steps
exactly the physics, success test and grasp-point measure the trainer uses; only the source
of the commands differs (arm torques from the OSC node, finger targets from the decoder
node, instead of a policy action mapped inside the env). ``graph_fingerprint`` lists what
the graph runs with, for the policy's checkpoint check.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from . import constants as C
from .config import resolve_resource
from .env import BatchedGraspEnv, EnvConfig
from .objects import OBJECT_NAMES, get_object
from .robot import distances_to_targets
from .scene import scene_xml


def mjcf_sha256(config: EnvConfig) -> str:
    """sha256 of the MJCF the env compiles (physics settings included)."""
    return hashlib.sha256(scene_xml(config.physics).encode()).hexdigest()


def graph_fingerprint(config: EnvConfig) -> dict:
    """What the sim runs with, under the field names of a checkpoint's fingerprint
    (``tog_policy.fingerprint.grasp_fingerprint``): the policy compares the two by name."""
    physics = config.physics
    fp = {
        "mjcf_sha256": mjcf_sha256(config),
        "physics_timestep_s": physics.timestep_s,
        "substeps": config.substeps,
        "control_hz": config.control_hz,
        "episode_s": config.episode_s,
        "action_position_scale_m": config.action_position_scale_m,
        "action_rotation_scale_rad": config.action_rotation_scale_rad,
        "targets_sha256": (hashlib.sha256(resolve_resource(config.targets_path).read_bytes()).hexdigest()
                           if config.targets_path else "placeholder"),
    }
    fp.update({f"osc.{k}": v for k, v in asdict(config.osc).items()})
    return fp


@dataclass(frozen=True)
class EpisodeState:
    """What /episode_status reports about the current step."""

    episode_id: int
    step: int
    object_name: str
    intent_index: int
    lift_height_m: float
    distance_to_target_m: float
    distance_to_other_target_m: float
    lifted: bool
    done: bool
    success: bool


class GraphSimulation:
    """One env, stepped by commands; time runs on across episodes (the graph's /clock)."""

    HOLD_KP = 400.0
    """Stiffness (N m/rad, per unit joint inertia scaling) of the gravity-compensated hold."""
    HOLD_PERIOD_KP = 2500.0
    """Stiffness (per unit joint inertia, 1/s^2) of ``hold_period``'s hold, applied every physics
    substep (5 ms: 50 rad/s, well inside what the substep resolves); ``HOLD_KP``'s is applied once
    per control period."""

    def __init__(self, config: EnvConfig):
        self.config = config
        self.env = BatchedGraspEnv(config, 1, num_threads=1, auto_reset=False, own_osc=False)
        m = self.env.model
        self.model = m
        self.data = self.env.datas[0]
        self.control_period_ns = int(round(1e9 / config.control_hz))
        self.time_ns = 0
        self.episode_id = -1
        self._joint_q = np.array([m.jnt_qposadr[m.joint(n).id] for n in C.ALL_JOINT_NAMES])
        self._joint_v = np.array([m.jnt_dofadr[m.joint(n).id] for n in C.ALL_JOINT_NAMES])
        self._arm_v = self._joint_v[: len(C.ARM_JOINT_NAMES)]
        self._arm_q = self._joint_q[: len(C.ARM_JOINT_NAMES)]
        self._obj_q = np.array([m.jnt_qposadr[m.joint(f"{o}_free").id] for o in OBJECT_NAMES])
        self._obj_v = np.array([m.jnt_dofadr[m.joint(f"{o}_free").id] for o in OBJECT_NAMES])
        self._frames = [(m.body(b).name, b) for b in range(1, m.nbody)]
        self._palm_site = m.site(C.PALM_SITE).id
        self._hold_q: np.ndarray | None = None
        self.finger_targets = np.zeros(len(C.FINGER_JOINT_NAMES))
        self._last = None
        self.done = True
        self.diverged = False
        self.concluding = False
        """``advance`` ran and ``conclude`` has not yet (the status is the step before's until it does)."""

    def reset(self, object_name: str, intent: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """New episode (same path as the trainer's ``GraspEnv.reset(seed, object, intent)``).

        Returns the object's initial pose (position m, quaternion w-x-y-z) in the base frame.
        Unknown names raise ValueError listing the valid ones.
        """
        get_object(object_name)
        C.intent_index(intent)
        self.env.reset(np.array([seed]), [object_name], [intent])
        self.episode_id += 1
        self.time_ns += self.control_period_ns  # every state of the graph has its own stamp
        self._last = None
        self._hold_q = None
        self.done = self.diverged = self.concluding = False
        self.finger_targets = self.env.current_finger_targets(0)
        a = self._obj_q[self.env.object_index[0]]
        return self.data.qpos[a:a + 3].copy(), self.data.qpos[a + 3:a + 7].copy()

    def step(self, arm_torques: np.ndarray, finger_targets: np.ndarray) -> None:
        """One control period with these commands (torques N m, targets rad): ``advance`` then
        ``conclude``."""
        self.advance(arm_torques, finger_targets)
        self.conclude()

    def advance(self, arm_torques: np.ndarray, finger_targets: np.ndarray) -> None:
        """The physics of one control period: the new stamp's joint and object states are readable
        after it; its status (``done``, ``diverged``, ``status()``) after ``conclude``."""
        if self.done:
            raise RuntimeError("the episode is over: reset first")
        if self.concluding:
            raise RuntimeError("advance() twice without conclude(): conclude the step first")
        self.finger_targets = np.asarray(finger_targets, dtype=float)
        self.env.advance_commands(np.asarray(arm_torques, dtype=float)[None], self.finger_targets[None])
        self.time_ns += self.control_period_ns
        self.concluding = True

    def conclude(self) -> None:
        """The verdicts of the period ``advance`` ran (the trainer's, unscored: nothing here reads a reward)."""
        if not self.concluding:
            raise RuntimeError("conclude() without advance()")
        self.concluding = False
        out = self.env.conclude_step(observe=False, score=False)
        self._last = out
        self.done = bool(out.done[0])
        self.diverged = bool(out.info["diverged"][0])

    def hold_period(self) -> None:
        """One control period of physics with the arm held still (a deactivated sim), outside the
        episode: no episode step is taken and nothing is concluded (the status stays the last
        step's); time runs on. Works whether an episode is running or over.

        Every physics substep the arm gets its gravity and Coriolis torques (``qfrc_bias``), minus
        the external joint torques of the substep before (``qfrc_constraint``: an object in the
        hand, the table; what the Gen3's joint torque sensors measure), plus a stiff
        critically-damped PD (``HOLD_PERIOD_KP``) to the configuration at the hold's start; the
        fingers keep their last targets. After the shipped policy's grasps (hammer use seed 0,
        hammer handoff seed 1, flashlight use seed 2) the palm moves at most 0.07 mm in 2 s;
        ``hold_torques`` applied once a period sags it 7 mm under the hammer (no external torques)."""
        if self.concluding:
            raise RuntimeError("hold_period() between advance() and conclude(): conclude the step first")
        m, d, ix = self.model, self.data, self.env.indices
        if self._hold_q is None:
            self._hold_q = d.qpos[self._arm_q].copy()
        mass = np.zeros((m.nv, m.nv))
        kp, kd = self.HOLD_PERIOD_KP, 2.0 * np.sqrt(self.HOLD_PERIOD_KP)
        d.ctrl[ix.wrist_act] = 0.0
        d.ctrl[ix.finger_act] = self.finger_targets
        for _ in range(self.config.substeps):
            mujoco.mj_fullM(m, d, mass)
            pd = kp * (self._hold_q - d.qpos[self._arm_q]) - kd * d.qvel[self._arm_v]
            d.ctrl[ix.arm_act] = (d.qfrc_bias[self._arm_v] - d.qfrc_constraint[self._arm_v]
                                  + mass[np.ix_(self._arm_v, self._arm_v)] @ pd)
            mujoco.mj_step2(m, d)
            mujoco.mj_step1(m, d)
        self.time_ns += self.control_period_ns

    def palm_position(self) -> np.ndarray:
        """The palm site's position in the base frame (m)."""
        return self.data.site_xpos[self._palm_site].copy()

    def hold_torques(self) -> np.ndarray:
        """Gravity-compensated hold of the arm configuration at the start of the hold (N m)."""
        d = self.data
        if self._hold_q is None:
            self._hold_q = d.qpos[self._arm_q].copy()
        mass = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, d, mass)
        arm_mass = mass[np.ix_(self._arm_v, self._arm_v)]
        kp, kd = self.HOLD_KP, 2.0 * np.sqrt(self.HOLD_KP)
        pd = kp * (self._hold_q - d.qpos[self._arm_q]) - kd * d.qvel[self._arm_v]
        return d.qfrc_bias[self._arm_v] + arm_mass @ pd

    def release_hold(self) -> None:
        """A real arm command arrived: the next hold anchors at the configuration of that moment."""
        self._hold_q = None

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (rad), velocities (rad/s), actuator efforts (N m) of ALL_JOINT_NAMES."""
        d = self.data
        return d.qpos[self._joint_q].copy(), d.qvel[self._joint_v].copy(), d.qfrc_actuator[self._joint_v].copy()

    def object_states(self):
        """Per object (OBJECT_NAMES order): position (m), quaternion w-x-y-z, linear and angular
        velocity (m/s, rad/s) in the base frame."""
        d = self.data
        out = []
        for a, v in zip(self._obj_q, self._obj_v):
            # free joint qvel: linear velocity in world frame, angular velocity in the body frame
            quat = d.qpos[a + 3:a + 7].copy()
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, quat)
            ang_world = rot.reshape(3, 3) @ d.qvel[v + 3:v + 6]
            out.append((d.qpos[a:a + 3].copy(), quat, d.qvel[v:v + 3].copy(), ang_world))
        return out

    def status(self) -> EpisodeState:
        """The current step's task quantities (those of the finished episode once done)."""
        env = self.env
        obj, intent = int(env.object_index[0]), int(env.intent_index[0])
        if self._last is None:
            m = env.measurements()
            lift = m.lift_height_m
            dist = distances_to_targets(m.grasp_point_in_object(), env.targets, env.object_index)[0]
            lifted, success = False, False
        else:
            info = self._last.info
            lift, dist = info["lift_height_m"], info["dist_to_targets"][0]
            lifted, success = bool(info["lifted"][0]), bool(info["success"][0])
        return EpisodeState(
            episode_id=max(self.episode_id, 0), step=int(env.episode_step[0]), object_name=OBJECT_NAMES[obj],
            intent_index=intent, lift_height_m=float(np.asarray(lift)[0]),
            distance_to_target_m=float(dist[intent]), distance_to_other_target_m=float(dist[1 - intent]),
            lifted=lifted, done=self.done, success=success,
        )

    def table_position(self) -> np.ndarray:
        """The table body's position in the base frame (m)."""
        return self.data.xpos[self.model.body(C.TABLE_BODY).id].copy()

    def frames(self):
        """(frame name, position, quaternion w-x-y-z) of every body and of the palm frame, in the base frame."""
        d = self.data
        out = [(name, d.xpos[b].copy(), d.xquat[b].copy()) for name, b in self._frames]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self._palm_site])
        out.append(("palm", d.site_xpos[self._palm_site].copy(), quat))
        return out
