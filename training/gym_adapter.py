"""A Gymnasium 1.x vector env over ``BatchedGraspEnv``, for library RL code (``training.library_ppo``).

    env = make_gym_env("training/configs/experiments/ppo_vae_d2.yaml", num_envs=64)
    obs, info = env.reset(seed=0)                 # env i gets seed 0 + i
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Spaces: ``single_observation_space`` is ``Box(-inf, inf, (obs_dim,), float32)`` and
``single_action_space`` ``Box(-1, 1, (action_dim,), float32)``, laid out as the env's
``observation_layout`` / ``action_layout`` (kept on the adapter under the same names).

Autoreset: ``AutoresetMode.SAME_STEP`` (``metadata["autoreset_mode"]``). Our env resets a finished
env inside ``step`` and returns the first observation of its new episode; so does this adapter.
Where env i finished, ``info["final_obs"][i]`` is the last observation of the finished episode
(before the reset; without the training observation noise, which the env does not draw twice)
and ``info["final_info"]`` holds the finished episode's step info with ``_key`` masks, as
Gymnasium's ``SyncVectorEnv`` lays them out in that mode; ``info["final_obs"]`` is an object
array with None where no episode ended (mask ``info["_final_obs"]``). Bootstrapping a truncated
episode needs ``final_obs``; rl_games and our trainer bootstrap with the value of the last
observed state instead.

``terminated`` = the physics diverged (``info["diverged"]``); ``truncated`` = the time limit
(``info["time_limit"]``, never together with ``terminated``). ``info`` carries every per-env array
of ``BatchedGraspEnv.step``'s info (``success``, ``lifted``, ``grasping``, ``pressing``, ...; for a
finished env they describe the finished episode), each with its all-true ``_key`` mask, and the
weighted reward terms under ``info["reward_terms"]``.

Seeds: ``reset(seed=s)`` seeds env i with ``s + i`` (as ``SyncVectorEnv`` seeds its sub-envs);
``seed`` may also be a list of N seeds. So ``reset(seed=int(training_seeds(run_seed, n)[0]))``
starts exactly the episodes our trainer starts. ``reset()`` without a seed draws N fresh seeds
from the adapter's ``np_random`` (seeded by the last given seed; from OS entropy if none was).
``options`` may pin ``objects`` / ``intents`` (lists of N names), as ``BatchedGraspEnv.reset``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from training.config import _merge, load_train_config
from training.envs import make_env


class GraspVectorEnv(VectorEnv):
    """Gymnasium vector env over a ``BatchedGraspEnv`` (or an env with its interface); see the module docstring."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, env):
        for name in ("reset", "step", "num_envs", "obs_dim", "action_dim"):
            if not hasattr(env, name):
                raise TypeError(f"GraspVectorEnv needs an env with BatchedGraspEnv's interface; {type(env).__name__} "
                                f"lacks {name!r}")
        self.env = env
        self.num_envs = int(env.num_envs)
        self.observation_layout = list(env.observation_layout)
        self.action_layout = list(env.action_layout)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (int(env.obs_dim),), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (int(env.action_dim),), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        if hasattr(env, "keep_final_observation"):
            env.keep_final_observation = True
        self._seeded = False

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (see the module docstring for ``seed`` and ``options``); returns (obs, {})."""
        if seed is None:
            if not self._seeded:
                self._np_random, _ = gym.utils.seeding.np_random(None)
                self._seeded = True
            seeds = self._np_random.integers(0, 2**62, self.num_envs)
        else:
            if isinstance(seed, (int, np.integer)):
                seeds = int(seed) + np.arange(self.num_envs, dtype=np.int64)
            else:
                seeds = np.asarray(seed, dtype=np.int64).reshape(-1)
                if seeds.shape[0] != self.num_envs:
                    raise ValueError(f"seed must be an int or {self.num_envs} ints, got {seeds.shape[0]}")
            if (seeds < 0).any():
                raise ValueError("seeds must be non-negative")
            self._np_random, _ = gym.utils.seeding.np_random(int(seeds[0]))
            self._seeded = True
        options = dict(options or {})
        unknown = set(options) - {"objects", "intents"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; valid: 'objects', 'intents'")
        obs = self.env.reset(seeds, options.get("objects"), options.get("intents"))
        return np.asarray(obs, dtype=np.float32), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step of every env: (obs, reward, terminated, truncated, info); see the module docstring."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        out = self.env.step(actions)
        done = np.asarray(out.done, dtype=bool)
        terminated = done & np.asarray(out.info["diverged"], dtype=bool)
        truncated = done & ~terminated
        every = np.ones(self.num_envs, dtype=bool)
        info: dict[str, Any] = {}
        for key, value in out.info.items():
            info[key], info[f"_{key}"] = np.asarray(value), every
        info["reward_terms"] = {k: np.asarray(v) for k, v in out.reward_terms.items()}
        info["_reward_terms"] = every
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            if hasattr(self.env, "final_observation"):
                last = self.env.final_observation()
                for i in np.flatnonzero(done):
                    final_obs[i] = last[i]
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            final_info: dict[str, Any] = {}
            for key, value in out.info.items():
                final_info[key] = np.where(done.reshape(-1, *([1] * (np.ndim(value) - 1))), value,
                                           np.zeros_like(value))
                final_info[f"_{key}"] = done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        return (np.asarray(out.obs, dtype=np.float32), np.asarray(out.reward, dtype=np.float64),
                terminated, truncated, info)

    def privileged_observation(self) -> np.ndarray:
        """The wrapped env's privileged state (N, privileged_dim), aligned with the last observation."""
        return self.env.privileged_observation()

    def set_training_progress(self, env_steps: int) -> None:
        """Pass the run's env steps to the env (its start-state curriculum decays with them)."""
        if hasattr(self.env, "set_training_progress"):
            self.env.set_training_progress(env_steps)

    def close(self, **kwargs: Any) -> None:
        """Stop the env's worker threads."""
        if hasattr(self.env, "close"):
            self.env.close()


def make_gym_env(config_path: str | Path, num_envs: int, env_overrides: dict[str, Any] | None = None,
                 num_threads: int | None = None) -> GraspVectorEnv:
    """The Gymnasium vector env of a training config's env (its ``env_kind``, ``env`` section and
    synergy), with ``num_envs`` envs; ``env_overrides`` are applied over the config's env section
    (e.g. ``{"episode_s": 0.4}``), ``num_threads`` defaults to the config's ``physics_threads``."""
    cfg = load_train_config(config_path)
    overrides = _merge(dict(cfg.env), dict(env_overrides or {}))
    threads = cfg.physics_threads if num_threads is None else num_threads
    env, _, _ = make_env(cfg.env_kind, overrides, num_envs, threads, cfg.synergy_path)
    return GraspVectorEnv(env)
