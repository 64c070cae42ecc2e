"""The env as the trainers see it: :class:`TrainingEnv`, which ``tog_sim.env.BatchedGraspEnv`` and the
toy TEST ENV (``training.toy_env.ToyGraspEnv``) implement.

A trainer checks an env once, when it builds it (:func:`check_training_env`), and from then on
calls these members and nothing else; an env that lacks one is refused then, by name.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from tog_sim.config import ConfigError


class TrainingEnv(Protocol):
    """A batch of ``num_envs`` envs that reset from seeds and step together (auto-resetting)."""

    num_envs: int
    obs_dim: int
    action_dim: int
    privileged_dim: int
    """Width of :meth:`privileged_observation` (the state a privileged critic reads)."""
    observation_layout: list[tuple[str, slice]]
    action_layout: list[tuple[str, slice]]
    config: Any
    """The env's config dataclass."""
    episode_step: np.ndarray
    """(N,) control steps into each env's episode (writable: a staggered start sets it)."""

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        """Start an episode in every env from its seed; the observations (N, obs_dim)."""

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], np.ndarray, dict]:
        """One control step of every env with actions (N, action_dim) in [-1, 1]: observations,
        rewards, reward terms by name, done flags and the info arrays by name."""

    def privileged_observation(self) -> np.ndarray:
        """(N, privileged_dim) of the current state, aligned with the last observation."""

    def set_training_progress(self, env_steps: int) -> None:
        """The run's env steps so far, for schedules such as a start-state curriculum."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything an exact resume needs to continue the episodes in progress."""

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict`."""


class StagedEnv(TrainingEnv, Protocol):
    """A training env whose reward and start-state curriculum can change mid-run (``TrainConfig.stages``)."""

    def set_config(self, config: Any) -> None:
        """Swap the runtime fields (``type(config).runtime_fields``) of a running env."""


TRAINING_ENV_MEMBERS = tuple(TrainingEnv.__annotations__) + tuple(
    name for name in vars(TrainingEnv) if not name.startswith("_") and callable(vars(TrainingEnv)[name]))
"""Every member of :class:`TrainingEnv`, attributes first."""


def check_training_env(env: Any, env_kind: str) -> TrainingEnv:
    """``env``, once it has every member of :class:`TrainingEnv`; a ConfigError naming those it lacks."""
    missing = [name for name in TRAINING_ENV_MEMBERS if not hasattr(env, name)]
    if missing:
        names = " and ".join(missing) if len(missing) < 3 else ", ".join(missing[:-1]) + " and " + missing[-1]
        raise ConfigError(f"{type(env).__name__} (env_kind {env_kind!r}) lacks {names} of "
                          "training.env_protocol.TrainingEnv: a trainer needs every one of them "
                          "(privileged_dim 0 where the env has no privileged state)")
    return env


def privileged_width(env: TrainingEnv, critic_inputs: str) -> int:
    """The env's privileged_dim when the critic reads privileged inputs, else 0 (a ConfigError for an
    env without privileged state)."""
    if critic_inputs != "privileged":
        return 0
    dim = int(env.privileged_dim)
    if dim <= 0:
        raise ConfigError(f"network.critic_inputs: privileged, but {type(env).__name__}.privileged_dim "
                          f"is {dim}; use critic_inputs: observation")
    return dim
