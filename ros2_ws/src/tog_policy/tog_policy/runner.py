"""The policy side of the graph, ROS-free: messages' arrays in, commands out.

``PolicyRunner`` turns the state a ROS node decoded from ``/joint_states`` and ``/objects``
into the trainer's observation through the robot interface (``tog_sim.robot.Observer``:
forward kinematics and the observation builder the env itself uses), runs the policy (a
checkpoint, or the scripted grasp), and maps the action to the graph's commands through the
trainer's ``tog_sim.action_map.ActionMap`` (one clip, the twist for the arm, the float32
synergy latent or the finger joint targets for the hand). No env, no physics, no noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tog_sim.action_map import ActionMap
from tog_sim.constants import INTENTS
from tog_sim.env_config import EnvConfig
from tog_sim.objects import OBJECT_NAMES
from tog_sim.robot import Observer


@dataclass
class Commands:
    """One control step's commands: arm twist (m/s, rad/s), and latent or finger targets."""

    twist: np.ndarray  # (6,)
    latent: np.ndarray | None  # (latent_dim,) float32, synergy modes
    finger_targets: np.ndarray | None  # (16,) rad, joint mode


class ScriptInputs:
    """What the scripted grasp reads besides the observation (``tog_sim.scripted.ScriptedGrasp``'s
    env interface), fed from /episode_status and the robot interface instead of an env."""

    def __init__(self, config: EnvConfig, action_map: ActionMap, targets: np.ndarray, observation_layout):
        self.config = config
        self.num_envs = 1
        self.action_dim = action_map.action_dim
        self.observation_layout = observation_layout
        self.episode_step = np.zeros(1, dtype=int)
        self.episode_id = np.full(1, -1)
        self.object_index = np.zeros(1, dtype=int)
        self.intent_index = np.zeros(1, dtype=int)
        self._action_map = action_map
        self._targets = targets

    def hand_targets(self, hand_actions: np.ndarray) -> np.ndarray:
        """The action map's hand action -> finger target mapping (the script decodes latents with it)."""
        return self._action_map.hand_targets(hand_actions)

    def intent_target_in_object(self) -> np.ndarray:
        """The commanded intent's grasp target in the object frame (the targets table)."""
        return self._targets[self.object_index, self.intent_index]


class PolicyRunner:
    """Observation -> action -> commands for one robot (batch size 1)."""

    def __init__(self, env_config: EnvConfig, checkpoint: str | Path | None = None, decoder=None,
                 expected_fingerprint: dict | None = None):
        self.config = env_config
        self.period_s = 1.0 / env_config.control_hz
        self.observer = Observer(env_config)
        self.action_map = ActionMap.from_config(env_config, decoder)
        self.observation_layout = self.observer.observation_layout
        self.action_layout = self.action_map.layout
        self._inputs = ScriptInputs(env_config, self.action_map, self.observer.targets, self.observation_layout)
        self._scripted = None
        self.policy = None
        if checkpoint is None:
            from tog_sim.scripted import ScriptedGrasp

            self.kind = "scripted"
            self._scripted = ScriptedGrasp(self._inputs)
        else:
            from tog_policy.policy import Policy

            self.kind = "checkpoint"
            self.policy = Policy.load(checkpoint, batch_size=1, expected_fingerprint=expected_fingerprint,
                                      torch_threads=1)  # batch size 1: one thread, in whichever thread acts
            self.policy.check_layout(self.observation_layout, self.action_layout)

    def new_episode(self, episode_id: int, object_name: str, intent: str) -> None:
        """Reset the recurrent state (checkpoint) or the script's phase (scripted)."""
        v = self._inputs
        v.episode_id[0] = episode_id
        v.object_index[0] = OBJECT_NAMES.index(object_name)
        v.intent_index[0] = INTENTS.index(intent)
        if self.policy is not None:
            self.policy.reset()

    def set_intent(self, intent: str) -> None:
        """Condition the running episode on another intent; the recurrent state (or the script's
        phase) is kept: the episode goes on, only what the policy is asked for changes."""
        self._inputs.intent_index[0] = INTENTS.index(intent)

    def observe(self, joint_names, positions, velocities, object_poses, episode_step: int | None) -> np.ndarray:
        """Observation (obs_dim,) float32 from decoded messages.

        ``object_poses``: per object in OBJECT_NAMES order, (position (3,), quaternion w-x-y-z);
        ``episode_step``: the step's number (the scripted grasp's clock; None: not known yet, which
        only a checkpoint can act without).
        """
        v = self._inputs
        if episode_step is None and self.policy is None:
            raise ValueError("the scripted grasp needs the episode step to act on")
        if episode_step is not None:
            v.episode_step[0] = episode_step
        return self.observer.observe(dict(zip(joint_names, positions)), dict(zip(joint_names, velocities)),
                                     object_poses, int(v.object_index[0]), int(v.intent_index[0]))

    def act(self, obs: np.ndarray, commit: bool = True) -> np.ndarray:
        """Action (action_dim,) in [-1, 1], deterministic. ``commit=False``: an act that changes
        nothing until ``commit()``: a checkpoint keeps its recurrent state (``Policy.act``); the
        scripted grasp has nothing to keep (its only state, the target it fixes at an episode's
        first act, comes out the same from a repeated act on the same observation)."""
        if self.policy is not None:
            return np.asarray(self.policy.act(obs[None], deterministic=True, commit=commit), dtype=float).reshape(-1)
        return self._scripted.act(obs[None])[0]

    def commit(self) -> None:
        """Make the last ``act(obs, commit=False)`` count."""
        if self.policy is not None:
            self.policy.commit()

    @property
    def can_act_ahead_without_step(self) -> bool:
        """Whether an act needs no episode step (a checkpoint; the scripted grasp's clock is the step)."""
        return self.policy is not None

    def commands(self, action: np.ndarray) -> Commands:
        """The graph's commands for an action, mapped exactly as the trainer's env maps it."""
        clean = self.action_map.sanitize(np.asarray(action, dtype=float)[None])
        cmd = self.action_map.commands(clean.actions)
        twist = self.action_map.twist(cmd.displacement[0])
        if self.config.hand_action_mode == "joint":
            return Commands(twist, None, cmd.hand[0])
        return Commands(twist, self.action_map.wire_latent(cmd.hand[0]), None)
