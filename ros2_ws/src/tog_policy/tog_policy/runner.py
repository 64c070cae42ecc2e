"""The policy side of the graph, ROS-free: messages' arrays in, commands out.

``PolicyRunner`` turns the state a ROS node decoded from ``/joint_states`` and ``/objects``
into the trainer's observation (through ``BatchedGraspEnv.load_state`` + ``observe``, the env's
own code path), runs the policy (a checkpoint, or the scripted grasp until one exists), and
maps the action to the graph's commands exactly as the trainer's env maps it internally:
the arm displacement as a twist (``tog_sim.commands``), the hand as a float32 synergy latent
(or finger joint targets in joint mode).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tog_sim import commands
from tog_sim.constants import ALL_JOINT_NAMES, INTENTS
from tog_sim.env import BatchedGraspEnv, EnvConfig
from tog_sim.objects import OBJECT_NAMES


@dataclass
class Commands:
    """One control step's commands: arm twist (m/s, rad/s), and latent or finger targets."""

    twist: np.ndarray  # (6,)
    latent: np.ndarray | None  # (latent_dim,) float32, synergy modes
    finger_targets: np.ndarray | None  # (16,) rad, joint mode


class _EpisodeView:
    """The env attributes ScriptedGrasp reads, fed from /episode_status instead of an env."""

    def __init__(self, env: BatchedGraspEnv):
        self._env = env
        self.config = env.config
        self.num_envs = 1
        self.action_dim = env.action_dim
        self.observation_layout = env.observation_layout
        self.episode_step = np.zeros(1, dtype=int)
        self.episode_id = np.full(1, -1)
        self.object_index = np.zeros(1, dtype=int)
        self.intent_index = np.zeros(1, dtype=int)

    def hand_targets(self, hand_actions: np.ndarray) -> np.ndarray:
        """The env's action -> finger target mapping (the script decodes latents with it)."""
        return self._env.hand_targets(hand_actions)

    def intent_target_in_object(self) -> np.ndarray:
        """The commanded intent's grasp target in the object frame (the env's targets table)."""
        return self._env.intent_target_in_object(self.object_index, self.intent_index)


class PolicyRunner:
    """Observation -> action -> commands for one robot (batch size 1)."""

    def __init__(self, env_config: EnvConfig, checkpoint: str | Path | None = None, decoder=None,
                 expected_fingerprint: dict | None = None):
        self.env = BatchedGraspEnv(env_config, 1, decoder=decoder, num_threads=1, auto_reset=False)
        self.config = env_config
        self.period_s = 1.0 / env_config.control_hz
        self._view = _EpisodeView(self.env)
        if checkpoint is None:
            from tog_sim.scripted import ScriptedGrasp

            self.kind = "scripted"
            self._scripted = ScriptedGrasp(self._view)
            self.policy = None
        else:
            from tog_policy.policy import Policy

            self.kind = "checkpoint"
            self.policy = Policy.load(checkpoint, batch_size=1, expected_fingerprint=expected_fingerprint)
            self.policy.check_layout(self.env.observation_layout, self.env.action_layout)
        self._qpos_index = {n: k for k, n in enumerate(ALL_JOINT_NAMES)}

    def new_episode(self, episode_id: int, object_name: str, intent: str) -> None:
        """Reset the recurrent state (checkpoint) or the script's phase (scripted)."""
        v = self._view
        v.episode_id[0] = episode_id
        v.object_index[0] = OBJECT_NAMES.index(object_name)
        v.intent_index[0] = INTENTS.index(intent)
        if self.policy is not None:
            self.policy.reset()

    def observe(self, joint_names, positions, velocities, object_poses, episode_step: int) -> np.ndarray:
        """Observation (obs_dim,) float32 from decoded messages.

        ``object_poses``: per object in OBJECT_NAMES order, (position (3,), quaternion w-x-y-z).
        """
        v = self._view
        v.episode_step[0] = episode_step
        return self.env.load_state(0, dict(zip(joint_names, positions)), dict(zip(joint_names, velocities)),
                                   object_poses, int(v.object_index[0]), int(v.intent_index[0]))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action (action_dim,) in [-1, 1], deterministic."""
        if self.policy is not None:
            return np.asarray(self.policy.act(obs[None], deterministic=True), dtype=float).reshape(-1)
        return self._scripted.act(obs[None])[0]

    def commands(self, action: np.ndarray) -> Commands:
        """The graph's commands for an action, as the env maps it (see tog_sim.env.action_commands)."""
        displacement, hand = self.env.action_commands(np.asarray(action, dtype=float)[None])
        twist = commands.displacement_to_twist(displacement[0], self.period_s)
        if self.config.hand_action_mode == "joint":
            return Commands(twist, None, hand[0])
        return Commands(twist, hand[0].astype(np.float32), None)
