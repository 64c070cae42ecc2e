"""Recurrent PPO for tog, CleanRL-style: config, GAE, rollout storage, update, trainer, in that order.

Why our own PPO and not rl_games or skrl: tog trains in one process on 2 CPU cores, with a
recurrent policy over a numpy-batched MuJoCo env. rl_games and skrl are built around GPU
vector envs and are not installed here (the project does not add them); a compact PPO we can
read top to bottom (like CleanRL's ``ppo_continuous_action.py`` + ``ppo_atari_lstm.py``) keeps
the hot path to the env step, one small GRU forward and one update, and lets us save the full
training state for an exact resume. No throughput comparison against rl_games/skrl was made
for that reason; the probe in ``shared/specs/compute_budget.md`` (GRU 128, horizon 32, 4 epochs
x 4 minibatches split by env, lr 3e-4, observation normalization, return scaling) is the
setting this trainer's defaults follow.

Algorithm, per iteration:
1. Collect ``horizon`` steps from ``num_envs`` envs with the stochastic policy, keeping the
   recurrent state across iterations and zeroing it where an episode starts.
2. GAE(gamma, lambda) on (return-scaled) rewards; time-limit truncations bootstrap with the
   value of the last observed state (the env auto-resets, so the final observation is gone).
3. ``update_epochs`` epochs over minibatches of whole envs: each env's rollout is cut into
   sequences of ``bptt_length`` steps, replayed from the recurrent state stored at the start
   of each sequence, with the same episode-start masks as in the rollout (truncated BPTT).
   Clipped surrogate, optional clipped value loss, entropy bonus, gradient clipping.
4. Learning rate: constant, linear decay, or adaptive on the KL between old and new policy.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import yaml
from safetensors.numpy import load_file as load_numpy
from safetensors.numpy import save_file as save_numpy

from tog_policy.checkpoint import (
    Checkpoint,
    CheckpointError,
    check_fingerprint,
    load_tensors,
    save_checkpoint,
    save_tensors,
)
from tog_policy.network import NetworkConfig, RecurrentActorCritic, squash_action
from tog_policy.normalization import ObservationNormalizer, ReturnScaler
from tog_sim.config import ConfigError, load_config, to_dict
from training.demos import DemoConfig, Demonstrations, collect_demonstrations
from training.envs import env_fingerprint, intent_names, make_env, object_names
from training.seeds import training_seeds


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters."""

    horizon: int = 32
    """Env steps collected per env per iteration (rollout length)."""
    bptt_length: int = 0
    """Length of the BPTT sequences the rollout is cut into (0: the whole horizon); must divide horizon."""
    update_epochs: int = 4
    """Passes over the rollout per iteration."""
    num_minibatches: int = 4
    """Minibatches per epoch; the rollout is split by env, so num_envs must be divisible by it."""
    gamma: float = 0.99
    """Discount factor per control step."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_coef: float = 0.2
    """Surrogate clipping range."""
    clip_value_loss: bool = False
    """Clip the value update to +-value_clip_coef around the rollout's value (PPO2-style)."""
    value_clip_coef: float = 0.2
    """Clipping range of the value update when clip_value_loss is on."""
    value_coef: float = 0.5
    """Weight of the value loss."""
    entropy_coef: float = 1e-3
    """Weight of the entropy bonus."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    learning_rate: float = 3e-4
    """Adam learning rate (the start value for the linear and adaptive schedules)."""
    lr_schedule: Literal["constant", "linear", "adaptive"] = "adaptive"
    """constant; linear decay to 0 over total_env_steps; adaptive (rsl_rl's rule, per minibatch):
    x1/1.5 when KL > 2 desired_kl, x1.5 below half. Measured on the toy env: adaptive reached
    0.96 / 0.76 success in 200k steps (2 seeds), constant and linear 3e-4 and a once-per-iteration
    adaptive rule 0.00; on the grasp env it drove the rate to 1e-5 within 5 iterations, hence the
    min_learning_rate floor of 1e-4."""
    desired_kl: float = 0.01
    """Target KL(old || new) per minibatch for the adaptive schedule."""
    min_learning_rate: float = 1e-4
    """Lower bound of the adaptive learning rate."""
    max_learning_rate: float = 3e-3
    """Upper bound of the adaptive learning rate."""
    normalize_advantages: bool = True
    """Standardize advantages per minibatch."""
    normalize_observations: bool = True
    """Running mean/var observation normalization (saved with the checkpoint, frozen at eval)."""
    observation_clip: float = 5.0
    """Clip of normalized observations."""
    scale_returns: bool = True
    """Divide rewards by the running std of the discounted return."""
    bootstrap_time_limits: bool = True
    """Treat time-limit ends as truncations (bootstrap with the value) rather than terminal states."""
    action_squash: Literal["clip", "tanh"] = "clip"
    """How the Gaussian sample maps into [-1, 1]: clip (CleanRL) or tanh."""

    def __post_init__(self) -> None:
        if self.horizon <= 0 or self.update_epochs <= 0 or self.num_minibatches <= 0:
            raise ValueError("horizon, update_epochs and num_minibatches must be positive")
        if self.bptt_length and self.horizon % self.bptt_length:
            raise ValueError(f"bptt_length {self.bptt_length} must divide horizon {self.horizon}")


@dataclass(frozen=True)
class TrainConfig:
    """A training run: env, network, PPO, seeds, length and checkpointing (one YAML file)."""

    env_kind: Literal["grasp", "toy"] = "grasp"
    """grasp: the MuJoCo env (tog_sim.env.BatchedGraspEnv); toy: the point-mass TEST ENV."""
    env: dict[str, Any] = field(default_factory=dict)
    """Overrides of the env's config dataclass (EnvConfig or ToyEnvConfig); unknown keys are rejected."""
    synergy_path: str | None = None
    """Synergy artifact for pca/vae hand actions (None: the default artifact for the env's mode and dim)."""
    seed: int = 0
    """Run seed: network init, action sampling, minibatch order and the training env seeds."""
    num_envs: int = 256
    """Parallel envs."""
    physics_threads: int = 2
    """Threads the env steps physics on."""
    torch_threads: int = 1
    """torch intra-op threads (1: physics gets the other core)."""
    total_env_steps: int = 30_000_000
    """Stop after this many env (control) steps."""
    max_wall_time_s: float = 0.0
    """Stop after this much training wall time, summed over resumes (0: no limit)."""
    checkpoint_every: int = 50
    """Save a checkpoint every this many iterations (and at the end)."""
    keep_checkpoints: int = 3
    """Periodic checkpoints kept (older ones deleted; the best validation checkpoint is kept apart)."""
    validation_every: int = 0
    """Validate every this many iterations on validation seeds (0: never); the best is copied to best/."""
    validation_trials: int = 60
    """Trials per validation (spread evenly over object x intent cells)."""
    validation_envs: int = 60
    """Envs of the separate validation env."""
    log_every: int = 1
    """Print a progress line every this many iterations (the CSV gets every iteration)."""
    stagger_episode_starts: bool = False
    """Start each env's first episode at a random step of its time limit, so that the envs'
    episodes are out of phase and every rollout holds every phase of the task (IsaacGymEnvs
    randomizes its progress buffer the same way); only the first episode of each env is shorter."""
    ppo: PPOConfig = PPOConfig()
    """PPO hyperparameters."""
    demos: DemoConfig = DemoConfig()
    """Behaviour-cloning warm start from scripted demonstrations (training.demos; off by default)."""
    network: NetworkConfig = NetworkConfig()
    """Actor-critic network."""

    def __post_init__(self) -> None:
        if self.num_envs % self.ppo.num_minibatches:
            raise ValueError(f"num_envs {self.num_envs} must be divisible by "
                             f"ppo.num_minibatches {self.ppo.num_minibatches}")


def load_train_config(path: str | Path | dict | None) -> TrainConfig:
    """Load a TrainConfig from YAML (unknown keys rejected, listing the valid ones).

    A file may start from another: ``base: ../default.yaml`` (relative to the file) loads that
    one first and applies this file's keys over it, mappings merged key by key. So an
    experiment arm states only how it differs from the shipped policy's config.
    """
    if isinstance(path, (str, Path)):
        return load_config(TrainConfig, resolve_config_file(Path(path)))
    return load_config(TrainConfig, path)


def resolve_config_file(path: Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The dict of a training YAML with its ``base`` chain applied (see ``load_train_config``)."""
    path = path.resolve()
    if path in _seen:
        raise ConfigError(f"{path}: 'base' chain loops: {' -> '.join(map(str, _seen + (path,)))}")
    if not path.is_file():
        where = f" (the base of {_seen[-1]})" if _seen else ""
        raise ConfigError(f"training config {path}{where} does not exist; the committed ones are in "
                          f"training/configs/")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: 'base' must be a file path, got {base!r}")
    return _merge(resolve_config_file(path.parent / base, _seen + (path,)), data)


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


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

    def __init__(self, horizon: int, num_envs: int, obs_dim: int, action_dim: int, state_shape: tuple[int, ...]):
        t, n = horizon, num_envs
        self.obs = torch.zeros(t, n, obs_dim)  # normalized, as the policy saw it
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
# Trainer
# ---------------------------------------------------------------------------------------------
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
        obs_dim, action_dim = self.env.obs_dim, self.env.action_dim
        torch.manual_seed(config.seed)
        self.model = RecurrentActorCritic(obs_dim, action_dim, config.network)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.ppo.learning_rate, eps=1e-5)
        self.obs_normalizer = ObservationNormalizer(obs_dim, clip=config.ppo.observation_clip)
        self.return_scaler = ReturnScaler(config.num_envs, config.ppo.gamma)
        self.np_rng = np.random.default_rng(config.seed)
        self.torch_rng = torch.Generator().manual_seed(config.seed)
        state_shape = tuple(self.model.initial_state(config.num_envs).shape)
        self.storage = RolloutStorage(config.ppo.horizon, config.num_envs, obs_dim, action_dim, state_shape)
        self.obs = self.env.reset(training_seeds(config.seed, config.num_envs))
        if config.stagger_episode_starts:
            self.env.episode_step[:] = self.np_rng.integers(0, self.env_config.episode_steps, config.num_envs)
        self.state = self.model.initial_state(config.num_envs)
        self.episode_starts = torch.ones(config.num_envs, dtype=torch.bool)
        self.episode_return = np.zeros(config.num_envs)
        self.recent_episodes: deque = deque(maxlen=config.num_envs)  # (success, lifted, return)
        self.iteration = 0
        self.env_steps = 0
        self.wall_time_s = 0.0
        self.best_validation: list[float] | None = None
        self._validation_env = None
        self.demos: Demonstrations | None = None

    @property
    def total_iterations(self) -> int:
        return math.ceil(self.config.total_env_steps / (self.config.num_envs * self.config.ppo.horizon))

    # --- collection ---------------------------------------------------------------------------
    def _normalize(self, obs: np.ndarray, update: bool) -> torch.Tensor:
        if not self.config.ppo.normalize_observations:
            return torch.from_numpy(np.asarray(obs, dtype=np.float32))
        self.obs_normalizer.training = update
        return torch.from_numpy(self.obs_normalizer(obs))

    @torch.no_grad()
    def collect(self) -> dict[str, float]:
        """Fill the storage with one rollout; returns episode and reward-term statistics and timings."""
        cfg, st = self.config.ppo, self.storage
        self._rollout_std = self.model.action_std().detach().clone()
        timing = {"physics_s": 0.0, "forward_s": 0.0}
        term_sums: dict[str, float] = {}
        reward_sum = 0.0
        finished = {"episodes": 0, "diverged": 0.0}
        update_normalizer = not (self.config.demos.source != "none" and self.config.demos.freeze_normalizer)
        for t in range(cfg.horizon):
            obs = self._normalize(self.obs, update=update_normalizer)
            st.obs[t], st.episode_starts[t], st.states[t] = obs, self.episode_starts, self.state
            t0 = time.perf_counter()
            mean, value, self.state = self.model(obs, self.episode_starts, self.state)
            std = self.model.action_std()
            raw = mean + std * torch.randn(mean.shape, generator=self.torch_rng)
            log_prob = torch.distributions.Normal(mean, std).log_prob(raw).sum(-1)
            action = squash_action(raw, cfg.action_squash).numpy()
            t1 = time.perf_counter()
            self.obs, reward, terms, done, info = self.env.step(action)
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
            if done.any():
                finished["episodes"] += int(done.sum())
                finished["diverged"] += float(np.asarray(info["diverged"], bool)[done].sum())
                self.recent_episodes.extend(zip(np.asarray(info["success"], bool)[done].astype(float),
                                                np.asarray(info["lifted"], bool)[done].astype(float),
                                                self.episode_return[done]))
                self.episode_return[done] = 0.0
        t0 = time.perf_counter()
        _, next_value, _ = self.model(self._normalize(self.obs, update=False), self.episode_starts, self.state)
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
        stats.update(timing)
        return stats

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
               for name in ("obs", "episode_starts", "raw_actions", "means", "log_probs", "values",
                            "advantages", "returns")}
        init = st.states[::length][:, :, idx].transpose(0, 1)  # (layers, chunks, B, S)
        out["initial_state"] = init.reshape(init.shape[0], -1, init.shape[-1])
        return out

    # --- demonstrations (training.demos) ---------------------------------------------------------
    def ensure_demonstrations(self) -> Demonstrations | None:
        """Collect the scripted demonstrations once (deterministic for the config); None when off."""
        cfg = self.config
        if cfg.demos.source == "none":
            return None
        if self.demos is None:
            self.demos = collect_demonstrations(cfg.demos, cfg.env_kind, cfg.env, cfg.seed, cfg.physics_threads,
                                                cfg.synergy_path)
        return self.demos

    def bc_loss(self, episode_ids: np.ndarray) -> torch.Tensor:
        """Mean squared error between the actor's mean action and the demonstrated action."""
        demos = self.demos
        steps, _, obs_dim = demos.obs.shape
        obs = demos.obs[:, episode_ids].reshape(-1, obs_dim)
        obs = self._normalize(obs, update=False).reshape(steps, len(episode_ids), obs_dim)
        starts = torch.zeros(steps, len(episode_ids), dtype=torch.bool)
        starts[0] = True
        mean, _, _ = self.model.forward_sequence(obs, starts, self.model.initial_state(len(episode_ids)))
        return ((mean - torch.from_numpy(demos.actions[:, episode_ids])) ** 2).mean()

    def pretrain(self, log=print) -> dict[str, float]:
        """Behaviour cloning of the demonstrations before PPO (normalizer fitted on them first)."""
        demos, dc = self.ensure_demonstrations(), self.config.demos
        if demos is None or dc.pretrain_updates <= 0:
            return {}
        t0 = time.perf_counter()
        if self.config.ppo.normalize_observations:
            self._normalize(demos.obs.reshape(-1, demos.obs.shape[-1]), update=True)
        optimizer = torch.optim.Adam(self.model.parameters(), lr=dc.pretrain_learning_rate)

        def fit(updates: int) -> tuple[float, float]:
            first = last = float("nan")
            for step in range(updates):
                ids = self.np_rng.choice(self.demos.episodes, min(dc.pretrain_batch, self.demos.episodes),
                                         replace=False)
                loss = self.bc_loss(ids)
                optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.config.ppo.max_grad_norm)
                optimizer.step()
                first = loss.item() if step == 0 else first
                last = loss.item()
            return first, last

        first, last = fit(dc.pretrain_updates)
        episodes_run = demos.collected
        stats = {"bc_pretrain_loss_first": first, "bc_pretrain_loss_last": last, "demo_episodes": demos.episodes,
                 "demo_success_rate": demos.success_rate}
        log(f"behaviour cloning: {dc.pretrain_updates} updates, loss {first:.4f} -> {last:.4f} "
            f"({time.perf_counter() - t0:.0f} s)")
        if dc.dagger_rounds:
            from tog_policy.policy import Policy
            from training.demos import dagger_round

            rounds = []
            weights = None
            best = (-1.0, None, -1)  # (cell-balanced success, weights, round whose policy it is)

            def run(k: int, cell_weights):
                snapshot = {name: t.detach().clone() for name, t in self.model.state_dict().items()}
                policy = Policy(self.policy_checkpoint(), batch_size=dc.dagger_envs)
                out = dagger_round(lambda o, p=policy: p.act(o, deterministic=True), dc, self.config.env_kind,
                                   self.config.env, self.config.seed, k, self.config.physics_threads,
                                   self.config.synergy_path, cell_weights)
                rates = [v for v in out[3].values() if v is not None]
                return out, float(np.mean(rates)) if rates else 0.0, snapshot

            for k in range(dc.dagger_rounds + (1 if dc.dagger_keep_best else 0)):
                (obs, actions, learner_success, per_cell), balanced, snapshot = run(k, weights)
                episodes_run += dc.dagger_envs
                if balanced > best[0]:
                    best = (balanced, snapshot, k)
                if k == dc.dagger_rounds:  # the measurement of the final policy: no data, no training
                    rounds.append({"learner_success": learner_success, "learner_success_per_cell": per_cell,
                                   "balanced_success": balanced, "measurement_only": True})
                    break
                if dc.dagger_focus:
                    rates = np.array([1.0 - (v if v is not None else 0.0) for v in per_cell.values()])
                    weights = rates + 0.1
                self.demos = Demonstrations(np.concatenate([self.demos.obs, obs], axis=1),
                                            np.concatenate([self.demos.actions, actions], axis=1),
                                            self.demos.success_rate, self.demos.collected)
                first, last = fit(dc.dagger_updates)
                rounds.append({"learner_success": learner_success, "learner_success_per_cell": per_cell,
                               "balanced_success": balanced, "loss_first": first, "loss_last": last,
                               "episodes": self.demos.episodes})
                log(f"DAgger round {k + 1}: the cloned policy succeeded in {learner_success:.2f} of "
                    f"{dc.dagger_envs} episodes; BC on {self.demos.episodes} episodes, loss {first:.4f} -> {last:.4f}")
            stats["dagger_rounds"] = rounds
            if dc.dagger_keep_best:
                self.model.load_state_dict(best[1])
                stats["dagger_kept"] = {"policy_of_round": best[2], "balanced_success": best[0]}
                log(f"DAgger: kept the policy measured in round {best[2] + 1} "
                    f"(cell-balanced success {best[0]:.2f} on its round's episodes)")
        stats["bc_pretrain_s"] = time.perf_counter() - t0
        # the demonstration and DAgger episodes are env steps of this run too
        stats["env_steps"] = episodes_run * getattr(self.env_config, "episode_steps", 0)
        return stats

    def _critic_warmup(self) -> dict[str, float]:
        """One iteration's epochs fitting only the value head to the rollout's returns."""
        cfg, st = self.config.ppo, self.storage
        if getattr(self, "_value_optimizer", None) is None:
            self._value_optimizer = torch.optim.Adam(self.model.value.parameters(),
                                                     lr=self.config.demos.critic_warmup_learning_rate)
        losses = []
        for _ in range(cfg.update_epochs):
            for env_ids in np.array_split(self.np_rng.permutation(st.rewards.shape[1]), cfg.num_minibatches):
                mb = self.minibatch(env_ids)
                with torch.no_grad():
                    features = self.model.features_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"])
                value_loss = 0.5 * ((self.model.value(features).squeeze(-1) - mb["returns"]) ** 2).mean()
                self._value_optimizer.zero_grad()
                value_loss.backward()
                self._value_optimizer.step()
                losses.append(value_loss.item())
        return {"policy_loss": 0.0, "value_loss": float(np.mean(losses)), "entropy": 0.0, "kl": 0.0,
                "clip_fraction": 0.0, "bc_loss": 0.0, "bc_weight": 0.0, "critic_warmup": 1.0,
                **self._rollout_value_stats()}

    def _rollout_value_stats(self) -> dict[str, float]:
        """Explained variance of the rollout's values, learning rate and action std (every update's row)."""
        st = self.storage
        values, returns = st.values.flatten(), st.returns.flatten()
        var = returns.var().item()
        return {"explained_variance": float("nan") if var == 0 else 1.0 - (returns - values).var().item() / var,
                "learning_rate": self.optimizer.param_groups[0]["lr"],
                "action_std": self.model.action_std().mean().item()}

    def update(self) -> dict[str, float]:
        """PPO epochs over minibatches of envs with truncated BPTT; returns loss statistics."""
        cfg, st = self.config.ppo, self.storage
        num_envs = st.rewards.shape[1]
        sums = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "kl": 0.0, "clip_fraction": 0.0,
                "bc_loss": 0.0}
        updates = 0
        bc_weight = self.config.demos.bc_weight(self.iteration) if self.demos is not None else 0.0
        if self.demos is not None and self.config.demos.warming_up(self.iteration):
            return self._critic_warmup()
        for _ in range(cfg.update_epochs):
            perm = self.np_rng.permutation(num_envs)
            for env_ids in np.array_split(perm, cfg.num_minibatches):
                mb = self.minibatch(env_ids)
                if self.config.demos.source != "none" and self.config.demos.value_detached:
                    features = self.model.features_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"])
                    mean = self.model.action_mean(features)
                    value = self.model.value(features.detach()).squeeze(-1)
                else:
                    mean, value, _ = self.model.forward_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"])
                std = self.model.action_std()
                dist = torch.distributions.Normal(mean, std)
                log_ratio = dist.log_prob(mb["raw_actions"]).sum(-1) - mb["log_probs"]
                ratio = log_ratio.exp()
                adv, ret, old_value, old_mean = mb["advantages"], mb["returns"], mb["values"], mb["means"]
                if cfg.normalize_advantages:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                if cfg.clip_value_loss:
                    clipped = old_value + (value - old_value).clamp(-cfg.value_clip_coef, cfg.value_clip_coef)
                    value_loss = 0.5 * torch.max((value - ret) ** 2, (clipped - ret) ** 2).mean()
                else:
                    value_loss = 0.5 * ((value - ret) ** 2).mean()
                entropy = dist.entropy().sum(-1).mean()
                loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                bc = torch.zeros(())
                if bc_weight > 0:
                    ids = self.np_rng.choice(self.demos.episodes, min(self.config.demos.bc_batch, self.demos.episodes),
                                             replace=False)
                    bc = self.bc_loss(ids)
                    loss = loss + bc_weight * bc

                with torch.no_grad():
                    # Analytic KL(old || new) of the diagonal Gaussians (old std from the rollout).
                    old_std = self._rollout_std
                    kl = (torch.log(std / old_std) + (old_std**2 + (old_mean - mean) ** 2) / (2 * std**2)
                          - 0.5).sum(-1).mean().item()
                    clip_fraction = ((ratio - 1).abs() > cfg.clip_coef).float().mean().item()
                if cfg.lr_schedule == "adaptive":
                    lr = self.optimizer.param_groups[0]["lr"]
                    if kl > 2.0 * cfg.desired_kl:
                        lr = max(cfg.min_learning_rate, lr / 1.5)
                    elif kl < 0.5 * cfg.desired_kl:
                        lr = min(cfg.max_learning_rate, lr * 1.5)
                    for group in self.optimizer.param_groups:
                        group["lr"] = lr
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                for key, v in (("policy_loss", policy_loss.item()), ("value_loss", value_loss.item()),
                               ("entropy", entropy.item()), ("kl", kl), ("clip_fraction", clip_fraction),
                               ("bc_loss", bc.item())):
                    sums[key] += v
                updates += 1
        stats = {k: v / updates for k, v in sums.items()}
        stats.update(self._rollout_value_stats())
        stats["bc_weight"] = bc_weight
        return stats

    # --- one iteration ------------------------------------------------------------------------
    def iterate(self) -> dict[str, float]:
        """Collect, update; returns the CSV row of this iteration."""
        cfg = self.config
        if cfg.ppo.lr_schedule == "linear":
            frac = max(0.0, 1.0 - self.iteration / self.total_iterations)
            for group in self.optimizer.param_groups:
                group["lr"] = cfg.ppo.learning_rate * frac
        t0 = time.perf_counter()
        rollout = self.collect()
        t1 = time.perf_counter()
        losses = self.update()
        t2 = time.perf_counter()
        steps = cfg.num_envs * cfg.ppo.horizon
        self.iteration += 1
        self.env_steps += steps
        self.wall_time_s += t2 - t0
        row = {"iteration": self.iteration, "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
               "env_steps_per_s": steps / (t2 - t0), "update_s": t2 - t1, "iteration_s": t2 - t0}
        row.update(rollout)
        row.update(losses)
        return row

    # --- checkpoints --------------------------------------------------------------------------
    def policy_checkpoint(self) -> Checkpoint:
        """The current policy as an in-memory Checkpoint (copied net, frozen normalizer copy)."""
        model = RecurrentActorCritic(self.env.obs_dim, self.env.action_dim, self.config.network)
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
                                     "seed": self.config.seed}},
        )
        ts = tmp / "training_state"
        ts.mkdir()
        torch.save(self.optimizer.state_dict(), ts / "optimizer.pt")
        save_tensors(ts / "tensors.safetensors", {
            "torch_rng": self.torch_rng.get_state(), "state": self.state,
            "episode_starts": self.episode_starts.to(torch.uint8),
        })
        arrays = {"obs": np.asarray(self.obs), "episode_return": self.episode_return,
                  "recent_episodes": np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3),
                  "obs_normalizer_raw.mean": self.obs_normalizer.stats.mean,
                  "obs_normalizer_raw.var": self.obs_normalizer.stats.var,
                  "obs_normalizer_raw.count": np.array(self.obs_normalizer.stats.count)}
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
        }))
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
        return path

    def load(self, path: str | Path) -> None:
        """Restore a full checkpoint written by :meth:`save` (exact resume)."""
        path = Path(path)
        ts = path / "training_state"
        if not (ts / "trainer.json").is_file():
            raise CheckpointError(f"{path} has no training_state/ (a policy-only checkpoint cannot be resumed)")
        meta = json.loads((path / "meta.json").read_text())
        check_fingerprint(meta["fingerprint"], self.fingerprint)
        saved_train = load_config(TrainConfig, path / "configs" / "train.yaml")
        for name in ("network", "ppo", "num_envs", "seed", "env_kind"):
            if getattr(saved_train, name) != getattr(self.config, name):
                raise ConfigError(f"cannot resume {path}: config field {name!r} differs "
                                  f"(checkpoint {getattr(saved_train, name)!r}, now {getattr(self.config, name)!r})")
        from safetensors.torch import load_file

        self.model.load_state_dict(load_file(str(path / "model.safetensors")))
        self.optimizer.load_state_dict(torch.load(ts / "optimizer.pt", weights_only=True))
        tensors = load_tensors(ts / "tensors.safetensors")
        self.torch_rng.set_state(tensors["torch_rng"])
        self.state = tensors["state"].clone()
        self.episode_starts = tensors["episode_starts"].bool()
        arrays = load_numpy(str(ts / "arrays.safetensors"))
        self.obs = arrays["obs"]
        self.episode_return = arrays["episode_return"]
        self.recent_episodes = deque(map(tuple, arrays["recent_episodes"]), maxlen=self.config.num_envs)
        self.obs_normalizer.load_state_dict({k.split(".")[1]: v for k, v in arrays.items()
                                             if k.startswith("obs_normalizer_raw.")})
        self.return_scaler.load_state_dict({k.split(".")[1]: v for k, v in arrays.items()
                                            if k.startswith("return_scaler.")})
        info = json.loads((ts / "trainer.json").read_text())
        if info["env_state_saved"] and hasattr(self.env, "load_state_dict"):
            self.env.load_state_dict(load_numpy(str(ts / "env.safetensors")))
        else:
            # The env cannot restore mid-episode state: start fresh episodes from resume-specific seeds.
            self.obs = self.env.reset(training_seeds(self.config.seed, self.config.num_envs) + 1 + info["iteration"])
            self.state = self.model.initial_state(self.config.num_envs)
            self.episode_starts[:] = True
            self.episode_return[:] = 0.0
            print(f"warning: {type(self.env).__name__} has no state_dict/load_state_dict; "
                  "resumed with fresh episodes (resume is exact except for the env state)", flush=True)
        self.np_rng.bit_generator.state = info["np_rng"]
        self.iteration, self.env_steps = info["iteration"], info["env_steps"]
        self.wall_time_s = info["wall_time_s"]
        self.best_validation = info.get("best_validation")

    # --- validation ---------------------------------------------------------------------------
    def validate(self) -> dict[str, float]:
        """Deterministic policy on validation seeds (never the evaluation seeds); success and task success."""
        from tog_policy.policy import Policy
        from training.evaluate import run_trials, summarize
        from training.seeds import validation_seeds

        if self._validation_env is None:
            self._validation_env, _, _ = make_env(self.config.env_kind, self.config.env,
                                                  self.config.validation_envs, self.config.physics_threads,
                                                  self.config.synergy_path)
        env = self._validation_env
        policy = Policy(self.policy_checkpoint(), batch_size=env.num_envs)
        records = run_trials(policy, env, validation_seeds(self.config.seed, self.config.validation_trials))
        summary = summarize(records, None, object_names(env), intent_names(env), cells=False)
        return {"val_success_rate": summary["success_rate"], "val_task_success_rate": summary["task_success_rate"],
                "val_intent_accuracy": summary["intent_accuracy"], "val_episode_return": summary["mean_episode_return"]}

    # --- the loop -----------------------------------------------------------------------------
    def checkpoint_dirs(self) -> list[Path]:
        """Complete periodic checkpoints of this run, oldest first."""
        root = self.run_dir / "checkpoints"
        if not root.is_dir():
            return []
        return sorted(p for p in root.iterdir() if p.name.startswith("iter_")
                      and (p / "training_state" / "trainer.json").is_file())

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
        if cfg.demos.source != "none" and cfg.demos.bc_weight(self.iteration) > 0:
            t0 = time.perf_counter()
            self.ensure_demonstrations()  # also on resume: the BC term needs them until it decays
            if self.iteration == 0:
                stats = self.pretrain()
                self.env_steps += stats.get("env_steps", 0)
                (self.run_dir / "pretrain.json").write_text(json.dumps(stats, indent=2))
            self.wall_time_s += time.perf_counter() - t0  # demonstrations and BC count as training time
        log = MetricsLog(self.run_dir / "metrics.csv", keep_until=self.iteration)
        board = tensorboard_writer(self.run_dir / "tensorboard")
        rows = []
        done_iterations = 0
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
            log.write(row)
            if board is not None:
                for key, value in row.items():
                    board.add_scalar(key, value, self.env_steps)
            rows.append(row)
            if self.iteration % cfg.log_every == 0:
                print(progress_line(row, cfg.total_env_steps), flush=True)
            if self.iteration % cfg.checkpoint_every == 0:
                self._periodic_checkpoint()
        if not self.checkpoint_dirs() or self.checkpoint_dirs()[-1].name != f"iter_{self.iteration:06d}":
            self._periodic_checkpoint()
        return rows

    def _periodic_checkpoint(self) -> None:
        self.save(self.run_dir / "checkpoints" / f"iter_{self.iteration:06d}")
        for old in self.checkpoint_dirs()[:-self.config.keep_checkpoints]:
            shutil.rmtree(old)


def tensorboard_writer(path: Path):
    """A TensorBoard SummaryWriter when ``tensorboard`` is installed, else None (the CSV is always written)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(path))


class MetricsLog:
    """metrics.csv, one row per iteration; on resume, rows after the resumed iteration are dropped."""

    def __init__(self, path: Path, keep_until: int):
        self.path = path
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
        """Append a row (columns fixed by the first row written; new keys are added to the header)."""
        if self.fields is None or not set(row) <= set(self.fields):
            old = []
            if self.path.is_file() and self.fields is not None:
                with self.path.open() as f:
                    old = list(csv.DictReader(f))
            self.fields = list(self.fields or []) + [k for k in row if k not in (self.fields or [])]
            with self.path.open("w", newline="") as f:
                writer = csv.DictWriter(f, self.fields)
                writer.writeheader()
                writer.writerows(old)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow(row)


def progress_line(row: dict[str, float], total_env_steps: int) -> str:
    """One line: progress, env-steps/s, success, episode return, reward terms, KL, LR, time shares."""
    frac = row["env_steps"] / total_env_steps
    bar = "#" * int(20 * min(1.0, frac))
    terms = " ".join(f"{k[5:]}={v:.3f}" for k, v in row.items() if k.startswith("term_"))
    it_s = row["iteration_s"]
    line = (f"[{bar:<20}] {100 * frac:5.1f}% it {row['iteration']} {row['env_steps'] / 1e6:.2f}M steps "
            f"{row['env_steps_per_s']:.0f} steps/s | success {row['success_rate']:.3f} "
            f"lifted {row['lifted_rate']:.3f} return {row['episode_return']:.2f} | {terms} | "
            f"kl {row['kl']:.4f} lr {row['learning_rate']:.2e} std {row['action_std']:.3f} | "
            f"physics {100 * row['physics_s'] / it_s:.0f}% forward {100 * row['forward_s'] / it_s:.0f}% "
            f"update {100 * row['update_s'] / it_s:.0f}%")
    if "val_success_rate" in row:
        line += f" | val success {row['val_success_rate']:.3f} task {row['val_task_success_rate']:.3f}"
    return line


def override_config(config: TrainConfig, **changes: Any) -> TrainConfig:
    """A copy of ``config`` with top-level fields replaced (tests, benchmarks)."""
    return replace(config, **changes)
