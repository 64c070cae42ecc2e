"""A scripted grasp (no learning): the sim's acceptance test, usable as a policy.

For each env it reads the palm pose and the intent's target point from the observation and
the target object / intent from the env, and produces env actions:

1. pre-grasp: palm down, the palm's y axis along the grasped part's long axis, fingers
   pointing away from the robot, the grasp centre ``approach_height_m`` above the target;
2. descend onto the target (plus a per-part offset in the palm frame);
3. close the hand (joint mode: a per-part posture, optionally through a hook pre-shape;
   synergy modes: from the latent whose decoded posture is the most open to the latent whose
   decoded posture is nearest the part's joint-mode posture, searched once over a latent grid);
4. lift by ``lift_m`` and hold.

Phase times are in seconds of episode time (the env's ``episode_step`` / control_hz).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import INTENTS
from .decoders import FINGER_LOWER_RAD, FINGER_UPPER_RAD, OPEN_HAND_RAD
from .grasp_geometry import INTENT_PART_AXIS_OBJ, PART_GRASP_OFFSET_M, palm_down_rotation
from .objects import OBJECT_NAMES
from .observation import quat_to_matrix_batch, target_world
from .osc import rotation_error_axis_angle


@dataclass(frozen=True)
class PartGrasp:
    """How the script grasps one object part (offsets in the palm-site frame, metres)."""

    part_axis_obj: tuple[float, float, float]
    """Long axis of the part in the object frame; the palm's y axis is aligned with it."""
    offset_along_fingers_m: float
    """Where the target sits along the palm x axis (fingers) relative to the grasp centre."""
    offset_across_m: float
    """Where the target sits along the palm y axis relative to the grasp centre."""
    height_offset_m: float
    """Grasp centre height above the target while closing (m; negative = lower)."""
    hook_posture_rad: tuple[float, ...]
    """Finger joint targets of the first half of the closing phase (16, rad)."""
    final_posture_rad: tuple[float, ...]
    """Finger joint targets of the second half of the closing phase and the lift (16, rad)."""


def _posture(thumb: tuple[float, float, float, float], finger: tuple[float, float, float]) -> tuple[float, ...]:
    return tuple(thumb) + tuple(finger) * 4


_POWER = _posture((0.785, 0.8, 1.2, 0.4), (1.3, 1.3, 0.9))
_POWER_SOFT = _posture((0.785, 0.55, 0.9, 0.3), (1.0, 1.1, 0.7))
_HOOK = _posture((0.785, 0.0, 0.5, 0.2), (0.0, 1.57, 0.5))
_HOOKED = _posture((0.785, 0.2, 1.2, 0.4), (1.0, 1.57, 0.8))
_HOOK_FLAT = _posture((0.785, 0.0, 0.0, 0.0), (0.0, 1.57, 0.3))
_HOOKED_FLAT = _posture((0.785, 0.0, 1.0, 0.4), (1.2, 1.57, 0.6))

_GRASP_SHAPES: dict[tuple[str, str], tuple[float, tuple[float, ...], tuple[float, ...]]] = {
    ("hammer", "use"): (-0.008, _HOOK, _HOOKED),
    ("hammer", "handoff"): (-0.008, _POWER_SOFT, _POWER_SOFT),
    ("flashlight", "use"): (-0.008, _POWER, _POWER),
    ("flashlight", "handoff"): (-0.008, _POWER, _POWER),
    ("light_bulb", "use"): (-0.008, _POWER_SOFT, _POWER_SOFT),
    ("light_bulb", "handoff"): (-0.014, _POWER, _POWER),
}
"""Per (object, intent): the grasp centre's height offset while closing and the two postures. The
bulb's base, tilted 17 deg when the bulb rests on its side (``PhysicsConfig.objects_at_rest``), is
held only from a narrow band of heights: -0.014 m lifts it from every seeded spawn of both scenes
(40 of 40 each, joint mode), -0.012 m from 7 of 16 at rest."""

PART_GRASPS: dict[tuple[str, str], PartGrasp] = {
    cell: PartGrasp(INTENT_PART_AXIS_OBJ[cell], *PART_GRASP_OFFSET_M[cell], *shape)
    for cell, shape in _GRASP_SHAPES.items()
}
"""Per (object, intent) grasp parameters (offsets: ``grasp_geometry.PART_GRASP_OFFSET_M``), chosen
by a sweep in this env (offsets along the fingers -0.01..0.01 m, across -0.02..0.02 m, height
-0.012..-0.004 m, four postures): each entry succeeds and so do most of its grid neighbours, so it
is not a lucky point."""


@dataclass(frozen=True)
class ScriptTiming:
    """Phase boundaries of the scripted grasp (s of episode time) and its motion sizes.

    Early enough that the lift also completes inside the default 5 s episode (measured: 6/6
    pairs succeed with 5 s episodes and a 0.5 s hold, and with 7 s episodes and a 2 s hold).
    """

    pregrasp_until_s: float = 1.0
    descend_until_s: float = 1.7
    close_until_s: float = 2.4
    approach_height_m: float = 0.08
    lift_m: float = 0.32


class ScriptedGrasp:
    """Scripted grasp policy for a BatchedGraspEnv: ``actions = policy.act(obs)`` each step."""

    def __init__(self, env, timing: ScriptTiming | None = None, grasps: list[PartGrasp] | None = None,
                 part_grasps: dict[tuple[str, str], PartGrasp] | None = None, close_latents: np.ndarray | None = None):
        """``grasps`` (one per env) overrides the PART_GRASPS lookup, e.g. to sweep parameters;
        ``part_grasps`` replaces entries of PART_GRASPS by (object, intent); ``close_latents``
        (num_envs, latent_dim), synergy modes only, the closing hand action of each env instead of
        the one nearest its part's joint-mode posture (``training.sweep_scripted --human-closures``)."""
        if grasps is not None and len(grasps) != env.num_envs:
            raise ValueError(f"grasps must have one entry per env ({env.num_envs}), got {len(grasps)}")
        if close_latents is not None:
            close_latents = np.asarray(close_latents, dtype=float)
            if env.config.hand_action_mode == "joint" or close_latents.shape != (env.num_envs, env.action_dim - 6):
                raise ValueError(f"close_latents must be ({env.num_envs}, {env.action_dim - 6}) in a synergy mode, "
                                 f"got {close_latents.shape} in {env.config.hand_action_mode} mode")
        self.close_latents = close_latents
        self.grasps = grasps
        self.part_grasps = {**PART_GRASPS, **(part_grasps or {})}
        self.env = env
        self.timing = timing or ScriptTiming()
        self.layout = dict(env.observation_layout)
        self.hand_mode = env.config.hand_action_mode
        self._start_target = np.zeros((env.num_envs, 3))
        self._last_episode = np.full(env.num_envs, -1)
        if self.hand_mode != "joint":
            self._open_latent, self._close_latent = synergy_grasp_actions(env)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Env actions (N, action_dim) in [-1, 1] for observations (N, obs_dim)."""
        env, cfg, tm = self.env, self.env.config, self.timing
        n = obs.shape[0]
        t = env.episode_step / cfg.control_hz
        palm_pos = obs[:, self.layout["palm_pos"]].astype(float)
        palm_rot = quat_to_matrix_batch(obs[:, self.layout["palm_quat"]].astype(float))
        obj_rot = quat_to_matrix_batch(obs[:, self.layout["object_quat"]].astype(float))
        if "target_pos" in self.layout:
            target = obs[:, self.layout["target_pos"]].astype(float)
        else:  # the policy does not observe the target: the demonstrator is privileged
            target = target_world(obs[:, self.layout["object_pos"]].astype(float),
                                  obs[:, self.layout["object_quat"]].astype(float), env.intent_target_in_object())
        new = env.episode_id != self._last_episode
        self._start_target[new] = target[new]
        self._last_episode = env.episode_id.copy()

        grasps = self.grasps or [
            self.part_grasps[(OBJECT_NAMES[o], INTENTS[i])] for o, i in zip(env.object_index, env.intent_index)
        ]
        desired_rot = palm_down_rotation(obj_rot, np.array([g.part_axis_obj for g in grasps]))
        fingers, axis = desired_rot[:, :, 0], desired_rot[:, :, 1]
        offset = np.array([[g.offset_along_fingers_m, g.offset_across_m] for g in grasps])
        base = self._start_target - fingers * offset[:, :1] - axis * offset[:, 1:2]
        height = np.array([g.height_offset_m for g in grasps])
        goal = base.copy()
        goal[:, 2] += np.select(
            [t < tm.pregrasp_until_s, t < tm.close_until_s], [np.full(n, tm.approach_height_m), height], tm.lift_m
        )
        closure = np.clip((t - tm.descend_until_s) / (tm.close_until_s - tm.descend_until_s), 0.0, 1.0)

        actions = np.zeros((n, env.action_dim))
        actions[:, 0:3] = np.clip((goal - palm_pos) / cfg.action_position_scale_m, -1.0, 1.0)
        rot_err = rotation_error_axis_angle(desired_rot, palm_rot)
        actions[:, 3:6] = np.clip(rot_err / cfg.action_rotation_scale_rad, -1.0, 1.0)
        if self.hand_mode == "joint":
            hook = np.array([g.hook_posture_rad for g in grasps])
            final = np.array([g.final_posture_rad for g in grasps])
            first = np.clip(2 * closure, 0, 1)[:, None]
            second = np.clip(2 * closure - 1, 0, 1)[:, None]
            posture = OPEN_HAND_RAD + first * (hook - OPEN_HAND_RAD) + second * (final - hook)
            actions[:, 6:] = 2 * (posture - FINGER_LOWER_RAD) / (FINGER_UPPER_RAD - FINGER_LOWER_RAD) - 1
        else:
            close = self.close_latents if self.close_latents is not None else np.array(
                [self._close_latent[(OBJECT_NAMES[o], INTENTS[i])] for o, i in zip(env.object_index, env.intent_index)])
            actions[:, 6:] = self._open_latent + closure[:, None] * (close - self._open_latent)
        return np.clip(actions, -1.0, 1.0)


def synergy_grasp_actions(env, points_per_axis: int = 41, samples: int = 4096):
    """Hand actions for the scripted grasp in a synergy mode: (open (latent_dim,), {(object, intent): close}).

    Decodes a grid over the action box ([-1, 1] per latent axis; ``samples`` seeded random points
    above 2 dims): "open" is the point whose decoded posture has the smallest largest flexion
    (thumb abduction aside), each part's "close" the point nearest its joint-mode final posture.
    """
    dim = env.action_dim - 6
    if dim <= 2:
        axes = [np.linspace(-1.0, 1.0, points_per_axis)] * dim
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    else:
        grid = np.random.default_rng(0).uniform(-1.0, 1.0, (samples, dim))
    postures = env.hand_targets(grid)
    open_action = grid[np.argmin((postures[:, 1:] - FINGER_LOWER_RAD[1:]).max(axis=1))]
    close = {key: grid[np.argmin(((postures - np.asarray(g.final_posture_rad)) ** 2).mean(axis=1))]
             for key, g in PART_GRASPS.items()}
    return open_action, close


def acceptance_check(config=None, episode_s: float = 7.0, hold_s: float = 2.0, num_threads: int = 1,
                     decoder=None) -> list[dict]:
    """The sim's acceptance test: scripted grasp of every object at every intent point.

    Runs one env per (object, intent) without spawn noise for ``episode_s``; an entry passes
    when the object ends the episode lifted by the env's lift_threshold_m while touching the
    hand for the last ``hold_s`` (the env's success flag with success_hold_s = hold_s), with no
    divergence. Penetration is sampled at every control step. ``decoder``: a synergy decoder for
    the pca / vae modes (default: the env's stand-in). Returns one dict per pair.
    """
    from .config import override
    from .env import BatchedGraspEnv, EnvConfig

    base = config or EnvConfig()
    cfg = override(
        base,
        {"episode_s": episode_s, "success_hold_s": hold_s, "object_position_noise_m": 0.0, "object_yaw_noise_rad": 0.0},
    )
    pairs = [(o, i) for o in OBJECT_NAMES for i in INTENTS]
    env = BatchedGraspEnv(cfg, len(pairs), decoder=decoder, num_threads=num_threads)
    obs = env.reset(np.arange(len(pairs)), objects=[p[0] for p in pairs], intents=[p[1] for p in pairs])
    policy = ScriptedGrasp(env)
    hold_steps = int(round(hold_s * cfg.control_hz))
    max_penetration = np.zeros(len(pairs))
    min_lift_hold = np.full(len(pairs), np.inf)
    diverged = np.zeros(len(pairs), dtype=bool)
    for step in range(cfg.episode_steps):
        obs, _, _, done, info = env.step(policy.act(obs))
        max_penetration = np.maximum(max_penetration, info["penetration_m"])
        diverged |= info["diverged"]
        if step >= cfg.episode_steps - hold_steps:
            min_lift_hold = np.minimum(min_lift_hold, info["lift_height_m"])
    env.close()
    return [
        {
            "object": o,
            "intent": i,
            "success": bool(info["success"][k] and not diverged[k]),
            "min_lift_last_hold_m": round(float(min_lift_hold[k]), 4),
            "max_penetration_mm": round(float(max_penetration[k]) * 1000, 2),
            "diverged": bool(diverged[k]),
        }
        for k, (o, i) in enumerate(pairs)
    ]
