"""Recurrent PPO for tog, CleanRL-style: rollout storage, GAE, collection, the update, in that order.

Per iteration (CleanRL's ``ppo_continuous_action.py`` + ``ppo_atari_lstm.py``, on 2 CPU cores):
``horizon`` steps of ``num_envs`` envs with the stochastic policy, the recurrent state carried over
and zeroed where an episode starts; GAE on return-scaled rewards, time limits bootstrapped with the
last observed state's value; ``update_epochs`` epochs of minibatches of whole envs, replayed in
``bptt_length``-step sequences from the stored state (truncated BPTT). Elsewhere: the config
(``training.config``), the run directory (``training.run_dir``), stages (``training.stages``), the
env's interface (``training.env_protocol``), the row's instruments (``training.instruments``) and
imitation (``training.imitation``: a pre-training step, the one :class:`AuxiliaryLoss`, a critic warm-up).
"""

from __future__ import annotations

import contextlib
import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from tog_policy.network import RecurrentActorCritic, apply_init_log_std, squash_action
from tog_policy.normalization import ObservationNormalizer, ReturnScaler
from training.config import TrainConfig
from training.env_protocol import TrainingEnv, check_training_env, privileged_width
from training.envs import env_fingerprint, make_env
from training.imitation import Imitation
from training.instruments import EpisodeLog, value_figures
from training.run_dir import RunDirectory
from training.seeds import training_seeds
from training.stages import StageSchedule

UPDATE_FIGURES = ("policy_loss", "value_loss", "entropy", "kl", "approx_kl", "clip_fraction")  # minibatch means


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


class AuxiliaryLoss(Protocol):
    """A loss the PPO update adds to its own, ``weight(iteration) * loss()`` per minibatch; the row
    gets ``<name>_loss`` (mean unweighted loss over the iteration's minibatches) and ``<name>_weight``."""

    name: str

    def weight(self, iteration: int) -> float:
        """Weight at PPO iteration ``iteration`` (0-based); 0 skips the term (no loss computed)."""

    def loss(self) -> torch.Tensor:
        """One minibatch's unweighted loss (a scalar with gradients into the trainer's model)."""


class Trainer(RunDirectory):
    """Builds env, net and optimizer from a TrainConfig; collects and updates. The run directory
    (train, save, load, validate: :class:`training.run_dir.RunDirectory`) is the other half."""

    def __init__(self, config: TrainConfig, run_dir: str | Path | None = None):
        self.config = config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        torch.set_num_threads(config.torch_threads)
        env, self.env_config, self.decoder = make_env(config.env_kind, config.env, config.num_envs,
                                                      config.physics_threads, config.synergy_path)
        self.env: TrainingEnv = check_training_env(env, config.env_kind)
        self.fingerprint = env_fingerprint(self.env, self.env_config, self.decoder)
        self.fingerprint["env_kind"] = config.env_kind
        self.stages = StageSchedule(config, self.env_config)
        obs_dim, action_dim = self.env.obs_dim, self.env.action_dim
        self.privileged_dim = privileged_width(self.env, config.network.critic_inputs)
        torch.manual_seed(config.seed)
        self.model = RecurrentActorCritic(obs_dim, action_dim, config.network, privileged_dim=self.privileged_dim)
        apply_init_log_std(self.model, config.network, self.env.action_layout)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.ppo.learning_rate, eps=1e-5)
        clip = config.ppo.observation_clip
        self.obs_normalizer = ObservationNormalizer(obs_dim, clip=clip)
        self.privileged_normalizer = ObservationNormalizer(self.privileged_dim, clip=clip) if self.privileged_dim else None
        self.return_scaler = ReturnScaler(config.num_envs, config.ppo.gamma)
        self.np_rng = np.random.default_rng(config.seed)
        self.torch_rng = torch.Generator().manual_seed(config.seed)
        self.storage = RolloutStorage(config.ppo.horizon, config.num_envs, obs_dim, action_dim,
                                      tuple(self.model.initial_state(config.num_envs).shape), self.privileged_dim)
        self.iteration, self.env_steps, self.wall_time_s = 0, 0, 0.0
        self.env.set_training_progress(0)
        self.obs = self.env.reset(training_seeds(config.seed, config.num_envs))
        if config.stagger_episode_starts:
            self.env.episode_step[:] = self.np_rng.integers(0, self.env_config.episode_steps, config.num_envs)
        self.privileged = self.env.privileged_observation() if self.privileged_dim else None
        self.state = self.model.initial_state(config.num_envs)
        self.episode_starts = torch.ones(config.num_envs, dtype=torch.bool)
        self.episodes = EpisodeLog(config.num_envs)
        self.best_validation: list[float] | None = None
        self._validation_env: TrainingEnv | None = None  # built at the first validation
        if config.init_from and not (self.run_dir is not None and self.checkpoint_dirs()):
            # (a run dir with checkpoints is resumed by train(resume=True); its source may be gone)
            self._warm_start(Path(config.init_from))
        self._value_optimizer: torch.optim.Optimizer | None = None
        self._rollout_std = self.model.action_std().detach().clone()
        self.imitation = Imitation(self) if config.demos.source != "none" else None
        demos = config.demos if self.imitation is not None else None  # the settings the imitation needs
        self.critic_warmup_learning_rate = demos.critic_warmup_learning_rate if demos else 1e-3
        self.detach_value_from_shared_trunk = bool(demos and demos.value_detached)
        self.update_observation_normalizer = not (demos and demos.freeze_normalizer)
        self._critic_warmup_override: int | None = None

    @property
    def auxiliary_loss(self) -> AuxiliaryLoss | None:
        """The update's auxiliary loss: the imitation's BC term once it has demonstrations."""
        return self.imitation if self.imitation is not None and self.imitation.active else None

    @property
    def critic_warmup_iterations(self) -> int:
        """First iterations that fit only the critic (the actor frozen): the imitation's, or as set."""
        if self._critic_warmup_override is None and self.imitation is not None:
            return self.imitation.critic_warmup_iterations
        return self._critic_warmup_override or 0

    @critic_warmup_iterations.setter
    def critic_warmup_iterations(self, iterations: int) -> None:
        self._critic_warmup_override = int(iterations)

    @property
    def side_by_side(self) -> bool:
        """Whether the update runs the actor's and the critic's passes on two threads (TrainConfig.update_side_by_side)."""
        return self.config.update_side_by_side and self.model.separate_critic and self.config.update_torch_threads >= 2

    def apply_stage(self) -> None:
        """Put the training and validation envs in the stage in force at ``env_steps`` (``stages``)."""
        if self.stages.apply(self.env_steps, self.env, self._validation_env):
            self.env_config = self.env.config

    def normalize(self, x: np.ndarray | None, update: bool, normalizer: ObservationNormalizer | None = None):
        """Observations (or with ``normalizer`` the privileged state) as the net sees them; ``update``:
        fold them into the running statistics."""
        if x is None:
            return None
        if not self.config.ppo.normalize_observations:
            return torch.from_numpy(np.asarray(x, dtype=np.float32))
        normalizer = self.obs_normalizer if normalizer is None else normalizer
        normalizer.training = update
        return torch.from_numpy(normalizer(x))

    # --- collection ---------------------------------------------------------------------------
    @torch.no_grad()
    def collect(self) -> dict[str, float]:
        """Fill the storage with one rollout; returns episode and reward-term statistics and timings."""
        cfg, st = self.config.ppo, self.storage
        self._rollout_std = self.model.action_std().detach().clone()
        timing = {"physics_s": 0.0, "forward_s": 0.0}
        self.episodes.begin_iteration()
        for t in range(cfg.horizon):
            obs = self.normalize(self.obs, update=self.update_observation_normalizer)
            privileged = self.normalize(self.privileged, True, self.privileged_normalizer)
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
            self.privileged = self.env.privileged_observation() if self.privileged_dim else None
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
            self.episodes.step(reward, terms, done, info)
        t0 = time.perf_counter()
        _, next_value, _ = self.model(self.normalize(self.obs, update=False), self.episode_starts, self.state,
                                      self.normalize(self.privileged, False, self.privileged_normalizer))
        timing["forward_s"] += time.perf_counter() - t0
        st.advantages[:], st.returns[:] = compute_gae(st.rewards, st.values, st.dones, next_value,
                                                      cfg.gamma, cfg.gae_lambda)
        return {**self.episodes.figures(), **timing}

    # The episodes' figures (training.instruments) under the trainer's names.
    _track_flags = property(lambda self: self.episodes.track_flags)
    _flag_shares = property(lambda self: self.episodes.flag_shares)
    recent_flags = property(lambda self: self.episodes.recent_flags)
    episode_flags = property(lambda self: self.episodes.episode_flags)

    # --- update -------------------------------------------------------------------------------
    def minibatch(self, env_ids: np.ndarray) -> dict[str, torch.Tensor]:
        """The rollout of ``env_ids`` cut into BPTT sequences, (bptt_length, chunks * B, ...), each from
        the recurrent state stored at its first step (``initial_state``) with the rollout's starts."""
        st = self.storage
        length = self.config.ppo.bptt_length or st.rewards.shape[0]
        idx = torch.from_numpy(np.asarray(env_ids))

        def chunk(x: torch.Tensor) -> torch.Tensor:  # (T, B, ...) -> (length, T/length * B, ...), chunk-major
            t, b = x.shape[:2]
            return x.reshape(t // length, length, b, *x.shape[2:]).transpose(0, 1).reshape(
                length, t // length * b, *x.shape[2:])

        out = {name: chunk(getattr(st, name)[:, idx])
               for name in ("obs", "privileged", "episode_starts", "raw_actions", "means", "log_probs", "values",
                            "advantages", "returns")}
        out["privileged"] = out["privileged"] if self.privileged_dim else None  # what the critic reads
        init = st.states[::length][:, :, idx].transpose(0, 1)  # (layers, chunks, B, S)
        out["initial_state"] = init.reshape(init.shape[0], -1, init.shape[-1])
        return out

    def _minibatches(self):
        """Each epoch's minibatches of whole envs, in an order drawn from the run's RNG."""
        cfg = self.config.ppo
        for _ in range(cfg.update_epochs):
            for env_ids in np.array_split(self.np_rng.permutation(self.config.num_envs), cfg.num_minibatches):
                yield self.minibatch(env_ids)

    def update(self) -> dict[str, float]:
        """PPO epochs over minibatches of envs with truncated BPTT; returns loss statistics."""
        cfg = self.config.ppo
        aux = self.auxiliary_loss
        aux_weight = aux.weight(self.iteration) if aux is not None else 0.0
        figures, aux_losses = [], []
        with self._critic_thread() as critic_thread:
            for mb in self._minibatches():
                self.optimizer.zero_grad()
                if critic_thread is not None:  # the critic's forward, loss and backward beside the actor's
                    critic_pass = critic_thread.submit(self._critic_pass, mb)
                    actor_state = mb["initial_state"][..., :self.model.actor_state_size]
                    with self._update_autocast():
                        mean = self.model.act_sequence(mb["obs"], mb["episode_starts"], actor_state)[0].float()
                else:
                    with self._update_autocast():
                        mean, value, _ = self.model.forward_sequence(
                            mb["obs"], mb["episode_starts"], mb["initial_state"], mb["privileged"],
                            detach_value_features=self.detach_value_from_shared_trunk)
                    mean, value = mean.float(), value.float()
                std = self.model.action_std()
                dist = torch.distributions.Normal(mean, std)
                log_ratio = dist.log_prob(mb["raw_actions"]).sum(-1) - mb["log_probs"]
                ratio = log_ratio.exp()
                adv = mb["advantages"]
                if cfg.normalize_advantages:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                entropy = dist.entropy().sum(-1).mean()
                if critic_thread is not None:
                    loss = policy_loss - cfg.entropy_coef * entropy
                else:
                    value_loss = self._value_loss(value, mb)
                    loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                if aux_weight > 0:
                    aux_loss = aux.loss()
                    loss = loss + aux_weight * aux_loss
                    aux_losses.append(aux_loss.item())
                with torch.no_grad():
                    # Analytic KL(old || new) of the diagonal Gaussians (old std from the rollout).
                    old_std = self._rollout_std
                    kl = (torch.log(std / old_std) + (old_std**2 + (mb["means"] - mean) ** 2) / (2 * std**2)
                          - 0.5).sum(-1).mean().item()
                    approx_kl = ((ratio - 1) - log_ratio).mean().item()  # CleanRL's estimator, on the samples
                    clip_fraction = ((ratio - 1).abs() > cfg.clip_coef).float().mean().item()
                if cfg.lr_schedule == "adaptive":
                    self._adapt_learning_rate(kl)
                loss.backward()
                if critic_thread is not None:
                    value_loss = critic_pass.result()
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                figures.append((policy_loss.item(), value_loss.item(), entropy.item(), kl, approx_kl, clip_fraction))
        stats = {key: sum(column) / len(figures) for key, column in zip(UPDATE_FIGURES, zip(*figures))}
        return {**stats, **self._more_figures(sum(aux_losses) / len(figures), aux_weight, warmup=0.0)}

    def _value_loss(self, value: torch.Tensor, mb: dict[str, torch.Tensor]) -> torch.Tensor:
        """A minibatch's value loss (clipped around the rollout's values with ``clip_value_loss``)."""
        cfg, ret, old_value = self.config.ppo, mb["returns"], mb["values"]
        if cfg.clip_value_loss:
            clipped = old_value + (value - old_value).clamp(-cfg.value_clip_coef, cfg.value_clip_coef)
            return 0.5 * torch.max((value - ret) ** 2, (clipped - ret) ** 2).mean()
        return 0.5 * ((value - ret) ** 2).mean()

    def _critic_pass(self, mb: dict[str, torch.Tensor]) -> torch.Tensor:
        """A separate critic's share of a minibatch: forward, value loss, backward; returns the loss."""
        with self._update_autocast():  # autocast is per thread: this pass may run on the critic's
            value = self.model.value_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"],
                                              mb["privileged"])
        value_loss = self._value_loss(value.float(), mb)
        (self.config.ppo.value_coef * value_loss).backward()
        return value_loss

    def _update_autocast(self):
        """The update's forward passes in ``update_precision`` (a null context for float32)."""
        if self.config.update_precision == "bfloat16":
            return torch.autocast("cpu", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _critic_thread(self):
        """A one-thread pool for the critic's pass when the update runs side by side, else a null context."""
        if self.side_by_side:
            return ThreadPoolExecutor(1, thread_name_prefix="critic", initializer=torch.set_num_threads, initargs=(1,))
        return contextlib.nullcontext()

    def _adapt_learning_rate(self, kl: float) -> None:
        """rsl_rl's adaptive rule, per minibatch: x1/1.5 when KL > 2 desired_kl, x1.5 below half."""
        cfg, lr = self.config.ppo, self.optimizer.param_groups[0]["lr"]
        if kl > 2.0 * cfg.desired_kl:
            lr = max(cfg.min_learning_rate, lr / 1.5)
        elif kl < 0.5 * cfg.desired_kl:
            lr = min(cfg.max_learning_rate, lr * 1.5)
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def _critic_warmup(self) -> dict[str, float]:
        """One iteration's epochs fitting only the critic to the rollout's returns (the actor frozen)."""
        if self._value_optimizer is None:
            self._value_optimizer = torch.optim.Adam(self.model.critic_parameters(),
                                                     lr=self.critic_warmup_learning_rate)
        losses = []
        for mb in self._minibatches():
            with self._update_autocast():
                value = self.model.value_sequence(mb["obs"], mb["episode_starts"], mb["initial_state"],
                                                  mb["privileged"])
            value_loss = 0.5 * ((value.float() - mb["returns"]) ** 2).mean()
            self._value_optimizer.zero_grad()
            value_loss.backward()
            self._value_optimizer.step()
            losses.append(value_loss.item())
        return {**dict.fromkeys(UPDATE_FIGURES, 0.0), "value_loss": float(np.mean(losses)),
                **self._more_figures(0.0, 0.0, warmup=1.0)}

    def _more_figures(self, aux_loss: float, aux_weight: float, warmup: float) -> dict[str, float]:
        """The rest of an update's row: the auxiliary loss's figures, whether the critic warmed up
        (where there is a warm-up) and ``training.instruments.value_figures``."""
        out = {}
        if self.auxiliary_loss is not None:
            out = {f"{self.auxiliary_loss.name}_loss": aux_loss, f"{self.auxiliary_loss.name}_weight": aux_weight}
        if self.critic_warmup_iterations:
            out["critic_warmup"] = warmup
        return {**out, **value_figures(self.storage.values, self.storage.returns, self.model.action_std().detach(),
                                       self.optimizer.param_groups[0]["lr"], self.env.action_layout)}

    # --- one iteration ------------------------------------------------------------------------
    def iterate(self) -> dict[str, float]:
        """Collect, update; returns the CSV row of this iteration."""
        cfg = self.config
        steps = cfg.num_envs * cfg.ppo.horizon
        if cfg.ppo.lr_schedule == "linear":
            frac = max(0.0, 1.0 - self.iteration / math.ceil(cfg.total_env_steps / steps))
            for group in self.optimizer.param_groups:
                group["lr"] = cfg.ppo.learning_rate * frac
        self.env.set_training_progress(int(self.env_steps))
        t0 = time.perf_counter()
        rollout = self.collect()
        t1 = time.perf_counter()
        if cfg.update_torch_threads:
            torch.set_num_threads(1 if self.side_by_side else cfg.update_torch_threads)
        try:
            losses = self._critic_warmup() if self.iteration < self.critic_warmup_iterations else self.update()
        finally:
            torch.set_num_threads(cfg.torch_threads)
        t2 = time.perf_counter()
        self.iteration += 1
        self.env_steps += steps
        self.wall_time_s += t2 - t0
        row = {"iteration": self.iteration, "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
               "env_steps_per_s": steps / (t2 - t0), "update_s": t2 - t1, "iteration_s": t2 - t0,
               "stage": self.stages.stage, **rollout, **losses}
        # The next iteration's stage, now: a checkpoint of this iteration then holds the env in the
        # stage a resume at these env steps recomputes.
        self.apply_stage()
        return row
