"""Imitation warm start of PPO: behaviour cloning, DAgger and the decaying BC term (``TrainConfig.demos``).

The method (DAPG-style, Rajeswaran et al. 2018; the data: ``training.demos``): behaviour
cloning of the actor on scripted demonstrations (optionally DAgger rounds), then PPO with a BC
term in its loss whose weight decays linearly to zero, after a critic warm-up that fits the
value function to the cloned policy first. The PPO trainer is handed an :class:`Imitation`
(``training.ppo.Trainer`` builds one when ``demos.source`` is not ``none``) and asks it:

- :meth:`Imitation.before_training`, its pre-training step: collect the demonstrations (also on
  a resume while the BC term is still on) and, on a fresh run, clone them (:meth:`Imitation.pretrain`);
- :meth:`Imitation.weight` and :meth:`Imitation.loss`: the BC term, the auxiliary loss the PPO
  update adds to its own (``training.ppo.AuxiliaryLoss``), on once there are demonstrations;
- the PPO settings the cloned policy needs (``DemoConfig`` says why for each):
  :attr:`Imitation.critic_warmup_iterations` (once the demonstrations are loaded) and the
  ``critic_warmup_learning_rate``, ``value_detached`` and ``freeze_normalizer`` of its config.

It reads the trainer through :class:`ImitationHost` and never sets anything on it.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np
import torch

from tog_policy.checkpoint import Checkpoint
from tog_policy.network import RecurrentActorCritic
from training.config import DemoConfig, TrainConfig
from training.demos import Demonstrations, collect_demonstrations, dagger_round


class ImitationHost(Protocol):
    """What the imitation reads of the PPO trainer it serves."""

    config: TrainConfig
    env_config: Any
    model: RecurrentActorCritic
    np_rng: np.random.Generator
    iteration: int

    def normalize(self, obs: np.ndarray, update: bool) -> torch.Tensor:
        """Observations as the policy sees them (``update``: fold them into the running statistics)."""

    def policy_checkpoint(self) -> Checkpoint:
        """The current policy as an in-memory checkpoint."""


class Imitation:
    """The imitation phase of one PPO run (``trainer.config.demos``, whose source is not ``none``)."""

    name = "bc"
    """Row keys of the BC term: ``bc_loss``, ``bc_weight`` (the AuxiliaryLoss protocol)."""

    def __init__(self, trainer: ImitationHost):
        self.trainer = trainer
        self.config: DemoConfig = trainer.config.demos
        if self.config.source == "none":
            raise ValueError("Imitation needs demos.source other than 'none'")
        self.demos: Demonstrations | None = None

    @property
    def active(self) -> bool:
        """Whether there are demonstrations: the BC term and the critic warm-up are on from then."""
        return self.demos is not None

    @property
    def critic_warmup_iterations(self) -> int:
        """The first PPO iterations that fit only the critic: the config's once there are demonstrations."""
        return self.config.critic_warmup_iterations if self.active else 0

    # --- the data ---------------------------------------------------------------------------------
    def set_demonstrations(self, demos: Demonstrations) -> None:
        """Use ``demos``; from now on the BC term and the critic warm-up are on."""
        self.demos = demos

    def ensure_demonstrations(self) -> Demonstrations:
        """Collect the scripted demonstrations once (deterministic for the config)."""
        if self.demos is None:
            t = self.trainer.config
            self.set_demonstrations(collect_demonstrations(self.config, t.env_kind, t.env, t.seed,
                                                           t.physics_threads, t.synergy_path))
        return self.demos

    def before_training(self) -> dict | None:
        """The pre-training step: demonstrations while the BC term is on; BC (+ DAgger) on a fresh run.
        Returns the pretraining figures (for pretrain.json), None when it did not pretrain."""
        if self.config.bc_weight(self.trainer.iteration) <= 0:
            return None
        self.ensure_demonstrations()  # also on resume: the BC term needs them until it decays
        if self.trainer.iteration != 0:
            return None
        return self.pretrain()

    # --- the auxiliary loss (training.ppo.AuxiliaryLoss) --------------------------------------------
    def weight(self, iteration: int) -> float:
        """BC weight at PPO iteration ``iteration`` (DemoConfig.bc_weight; 0 without demonstrations)."""
        return self.config.bc_weight(iteration) if self.active else 0.0

    def loss(self) -> torch.Tensor:
        """The BC loss on ``bc_batch`` demonstration episodes drawn with the trainer's RNG."""
        demos = self.demos
        ids = self.trainer.np_rng.choice(demos.episodes, min(self.config.bc_batch, demos.episodes), replace=False)
        return self.bc_loss(ids)

    def bc_loss(self, episode_ids: np.ndarray) -> torch.Tensor:
        """Mean squared error between the actor's mean action and the demonstrated action."""
        t, demos = self.trainer, self.demos
        steps, _, obs_dim = demos.obs.shape
        obs = demos.obs[:, episode_ids].reshape(-1, obs_dim)
        obs = t.normalize(obs, update=False).reshape(steps, len(episode_ids), obs_dim)
        starts = torch.zeros(steps, len(episode_ids), dtype=torch.bool)
        starts[0] = True
        mean, _ = t.model.act_sequence(obs, starts, t.model.initial_actor_state(len(episode_ids)))
        return ((mean - torch.from_numpy(demos.actions[:, episode_ids])) ** 2).mean()

    # --- pretraining ------------------------------------------------------------------------------
    def pretrain(self, log=print) -> dict:
        """Behaviour cloning of the demonstrations before PPO (normalizer fitted on them first),
        then the DAgger rounds; returns the figures, ``env_steps`` the episodes it ran."""
        t, dc = self.trainer, self.config
        demos = self.ensure_demonstrations()
        if dc.pretrain_updates <= 0:
            return {}
        t0 = time.perf_counter()
        if t.config.ppo.normalize_observations:
            t.normalize(demos.obs.reshape(-1, demos.obs.shape[-1]), update=True)
        optimizer = torch.optim.Adam(t.model.parameters(), lr=dc.pretrain_learning_rate)

        def fit(updates: int) -> tuple[float, float]:
            first = last = float("nan")
            for step in range(updates):
                ids = t.np_rng.choice(self.demos.episodes, min(dc.pretrain_batch, self.demos.episodes),
                                      replace=False)
                loss = self.bc_loss(ids)
                optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(t.model.parameters(), t.config.ppo.max_grad_norm)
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
            episodes_run += self._dagger(fit, stats, log)
        stats["bc_pretrain_s"] = time.perf_counter() - t0
        # the demonstration and DAgger episodes are env steps of this run too
        stats["env_steps"] = episodes_run * getattr(t.env_config, "episode_steps", 0)
        return stats

    def _dagger(self, fit, stats: dict, log) -> int:
        """The DAgger rounds (DemoConfig.dagger_*); fills ``stats``; returns the episodes they ran."""
        from tog_policy.policy import Policy

        t, dc = self.trainer, self.config
        rounds = []
        weights = None
        best = (-1.0, None, -1)  # (cell-balanced success, weights, round whose policy it is)
        episodes_run = 0

        def run(k: int, cell_weights):
            snapshot = {name: p.detach().clone() for name, p in t.model.state_dict().items()}
            policy = Policy(t.policy_checkpoint(), batch_size=dc.dagger_envs)
            out = dagger_round(lambda o, p=policy: p.act(o, deterministic=True), dc, t.config.env_kind,
                               t.config.env, t.config.seed, k, t.config.physics_threads,
                               t.config.synergy_path, cell_weights)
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
            t.model.load_state_dict(best[1])
            stats["dagger_kept"] = {"policy_of_round": best[2], "balanced_success": best[0]}
            log(f"DAgger: kept the policy measured in round {best[2] + 1} "
                f"(cell-balanced success {best[0]:.2f} on its round's episodes)")
        return episodes_run
