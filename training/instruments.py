"""The learning instruments of an iteration's row (metrics.csv, TensorBoard).

:class:`EpisodeLog`: the episodes a rollout plays, per iteration the reward terms and the episodes
that finished (and diverged); over the last ``num_envs`` finished episodes success, lifted, return
and the share that ever pressed, grasped or lifted. :func:`value_figures`: the critic's explained
variance, the learning rate and the policy's std per action dimension.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

EPISODE_FLAGS = ("pressing", "grasping", "lifted")
"""Per-step ``info`` flags whose "true at any step of the episode" share is logged."""
SHARE_COLUMNS = ("share_pressed", "share_grasped", "share_lifted")
"""The row keys of those shares (a column only where the env reports the flag)."""


class EpisodeLog:
    """Each env's episode in progress (return, flags seen), a rolling window of finished ones and the
    sums of the iteration in progress."""

    def __init__(self, num_envs: int):
        self.episode_return = np.zeros(num_envs)
        self.recent_episodes: deque = deque(maxlen=num_envs)  # (success, lifted, return)
        self.episode_flags = np.zeros((num_envs, len(EPISODE_FLAGS)), bool)  # flag seen this episode
        self.recent_flags: deque = deque(maxlen=num_envs)  # per finished episode; NaN: env lacks it
        self.flags_reported: tuple[bool, ...] | None = None  # which EPISODE_FLAGS the env's info carries
        self.begin_iteration()

    def begin_iteration(self) -> None:
        """Start the sums of an iteration: reward terms, step reward, finished and diverged episodes."""
        self.term_sums: dict[str, float] = {}
        self.reward_sum, self.steps, self.finished, self.diverged = 0.0, 0, 0, 0.0

    def step(self, reward: np.ndarray, terms: dict[str, np.ndarray], done: np.ndarray, info: dict) -> None:
        """Add one step of every env; file the episodes that ended with it."""
        for name, v in terms.items():
            self.term_sums[name] = self.term_sums.get(name, 0.0) + float(np.mean(v))
        self.steps += 1
        self.episode_return += reward
        self.reward_sum += float(reward.mean())
        self.track_flags(info, done)
        if done.any():
            self.finished += int(done.sum())
            self.diverged += float(np.asarray(info["diverged"], bool)[done].sum())
            self.recent_episodes.extend(zip(np.asarray(info["success"], bool)[done].astype(float),
                                            np.asarray(info["lifted"], bool)[done].astype(float),
                                            self.episode_return[done]))
            self.episode_return[done] = 0.0

    def track_flags(self, info: dict, done: np.ndarray) -> None:
        """OR this step's pressing / grasping / lifted flags into each episode's; file finished episodes."""
        reported = tuple(key in info for key in EPISODE_FLAGS)
        self.flags_reported = reported
        for j, key in enumerate(EPISODE_FLAGS):
            if reported[j]:
                self.episode_flags[:, j] |= np.asarray(info[key], bool)
        if done.any():
            rows = np.where(np.array(reported), self.episode_flags[done].astype(np.float64), np.nan)
            self.recent_flags.extend(map(tuple, rows))
            self.episode_flags[done] = False

    def figures(self) -> dict[str, float]:
        """The iteration's row figures: ``term_<name>`` and ``step_reward`` (means per step), the
        episodes that finished and diverged, and the window's success, lifted, return and shares."""
        recent = np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3)
        window = recent.mean(axis=0) if len(recent) else np.full(3, np.nan)
        return {**{f"term_{k}": v / self.steps for k, v in self.term_sums.items()},
                "episodes": self.finished, "success_rate": window[0], "lifted_rate": window[1],
                "episode_return": window[2], "diverged": self.diverged, "step_reward": self.reward_sum / self.steps,
                **self.flag_shares()}

    def flag_shares(self) -> dict[str, float]:
        """Share of the last num_envs finished episodes in which each reported flag was ever true."""
        if self.flags_reported is None:
            return {}
        recent = np.array(self.recent_flags, dtype=np.float64).reshape(-1, len(EPISODE_FLAGS))
        return {name: (float(np.mean(recent[:, j])) if len(recent) else float("nan"))
                for j, name in enumerate(SHARE_COLUMNS) if self.flags_reported[j]}

    def state_arrays(self) -> dict[str, np.ndarray]:
        """What a checkpoint keeps (``arrays.safetensors``); ``flags_reported`` goes to trainer.json."""
        return {"episode_return": self.episode_return,
                "recent_episodes": np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3),
                "episode_flags": self.episode_flags.astype(np.uint8),
                "recent_flags": np.array(self.recent_flags, dtype=np.float64).reshape(-1, len(EPISODE_FLAGS))}

    def load_state_arrays(self, arrays: dict[str, np.ndarray], flags_reported: list | None) -> None:
        """Restore :meth:`state_arrays` (a checkpoint from before the flag shares starts them empty)."""
        self.episode_return = arrays["episode_return"]
        self.recent_episodes = deque(map(tuple, arrays["recent_episodes"]), maxlen=self.recent_episodes.maxlen)
        if "episode_flags" in arrays:
            self.episode_flags = arrays["episode_flags"].astype(bool).reshape(self.episode_flags.shape)
            self.recent_flags = deque(map(tuple, arrays["recent_flags"].reshape(-1, len(EPISODE_FLAGS))),
                                      maxlen=self.recent_flags.maxlen)
        self.flags_reported = tuple(flags_reported) if flags_reported is not None else None

    def start_fresh(self) -> None:
        """Every episode starts anew (a resume without the env's state)."""
        self.episode_return[:] = 0.0
        self.episode_flags[:] = False


def value_figures(values: torch.Tensor, returns: torch.Tensor, std: torch.Tensor, learning_rate: float,
                  action_layout: list[tuple[str, slice]]) -> dict[str, float]:
    """Explained variance of the rollout's values, the learning rate and the action std (mean and per
    action dimension: ``std/<action layout name>[k]``, or ``std/<name>`` for a one-wide group)."""
    values, returns = values.flatten(), returns.flatten()
    var = returns.var().item()
    out = {"explained_variance": float("nan") if var == 0 else 1.0 - (returns - values).var().item() / var,
           "learning_rate": learning_rate, "action_std": std.mean().item()}
    for name, sl in action_layout:
        size = sl.stop - sl.start
        for k in range(size):
            out[f"std/{name}[{k}]" if size > 1 else f"std/{name}"] = std[sl.start + k].item()
    return out
