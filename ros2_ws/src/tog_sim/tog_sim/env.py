"""The batched grasp env: N MuJoCo envs stepped on worker threads, the paper's reward.

    env = BatchedGraspEnv(EnvConfig(), num_envs=256)
    obs = env.reset(np.arange(256))                      # (N, obs_dim) float32
    obs, reward, reward_terms, done, info = env.step(actions)   # actions (N, action_dim) in [-1, 1]

Per env: one target object (of the three on the table) and one intent (use / handoff). The
target object goes to the centre slot with Gaussian position and yaw noise; the other two
objects rest in the side slots.

Control (``control_hz``, default 25 Hz): each step, the arm action is a displacement of the
palm frame (PALM_SITE) relative to its current pose: position ``a[0:3] *
action_position_scale_m`` (m) and axis-angle ``a[3:6] * action_rotation_scale_rad`` (rad),
both in the base frame, with no memory between steps. The OSC turns it into arm torques once
per control step, held over the physics substeps. The hand action (``action_layout``):
``joint`` mode maps a[6:22] linearly onto the 16 finger joint ranges; ``pca`` / ``vae`` map
a[6:6+k] onto the decoder's latent box and decode to finger joint targets. The three wrist
joints are held at 0 rad by position servos.

Episodes end at ``episode_s`` (time_limit) or when the physics diverges (non-finite state or
a MuJoCo instability warning, penetration beyond ``divergence_penetration_m``, joint speed
beyond ``divergence_qvel``);
done envs are reset inside ``step`` and the returned obs is the first of the new episode,
while ``info`` describes the finished one. Success: the target object raised at least
``lift_threshold_m`` above its resting height while touching the hand, over the whole last
``success_hold_s`` of the episode.

Determinism: env i's randomness comes only from ``np.random.default_rng(seeds[i])`` given to
``reset``; each new episode draws its seed from that stream, so env i of a batch behaves
exactly like a single env reset with the same seed.
"""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
import yaml

from . import commands
from . import constants as C
from .config import resolve_resource
from .decoders import (
    FINGER_LOWER_RAD,
    FINGER_UPPER_RAD,
    OPEN_HAND_RAD,
    LinearStandInDecoder,
    check_decoder,
    finger_targets_from_latent,
)
from .objects import OBJECT_NAMES, OBJECTS, get_object
from .observation import build_observation, observation_layout, quat_to_matrix_batch, target_world
from .osc import OperationalSpaceController, OSCBuffers, OSCConfig
from .rewards import RewardScales, compute_reward, is_lifted
from .scene import OBJECT_SLOTS_XY_M, PhysicsConfig, build_model, object_spawn_height_m

_INSTABILITY_WARNINGS = np.array(
    [int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL), int(mujoco.mjtWarning.mjWARN_BADQACC)]
)

_CHUNKS_PER_THREAD = 4

OBJECT_NOMINAL_YAW_RAD: dict[str, float] = {"hammer": -math.pi / 4, "flashlight": 0.0, "light_bulb": 0.0}
"""Spawn yaw (rad, about world z) before noise. The hammer lies diagonally so that both its
handle (long axis +y) and its head (long axis +x) can be grasped palm-down without a 90 deg
turn of the whole arm."""


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of the batched grasp env (defaults chosen by measurement, see issue 3)."""

    control_hz: float = 25.0
    """Policy / OSC rate (Hz, at most 60); the physics substeps = 1 / (control_hz * timestep_s)."""
    episode_s: float = 5.0
    """Episode length in simulated seconds (the paper authors: 5 s)."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """MuJoCo solver settings and hand servo gains."""
    osc: OSCConfig = field(default_factory=OSCConfig)
    """Operational space controller gains."""
    reward: RewardScales = field(default_factory=RewardScales)
    """Reward term weights."""
    hand_action_mode: Literal["joint", "pca", "vae"] = "joint"
    """Hand action space: 16 finger joint targets, or a synergy latent decoded by a decoder."""
    stand_in_latent_dim: int = 2
    """Latent size of LinearStandInDecoder, used when mode is pca/vae and no decoder is given."""
    action_position_scale_m: float = 0.05
    """Palm position displacement for an action of 1 (m per control step)."""
    action_rotation_scale_rad: float = 0.25
    """Palm rotation displacement for an action of 1 (rad per control step)."""
    object_position_noise_m: float = 0.02
    """Std of the Gaussian noise added to the target object's spawn x and y (m)."""
    object_yaw_noise_rad: float = 0.3
    """Std of the Gaussian noise added to the target object's spawn yaw (rad)."""
    observation_noise_std: float = 0.0
    """Std of Gaussian noise added to every observation entry (0 = off)."""
    action_noise_std: float = 0.0
    """Std of Gaussian noise added to the (clipped) actions (0 = off)."""
    observe_object_category: bool = True
    """Include the object one-hot in the observation (the paper's ablation removes it)."""
    observe_intent_target: bool = True
    """Include the intent's grasp target point (target_pos, target_rel_palm) in the observation.
    The paper's policy does not observe it; without it, only the category and the intent tell the
    policy where to grasp (the ablation arm vae_d2_no_category_no_target). A checkpoint's
    fingerprint holds it through its observation layout."""
    targets_path: str = ""
    """Grasp targets file (JSON/YAML: {object: {intent: [x, y, z]}}, object frame, m), a path or
    package://<package>/<path> (e.g. package://tog_synergy/artifacts/targets.json, the synergy
    pipeline's k-means targets); "" = the geometric placeholder targets of tog_sim.objects."""
    lift_threshold_m: float = 0.245
    """Lift above the resting height that counts as lifted (m; authors: z > 0.45 from 0.205)."""
    success_hold_s: float = 0.5
    """The object must stay lifted over this final stretch of the episode (s)."""
    divergence_penetration_m: float = 0.02
    """A contact deeper than this marks the env diverged (m)."""
    divergence_qvel: float = 100.0
    """A joint speed above this marks the env diverged (rad/s or m/s)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.control_hz <= 60.0:
            raise ValueError(f"control_hz must be in (0, 60], got {self.control_hz}")
        ratio = 1.0 / (self.control_hz * self.physics.timestep_s)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"1 / (control_hz * timestep_s) = {ratio:.4f} must be a whole number of substeps; "
                f"pick e.g. control_hz {1.0 / (10 * self.physics.timestep_s):g} for 10 substeps"
            )
        if self.episode_s * self.control_hz < 1:
            raise ValueError("episode_s must cover at least one control step")
        if self.stand_in_latent_dim < 1:
            raise ValueError("stand_in_latent_dim must be >= 1")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(1.0 / (self.control_hz * self.physics.timestep_s)))

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_s * self.control_hz))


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


class BatchedGraspEnv:
    """N grasp envs on ``num_threads`` worker threads (see the module docstring)."""

    def __init__(self, config: EnvConfig, num_envs: int, decoder=None, num_threads: int = 2,
                 auto_reset: bool = True):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if num_threads < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads}")
        self.config = config
        self.num_envs = num_envs
        self.auto_reset = auto_reset
        """Reset done envs inside step (training); False leaves them at their final state (the graph)."""
        self.model = build_model(config.physics)
        m = self.model
        self.datas = [mujoco.MjData(m) for _ in range(num_envs)]
        self._targets = load_targets(config.targets_path)

        if config.hand_action_mode == "joint":
            self.decoder = None
            hand_dim, hand_name = len(C.FINGER_JOINT_NAMES), "finger_joint_targets"
        else:
            self.decoder = decoder if decoder is not None else LinearStandInDecoder(config.stand_in_latent_dim)
            check_decoder(self.decoder)
            hand_dim, hand_name = int(self.decoder.latent_dim), "synergy_latent"
        self.action_layout = [
            ("palm_displacement_position", slice(0, 3)),
            ("palm_displacement_rotation", slice(3, 6)),
            (hand_name, slice(6, 6 + hand_dim)),
        ]
        self.action_dim = 6 + hand_dim
        self.observation_layout = observation_layout(config.observe_object_category, config.observe_intent_target)
        self.obs_dim = self.observation_layout[-1][1].stop

        # Indices, looked up by name.
        jid = {n: m.joint(n).id for n in C.ALL_JOINT_NAMES}
        self._arm_q = np.array([m.jnt_qposadr[jid[n]] for n in C.ARM_JOINT_NAMES])
        self._arm_v = np.array([m.jnt_dofadr[jid[n]] for n in C.ARM_JOINT_NAMES])
        self._finger_q = np.array([m.jnt_qposadr[jid[n]] for n in C.FINGER_JOINT_NAMES])
        self._wrist_q = np.array([m.jnt_qposadr[jid[n]] for n in C.WRIST_JOINT_NAMES])
        self._obj_q = np.array([m.jnt_qposadr[m.joint(f"{o}_free").id] for o in OBJECT_NAMES])
        self._obj_v = np.array([m.jnt_dofadr[m.joint(f"{o}_free").id] for o in OBJECT_NAMES])
        self._arm_act = np.array([m.actuator(n).id for n in C.ARM_ACTUATOR_NAMES])
        self._wrist_act = np.array([m.actuator(n).id for n in C.WRIST_ACTUATOR_NAMES])
        self._finger_act = np.array([m.actuator(n).id for n in C.FINGER_ACTUATOR_NAMES])
        self._palm_pos_s = self._sensor_slice(C.PALM_POS_SENSOR)
        self._palm_quat_s = self._sensor_slice(C.PALM_QUAT_SENSOR)
        grasp_tips = [C.FINGERS.index(f) for f in C.GRASP_POINT_FINGERS]
        self._tip_adr = np.array(
            [m.sensor(C.FINGERTIP_POS_SENSORS[k]).adr[0] + np.arange(3) for k in grasp_tips]
        )  # (3 fingertips, 3)
        self._touch_adr = np.array(
            [m.sensor(f"{o}{C.OBJECT_TOUCH_SENSOR_SUFFIX}").adr[0] for o in OBJECT_NAMES]
        )
        self._deepest_adr = int(m.sensor(C.DEEPEST_CONTACT_SENSOR).adr[0])
        self._rest_z = np.array([object_spawn_height_m(OBJECTS[o]) for o in OBJECT_NAMES])

        self._osc = OperationalSpaceController(m, config.osc)
        self._osc_buf = OSCBuffers(num_envs)
        self._substeps = config.substeps
        self._hold_steps = max(1, int(math.ceil(config.success_hold_s * config.control_hz - 1e-9)))

        n = num_envs
        self._qpos = np.zeros((n, m.nq))
        self._qvel = np.zeros((n, m.nv))
        self._sens = np.zeros((n, m.nsensordata))
        self._physics_warning = np.zeros(n, dtype=bool)
        self._ctrl = np.zeros((n, m.nu))
        self.object_index = np.zeros(n, dtype=int)
        self.intent_index = np.zeros(n, dtype=int)
        self.episode_step = np.zeros(n, dtype=int)
        self.episode_id = np.zeros(n, dtype=int)
        self._lift_streak = np.zeros(n, dtype=int)
        self._fixed_object = [None] * n
        self._fixed_intent = [None] * n
        self._rngs = [np.random.default_rng(0) for _ in range(n)]
        self._episode_seed = np.zeros(n, dtype=np.int64)

        self._num_threads = min(num_threads, num_envs)
        # More chunks than threads, handed out as threads free up: envs that are grasping cost
        # more than envs in free motion, so equal static halves would leave a core idle.
        num_chunks = 1 if self._num_threads == 1 else min(n, self._num_threads * _CHUNKS_PER_THREAD)
        chunks = np.array_split(np.arange(n), num_chunks)
        self._chunks = [(c, self._osc.copy_for_thread()) for c in chunks if len(c)]
        self._pool = ThreadPoolExecutor(self._num_threads) if self._num_threads > 1 else None
        self._has_reset = False

    # ------------------------------------------------------------------ public API

    def reset(
        self, seeds: np.ndarray, objects: list[str] | None = None, intents: list[str] | None = None
    ) -> np.ndarray:
        """Reset every env; env i is seeded by seeds[i]. Returns obs (N, obs_dim) float32.

        ``objects`` / ``intents`` (length N) pin env i's target object / intent for all its
        episodes; None draws them at random each episode. Unknown names raise ValueError
        listing the valid ones.
        """
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.shape[0] != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {seeds.shape[0]}")
        for name, values in (("objects", objects), ("intents", intents)):
            if values is not None and len(values) != self.num_envs:
                raise ValueError(f"{name} must have {self.num_envs} entries, got {len(values)}")
        self._fixed_object = [None] * self.num_envs if objects is None else [
            OBJECT_NAMES.index(get_object(o).name) for o in objects
        ]
        self._fixed_intent = [None] * self.num_envs if intents is None else [C.intent_index(i) for i in intents]
        for i in range(self.num_envs):
            self._rngs[i] = np.random.default_rng(int(seeds[i]))
            self.episode_id[i] = -1
            self._reset_env(i)
        self._has_reset = True
        return self._observe()

    def step(self, actions: np.ndarray):
        """Advance every env by one control step; see the module docstring.

        Returns obs (N, obs_dim) float32, reward (N,), reward_terms {name: (N,)} (weighted,
        summing to reward), done (N,) bool, info {name: (N, ...)}.
        """
        if not self._has_reset:
            raise RuntimeError("call reset(seeds) before step()")
        actions, invalid, clipped = self._sanitize(actions)
        displacement, hand = self.action_commands(actions)
        # The displacement and latent go through the graph's wire format (twist, float32), so the
        # ROS graph, which carries them as messages, applies bit-identical commands.
        wire = commands.wire_displacement(displacement, 1.0 / self.config.control_hz)
        torques = self._osc.torques(self._osc_buf, wire)
        return self.step_commands(torques, self.finger_targets_from_hand(hand), invalid, clipped)

    def action_commands(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split clipped actions (N, action_dim) into the commands the graph carries.

        Returns the palm displacement (N, 6) [m, axis-angle rad] and the hand command: the
        synergy latent (N, latent_dim) in pca/vae mode, finger joint targets (N, 16) in joint mode.
        """
        cfg = self.config
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        displacement = np.concatenate(
            [a[:, 0:3] * cfg.action_position_scale_m, a[:, 3:6] * cfg.action_rotation_scale_rad], axis=1
        )
        unit = (a[:, 6:] + 1.0) / 2.0
        if self.decoder is None:
            return displacement, FINGER_LOWER_RAD + unit * (FINGER_UPPER_RAD - FINGER_LOWER_RAD)
        low, high = np.asarray(self.decoder.latent_low), np.asarray(self.decoder.latent_high)
        return displacement, low + unit * (high - low)

    def finger_targets_from_hand(self, hand: np.ndarray) -> np.ndarray:
        """Finger joint targets (N, 16) rad from ``action_commands``' hand command.

        Synergy modes round the latent to float32 (the SynergyCommand wire type) and decode with
        ``decoders.finger_targets_from_latent``, the function the decoder node uses.
        """
        if self.decoder is None:
            return np.clip(np.asarray(hand, dtype=float), FINGER_LOWER_RAD, FINGER_UPPER_RAD)
        return finger_targets_from_latent(self.decoder, np.asarray(hand).astype(np.float32))

    def step_commands(self, arm_torques: np.ndarray, finger_targets: np.ndarray,
                      invalid: np.ndarray | None = None, clipped: np.ndarray | None = None):
        """Advance every env by one control step under explicit commands: arm torques (N, 7) N m
        (held over the substeps) and finger joint targets (N, 16) rad. Returns as ``step``.

        This is the whole of ``step`` after the action mapping; the ROS sim node calls it with
        the commands it received.
        """
        if not self._has_reset:
            raise RuntimeError("call reset(seeds) before step_commands()")
        cfg = self.config
        zeros = np.zeros(self.num_envs, dtype=int)
        invalid = zeros if invalid is None else invalid
        clipped = zeros if clipped is None else clipped
        self._ctrl[:, self._arm_act] = arm_torques
        self._ctrl[:, self._wrist_act] = 0.0
        self._ctrl[:, self._finger_act] = finger_targets
        self._parallel(self._advance_chunk)
        self.episode_step += 1

        s = self._derive()
        self._touching = self._sens[np.arange(self.num_envs), self._touch_adr[self.object_index]] > 0
        self._penetration = np.maximum(0.0, -self._sens[:, self._deepest_adr])
        diverged = (
            self._physics_warning
            | ~np.isfinite(self._qpos).all(axis=1)
            | ~np.isfinite(self._qvel).all(axis=1)
            | (self._penetration > cfg.divergence_penetration_m)
            | (np.abs(np.nan_to_num(self._qvel, nan=np.inf)).max(axis=1) > cfg.divergence_qvel)
        )
        lifted_now = is_lifted(s["lift_height_m"], self._touching, cfg.lift_threshold_m) & ~diverged
        self._lift_streak = np.where(lifted_now, self._lift_streak + 1, 0)
        reward, terms = compute_reward(
            cfg.reward, s["tips"], s["palm_pos"], s["palm_normal"], s["target"], s["lift_height_m"], lifted_now,
            self._touching,
        )
        reward = np.where(diverged, 0.0, np.nan_to_num(reward))
        terms = {k: np.where(diverged, 0.0, np.nan_to_num(v)) for k, v in terms.items()}
        time_limit = (self.episode_step >= cfg.episode_steps) & ~diverged
        done = time_limit | diverged
        success = time_limit & (self._lift_streak >= self._hold_steps)

        grasp_point = s["tips"].mean(axis=1)
        rot = quat_to_matrix_batch(np.nan_to_num(s["object_quat"], nan=1.0))
        grasp_obj = np.einsum("nji,nj->ni", rot, grasp_point - s["object_pos"])
        dist_to_targets = np.linalg.norm(grasp_obj[:, None, :] - self._targets[self.object_index], axis=-1)
        info = {
            "success": success,
            "lifted": lifted_now,
            "time_limit": time_limit,
            "diverged": diverged,
            "episode_id": self.episode_id.copy(),
            "episode_seed": self._episode_seed.copy(),
            "episode_step": self.episode_step.copy(),
            "object_index": self.object_index.copy(),
            "intent_index": self.intent_index.copy(),
            "grasp_point_obj": np.nan_to_num(grasp_obj),
            "dist_to_targets": np.nan_to_num(dist_to_targets, nan=np.inf),
            "lift_height_m": np.nan_to_num(s["lift_height_m"]),
            "touching": self._touching.copy(),
            "penetration_m": np.nan_to_num(self._penetration, nan=np.inf),
            "finger_qpos": np.nan_to_num(self._qpos[:, self._finger_q]),
            "invalid_actions": invalid,
            "clipped_actions": clipped,
        }
        if self.auto_reset:
            for i in np.flatnonzero(done):
                self._reset_env(int(i))
        return self._observe(), reward, terms, done, info

    def intent_target_in_object(self, object_index: np.ndarray | None = None,
                                intent_index: np.ndarray | None = None) -> np.ndarray:
        """The commanded intent's grasp target (N, 3) in each env's object frame (m), or for the
        given object and intent indices: privileged, for the scripted demonstrator when the
        policy does not observe the target."""
        objects = self.object_index if object_index is None else np.asarray(object_index)
        intents = self.intent_index if intent_index is None else np.asarray(intent_index)
        return self._targets[objects, intents]

    def hand_targets(self, hand_actions: np.ndarray) -> np.ndarray:
        """Finger joint targets (N, 16) in rad for hand actions in [-1, 1] (per the hand mode)."""
        n = np.asarray(hand_actions).shape[0]
        actions = np.concatenate([np.zeros((n, 6)), np.asarray(hand_actions, dtype=float)], axis=1)
        return self.finger_targets_from_hand(self.action_commands(actions)[1])

    def current_finger_targets(self, i: int) -> np.ndarray:
        """The finger joint targets (16,) rad env i's servos hold now."""
        return self._ctrl[i, self._finger_act].copy()

    def measure(self) -> dict[str, np.ndarray]:
        """Lift height (N,) m and grasp-point distances to the (use, handoff) targets (N, 2) m, now."""
        s = self._derive()
        rot = quat_to_matrix_batch(np.nan_to_num(s["object_quat"], nan=1.0))
        grasp_obj = np.einsum("nji,nj->ni", rot, s["tips"].mean(axis=1) - s["object_pos"])
        dist = np.linalg.norm(grasp_obj[:, None, :] - self._targets[self.object_index], axis=-1)
        return {"lift_height_m": s["lift_height_m"], "dist_to_targets": dist, "grasp_point_obj": grasp_obj}

    def load_state(self, i: int, joint_positions: dict, joint_velocities: dict, object_poses,
                   object_index: int, intent_index: int) -> np.ndarray:
        """Put env i into a state decoded from messages and return its observation (obs_dim,).

        ``joint_positions`` / ``joint_velocities``: joint name -> value (rad, rad/s) for the robot's
        joints; ``object_poses``: per object in OBJECT_NAMES order, (position (3,) m, quaternion
        w-x-y-z). The observation then comes out of the env's own code path (forward kinematics,
        sensors, ``build_observation``), so a ROS node sees exactly what the trainer sees.
        Missing joints raise KeyError naming them.
        """
        m, d = self.model, self.datas[i]
        missing = [n for n in C.ALL_JOINT_NAMES if n not in joint_positions or n not in joint_velocities]
        if missing:
            raise KeyError(f"joint state lacks {', '.join(missing[:4])}{'...' if len(missing) > 4 else ''}")
        for name in C.ALL_JOINT_NAMES:
            j = m.joint(name).id
            d.qpos[m.jnt_qposadr[j]] = joint_positions[name]
            d.qvel[m.jnt_dofadr[j]] = joint_velocities[name]
        for k, (pos, quat) in enumerate(object_poses):
            a = self._obj_q[k]
            d.qpos[a:a + 3] = pos
            d.qpos[a + 3:a + 7] = quat
            d.qvel[self._obj_v[k]:self._obj_v[k] + 6] = 0.0
        mujoco.mj_forward(m, d)
        self.object_index[i] = object_index
        self.intent_index[i] = intent_index
        self._read_state(i, d, self._osc)
        return self._observe()[i]

    def close(self) -> None:
        """Stop the worker threads."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # ------------------------------------------------------------------ internals

    def _sensor_slice(self, name: str) -> slice:
        s = self.model.sensor(name)
        return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

    def _sanitize(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clip actions to [-1, 1]; non-finite entries become 0. Returns (actions, #invalid, #clipped)."""
        a = np.asarray(actions, dtype=float)
        if a.shape != (self.num_envs, self.action_dim):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.action_dim}), got {a.shape}")
        finite = np.isfinite(a)
        invalid = (~finite).sum(axis=1)
        a = np.where(finite, a, 0.0)
        clipped = (np.abs(a) > 1.0).sum(axis=1)
        a = np.clip(a, -1.0, 1.0)
        if self.config.action_noise_std > 0:
            noise = np.stack([r.normal(0.0, self.config.action_noise_std, self.action_dim) for r in self._rngs])
            a = np.clip(a + noise, -1.0, 1.0)
        return a, invalid, clipped

    def _parallel(self, fn) -> None:
        if self._pool is None:
            for rows, ctl in self._chunks:
                fn(rows, ctl)
        else:
            for future in [self._pool.submit(fn, rows, ctl) for rows, ctl in self._chunks]:
                future.result()

    def _advance_chunk(self, rows: np.ndarray, ctl: OperationalSpaceController) -> None:
        """Physics for some envs: mj_step2 + (substeps-1) mj_step + mj_step1 (= substeps mj_step,
        leaving positions and velocities forwarded for the observation and the next OSC)."""
        m, sub = self.model, self._substeps
        for i in rows:
            d = self.datas[i]
            d.ctrl[:] = self._ctrl[i]
            mujoco.mj_step2(m, d)
            if sub > 1:
                mujoco.mj_step(m, d, nstep=sub - 1)
            mujoco.mj_step1(m, d)
            self._read_state(int(i), d, ctl)

    def _read_state(self, i: int, d: mujoco.MjData, ctl: OperationalSpaceController) -> None:
        self._qpos[i] = d.qpos
        self._qvel[i] = d.qvel
        self._sens[i] = d.sensordata
        # MuJoCo resets a data whose state blew up and counts a warning (zeroed by mj_resetData).
        self._physics_warning[i] = d.warning.number[_INSTABILITY_WARNINGS].any()
        ctl.gather(d, i, self._osc_buf)

    def _reset_env(self, i: int) -> None:
        """Start a new episode in env i with a seed drawn from its own stream."""
        cfg = self.config
        self._episode_seed[i] = self._rngs[i].integers(0, 2**62)
        rng = np.random.default_rng(int(self._episode_seed[i]))
        obj = self._fixed_object[i] if self._fixed_object[i] is not None else int(rng.integers(len(OBJECT_NAMES)))
        intent = self._fixed_intent[i] if self._fixed_intent[i] is not None else int(rng.integers(len(C.INTENTS)))
        m, d = self.model, self.datas[i]
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_q] = C.ARM_HOME_QPOS_RAD
        d.qpos[self._wrist_q] = 0.0
        d.qpos[self._finger_q] = OPEN_HAND_RAD
        others = [k for k in range(len(OBJECT_NAMES)) if k != obj]
        for slot, k in enumerate([obj] + others):
            x, y = OBJECT_SLOTS_XY_M[slot]
            yaw = OBJECT_NOMINAL_YAW_RAD[OBJECT_NAMES[k]]
            if slot == 0:
                x, y = (x, y) + rng.normal(0.0, cfg.object_position_noise_m, 2)
                yaw += rng.normal(0.0, cfg.object_yaw_noise_rad)
            a = self._obj_q[k]
            d.qpos[a : a + 3] = (x, y, self._rest_z[k] + 0.001)
            d.qpos[a + 3 : a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        d.ctrl[:] = 0.0
        d.ctrl[self._finger_act] = OPEN_HAND_RAD
        self._ctrl[i] = d.ctrl
        mujoco.mj_forward(m, d)
        self.object_index[i] = obj
        self.intent_index[i] = intent
        self.episode_step[i] = 0
        self.episode_id[i] += 1
        self._lift_streak[i] = 0
        self._read_state(i, d, self._osc)

    def _derive(self) -> dict[str, np.ndarray]:
        """Task quantities of every env from the state buffers."""
        rows = np.arange(self.num_envs)
        q_adr = self._obj_q[self.object_index]
        object_pos = self._qpos[rows[:, None], q_adr[:, None] + np.arange(3)]
        object_quat = self._qpos[rows[:, None], q_adr[:, None] + 3 + np.arange(4)]
        palm_quat = self._sens[:, self._palm_quat_s]
        palm_rot = quat_to_matrix_batch(np.nan_to_num(palm_quat, nan=1.0))
        target = target_world(
            object_pos, np.nan_to_num(object_quat, nan=1.0), self._targets[self.object_index, self.intent_index]
        )
        return {
            "object_pos": object_pos,
            "object_quat": object_quat,
            "palm_pos": self._sens[:, self._palm_pos_s],
            "palm_quat": palm_quat,
            "palm_normal": palm_rot[:, :, 2],
            "tips": self._sens[:, self._tip_adr],
            "target": target,
            "lift_height_m": object_pos[:, 2] - self._rest_z[self.object_index],
        }

    def _observe(self) -> np.ndarray:
        s = self._derive()
        obs = build_observation(
            self._qpos[:, self._arm_q],
            self._qvel[:, self._arm_v],
            self._qpos[:, self._finger_q],
            s["palm_pos"],
            s["palm_quat"],
            s["object_pos"],
            s["object_quat"],
            self._targets[self.object_index, self.intent_index],
            self.object_index,
            self.intent_index,
            self.config.observe_object_category,
            self.config.observe_intent_target,
        )
        if self.config.observation_noise_std > 0:
            obs = obs + np.stack(
                [r.normal(0.0, self.config.observation_noise_std, self.obs_dim) for r in self._rngs]
            ).astype(np.float32)
        return obs

    def __del__(self) -> None:
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown(wait=False)


class GraspEnv:
    """Single-env convenience over BatchedGraspEnv (batch size 1): unbatched arrays and scalars."""

    def __init__(self, config: EnvConfig, decoder=None):
        self.batched = BatchedGraspEnv(config, 1, decoder=decoder, num_threads=1)
        self.observation_layout = self.batched.observation_layout
        self.action_layout = self.batched.action_layout
        self.obs_dim = self.batched.obs_dim
        self.action_dim = self.batched.action_dim

    def reset(self, seed: int, object_name: str | None = None, intent: str | None = None) -> np.ndarray:
        """Reset with ``seed``; optionally pin the object and intent. Returns obs (obs_dim,)."""
        objects = None if object_name is None else [object_name]
        intents = None if intent is None else [intent]
        return self.batched.reset(np.array([seed]), objects, intents)[0]

    def step(self, action: np.ndarray):
        """One control step: obs (obs_dim,), reward float, terms {name: float}, done bool, info."""
        obs, reward, terms, done, info = self.batched.step(np.asarray(action, dtype=float).reshape(1, -1))
        return (
            obs[0],
            float(reward[0]),
            {k: float(v[0]) for k, v in terms.items()},
            bool(done[0]),
            {k: v[0] for k, v in info.items()},
        )
