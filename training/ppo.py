"""Recurrent PPO for tog, CleanRL-style: GAE, rollout storage, rollout, update, trainer, in that order.

Why our own PPO beside a library's: tog trains in one process on 2 CPU cores, with a recurrent
policy over a numpy-batched MuJoCo env; a compact PPO we can read top to bottom (like CleanRL's
``ppo_continuous_action.py`` + ``ppo_atari_lstm.py``) keeps the hot path to the env step, one small
GRU forward and one update, lets the policy node load its checkpoints, and saves the full training
state for an exact resume. The paper authors' library, rl_games, runs on the same env through
``training.gym_adapter`` (``training.library_ppo``; measured about the same env-steps/s per step,
``docs/training.md``), so the two can be compared at one budget. The probe in
``shared/specs/compute_budget.md`` (GRU 128, horizon 32, 4 epochs x 4 minibatches split by env, lr
3e-4, observation normalization, return scaling) is the
setting this trainer's defaults follow. The config schema is ``training.config``.

Algorithm, per iteration:
1. Collect ``horizon`` steps from ``num_envs`` envs with the stochastic policy, keeping the
   recurrent state across iterations and zeroing it where an episode starts. An env with
   ``set_training_progress(env_steps)`` is told the run's env steps so far first (schedules
   such as a start-state curriculum); a privileged critic also stores
   ``env.privileged_observation()`` (normalized by its own running statistics).
2. GAE(gamma, lambda) on (return-scaled) rewards; time-limit truncations bootstrap with the
   value of the last observed state (the env auto-resets, so the final observation is gone).
3. ``update_epochs`` epochs over minibatches of whole envs: each env's rollout is cut into
   sequences of ``bptt_length`` steps, replayed from the recurrent state stored at the start
   of each sequence, with the same episode-start masks as in the rollout (truncated BPTT).
   Clipped surrogate, optional clipped value loss, entropy bonus, gradient clipping. The first
   ``critic_warmup_iterations`` fit the critic alone (the actor frozen).
4. Learning rate: constant, linear decay, or adaptive on the KL between old and new policy.
5. Stages (``TrainConfig.stages``): when the env steps reach a stage's ``from_env_steps``, the
   training env (and the validation env, its start kept nominal) swaps in that stage's reward
   and curriculum (:class:`StageSchedule`) before the next iteration; a resume recomputes the
   stage from the saved env steps, so a resumed run equals a straight one.

Extension points (plain PPO leaves them alone; ``training.imitation`` sets them when
``demos.source`` is not ``none``): ``auxiliary_loss``, the one hook the update calls (a loss
added to the PPO loss per minibatch); ``pretraining``, called once when ``train`` starts; and
four plain settings: the critic warm-up's length and learning rate, a shared value head fed
detached features, and a frozen observation normalizer.

Instruments, one row per iteration (``metrics.csv`` and TensorBoard under ``tensorboard/``):
episode figures over the last ``num_envs`` finished episodes (success, lifted at the end,
return; and the share that pressed, grasped and lifted at any step, where the env's ``info``
carries ``pressing`` / ``grasping`` / ``lifted``), per-term reward means, losses, exact and
approximate KL, clip fraction, explained variance, learning rate, the policy std per action
dimension (``std/<action layout name>[k]``), validation figures and timings.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import sys
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
import yaml
from safetensors.numpy import save_file as save_numpy

from tog_policy.checkpoint import (
    Checkpoint,
    CheckpointError,
    check_fingerprint,
    checkpoint_files,
    load_arrays,
    load_state_dict,
    load_tensors,
    load_torch_state,
    read_meta,
    save_checkpoint,
    save_tensors,
    seal,
    verify_files,
)
from tog_policy.network import RecurrentActorCritic, apply_init_log_std, squash_action
from tog_policy.normalization import ObservationNormalizer, ReturnScaler
from tog_sim.config import ConfigError, load_config, to_dict
from training.config import TrainConfig
from training.envs import env_fingerprint, intent_names, make_env, nominal_start, object_names
from training.progress import ProgressBar
from training.seeds import training_seeds

EPISODE_FLAGS = ("pressing", "grasping", "lifted")
"""Per-step ``info`` flags whose "true at any step of the episode" share is logged."""
SHARE_COLUMNS = ("share_pressed", "share_grasped", "share_lifted")
"""The row keys of those shares (a column only where the env reports the flag)."""
VALIDATION_COLUMNS = ("val_success_rate", "val_task_success_rate", "val_intent_accuracy", "val_episode_return")


# ---------------------------------------------------------------------------------------------
# GAE
# ---------------------------------------------------------------------------------------------
def compute_gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, next_value: torch.Tensor,
                gamma: float, gae_lambda: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns, batched over envs: all (T, N); ``dones[t]``: the episode ended at step t.

    ``next_value`` (N,) is the value of the observation after the last step.
    """
    horizon = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(horizon)):
        not_done = 1.0 - dones[t].to(rewards.dtype)
        following = next_value if t == horizon - 1 else values[t + 1]
        delta = rewards[t] + gamma * following * not_done - values[t]
        last = delta + gamma * gae_lambda * not_done * last
        advantages[t] = last
    return advantages, advantages + values


# ---------------------------------------------------------------------------------------------
# Rollout storage (preallocated)
# ---------------------------------------------------------------------------------------------
class RolloutStorage:
    """One iteration's rollout, preallocated: (T, N, ...) tensors."""

    def __init__(self, horizon: int, num_envs: int, obs_dim: int, action_dim: int, state_shape: tuple[int, ...],
                 privileged_dim: int = 0):
        t, n = horizon, num_envs
        self.obs = torch.zeros(t, n, obs_dim)  # normalized, as the policy saw it
        self.privileged = torch.zeros(t, n, privileged_dim)  # normalized, as a privileged critic saw it
        self.episode_starts = torch.zeros(t, n, dtype=torch.bool)
        self.states = torch.zeros(t, *state_shape)  # recurrent state before step t: (T, layers, N, S)
        self.raw_actions = torch.zeros(t, n, action_dim)  # pre-squash Gaussian samples
        self.means = torch.zeros(t, n, action_dim)
        self.log_probs = torch.zeros(t, n)
        self.values = torch.zeros(t, n)
        self.rewards = torch.zeros(t, n)  # scaled, time-limit bootstrap included
        self.dones = torch.zeros(t, n, dtype=torch.bool)
        self.advantages = torch.zeros(t, n)
        self.returns = torch.zeros(t, n)


# ---------------------------------------------------------------------------------------------
# The extension hook
# ---------------------------------------------------------------------------------------------
class AuxiliaryLoss(Protocol):
    """A loss the PPO update adds to its own, ``weight(iteration) * loss()`` per minibatch.

    The row gets ``<name>_loss`` (mean unweighted loss over the iteration's minibatches, 0 where
    the weight is 0) and ``<name>_weight``.
    """

    name: str

    def weight(self, iteration: int) -> float:
        """Weight at PPO iteration ``iteration`` (0-based); 0 skips the term (no loss computed)."""

    def loss(self) -> torch.Tensor:
        """One minibatch's unweighted loss (a scalar with gradients into the trainer's model)."""


# ---------------------------------------------------------------------------------------------
# Stages
# ---------------------------------------------------------------------------------------------
def stage_env_config(env_config: Any, env_overrides: dict[str, Any]) -> Any:
    """``env_config`` with its runtime fields (``type(env_config).runtime_fields``: reward,
    start_curriculum) parsed from ``env_overrides``, a full env section; every other field kept."""
    parsed = load_config(type(env_config), dict(env_overrides))
    return replace(env_config, **{name: getattr(parsed, name) for name in type(env_config).runtime_fields})


class StageSchedule:
    """Applies ``TrainConfig.stages`` to a running training env and validation env (shared by our
    trainer and ``training.library_ppo``). ``stage`` is the stage in force: 0 = the config's env."""

    def __init__(self, config: TrainConfig, env_config: Any):
        """Checks every stage's env against ``env_config`` (the training env's) now, so that a bad
        value fails at the start of the run, not hours into it."""
        self.config = config
        self.stage = 0
        for k, stage in enumerate(config.stages, start=1):
            overrides = config.env_at(stage.from_env_steps)
            try:
                stage_env_config(env_config, overrides)
                stage_env_config(env_config, nominal_start(config.env_kind, overrides))
            except ConfigError as exc:
                raise ConfigError(f"stages[{k}] (from {stage.from_env_steps} env steps): {exc}") from exc

    def apply(self, env_steps: int, env: Any, validation_env: Any = None) -> bool:
        """Put ``env`` (and ``validation_env``, from the nominal start) in the stage in force after
        ``env_steps`` env steps, saying so; True if the stage changed."""
        stage = self.config.stage_at(env_steps)
        if stage == self.stage:
            return False
        overrides = self.config.env_at(env_steps)
        env.set_config(stage_env_config(env.config, overrides))
        if validation_env is not None:
            validation_env.set_config(stage_env_config(validation_env.config,
                                                       nominal_start(self.config.env_kind, overrides)))
        self.stage = stage
        if stage:
            spec = self.config.stages[stage - 1]
            print(f"stage {stage}/{len(self.config.stages)} (from {spec.from_env_steps} env steps) in force at "
                  f"{env_steps} env steps: env {spec.env}", flush=True)
        else:
            print(f"stage 0 (the config's env) in force at {env_steps} env steps", flush=True)
        return True


# ---------------------------------------------------------------------------------------------
# Trainer
# ---------------------------------------------------------------------------------------------
SEGMENTS_FILE = "segments.jsonl"
"""One JSON line per start or resume of a run: where it began and the code that trained it."""
CODE_COMMIT_ENV = "TOG_CODE_COMMIT"
"""The commit of a code snapshot without .git (``git archive`` of a commit, as a long run's frozen copy)."""


def code_commit() -> dict[str, Any]:
    """``{"commit", "dirty"}`` of the code this trainer runs: git's HEAD of the checkout holding
    this file (dirty: uncommitted changes under it), else $TOG_CODE_COMMIT (a frozen snapshot of
    that commit), else commit "unknown"."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
        return {"commit": head, "dirty": bool(status.strip())}
    except (OSError, subprocess.SubprocessError):
        pass
    return {"commit": os.environ.get(CODE_COMMIT_ENV) or "unknown", "dirty": False}


def record_segment(run_dir: Path, iteration: int, env_steps: int) -> None:
    """Append this start (or resume) of a run to ``run_dir/segments.jsonl``."""
    line = {"started_at_iteration": iteration, "started_at_env_steps": env_steps,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **code_commit()}
    with (run_dir / SEGMENTS_FILE).open("a") as f:
        f.write(json.dumps(line) + "\n")


def read_segments(run_dir: Path) -> list[dict[str, Any]]:
    """The run's segments (see ``record_segment``); unreadable lines are skipped, not fatal."""
    path = Path(run_dir) / SEGMENTS_FILE
    out = []
    if path.is_file():
        for ln in path.read_text().splitlines():
            try:
                out.append(json.loads(ln))
            except json.JSONDecodeError:
                continue
    return out


class Trainer:
    """Builds env, net and optimizer from a TrainConfig; runs iterations; saves and resumes exactly."""

    def __init__(self, config: TrainConfig, run_dir: str | Path | None = None):
        self.config = config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        torch.set_num_threads(config.torch_threads)
        self.env, self.env_config, self.decoder = make_env(
            config.env_kind, config.env, config.num_envs, config.physics_threads, config.synergy_path)
        self.fingerprint = env_fingerprint(self.env, self.env_config, self.decoder)
        self.fingerprint["env_kind"] = config.env_kind
        self.stages = StageSchedule(config, self.env_config)
        obs_dim, action_dim = self.env.obs_dim, self.env.action_dim
        self.privileged_dim = self._privileged_dim()
        torch.manual_seed(config.seed)
        self.model = RecurrentActorCritic(obs_dim, action_dim, config.network, privileged_dim=self.privileged_dim)
        apply_init_log_std(self.model, config.network, self.env.action_layout)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.ppo.learning_rate, eps=1e-5)
        self.obs_normalizer = ObservationNormalizer(obs_dim, clip=config.ppo.observation_clip)
        self.privileged_normalizer = (ObservationNormalizer(self.privileged_dim, clip=config.ppo.observation_clip)
                                      if self.privileged_dim else None)
        self.return_scaler = ReturnScaler(config.num_envs, config.ppo.gamma)
        self.np_rng = np.random.default_rng(config.seed)
        self.torch_rng = torch.Generator().manual_seed(config.seed)
        state_shape = tuple(self.model.initial_state(config.num_envs).shape)
        self.storage = RolloutStorage(config.ppo.horizon, config.num_envs, obs_dim, action_dim, state_shape,
                                      self.privileged_dim)
        self.iteration = 0
        self.env_steps = 0
        self.wall_time_s = 0.0
        self._tell_progress()
        self.obs = self.env.reset(training_seeds(config.seed, config.num_envs))
        if config.stagger_episode_starts:
            self.env.episode_step[:] = self.np_rng.integers(0, self.env_config.episode_steps, config.num_envs)
        self.privileged = self._privileged_observation()
        self.state = self.model.initial_state(config.num_envs)
        self.episode_starts = torch.ones(config.num_envs, dtype=torch.bool)
        self.episode_return = np.zeros(config.num_envs)
        self.recent_episodes: deque = deque(maxlen=config.num_envs)  # (success, lifted, return)
        self.episode_flags = np.zeros((config.num_envs, len(EPISODE_FLAGS)), bool)  # flag seen this episode
        self.recent_flags: deque = deque(maxlen=config.num_envs)  # per finished episode; NaN: env lacks it
        self.flags_reported: tuple[bool, ...] | None = None  # which EPISODE_FLAGS the env's info carries
        self.best_validation: list[float] | None = None
        self._validation_env = None
        if config.init_from and not (self.run_dir is not None and self.checkpoint_dirs()):
            # (a run dir with checkpoints is resumed by train(resume=True); its source may be gone)
            self._warm_start(Path(config.init_from))
        self._value_optimizer: torch.optim.Optimizer | None = None
        self._rollout_std = self.model.action_std().detach().clone()
        # Extension points (module docstring); training.imitation sets them, plain PPO leaves them.
        self.auxiliary_loss: AuxiliaryLoss | None = None
        """The one hook into the PPO update (see AuxiliaryLoss)."""
        self.pretraining: Callable[[], dict | None] | None = None
        """Called once when train() starts; a dict (with ``env_steps`` it ran) goes to pretrain.json."""
        self.critic_warmup_iterations = 0
        """First iterations that fit only the critic (value head, or the separate critic), actor frozen."""
        self.critic_warmup_learning_rate = 1e-3
        """Adam learning rate of the critic warm-up (its own optimizer)."""
        self.detach_value_from_shared_trunk = False
        """A shared value head trains on detached trunk features (value gradients reach the head only)."""
        self.update_observation_normalizer = True
        """Update the observation normalizer's statistics in rollouts (False: keep them as they are)."""
        self.imitation = None
        if config.demos.source != "none":  # the one place PPO meets imitation: it attaches through the hooks
            from training.imitation import Imitation

            self.imitation = Imitation(self)

    @property
    def total_iterations(self) -> int:
        return math.ceil(self.config.total_env_steps / (self.config.num_envs * self.config.ppo.horizon))

    def _privileged_dim(self) -> int:
        """The env's privileged_dim when the critic reads privileged inputs, else 0 (ConfigError if it has none)."""
        if self.config.network.critic_inputs != "privileged":
            return 0
        if not (hasattr(self.env, "privileged_dim") and hasattr(self.env, "privileged_observation")):
            raise ConfigError(f"network.critic_inputs: privileged needs an env with privileged_dim and "
                              f"privileged_observation(); {type(self.env).__name__} (env_kind "
                              f"{self.config.env_kind!r}) has neither. Use critic_inputs: observation.")
        dim = int(self.env.privileged_dim)
        if dim <= 0:
            raise ConfigError(f"network.critic_inputs: privileged, but {type(self.env).__name__}.privileged_dim "
                              f"is {dim}; use critic_inputs: observation")
        return dim

    def _privileged_observation(self) -> np.ndarray | None:
        return self.env.privileged_observation() if self.privileged_dim else None

    def _apply_stage(self) -> None:
        """Put the training and validation envs in the stage in force at ``env_steps`` (``stages``)."""
        if self.stages.apply(self.env_steps, self.env, self._validation_env):
            self.env_config = self.env.config

    def _tell_progress(self) -> None:
        """Tell an env with training-progress schedules how many env steps this run has taken."""
        if hasattr(self.env, "set_training_progress"):
            self.env.set_training_progress(int(self.env_steps))

    # --- collection ---------------------------------------------------------------------------
    def _normalize(self, obs: np.ndarray, update: bool) -> torch.Tensor:
        if not self.config.ppo.normalize_observations:
            return torch.from_numpy(np.asarray(obs, dtype=np.float32))
        self.obs_normalizer.training = update
        return torch.from_numpy(self.obs_normalizer(obs))

    def _normalize_privileged(self, privileged: np.ndarray | None, update: bool) -> torch.Tensor | None:
        if privileged is None:
            return None
        if not self.config.ppo.normalize_observations:
            return torch.from_numpy(np.asarray(privileged, dtype=np.float32))
        self.privileged_normalizer.training = update
        return torch.from_numpy(self.privileged_normalizer(privileged))

    @torch.no_grad()
    def collect(self) -> dict[str, float]:
        """Fill the storage with one rollout; returns episode and reward-term statistics and timings."""
        cfg, st = self.config.ppo, self.storage
        self._rollout_std = self.model.action_std().detach().clone()
        timing = {"physics_s": 0.0, "forward_s": 0.0}
        term_sums: dict[str, float] = {}
        reward_sum = 0.0
        finished = {"episodes": 0, "diverged": 0.0}
        for t in range(cfg.horizon):
            obs = self._normalize(self.obs, update=self.update_observation_normalizer)
            privileged = self._normalize_privileged(self.privileged, update=True)
            st.obs[t], st.episode_starts[t], st.states[t] = obs, self.episode_starts, self.state
            if privileged is not None:
                st.privileged[t] = privileged
            t0 = time.perf_counter()
            mean, value, self.state = self.model(obs, self.episode_starts, self.state, privileged)
            std = self.model.action_std()
            raw = mean + std * torch.randn(mean.shape, generator=self.torch_rng)
            log_prob = torch.distributions.Normal(mean, std).log_prob(raw).sum(-1)
            action = squash_action(raw, cfg.action_squash).numpy()
            t1 = time.perf_counter()
            self.obs, reward, terms, done, info = self.env.step(action)
            self.privileged = self._privileged_observation()
            t2 = time.perf_counter()
            timing["forward_s"] += t1 - t0
            timing["physics_s"] += t2 - t1
            done = np.asarray(done, dtype=bool)
            reward = np.asarray(reward, dtype=np.float64)
            scaled = self.return_scaler(reward, done) if cfg.scale_returns else reward.astype(np.float32)
            scaled = torch.from_numpy(np.asarray(scaled, dtype=np.float32))
            if cfg.bootstrap_time_limits:
                truncated = done & np.asarray(info["time_limit"], bool) & ~np.asarray(info["diverged"], bool)
                scaled = scaled + cfg.gamma * value * torch.from_numpy(truncated).float()
            st.raw_actions[t], st.means[t], st.log_probs[t], st.values[t] = raw, mean, log_prob, value
            st.rewards[t], st.dones[t] = scaled, torch.from_numpy(done)
            self.episode_starts = torch.from_numpy(done.copy())
            for name, v in terms.items():
                term_sums[name] = term_sums.get(name, 0.0) + float(np.mean(v))
            self.episode_return += reward
            reward_sum += float(reward.mean())
            self._track_flags(info, done)
            if done.any():
                finished["episodes"] += int(done.sum())
                finished["diverged"] += float(np.asarray(info["diverged"], bool)[done].sum())
                self.recent_episodes.extend(zip(np.asarray(info["success"], bool)[done].astype(float),
                                                np.asarray(info["lifted"], bool)[done].astype(float),
                                                self.episode_return[done]))
                self.episode_return[done] = 0.0
        t0 = time.perf_counter()
        _, next_value, _ = self.model(self._normalize(self.obs, update=False), self.episode_starts, self.state,
                                      self._normalize_privileged(self.privileged, update=False))
        timing["forward_s"] += time.perf_counter() - t0
        st.advantages[:], st.returns[:] = compute_gae(st.rewards, st.values, st.dones, next_value,
                                                      cfg.gamma, cfg.gae_lambda)
        recent = np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3)
        stats = {f"term_{k}": v / cfg.horizon for k, v in term_sums.items()}
        # Episode figures over the last num_envs finished episodes (a rolling window).
        window = recent.mean(axis=0) if len(recent) else np.full(3, np.nan)
        stats.update({
            "episodes": finished["episodes"],
            "success_rate": window[0],
            "lifted_rate": window[1],
            "episode_return": window[2],
            "diverged": finished["diverged"],
            "step_reward": reward_sum / cfg.horizon,
        })
        stats.update(self._flag_shares())
        stats.update(timing)
        return stats

    def _track_flags(self, info: dict, done: np.ndarray) -> None:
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

    def _flag_shares(self) -> dict[str, float]:
        """Share of the last num_envs finished episodes in which each reported flag was ever true."""
        if self.flags_reported is None:
            return {}
        recent = np.array(self.recent_flags, dtype=np.float64).reshape(-1, len(EPISODE_FLAGS))
        return {name: (float(np.mean(recent[:, j])) if len(recent) else float("nan"))
                for j, name in enumerate(SHARE_COLUMNS) if self.flags_reported[j]}

    # --- update -------------------------------------------------------------------------------
    @staticmethod
    def _chunk(x: torch.Tensor, length: int) -> torch.Tensor:
        """(T, B, ...) -> (length, T/length * B, ...): sequences of ``length`` steps, chunk-major."""
        t, b = x.shape[:2]
        c = t // length
        return x.reshape(c, length, b, *x.shape[2:]).transpose(0, 1).reshape(length, c * b, *x.shape[2:])

    def minibatch(self, env_ids: np.ndarray) -> dict[str, torch.Tensor]:
        """The rollout of ``env_ids`` cut into BPTT sequences: (bptt_length, chunks * B, ...) tensors.

        ``initial_state`` is the recurrent state stored at each sequence's first step; the
        sequence's episode-start flags zero it exactly where the rollout did.
        """
        st = self.storage
        horizon = st.rewards.shape[0]
        length = self.config.ppo.bptt_length or horizon
        idx = torch.from_numpy(np.asarray(env_ids))
        out = {name: self._chunk(getattr(st, name)[:, idx], length)
               for name in ("obs", "privileged", "episode_starts", "raw_actions", "means", "log_probs", "values",
                            "advantages", "returns")}
        init = st.states[::length][:, :, idx].transpose(0, 1)  # (layers, chunks, B, S)
        out["initial_state"] = init.reshape(init.shape[0], -1, init.shape[-1])
        return out

    def _privileged_input(self, mb: dict[str, torch.Tensor]) -> torch.Tensor | None:
        return mb["privileged"] if self.privileged_dim else None

    def _auxiliary_figures(self, loss: float, weight: float) -> dict[str, float]:
        if self.auxiliary_loss is None:
            return {}
        return {f"{self.auxiliary_loss.name}_loss": loss, f"{self.auxiliary_loss.name}_weight": weight}

    def _critic_warmup(self) -> dict[str, float]:
        """One iteration's epochs fitting only the critic to the rollout's returns (the actor frozen)."""
        cfg, st = self.config.ppo, self.storage
        if self._value_optimizer is None:
            self._value_optimizer = torch.optim.Adam(self.model.critic_parameters(),
                                                     lr=self.critic_warmup_learning_rate)
        losses = []
        for _ in range(cfg.update_epochs):
            for env_ids in np.array_split(self.np_rng.permutation(st.rewards.shape[1]), cfg.num_minibatches):
                mb = self.minibatch(env_ids)
                value = self.model.value_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"],
                                                  self._privileged_input(mb))
                value_loss = 0.5 * ((value - mb["returns"]) ** 2).mean()
                self._value_optimizer.zero_grad()
                value_loss.backward()
                self._value_optimizer.step()
                losses.append(value_loss.item())
        return {"policy_loss": 0.0, "value_loss": float(np.mean(losses)), "entropy": 0.0, "kl": 0.0,
                "approx_kl": 0.0, "clip_fraction": 0.0, **self._auxiliary_figures(0.0, 0.0), "critic_warmup": 1.0,
                **self._rollout_value_stats()}

    def _rollout_value_stats(self) -> dict[str, float]:
        """Explained variance of the rollout's values, learning rate and action std (mean and per
        action dimension: ``std/<action layout name>[k]``), in every update's row."""
        st = self.storage
        values, returns = st.values.flatten(), st.returns.flatten()
        var = returns.var().item()
        std = self.model.action_std().detach()
        out = {"explained_variance": float("nan") if var == 0 else 1.0 - (returns - values).var().item() / var,
               "learning_rate": self.optimizer.param_groups[0]["lr"],
               "action_std": std.mean().item()}
        for name, sl in self.env.action_layout:
            size = sl.stop - sl.start
            for k in range(size):
                out[f"std/{name}[{k}]" if size > 1 else f"std/{name}"] = std[sl.start + k].item()
        return out

    def update(self) -> dict[str, float]:
        """PPO epochs over minibatches of envs with truncated BPTT; returns loss statistics."""
        cfg, st = self.config.ppo, self.storage
        if self.iteration < self.critic_warmup_iterations:
            return self._critic_warmup()
        num_envs = st.rewards.shape[1]
        sums = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "kl": 0.0, "approx_kl": 0.0,
                "clip_fraction": 0.0}
        aux_sum = 0.0
        updates = 0
        aux = self.auxiliary_loss
        aux_weight = aux.weight(self.iteration) if aux is not None else 0.0
        with self._critic_thread() as critic_thread:
            for _ in range(cfg.update_epochs):
                perm = self.np_rng.permutation(num_envs)
                for env_ids in np.array_split(perm, cfg.num_minibatches):
                    mb = self.minibatch(env_ids)
                    self.optimizer.zero_grad()
                    if critic_thread is not None:  # the critic's forward, loss and backward beside the actor's
                        critic_pass = critic_thread.submit(self._critic_pass, mb)
                        mean = self.model.act_sequence(mb["obs"], mb["episode_starts"],
                                                       mb["initial_state"][..., :self.model.actor_state_size])[0]
                    else:
                        mean, value, _ = self.model.forward_sequence(
                            mb["obs"], mb["episode_starts"], mb["initial_state"], self._privileged_input(mb),
                            detach_value_features=self.detach_value_from_shared_trunk)
                    std = self.model.action_std()
                    dist = torch.distributions.Normal(mean, std)
                    log_ratio = dist.log_prob(mb["raw_actions"]).sum(-1) - mb["log_probs"]
                    ratio = log_ratio.exp()
                    adv, old_mean = mb["advantages"], mb["means"]
                    if cfg.normalize_advantages:
                        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                    policy_loss = torch.max(-adv * ratio,
                                            -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                    entropy = dist.entropy().sum(-1).mean()
                    if critic_thread is not None:
                        loss = policy_loss - cfg.entropy_coef * entropy
                    else:
                        value_loss = self._value_loss(value, mb)
                        loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                    if aux_weight > 0:
                        aux_loss = aux.loss()
                        loss = loss + aux_weight * aux_loss
                        aux_sum += aux_loss.item()

                    with torch.no_grad():
                        # Analytic KL(old || new) of the diagonal Gaussians (old std from the rollout).
                        old_std = self._rollout_std
                        kl = (torch.log(std / old_std) + (old_std**2 + (old_mean - mean) ** 2) / (2 * std**2)
                              - 0.5).sum(-1).mean().item()
                        approx_kl = ((ratio - 1) - log_ratio).mean().item()  # CleanRL's estimator, on the samples
                        clip_fraction = ((ratio - 1).abs() > cfg.clip_coef).float().mean().item()
                    if cfg.lr_schedule == "adaptive":
                        lr = self.optimizer.param_groups[0]["lr"]
                        if kl > 2.0 * cfg.desired_kl:
                            lr = max(cfg.min_learning_rate, lr / 1.5)
                        elif kl < 0.5 * cfg.desired_kl:
                            lr = min(cfg.max_learning_rate, lr * 1.5)
                        for group in self.optimizer.param_groups:
                            group["lr"] = lr
                    loss.backward()
                    if critic_thread is not None:
                        value_loss = critic_pass.result()
                    torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)
                    self.optimizer.step()
                    for key, v in (("policy_loss", policy_loss.item()), ("value_loss", value_loss.item()),
                                   ("entropy", entropy.item()), ("kl", kl), ("approx_kl", approx_kl),
                                   ("clip_fraction", clip_fraction)):
                        sums[key] += v
                    updates += 1
        stats = {k: v / updates for k, v in sums.items()}
        stats.update(self._auxiliary_figures(aux_sum / updates, aux_weight))
        if self.critic_warmup_iterations:
            stats["critic_warmup"] = 0.0
        stats.update(self._rollout_value_stats())
        return stats

    def _value_loss(self, value: torch.Tensor, mb: dict[str, torch.Tensor]) -> torch.Tensor:
        """The value loss of a minibatch (clipped around the rollout's values with ``clip_value_loss``)."""
        cfg = self.config.ppo
        ret, old_value = mb["returns"], mb["values"]
        if cfg.clip_value_loss:
            clipped = old_value + (value - old_value).clamp(-cfg.value_clip_coef, cfg.value_clip_coef)
            return 0.5 * torch.max((value - ret) ** 2, (clipped - ret) ** 2).mean()
        return 0.5 * ((value - ret) ** 2).mean()

    def _critic_pass(self, mb: dict[str, torch.Tensor]) -> torch.Tensor:
        """A separate critic's share of a minibatch: forward, value loss, backward; returns the loss."""
        value = self.model.value_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"],
                                          self._privileged_input(mb))
        value_loss = self._value_loss(value, mb)
        (self.config.ppo.value_coef * value_loss).backward()
        return value_loss

    @property
    def side_by_side(self) -> bool:
        """Whether the update runs the actor's and the critic's passes on two threads (TrainConfig.update_side_by_side)."""
        cfg = self.config
        return cfg.update_side_by_side and self.model.separate_critic and cfg.update_torch_threads >= 2

    def _critic_thread(self):
        """A one-thread pool for the critic's pass when the update runs side by side, else a null context."""
        if not self.side_by_side:
            return contextlib.nullcontext()
        return ThreadPoolExecutor(1, thread_name_prefix="critic", initializer=torch.set_num_threads, initargs=(1,))

    # --- one iteration ------------------------------------------------------------------------
    def iterate(self) -> dict[str, float]:
        """Collect, update; returns the CSV row of this iteration."""
        cfg = self.config
        if cfg.ppo.lr_schedule == "linear":
            frac = max(0.0, 1.0 - self.iteration / self.total_iterations)
            for group in self.optimizer.param_groups:
                group["lr"] = cfg.ppo.learning_rate * frac
        self._tell_progress()
        t0 = time.perf_counter()
        rollout = self.collect()
        t1 = time.perf_counter()
        if cfg.update_torch_threads:
            torch.set_num_threads(1 if self.side_by_side else cfg.update_torch_threads)
        try:
            losses = self.update()
        finally:
            torch.set_num_threads(cfg.torch_threads)
        t2 = time.perf_counter()
        steps = cfg.num_envs * cfg.ppo.horizon
        self.iteration += 1
        self.env_steps += steps
        self.wall_time_s += t2 - t0
        row = {"iteration": self.iteration, "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
               "env_steps_per_s": steps / (t2 - t0), "update_s": t2 - t1, "iteration_s": t2 - t0,
               "stage": self.stages.stage}
        row.update(rollout)
        row.update(losses)
        # The next iteration's stage, now: a checkpoint of this iteration then holds the env in the
        # stage a resume at these env steps recomputes.
        self._apply_stage()
        return row

    # --- checkpoints --------------------------------------------------------------------------
    def policy_checkpoint(self) -> Checkpoint:
        """The current policy as an in-memory Checkpoint (copied net, frozen normalizer copy)."""
        model = RecurrentActorCritic(self.env.obs_dim, self.env.action_dim, self.config.network,
                                     privileged_dim=self.privileged_dim)
        model.load_state_dict(self.model.state_dict())
        model.eval()
        normalizer = ObservationNormalizer(self.env.obs_dim, clip=self.config.ppo.observation_clip)
        normalizer.load_state_dict(self.obs_normalizer.state_dict())
        if not self.config.ppo.normalize_observations:
            normalizer.stats.mean[:] = 0.0
            normalizer.stats.var[:] = 1.0 - normalizer.epsilon
            normalizer.clip = float("inf")
        normalizer.training = False
        meta = {"action_squash": self.config.ppo.action_squash, "fingerprint": self.fingerprint,
                "observation_layout": [[n, s.start, s.stop] for n, s in self.env.observation_layout],
                "action_layout": [[n, s.start, s.stop] for n, s in self.env.action_layout]}
        return Checkpoint(model=model, normalizer=normalizer, meta=meta, path=Path("."))

    def _trained_randomization(self) -> dict[str, Any] | None:
        """The domain randomization this policy trained under (profile and resolved ranges), or None
        for an env without one (the toy env)."""
        rand = getattr(self.env_config, "randomization", None)
        return None if rand is None else {**to_dict(rand), "enabled": rand.enabled}

    def save(self, path: str | Path) -> Path:
        """Write a full checkpoint directory (policy + training state) atomically; returns its path."""
        path = Path(path)
        tmp = path.with_name(f".tmp-{path.name}")
        if tmp.exists():
            shutil.rmtree(tmp)
        policy = self.policy_checkpoint()
        save_checkpoint(
            tmp, policy.model, policy.normalizer,
            observation_layout=self.env.observation_layout, action_layout=self.env.action_layout,
            action_squash=self.config.ppo.action_squash, fingerprint=self.fingerprint,
            configs={"train": to_dict(self.config), "env": to_dict(self.env_config),
                     "network": to_dict(self.config.network), "ppo": to_dict(self.config.ppo)},
            extra_meta={"training": {"env_kind": self.config.env_kind, "iteration": self.iteration,
                                     "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
                                     "seed": self.config.seed, "stage": self.stages.stage,
                                     # randomization is not in the fingerprint (the nominal graph runs it)
                                     "randomization": self._trained_randomization()}},
        )
        ts = tmp / "training_state"
        ts.mkdir()
        # A torch.save file: loaded with weights_only=True (torch's restricted unpickler: tensors and
        # plain containers only, no code), the one pickle-format file of a training checkpoint.
        torch.save(self.optimizer.state_dict(), ts / "optimizer.pt")
        save_tensors(ts / "tensors.safetensors", {
            "torch_rng": self.torch_rng.get_state(), "state": self.state,
            "episode_starts": self.episode_starts.to(torch.uint8),
        })
        arrays = {"obs": np.asarray(self.obs), "episode_return": self.episode_return,
                  "recent_episodes": np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3),
                  "episode_flags": self.episode_flags.astype(np.uint8),
                  "recent_flags": np.array(self.recent_flags, dtype=np.float64).reshape(-1, len(EPISODE_FLAGS)),
                  "obs_normalizer_raw.mean": self.obs_normalizer.stats.mean,
                  "obs_normalizer_raw.var": self.obs_normalizer.stats.var,
                  "obs_normalizer_raw.count": np.array(self.obs_normalizer.stats.count)}
        if self.privileged_dim:
            arrays["privileged"] = np.asarray(self.privileged)
            arrays.update({f"privileged_normalizer.{k}": v
                           for k, v in self.privileged_normalizer.stats.state_dict().items()})
        arrays.update({f"return_scaler.{k}": v for k, v in self.return_scaler.state_dict().items()})
        save_numpy({k: np.ascontiguousarray(v) for k, v in arrays.items()}, str(ts / "arrays.safetensors"))
        env_state = hasattr(self.env, "state_dict")
        if env_state:
            save_numpy({k: np.ascontiguousarray(v) for k, v in self.env.state_dict().items()},
                       str(ts / "env.safetensors"))
        (ts / "trainer.json").write_text(json.dumps({
            "iteration": self.iteration, "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
            "np_rng": self.np_rng.bit_generator.state, "env_state_saved": env_state,
            "best_validation": self.best_validation,
            "flags_reported": list(self.flags_reported) if self.flags_reported is not None else None,
        }))
        seal(tmp)  # meta.json's sha256: the weights, the normalizer and every training_state/ file
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
        return path

    def _read_training_checkpoint(self, path: Path, fields: tuple[str, ...], what: str) -> tuple[dict, dict]:
        """Check a full training checkpoint against this run (every file's sha256, the fingerprint, the
        config ``fields``), load its weights, observation / privileged normalizers and return scaler;
        returns (trainer.json, arrays). Every refusal is one CheckpointError or ConfigError naming the file."""
        from safetensors.torch import load_file

        ts = path / "training_state"
        if not (ts / "trainer.json").is_file():
            raise CheckpointError(f"{path} has no training_state/ (a policy-only checkpoint cannot be resumed "
                                  "or warm-started from)")
        meta = read_meta(path)
        recorded = meta.get("sha256") if isinstance(meta.get("sha256"), dict) else {}
        verify_files(path, meta, required=sorted(set(checkpoint_files(path)) | set(recorded)))
        check_fingerprint(meta["fingerprint"], self.fingerprint)
        saved = load_config(TrainConfig, path / "configs" / "train.yaml")
        for name in fields:
            if getattr(saved, name) != getattr(self.config, name):
                raise ConfigError(f"cannot {what} {path}: config field {name!r} differs "
                                  f"(checkpoint {getattr(saved, name)!r}, now {getattr(self.config, name)!r})")
        model_file = path / "model.safetensors"
        try:
            weights = load_file(str(model_file))
        except Exception as exc:  # noqa: BLE001 - safetensors raises its own SafetensorError (no public base)
            raise CheckpointError(f"{model_file} cannot be read as safetensors ({exc}); restore the checkpoint") from exc
        load_state_dict(self.model, weights, model_file)
        arrays_file = ts / "arrays.safetensors"
        arrays = load_arrays(arrays_file)
        load_state_dict(self.obs_normalizer, {k.split(".")[1]: v for k, v in arrays.items()
                                              if k.startswith("obs_normalizer_raw.")}, arrays_file)
        if self.privileged_dim:
            load_state_dict(self.privileged_normalizer, {k.split(".")[1]: v for k, v in arrays.items()
                                                         if k.startswith("privileged_normalizer.")}, arrays_file)
        load_state_dict(self.return_scaler, {k.split(".")[1]: v for k, v in arrays.items()
                                             if k.startswith("return_scaler.")}, arrays_file)
        try:
            info = json.loads((ts / "trainer.json").read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise CheckpointError(f"{ts / 'trainer.json'} is unreadable ({exc}); restore the checkpoint") from exc
        if not isinstance(info, dict):
            raise CheckpointError(f"{ts / 'trainer.json'} holds no JSON object; restore the checkpoint")
        return info, arrays

    def _warm_start(self, path: Path) -> None:
        """Start from another run's checkpoint (``TrainConfig.init_from``): weights, normalizers, return
        scaler and the iteration / env-step / wall-time counters; optimizer and episodes fresh."""
        if not path.is_absolute() and not path.exists():
            path = Path(__file__).resolve().parent.parent / path
        info, _ = self._read_training_checkpoint(path, ("network", "num_envs", "env_kind"), "warm-start from")
        self.iteration, self.env_steps = info["iteration"], info["env_steps"]
        self.wall_time_s = info["wall_time_s"]
        self._apply_stage()
        self._tell_progress()
        print(f"warm start from {path}: iteration {self.iteration}, {self.env_steps} env steps, "
              f"{self.wall_time_s:.0f} s of training so far", flush=True)

    def load(self, path: str | Path) -> None:
        """Restore a full checkpoint written by :meth:`save` (exact resume); one that cannot be restored
        whole is refused with a CheckpointError or ConfigError naming the file."""
        path = Path(path)
        ts = path / "training_state"
        info, arrays = self._read_training_checkpoint(path, ("network", "ppo", "num_envs", "seed", "env_kind"),
                                                      "resume")
        load_state_dict(self.optimizer, load_torch_state(ts / "optimizer.pt"), ts / "optimizer.pt")
        tensors_file = ts / "tensors.safetensors"
        tensors = load_tensors(tensors_file)
        env_state = load_arrays(ts / "env.safetensors") if info.get("env_state_saved") else None
        try:
            self._restore(info, arrays, tensors, env_state)
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as exc:
            if isinstance(exc, CheckpointError):
                raise
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise CheckpointError(f"{ts} does not fit this run ({type(exc).__name__}: {first[:200]}); "
                                  "restore the checkpoint or start a new run dir") from exc

    def _restore(self, info: dict, arrays: dict, tensors: dict, env_state: dict | None) -> None:
        """The rollout, RNG and env state of :meth:`load`, from its files' contents."""
        self.torch_rng.set_state(tensors["torch_rng"])
        self.state = tensors["state"].clone()
        self.episode_starts = tensors["episode_starts"].bool()
        self.obs = arrays["obs"]
        self.episode_return = arrays["episode_return"]
        self.recent_episodes = deque(map(tuple, arrays["recent_episodes"]), maxlen=self.config.num_envs)
        # (checkpoints from before the pressed/grasped/lifted shares carry no flags: start them empty)
        if "episode_flags" in arrays:
            self.episode_flags = arrays["episode_flags"].astype(bool).reshape(self.episode_flags.shape)
            self.recent_flags = deque(map(tuple, arrays["recent_flags"].reshape(-1, len(EPISODE_FLAGS))),
                                      maxlen=self.config.num_envs)
        reported = info.get("flags_reported")
        self.flags_reported = tuple(reported) if reported is not None else None
        if self.privileged_dim:
            self.privileged = arrays["privileged"]
        self.np_rng.bit_generator.state = info["np_rng"]
        self.iteration, self.env_steps = info["iteration"], info["env_steps"]
        self.wall_time_s = info["wall_time_s"]
        self.best_validation = info.get("best_validation")
        self._apply_stage()  # before the env state: it was saved in this stage's curriculum
        self._tell_progress()
        if env_state is not None and hasattr(self.env, "load_state_dict"):
            self.env.load_state_dict(env_state)
        else:
            # The env cannot restore mid-episode state: start fresh episodes from resume-specific seeds.
            self.obs = self.env.reset(training_seeds(self.config.seed, self.config.num_envs) + 1 + info["iteration"])
            self.privileged = self._privileged_observation()
            self.state = self.model.initial_state(self.config.num_envs)
            self.episode_starts[:] = True
            self.episode_return[:] = 0.0
            self.episode_flags[:] = False
            print(f"warning: {type(self.env).__name__} has no state_dict/load_state_dict; "
                  "resumed with fresh episodes (resume is exact except for the env state)", flush=True)

    # --- validation ---------------------------------------------------------------------------
    def validate(self) -> dict[str, float]:
        """Deterministic policy on validation seeds (never the evaluation seeds), from the nominal
        start (a start-state curriculum is off there); success and task success."""
        from tog_policy.policy import Policy
        from training.evaluate import run_trials
        from training.seeds import validation_seeds

        if self._validation_env is None:
            self._validation_env, _, _ = make_env(self.config.env_kind,
                                                  nominal_start(self.config.env_kind,
                                                                self.config.env_at(self.env_steps)),
                                                  self.config.validation_envs, self.config.physics_threads,
                                                  self.config.synergy_path)
        env = self._validation_env
        policy = Policy(self.policy_checkpoint(), batch_size=env.num_envs)
        records = run_trials(policy, env, validation_seeds(self.config.seed, self.config.validation_trials))
        return validation_row(records, env)

    # --- the loop -----------------------------------------------------------------------------
    def checkpoint_dirs(self) -> list[Path]:
        """Complete periodic checkpoints of this run, oldest first."""
        return periodic_checkpoints(self.run_dir, "training_state/trainer.json")

    def train(self, resume: bool = False, max_iterations: int | None = None) -> list[dict[str, float]]:
        """Run until total_env_steps / max_wall_time_s / max_iterations; log CSV, checkpoint; returns rows."""
        cfg = self.config
        if self.run_dir is None:
            raise ValueError("train() needs a run_dir for logs and checkpoints")
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "checkpoints").mkdir(exist_ok=True)
        if resume and self.checkpoint_dirs():
            latest = self.checkpoint_dirs()[-1]
            self.load(latest)
            print(f"resumed from {latest} at iteration {self.iteration} ({self.env_steps} env steps)", flush=True)
        elif resume:
            print(f"--resume: no checkpoint in {self.run_dir / 'checkpoints'}; starting fresh", flush=True)
        (self.run_dir / "train.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        record_segment(self.run_dir, self.iteration, self.env_steps)
        if self.pretraining is not None:
            t0 = time.perf_counter()
            stats = self.pretraining()
            if stats is not None:
                self.env_steps += stats.get("env_steps", 0)
                (self.run_dir / "pretrain.json").write_text(json.dumps(stats, indent=2))
            self.wall_time_s += time.perf_counter() - t0  # pretraining counts as training time
        log = MetricsLog(self.run_dir / "metrics.csv", keep_until=self.iteration,
                         later_columns=VALIDATION_COLUMNS if cfg.validation_every else ())
        board = tensorboard_writer(self.run_dir / "tensorboard")
        bar = ProgressBar(cfg.total_env_steps, "train", stream=sys.stdout, unit="env steps",
                          time_limit_s=cfg.max_wall_time_s or None)
        bar.start(self.env_steps, self.wall_time_s)
        rows = []
        done_iterations = 0
        try:
            while self.env_steps < cfg.total_env_steps:
                if cfg.max_wall_time_s and self.wall_time_s >= cfg.max_wall_time_s:
                    break
                if max_iterations is not None and done_iterations >= max_iterations:
                    break
                row = self.iterate()
                done_iterations += 1
                if cfg.validation_every and self.iteration % cfg.validation_every == 0:
                    row.update(self.validate())
                    # Best: task success, then success, then return (early on every rate is 0).
                    score = [row["val_task_success_rate"], row["val_success_rate"], row["val_episode_return"]]
                    best = self.best_validation if isinstance(self.best_validation, list) else None
                    if best is None or score > best:
                        self.best_validation = score
                        self.save(self.run_dir / "best")
                record_row(log, board, row, self.env_steps)
                rows.append(row)
                if self.iteration % cfg.log_every == 0:
                    bar.update(self.env_steps, self.wall_time_s, progress_line(row))
                if self.iteration % cfg.checkpoint_every == 0:
                    self._periodic_checkpoint()
        finally:
            bar.close()
            if board is not None:
                board.close()
        if not self.checkpoint_dirs() or self.checkpoint_dirs()[-1].name != f"iter_{self.iteration:06d}":
            self._periodic_checkpoint()
        return rows

    def _periodic_checkpoint(self) -> None:
        save_periodic_checkpoint(self.save, self.run_dir, self.iteration, self.config.keep_checkpoints,
                                 "training_state/trainer.json")


def periodic_checkpoints(run_dir: Path, marker: str) -> list[Path]:
    """``run_dir/checkpoints/iter_*`` holding ``marker`` (the file a checkpoint writes last, so one
    cut short by a kill does not count), oldest first; the trainers' and the library run's layout."""
    root = Path(run_dir) / "checkpoints"
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.name.startswith("iter_") and (p / marker).is_file())


def save_periodic_checkpoint(save: Callable[[Path], Any], run_dir: Path, iteration: int, keep: int,
                             marker: str) -> None:
    """``save(run_dir/checkpoints/iter_NNNNNN)``, then remove all but the newest ``keep`` complete ones."""
    save(Path(run_dir) / "checkpoints" / f"iter_{iteration:06d}")
    for old in periodic_checkpoints(run_dir, marker)[:-keep]:
        shutil.rmtree(old)


def validation_row(records: dict, env) -> dict[str, float]:
    """A validation's figures for metrics.csv from its trial records (``training.evaluate.run_trials``):
    ``VALIDATION_COLUMNS`` and, per object and intent, ``val_task_success_<object>_<intent>`` (a
    cell that one intent's part fails shows there during training, not only in the final
    evaluation: the bulb's handoff under PCA d2, its use under joint)."""
    from training.evaluate import summarize

    summary = summarize(records, None, object_names(env), intent_names(env), cells=True)
    row = {"val_success_rate": summary["success_rate"], "val_task_success_rate": summary["task_success_rate"],
           "val_intent_accuracy": summary["intent_accuracy"], "val_episode_return": summary["mean_episode_return"]}
    for cell, figures in summary["cells"].items():
        row["val_task_success_" + cell.replace("/", "_")] = figures["task_success_rate"]
    return row


def record_row(log: MetricsLog, board, row: dict, env_steps: int) -> None:
    """One iteration's row into metrics.csv and, when there is a writer, TensorBoard (its set
    values, at ``env_steps``): both trainers' way of logging an iteration."""
    log.write(row)
    if board is not None:
        for key, value in row.items():
            if value is not None:
                board.add_scalar(key, value, env_steps)


def tensorboard_writer(path: Path):
    """A TensorBoard SummaryWriter (``tensorboard --logdir runs/``); None, saying so once, when the
    ``tensorboard`` package is missing (it is in requirements.txt; the CSV is always written)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as exc:
        print(f"warning: no TensorBoard logging ({exc}); pip install -r requirements.txt", flush=True)
        return None
    return SummaryWriter(str(path))


class MetricsLog:
    """metrics.csv, one row per iteration; on resume, rows after the resumed iteration are dropped.

    The header is the first row's keys plus ``later_columns`` (keys that appear only in some rows,
    e.g. validation figures), written once; a missing value is an empty cell. A key the header
    lacks (a resumed run whose instruments grew) extends the header, rewriting the file once.
    """

    def __init__(self, path: Path, keep_until: int, later_columns: tuple[str, ...] = ()):
        self.path = path
        self.later_columns = tuple(later_columns)
        self.fields: list[str] | None = None
        if path.is_file():
            with path.open() as f:
                reader = csv.DictReader(f)
                self.fields = reader.fieldnames
                rows = [r for r in reader if int(r["iteration"]) <= keep_until]
            with path.open("w", newline="") as f:
                writer = csv.DictWriter(f, self.fields)
                writer.writeheader()
                writer.writerows(rows)

    def write(self, row: dict[str, float]) -> None:
        """Append a row (the header is fixed when the file is created; see the class docstring)."""
        if self.fields is None or not set(row) <= set(self.fields):
            old = []
            if self.path.is_file() and self.fields is not None:
                with self.path.open() as f:
                    old = list(csv.DictReader(f))
            wanted = list(row) + [k for k in self.later_columns if k not in row]
            self.fields = list(self.fields or []) + [k for k in wanted if k not in (self.fields or [])]
            with self.path.open("w", newline="") as f:
                writer = csv.DictWriter(f, self.fields, restval="")
                writer.writeheader()
                writer.writerows(old)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields, restval="").writerow(row)


def progress_line(row: dict[str, float]) -> str:
    """One line: iteration, env-steps/s, success, shares, episode return, reward terms, KL, LR, time shares."""
    terms = " ".join(f"{k[5:]}={v:.3f}" for k, v in row.items() if k.startswith("term_"))
    shares = " ".join(f"{k[6:]} {row[k]:.2f}" for k in SHARE_COLUMNS if k in row)
    it_s = row["iteration_s"]
    line = (f"it {row['iteration']} {row['env_steps'] / 1e6:.2f}M steps "
            f"{row['env_steps_per_s']:.0f} steps/s | success {row['success_rate']:.3f} "
            f"lifted {row['lifted_rate']:.3f} {shares + ' ' if shares else ''}return {row['episode_return']:.2f} | "
            f"{terms} | kl {row['kl']:.4f} clip {row['clip_fraction']:.3f} ev {row['explained_variance']:.2f} "
            f"lr {row['learning_rate']:.2e} std {row['action_std']:.3f} | "
            f"physics {100 * row['physics_s'] / it_s:.0f}% forward {100 * row['forward_s'] / it_s:.0f}% "
            f"update {100 * row['update_s'] / it_s:.0f}%")
    if "val_success_rate" in row:
        line += f" | val success {row['val_success_rate']:.3f} task {row['val_task_success_rate']:.3f}"
    return line
