"""Per-env domain randomization, drawn at every episode reset from the env's own seed stream.

Randomization is a training (and robustness-evaluation) setting: the ROS graph runs nominal
physics, and a checkpoint's fingerprint does not hold these fields, so a policy trained with
randomization runs in the nominal graph. What it changes, per env and per episode:

| field | what | nominal |
|---|---|---|
| object_mass_scale | mass and inertia of the three objects, one factor per episode | (1, 1) |
| friction_scale | sliding friction of the object and hand geoms, one factor | (1, 1) |
| finger_kp_scale | finger position-servo stiffness (kp; the servo's bias term with it) | (1, 1) |
| finger_damping_scale | finger servo damping (kv) and finger joint damping | (1, 1) |
| arm_damping_scale | Gen3 joint damping | (1, 1) |
| spawn_xy_range_m | the target object's x/y offset, uniform in +-range (clipped per object to keep it on the table) | 0 |
| spawn_yaw_range_rad | the target object's yaw offset, uniform in +-range | 0 |
| arm_start_noise_rad | each arm joint's start angle + U(0, noise) (the authors' +0.05 U(0, 1)) | 0 |
| observation_noise_std | Gaussian noise on every observation entry, every step | 0 |
| action_noise_std | Gaussian noise on the clipped actions, every step | 0 |
| perception_* | the object pose the policy observes, as a camera's pose estimator gives it (below) | exact |

The perception fields model a camera-based pose estimator (``PerceptionModel``): a per-episode
bias (position std ``perception_position_bias_m`` per axis, rotation std
``perception_rotation_bias_rad`` per axis), per-step noise (``perception_position_noise_m``,
``perception_rotation_noise_rad``), a per-episode latency of 0..``perception_max_latency_steps``
control steps (uniform), and dropouts: each step starts, with probability
``perception_dropout_rate``, a hold of the last estimate for 1..``perception_dropout_max_steps``
steps. Only the actor's observation sees the estimate; every object-derived field of it (the pose,
the pose in the palm frame) is computed from it. ``PERCEPTION`` holds camera-grade values (5 mm /
2 deg bias, 5 mm / 3 deg noise, 0-160 ms at 25 Hz, 2% dropouts of 1-5 steps).

Scale factors are drawn log-uniformly in [low, high] (so x0.5..x2 is symmetric around 1).
Spawn offsets add to the env's Gaussian spawn noise (``object_position_noise_m``); side
objects are moved outwards where the target object would reach into their slot.

Profiles: ``profile: off`` (default: nothing randomized, the env is bit-identical to an env
without this config), ``paper`` (the paper authors' ranges, ``cfg/task/TaskGraspMulti.yaml``
in el-cangrejo/IsaacGymEnvs) and ``robust`` (covers every condition of ``make eval-robust``).
A profile fills every field left at its nominal value; fields set explicitly to another value win.
So a field cannot be turned back to nominal under a profile (``profile: robust,
observation_noise_std: 0`` still gets the profile's 0.002): list the fields you want under
``profile: custom`` instead. (Merging configs with ``tog_sim.config.override`` relies on this:
a resolved config's nominal fields must not block a new profile.)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from . import constants as C
from .objects import OBJECT_NAMES

ScaleRange = tuple[float, float]

_NOMINAL: dict[str, object] = {}  # filled below from the dataclass defaults

PROFILES: dict[str, dict[str, object]] = {
    "off": {},
    "paper": {
        "object_mass_scale": (0.5, 2.0),
        "friction_scale": (0.2, 1.2),
        "finger_kp_scale": (0.75, 1.5),
        "finger_damping_scale": (0.3, 3.0),
        "arm_damping_scale": (0.3, 3.0),
        "spawn_xy_range_m": 0.125,
        "spawn_yaw_range_rad": 0.2,
        "arm_start_noise_rad": 0.05,
        "observation_noise_std": 0.002,
        "action_noise_std": 0.05,
    },
    "robust": {
        "object_mass_scale": (0.6, 1.7),
        "friction_scale": (0.5, 1.5),
        "finger_kp_scale": (0.75, 1.5),
        "finger_damping_scale": (0.5, 2.0),
        "arm_damping_scale": (0.3, 3.0),
        "spawn_xy_range_m": 0.13,
        "spawn_yaw_range_rad": 0.22,
        "arm_start_noise_rad": 0.05,
        "observation_noise_std": 0.002,
        "action_noise_std": 0.05,
    },
}
PERCEPTION: dict[str, object] = {
    "perception_position_bias_m": 0.005,
    "perception_rotation_bias_rad": math.radians(2.0),
    "perception_position_noise_m": 0.005,
    "perception_rotation_noise_rad": math.radians(3.0),
    "perception_max_latency_steps": 4,
    "perception_dropout_rate": 0.02,
    "perception_dropout_max_steps": 5,
}
"""A camera-grade pose estimate (the ``perception`` robustness condition and the
``robust_perception`` profile)."""
PROFILES["robust_perception"] = {**PROFILES["robust"], **PERCEPTION}
"""Named ranges. ``robust`` is wider than every ``make eval-robust`` condition (mass x0.7-x1.5,
friction x0.6-x1.4, spawn +-12.5 cm / +-0.2 rad, the authors' noise); ``paper``'s friction
range (x0.2-x1.2) does not reach x1.4."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-env domain randomization ranges (see the module docstring); defaults = nominal."""

    profile: Literal["off", "paper", "robust", "robust_perception", "custom"] = "off"
    """Named ranges filling every field left nominal: off, paper (the authors'), robust (covers
    make eval-robust), custom (only the fields given)."""
    object_mass_scale: ScaleRange = (1.0, 1.0)
    """Factor on the objects' masses and inertias, log-uniform in [low, high]."""
    friction_scale: ScaleRange = (1.0, 1.0)
    """Factor on the sliding friction of object and hand geoms, log-uniform."""
    finger_kp_scale: ScaleRange = (1.0, 1.0)
    """Factor on the finger servos' stiffness, log-uniform."""
    finger_damping_scale: ScaleRange = (1.0, 1.0)
    """Factor on the finger servos' and finger joints' damping, log-uniform."""
    arm_damping_scale: ScaleRange = (1.0, 1.0)
    """Factor on the Gen3 joints' damping, log-uniform."""
    spawn_xy_range_m: float = 0.0
    """Target object x and y offset, uniform in +-range (m); clipped per object to stay on the table."""
    spawn_yaw_range_rad: float = 0.0
    """Target object yaw offset, uniform in +-range (rad)."""
    arm_start_noise_rad: float = 0.0
    """Each arm joint starts at its home angle + U(0, noise) (rad)."""
    observation_noise_std: float = 0.0
    """Std of Gaussian noise on every observation entry (training observation only)."""
    action_noise_std: float = 0.0
    """Std of Gaussian noise on the clipped actions, before they are applied."""
    perception_position_bias_m: float = 0.0
    """Std (m, per axis) of the observed object position's per-episode bias."""
    perception_rotation_bias_rad: float = 0.0
    """Std (rad, per axis of a rotation vector) of the observed object orientation's per-episode bias."""
    perception_position_noise_m: float = 0.0
    """Std (m, per axis) of the observed object position's per-step noise."""
    perception_rotation_noise_rad: float = 0.0
    """Std (rad, per axis of a rotation vector) of the observed object orientation's per-step noise."""
    perception_max_latency_steps: int = 0
    """The observed object pose is 0..this many control steps old, drawn once per episode."""
    perception_dropout_rate: float = 0.0
    """Probability that a step starts a dropout (the last estimate held)."""
    perception_dropout_max_steps: int = 0
    """A dropout holds the last estimate for 1..this many steps."""

    def __post_init__(self) -> None:
        if self.profile not in PROFILES and self.profile != "custom":
            raise ValueError(f"unknown randomization profile {self.profile!r}; valid: {', '.join(PROFILES)}, custom")
        for name, value in PROFILES.get(self.profile, {}).items():
            if getattr(self, name) == _NOMINAL.get(name, getattr(self, name)):
                object.__setattr__(self, name, value)
        for name in ("object_mass_scale", "friction_scale", "finger_kp_scale", "finger_damping_scale",
                     "arm_damping_scale"):
            low, high = getattr(self, name)
            if not 0.0 < low <= high:
                raise ValueError(f"{name} must satisfy 0 < low <= high, got {(low, high)}")
        for name in ("spawn_xy_range_m", "spawn_yaw_range_rad", "arm_start_noise_rad", "observation_noise_std",
                     "action_noise_std", "perception_position_bias_m", "perception_rotation_bias_rad",
                     "perception_position_noise_m", "perception_rotation_noise_rad"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("perception_max_latency_steps", "perception_dropout_max_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")
        if not 0.0 <= self.perception_dropout_rate <= 1.0:
            raise ValueError(f"perception_dropout_rate must be in [0, 1], got {self.perception_dropout_rate}")
        if self.perception_dropout_rate > 0 and self.perception_dropout_max_steps < 1:
            raise ValueError("perception_dropout_rate > 0 needs perception_dropout_max_steps >= 1")

    @property
    def physics_randomized(self) -> bool:
        """Any model parameter varies per env (then every env gets its own MjModel copy)."""
        return any(getattr(self, n) != (1.0, 1.0) for n in
                   ("object_mass_scale", "friction_scale", "finger_kp_scale", "finger_damping_scale",
                    "arm_damping_scale"))

    @property
    def perception_enabled(self) -> bool:
        """The observed object pose differs from the true one (``PerceptionModel``)."""
        return any(getattr(self, n) != _NOMINAL[n] for n in PERCEPTION)

    @property
    def enabled(self) -> bool:
        """Anything at all is randomized."""
        return any(getattr(self, f.name) != _NOMINAL[f.name] for f in dataclasses.fields(self)
                   if f.name != "profile")


_NOMINAL.update({f.name: f.default for f in dataclasses.fields(RandomizationConfig)})


@dataclass(frozen=True)
class PhysicsDraw:
    """One episode's drawn physics factors (1 = nominal)."""

    object_mass_scale: float = 1.0
    friction_scale: float = 1.0
    finger_kp_scale: float = 1.0
    finger_damping_scale: float = 1.0
    arm_damping_scale: float = 1.0

    def as_array(self) -> np.ndarray:
        """(5,) in field order (for privileged inputs and logs)."""
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)])


def _log_uniform(rng: np.random.Generator, bounds: ScaleRange) -> float:
    low, high = bounds
    if low == high:
        return float(low)
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def draw_physics(config: RandomizationConfig, rng: np.random.Generator) -> PhysicsDraw:
    """Draw one episode's physics factors (always five draws, in field order)."""
    return PhysicsDraw(*(_log_uniform(rng, getattr(config, f.name)) for f in dataclasses.fields(PhysicsDraw)))


class ModelRandomizer:
    """Writes a PhysicsDraw into a per-env MjModel copy, from the nominal model's values."""

    def __init__(self, nominal: mujoco.MjModel):
        m = nominal
        self._nominal = nominal
        object_bodies = [m.body(o).id for o in OBJECT_NAMES]
        self._object_bodies = np.array(object_bodies)
        hand_root = m.body(C.HAND_FOREARM_BODY).id
        in_hand = np.array([_descends_from(m, b, hand_root) for b in range(m.nbody)])
        geom_body = m.geom_bodyid
        self._friction_geoms = np.flatnonzero(np.isin(geom_body, object_bodies) | in_hand[geom_body])
        self._finger_act = np.array([m.actuator(n).id for n in C.FINGER_ACTUATOR_NAMES])
        self._finger_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in C.FINGER_JOINT_NAMES])
        self._arm_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in C.ARM_JOINT_NAMES])

    def apply(self, model: mujoco.MjModel, draw: PhysicsDraw) -> None:
        """Set ``model``'s randomized parameters to nominal x the draw's factors."""
        nom = self._nominal
        b = self._object_bodies
        model.body_mass[b] = nom.body_mass[b] * draw.object_mass_scale
        model.body_inertia[b] = nom.body_inertia[b] * draw.object_mass_scale
        g = self._friction_geoms
        model.geom_friction[g, 0] = nom.geom_friction[g, 0] * draw.friction_scale
        a = self._finger_act
        # Position servo: force = kp (ctrl - q) - kv qdot: gainprm[0] = kp, biasprm[1] = -kp, biasprm[2] = -kv.
        model.actuator_gainprm[a, 0] = nom.actuator_gainprm[a, 0] * draw.finger_kp_scale
        model.actuator_biasprm[a, 1] = nom.actuator_biasprm[a, 1] * draw.finger_kp_scale
        model.actuator_biasprm[a, 2] = nom.actuator_biasprm[a, 2] * draw.finger_damping_scale
        model.dof_damping[self._finger_dof] = nom.dof_damping[self._finger_dof] * draw.finger_damping_scale
        model.dof_damping[self._arm_dof] = nom.dof_damping[self._arm_dof] * draw.arm_damping_scale


def _descends_from(m: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(m.body_parentid[body])
    return body == root


def footprint_radius_m(object_name: str) -> float:
    """Radius (m) of a disc around the object-frame origin that covers the object's footprint."""
    from .objects import OBJECTS

    radius = 0.0
    for p in OBJECTS[object_name].primitives:
        reach = float(np.linalg.norm(p.pos[:2])) + float(np.linalg.norm(np.asarray(p.size)))
        radius = max(radius, reach)
    return radius


def spawn_offset_limit_m(object_name: str, slot_xy: tuple[float, float], table_center_xy: tuple[float, float],
                         table_half_size: tuple[float, float]) -> np.ndarray:
    """(2,) largest |x|, |y| offsets (m) from ``slot_xy`` that keep the object's footprint on the table."""
    r = footprint_radius_m(object_name)
    out = []
    for k in range(2):
        lo = table_center_xy[k] - table_half_size[k] + r
        hi = table_center_xy[k] + table_half_size[k] - r
        out.append(max(0.0, min(slot_xy[k] - lo, hi - slot_xy[k])))
    return np.array(out)


def rotvec_quat(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) w-first of rotation vectors (N, 3) (rad)."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-12), 0.5)
    return np.concatenate([np.cos(half), rotvec * scale], axis=-1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a * b of quaternion rows (N, 4), w-first."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


class PerceptionModel:
    """The object pose a camera-based estimator reports, for N envs (the ``perception_*`` fields).

    Each episode's draws (bias, latency, per-step noise, dropout holds) are made at its reset from
    the generator it is given, ``episode_steps + 1`` steps ahead, so a step costs array indexing only.
    ``observe`` is called once per control step with the true poses and returns the estimates.
    """

    def __init__(self, config: RandomizationConfig, num_envs: int, episode_steps: int):
        self.config = c = config
        n, self._steps = num_envs, episode_steps + 1
        self._depth = c.perception_max_latency_steps + 1
        self._history = np.zeros((n, self._depth, 7))  # true poses of the last steps (ring)
        self._t = np.zeros(n, dtype=int)  # observations made this episode
        self._fresh = np.ones(n, dtype=bool)  # reset since the last observation: fill the history
        self._latency = np.zeros(n, dtype=int)
        self._bias_pos = np.zeros((n, 3))
        self._bias_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self._noise_pos = np.zeros((n, self._steps, 3))
        self._noise_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, self._steps, 1))
        self._held = np.zeros((n, self._steps), dtype=bool)
        self._estimate = np.zeros((n, 7))

    def reset_env(self, i: int, rng: np.random.Generator) -> None:
        """Draw env i's episode (a fixed number of draws in a fixed order)."""
        c, steps = self.config, self._steps
        self._latency[i] = rng.integers(0, c.perception_max_latency_steps + 1)
        self._bias_pos[i] = rng.normal(0.0, 1.0, 3) * c.perception_position_bias_m
        self._bias_quat[i] = rotvec_quat(rng.normal(0.0, 1.0, (1, 3)) * c.perception_rotation_bias_rad)[0]
        self._noise_pos[i] = rng.normal(0.0, 1.0, (steps, 3)) * c.perception_position_noise_m
        self._noise_quat[i] = rotvec_quat(rng.normal(0.0, 1.0, (steps, 3)) * c.perception_rotation_noise_rad)
        starts = rng.random(steps) < c.perception_dropout_rate
        lengths = rng.integers(1, max(c.perception_dropout_max_steps, 1) + 1, steps)
        held = np.zeros(steps, dtype=bool)
        t = 1  # the episode's first observation has no estimate to hold
        while t < steps:
            if starts[t]:
                held[t:t + lengths[t]] = True
                t += int(lengths[t])
            else:
                t += 1
        self._held[i] = held
        self._t[i] = 0
        self._fresh[i] = True

    _STATE = ("_history", "_t", "_fresh", "_latency", "_bias_pos", "_bias_quat", "_noise_pos", "_noise_quat",
              "_held", "_estimate")

    def state_dict(self) -> dict[str, np.ndarray]:
        """Every array of the model's state (exact resume)."""
        return {k.lstrip("_"): getattr(self, k).copy() for k in self._STATE}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` (same envs, episode length and config); ValueError if it does not fit."""
        for k in self._STATE:
            key = k.lstrip("_")
            if key not in state or np.shape(state[key]) != getattr(self, k).shape:
                raise ValueError(f"perception state lacks {key!r} or has another shape: resume with the run's config")
            getattr(self, k)[...] = state[key]

    def observe(self, object_pos: np.ndarray, object_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimates (N, 3) positions and (N, 4) unit quaternions (w >= 0) of the true poses now."""
        n = object_pos.shape[0]
        rows = np.arange(n)
        pose = np.concatenate([object_pos, object_quat], axis=1)
        fresh = self._fresh
        if fresh.any():
            self._history[fresh] = pose[fresh, None, :]
            self._fresh[:] = False
        t = np.minimum(self._t, self._steps - 1)
        self._history[rows, self._t % self._depth] = pose
        seen = self._history[rows, (self._t - np.minimum(self._latency, self._t)) % self._depth]
        pos = seen[:, :3] + self._bias_pos + self._noise_pos[rows, t]
        quat = quat_mul(self._noise_quat[rows, t], quat_mul(self._bias_quat, seen[:, 3:]))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        quat = np.where(quat[:, :1] < 0, -quat, quat)
        estimate = np.concatenate([pos, quat], axis=1)
        held = self._held[rows, t]
        estimate[held] = self._estimate[held]
        self._estimate = estimate
        self._t += 1
        return estimate[:, :3].copy(), estimate[:, 3:].copy()
