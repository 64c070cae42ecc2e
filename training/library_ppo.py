"""A library PPO side by side with ours: rl_games' recurrent PPO on the Gymnasium adapter.

    python -m training.library_ppo --config training/configs/experiments/ppo_vae_d2.yaml \\
        --run-dir runs/library/ppo_vae_d2 --total-env-steps 30000000 [--resume]

Why rl_games: it is the paper authors' library (their ``TaskGraspPPO_LSTM`` runs on it), rl-games
1.6.5 installs cleanly from the package index (with gymnasium, no gym) and its ``A2CAgent`` runs
on CPU with a numpy vector env behind its ``IVecEnv`` interface.

What is rl_games' and what is ours. rl_games does the PPO: rollout with its recurrent model,
GAE, value bootstrap on time-outs (with the value of the last observed state, as ours), minibatch
epochs over sequences, clipped surrogate, its adaptive learning rate, its input / value /
advantage normalization, its bounds loss, and its asymmetric critic (``central_value_config``).
This module only drives it one iteration at a time (``agent.train_epoch()``, the loop its
``train()`` runs, without its pickle checkpoints) and adds what the comparison needs: a
``metrics.csv`` with our trainer's column names (``training.plot_runs`` draws both runs in one
figure), validation on our validation seeds with ``training.evaluate.run_trials`` from the
nominal start, and checkpoints in safetensors (the optimizer as torch.save, loaded with
``weights_only=True``, as our trainer does) with an exact resume; ``trainer.json``, written last,
records the sha256 of every other file of the checkpoint, and a resume refuses one that differs or
is not recorded (one line naming the file, exit 2). A config's ``stages`` apply as in our trainer
(``training.stages.StageSchedule``: at iteration boundaries, recomputed on resume).

Settings (:func:`rl_games_params`): our arm's wherever rl_games has the knob (num_envs, horizon,
epochs, minibatches, lr, adaptive KL target and the lr floor and ceiling, entropy, gamma, lambda,
clip, grad norm, initial log-std, GRU size, a separate critic reading the privileged state, the
staggered first episodes); the authors' ``TaskGraspPPO_LSTM`` values where ours has none (value
normalization in place of our return scaling, bounds loss 1e-4, value bootstrap). Where the library
cannot follow: the model is MLP -> GRU -> heads (ours: input MLP -> GRU -> MLP; rl_games puts the
MLP either before or after the RNN), and the asymmetric critic keeps a constant learning rate
(rl_games adapts only the actor's).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from safetensors.numpy import save_file as save_numpy

from tog_policy.checkpoint import (
    CheckpointError,
    check_hashes,
    file_sha256,
    load_arrays,
    load_state_dict,
    load_tensors,
    load_torch_state,
    save_tensors,
)
from tog_sim.config import ConfigError, to_dict
from training.config import TrainConfig, load_train_config, override_config
from training.envs import make_env, nominal_start
from training.gym_adapter import GraspVectorEnv
from training.instruments import EPISODE_FLAGS, SHARE_COLUMNS
from training.run_dir import (
    VALIDATION_COLUMNS,
    MetricsLog,
    periodic_checkpoints,
    record_row,
    record_segment,
    save_periodic_checkpoint,
    tensorboard_writer,
    validation_row,
)
from training.seeds import training_seeds, validation_seeds
from training.stages import StageSchedule

BOUNDS_LOSS_COEF = 1e-4
"""The authors' ``bounds_loss_coef`` (TaskGraspPPO_LSTM); our trainer clips instead."""


class RlGamesVecEnv:
    """rl_games' ``IVecEnv`` over :class:`GraspVectorEnv`, counting what our trainer logs.

    Observations are ``{"obs": obs, "states": obs ++ privileged}`` when the critic reads the
    privileged state, else plain arrays; ``infos["time_outs"]`` marks truncations (rl_games
    bootstraps them). Per iteration it sums the reward terms and the step reward; over the last
    ``num_envs`` finished episodes it keeps success, lifted, return and whether the episode ever
    pressed / grasped / lifted (the columns of ``training.instruments``). ``stagger_episode_steps`` > 0
    starts each env's first episode at a random step of its time limit, drawn as our trainer draws
    it for ``stagger_episode_starts`` (the first draw of ``default_rng(seed)``).
    """

    def __init__(self, env: GraspVectorEnv, seed: int, privileged_states: bool, stagger_episode_steps: int = 0):
        self.env = env
        self.num_envs = env.num_envs
        self.seed = seed
        self.privileged_states = privileged_states
        self.stagger_episode_steps = stagger_episode_steps
        self.episode_return = np.zeros(self.num_envs)
        self.episode_flags = np.zeros((self.num_envs, len(EPISODE_FLAGS)), dtype=bool)
        self.recent_episodes: deque = deque(maxlen=self.num_envs)
        self.recent_flags: deque = deque(maxlen=self.num_envs)
        self.clear_iteration()

    # --- IVecEnv ------------------------------------------------------------------------------
    def get_number_of_agents(self) -> int:
        """One agent per env."""
        return 1

    def has_action_masks(self) -> bool:
        """Continuous actions: no masks."""
        return False

    def get_env_info(self) -> dict[str, Any]:
        """Spaces for rl_games (per env)."""
        info = {"observation_space": self.env.single_observation_space,
                "action_space": self.env.single_action_space, "agents": 1, "value_size": 1}
        if self.privileged_states:
            dim = self.env.single_observation_space.shape[0] + self.env.env.privileged_dim
            info["state_space"] = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        return info

    def set_train_info(self, env_frames, *args, **kwargs) -> None:
        """rl_games tells the env steps so far before each rollout: the curriculum decays with them."""
        self.env.set_training_progress(int(env_frames))

    def reset(self):
        """Reset every env with the training seeds our trainer uses for this run seed."""
        obs, _ = self.env.reset(seed=int(training_seeds(self.seed, self.num_envs)[0]))
        if self.stagger_episode_steps:
            self.env.env.episode_step[:] = np.random.default_rng(self.seed).integers(
                0, self.stagger_episode_steps, self.num_envs)
        self.episode_return[:] = 0.0
        self.episode_flags[:] = False
        return self._observation(obs)

    def step(self, actions):
        """One step; returns (obs, reward, done, infos) as rl_games expects them."""
        obs, reward, terminated, truncated, info = self.env.step(np.asarray(actions))
        done = terminated | truncated
        for name, value in info["reward_terms"].items():
            self.term_sums[name] = self.term_sums.get(name, 0.0) + float(np.mean(value))
        self.steps += 1
        self.reward_sum += float(np.mean(reward))
        self.episode_return += reward
        for j, key in enumerate(EPISODE_FLAGS):
            self.episode_flags[:, j] |= np.asarray(info[key], bool)
        if done.any():
            self.finished += int(done.sum())
            self.diverged += int(terminated.sum())
            self.recent_episodes.extend(zip(info["success"][done].astype(float), info["lifted"][done].astype(float),
                                            self.episode_return[done]))
            self.recent_flags.extend(map(tuple, self.episode_flags[done].astype(float)))
            self.episode_return[done] = 0.0
            self.episode_flags[done] = False
        infos = {"time_outs": truncated.astype(np.float32)}
        return self._observation(obs), reward.astype(np.float32), done.astype(np.uint8), infos

    def _observation(self, obs: np.ndarray):
        if not self.privileged_states:
            return obs
        return {"obs": obs, "states": np.concatenate([obs, self.env.privileged_observation()], axis=1)}

    # --- instruments --------------------------------------------------------------------------
    def clear_iteration(self) -> None:
        """Start the per-iteration sums."""
        self.term_sums: dict[str, float] = {}
        self.steps = 0
        self.reward_sum = 0.0
        self.finished = 0
        self.diverged = 0

    def iteration_stats(self) -> dict[str, float]:
        """The row figures of our trainer's ``collect`` for the iteration just played."""
        steps = max(self.steps, 1)
        recent = np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3)
        window = recent.mean(axis=0) if len(recent) else np.full(3, np.nan)
        flags = np.array(self.recent_flags, dtype=np.float64).reshape(-1, len(EPISODE_FLAGS))
        row = {f"term_{k}": v / steps for k, v in self.term_sums.items()}
        row.update({"episodes": self.finished, "success_rate": window[0], "lifted_rate": window[1],
                    "episode_return": window[2], "diverged": self.diverged, "step_reward": self.reward_sum / steps})
        row.update({name: float(flags[:, j].mean()) if len(flags) else float("nan")
                    for j, name in enumerate(SHARE_COLUMNS)})
        return row

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The counters an exact resume needs."""
        return {"episode_return": self.episode_return, "episode_flags": self.episode_flags.astype(np.uint8),
                "recent_episodes": np.array(self.recent_episodes, dtype=np.float64).reshape(-1, 3),
                "recent_flags": np.array(self.recent_flags, dtype=np.float64).reshape(-1, len(EPISODE_FLAGS))}

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_arrays`."""
        self.episode_return[:] = arrays["episode_return"]
        self.episode_flags[:] = arrays["episode_flags"].astype(bool)
        self.recent_episodes = deque(map(tuple, arrays["recent_episodes"]), maxlen=self.num_envs)
        self.recent_flags = deque(map(tuple, arrays["recent_flags"]), maxlen=self.num_envs)


def rl_games_params(cfg: TrainConfig, vec_env: RlGamesVecEnv, run_dir: Path) -> dict[str, Any]:
    """rl_games ``A2CAgent`` params for a training config (see the module docstring for the mapping)."""
    ppo, net = cfg.ppo, cfg.network
    if ppo.lr_schedule not in ("adaptive", "constant", "linear"):
        raise ConfigError(f"lr_schedule {ppo.lr_schedule!r} has no rl_games counterpart")
    if net.rnn_layers < 1 or not net.input_mlp:
        raise ConfigError("the library arm needs a recurrent network with an input MLP (network.rnn_layers, input_mlp)")
    seq_length = ppo.bptt_length or ppo.horizon
    batch = cfg.num_envs * ppo.horizon
    if ppo.horizon % seq_length or batch % ppo.num_minibatches or (batch // ppo.num_minibatches) % seq_length:
        raise ConfigError(f"rl_games needs horizon ({ppo.horizon}) divisible by the sequence length ({seq_length}) "
                          f"and num_envs x horizon / num_minibatches ({batch} / {ppo.num_minibatches}) a multiple of it")
    if net.init_log_std_by_action:
        raise ValueError("network.init_log_std_by_action is not supported under rl_games (its sigma starts at one "
                         "constant, network.init_log_std); remove it for the library run")
    rnn = {"name": net.rnn_type, "units": net.rnn_hidden, "layers": net.rnn_layers, "before_mlp": False,
           "layer_norm": False}
    mlp = {"units": list(net.input_mlp), "activation": net.activation, "d2rl": False,
           "initializer": {"name": "default"}, "regularizer": {"name": "None"}}
    privileged = net.critic == "separate" and net.critic_inputs == "privileged"
    network = {
        "name": "actor_critic", "separate": net.critic == "separate" and not privileged,
        "space": {"continuous": {"mu_activation": "None", "sigma_activation": "None", "mu_init": {"name": "default"},
                                 "sigma_init": {"name": "const_initializer", "val": net.init_log_std},
                                 "fixed_sigma": True}},
        "mlp": mlp, "rnn": rnn,
    }
    shaper, observer = _rl_games_hooks()
    config: dict[str, Any] = {
        "name": "library_ppo", "full_experiment_name": "rl_games", "train_dir": str(run_dir),
        "env_name": "tog_grasp", "env_info": vec_env.get_env_info(), "vec_env": vec_env,
        "device": "cpu", "ppo": True, "multi_gpu": False, "mixed_precision": False, "print_stats": False,
        "normalize_input": ppo.normalize_observations, "normalize_value": True, "normalize_advantage":
            ppo.normalize_advantages, "value_bootstrap": ppo.bootstrap_time_limits,
        "reward_shaper": shaper, "num_actors": cfg.num_envs,
        "gamma": ppo.gamma, "tau": ppo.gae_lambda, "learning_rate": ppo.learning_rate,
        "lr_schedule": ppo.lr_schedule if ppo.lr_schedule != "constant" else "None",
        "schedule_type": "standard", "kl_threshold": ppo.desired_kl,
        "horizon_length": ppo.horizon, "minibatch_size": batch // ppo.num_minibatches,
        "mini_epochs": ppo.update_epochs, "seq_length": seq_length, "zero_rnn_on_done": True,
        "e_clip": ppo.clip_coef, "clip_value": ppo.clip_value_loss, "critic_coef": 2.0 * ppo.value_coef,
        "entropy_coef": ppo.entropy_coef, "bounds_loss_coef": BOUNDS_LOSS_COEF, "truncate_grads": True,
        "grad_norm": ppo.max_grad_norm, "clip_actions": True, "max_epochs": -1, "max_frames": -1,
        "save_frequency": 0, "save_best_after": 10**9, "features": {"observer": observer},
    }
    if privileged:
        config["use_experimental_cv"] = False  # the actor's own value head untrained: no value gradient in its trunk
        config["central_value_config"] = {
            "minibatch_size": batch // ppo.num_minibatches, "mini_epochs": ppo.update_epochs,
            "learning_rate": ppo.learning_rate, "lr_schedule": "None", "clip_value": ppo.clip_value_loss,
            "normalize_input": ppo.normalize_observations, "truncate_grads": True, "grad_norm": ppo.max_grad_norm,
            "network": {"name": "actor_critic", "central_value": True, "mlp": dict(mlp), "rnn": dict(rnn)},
        }
    return {"config": config, "model": {"name": "continuous_a2c_logstd"}, "network": network}


def _mean(values: list) -> float:
    """Mean of a list of rl_games' per-minibatch scalars (tensors or None); NaN if there are none."""
    values = [torch.as_tensor(v).detach().float().mean() for v in values if v is not None]
    return float(torch.stack(values).mean()) if values else float("nan")


def _rl_games_hooks():
    """rl_games' identity reward shaper and its do-nothing observer (rl_games imported only here)."""
    from rl_games.common.algo_observer import AlgoObserver
    from rl_games.common.tr_helpers import DefaultRewardsShaper

    return DefaultRewardsShaper(scale_value=1.0), AlgoObserver()


class RlGamesPolicy:
    """rl_games' actor behind the ``reset(mask)`` / ``act(obs, deterministic)`` interface of
    ``training.evaluate.run_trials`` (the mean action where deterministic, clipped to [-1, 1])."""

    def __init__(self, model, batch_size: int):
        self.model = model
        self.default = [s.detach() for s in model.get_default_rnn_state()]
        self.batch_size = batch_size
        self.reset()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the recurrent state of every env (``mask`` None) or of the masked envs."""
        if mask is None:
            self.states = [torch.zeros(s.shape[0], self.batch_size, s.shape[2]) for s in self.default]
            return
        rows = torch.from_numpy(np.asarray(mask, dtype=bool))
        for s in self.states:
            s[:, rows, :] = 0.0

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions (N, action_dim) in [-1, 1] for observations (N, obs_dim)."""
        self.model.eval()
        out = self.model({"is_train": False, "prev_actions": None, "obs": torch.as_tensor(obs, dtype=torch.float32),
                          "rnn_states": self.states})
        self.states = [s.clone() for s in out["rnn_states"]]
        action = out["mus"] if deterministic else out["actions"]
        return torch.clamp(action, -1.0, 1.0).numpy().astype(np.float64)


class LibraryTrainer:
    """Drives rl_games' ``A2CAgent`` one iteration at a time; logs, validates, checkpoints, resumes."""

    def __init__(self, config: TrainConfig, run_dir: str | Path):
        from rl_games.algos_torch.a2c_continuous import A2CAgent

        self.config = config
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(config.torch_threads)
        torch.manual_seed(config.seed)
        env, env_cfg, _ = make_env(config.env_kind, config.env, config.num_envs, config.physics_threads,
                                   config.synergy_path)
        privileged = config.network.critic == "separate" and config.network.critic_inputs == "privileged"
        stagger = env_cfg.episode_steps if config.stagger_episode_starts else 0
        self.stages = StageSchedule(config, env_cfg)
        self.vec_env = RlGamesVecEnv(GraspVectorEnv(env), config.seed, privileged, stagger)
        self.agent = A2CAgent("run", rl_games_params(config, self.vec_env, self.run_dir))
        if self.agent.is_adaptive_lr:  # our arm's lr floor and ceiling (rl_games': 1e-6 and 1e-2)
            self.agent.scheduler.min_lr = config.ppo.min_learning_rate
            self.agent.scheduler.max_lr = config.ppo.max_learning_rate
        self.agent.init_tensors()
        self.agent.obs = self.agent.env_reset()
        self.iteration = 0
        self.wall_time_s = 0.0
        self._validation_env = None

    @property
    def env_steps(self) -> int:
        """Env steps played so far (rl_games' frame counter)."""
        return int(self.agent.frame)

    def iterate(self) -> dict[str, Any]:
        """One rl_games epoch (rollout + update); returns the CSV row."""
        agent = self.agent
        self.vec_env.clear_iteration()
        t0 = time.perf_counter()
        agent.update_epoch()
        step_time, play_time, update_time, _, a_losses, c_losses, b_losses, entropies, kls, last_lr, lr_mul = \
            agent.train_epoch()
        agent.dataset.update_values_dict(None)
        agent.frame += agent.curr_frames
        elapsed = time.perf_counter() - t0
        self.iteration += 1
        self.wall_time_s += elapsed
        steps = agent.curr_frames
        row = {"iteration": self.iteration, "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
               "env_steps_per_s": steps / elapsed, "update_s": update_time, "iteration_s": elapsed,
               "physics_s": step_time, "forward_s": play_time - step_time, "stage": self.stages.stage}
        row.update(self.vec_env.iteration_stats())
        row.update({"policy_loss": _mean(a_losses), "value_loss": _mean(c_losses), "entropy": _mean(entropies),
                    "bounds_loss": _mean(b_losses), "kl": _mean(kls), "learning_rate": float(last_lr * lr_mul),
                    "action_std": float(torch.exp(agent.model.a2c_network.sigma.detach()).mean())})
        if agent.has_central_value:  # the actor's value head is not trained (rl_games logs losses/cval_loss)
            del row["value_loss"]
        agent.write_stats(self.wall_time_s, agent.epoch_num, step_time, play_time, update_time, a_losses, c_losses,
                          entropies, kls, last_lr, lr_mul, self.env_steps, elapsed, play_time, steps)
        self._apply_stage(self.env_steps)  # the next iteration's stage, as our trainer's iterate does
        return row

    def _apply_stage(self, env_steps: int) -> None:
        """Put the training and validation envs in the stage in force at ``env_steps`` (``stages``)."""
        self.stages.apply(env_steps, self.vec_env.env.env, self._validation_env)

    def validate(self) -> dict[str, float]:
        """The deterministic policy on our validation seeds, from the nominal start, with our harness."""
        from training.evaluate import run_trials

        cfg = self.config
        if self._validation_env is None:
            overrides = nominal_start(cfg.env_kind, cfg.env_at(self.env_steps))  # the stage in force
            self._validation_env, _, _ = make_env(cfg.env_kind, overrides, cfg.validation_envs, cfg.physics_threads,
                                                  cfg.synergy_path)
        env = self._validation_env
        policy = RlGamesPolicy(self.agent.model, env.num_envs)
        with torch.random.fork_rng():  # rl_games' forward also samples: keep training's torch stream untouched
            records = run_trials(policy, env, validation_seeds(cfg.seed, cfg.validation_trials))
        return validation_row(records, env)

    # --- checkpoints --------------------------------------------------------------------------
    def checkpoint_dirs(self) -> list[Path]:
        """Complete checkpoints of this run, oldest first."""
        return periodic_checkpoints(self.run_dir, "trainer.json")

    def save(self, path: Path) -> Path:
        """Weights (with rl_games' normalizers), optimizers, the rollout state and the env, atomically."""
        from safetensors.torch import save_file

        agent = self.agent
        tmp = path.with_name(f".tmp-{path.name}")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        save_file({k: v.contiguous() for k, v in agent.model.state_dict().items()}, str(tmp / "model.safetensors"))
        torch.save(agent.optimizer.state_dict(), tmp / "optimizer.pt")
        obs = agent.obs if isinstance(agent.obs, dict) else {"obs": agent.obs}
        tensors = {f"obs.{k}": v for k, v in obs.items()}
        tensors.update({f"rnn_state.{i}": s for i, s in enumerate(agent.rnn_states)})
        tensors.update({"dones": agent.dones.to(torch.uint8), "torch_rng": torch.get_rng_state(),
                        "current_rewards": agent.current_rewards, "current_shaped_rewards": agent.current_shaped_rewards,
                        "current_lengths": agent.current_lengths})
        if agent.has_central_value:
            cv = agent.central_value_net
            save_file({k: v.contiguous() for k, v in cv.state_dict().items()}, str(tmp / "central_value.safetensors"))
            torch.save(cv.optimizer.state_dict(), tmp / "central_value_optimizer.pt")
            tensors.update({f"cv_rnn_state.{i}": s for i, s in enumerate(cv.rnn_states or [])})
        save_tensors(tmp / "rollout.safetensors", tensors)
        save_numpy({k: np.ascontiguousarray(v) for k, v in self.vec_env.state_arrays().items()},
                   str(tmp / "counters.safetensors"))
        save_numpy({k: np.ascontiguousarray(v) for k, v in self.vec_env.env.env.state_dict().items()},
                   str(tmp / "env.safetensors"))
        (tmp / "train.yaml").write_text(yaml.safe_dump(to_dict(self.config), sort_keys=False))
        (tmp / TRAINER_FILE).write_text(json.dumps({
            "library": "rl-games", "iteration": self.iteration, "env_steps": self.env_steps,
            "wall_time_s": self.wall_time_s, "epoch_num": agent.epoch_num, "last_lr": float(agent.last_lr),
            "stage": self.stages.stage, "demonstrations": 0,
            "sha256": {name: file_sha256(tmp / name) for name in library_checkpoint_files(tmp)}}))
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
        return path

    def load(self, path: Path) -> None:
        """Restore :meth:`save` (same config); the next iteration continues where that run stopped. A
        checkpoint that cannot be restored whole is a CheckpointError or ConfigError naming the file."""
        from safetensors.torch import load_file

        info = read_library_checkpoint(path)
        saved = load_train_config(path / "train.yaml")
        for name in ("network", "ppo", "num_envs", "seed", "env_kind", "env"):
            if getattr(saved, name) != getattr(self.config, name):
                raise ConfigError(f"cannot resume {path}: config field {name!r} differs (checkpoint "
                                  f"{getattr(saved, name)!r}, now {getattr(self.config, name)!r}); start a new run dir")
        agent = self.agent

        def weights(name: str) -> dict:
            try:
                return load_file(str(path / name))
            except Exception as exc:  # noqa: BLE001 - safetensors raises its own SafetensorError (no public base)
                raise CheckpointError(f"{path / name} cannot be read as safetensors ({exc}); "
                                      "restore the checkpoint") from exc

        load_state_dict(agent.model, weights("model.safetensors"), path / "model.safetensors")
        load_state_dict(agent.optimizer, load_torch_state(path / "optimizer.pt"), path / "optimizer.pt")
        t = load_tensors(path / "rollout.safetensors")
        try:
            obs = {k[4:]: v for k, v in t.items() if k.startswith("obs.")}
            agent.obs = obs
            agent.rnn_states = [t[f"rnn_state.{i}"].clone() for i in range(len(agent.rnn_states))]
            agent.dones = t["dones"].clone()
            torch.set_rng_state(t["torch_rng"])
            for key in ("current_rewards", "current_shaped_rewards", "current_lengths"):
                getattr(agent, key)[...] = t[key]
        except (KeyError, RuntimeError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{path / 'rollout.safetensors'} does not fit this run ({type(exc).__name__}: "
                                  f"{str(exc).splitlines()[0][:200] if str(exc) else ''}); restore the checkpoint") from exc
        if agent.has_central_value:
            cv = agent.central_value_net
            load_state_dict(cv, weights("central_value.safetensors"), path / "central_value.safetensors")
            load_state_dict(cv.optimizer, load_torch_state(path / "central_value_optimizer.pt"),
                            path / "central_value_optimizer.pt")
            if cv.rnn_states is not None:
                cv.rnn_states = [t[f"cv_rnn_state.{i}"].clone() for i in range(len(cv.rnn_states))]
        counters = load_arrays(path / "counters.safetensors")
        try:
            self.vec_env.load_state_arrays(counters)
        except (KeyError, ValueError, TypeError) as exc:
            raise CheckpointError(f"{path / 'counters.safetensors'} does not fit this run ({type(exc).__name__}: "
                                  f"{exc}); restore the checkpoint") from exc
        self._apply_stage(info["env_steps"])  # before the env state: it was saved in this stage's curriculum
        load_state_dict(self.vec_env.env.env, load_arrays(path / "env.safetensors"), path / "env.safetensors")
        agent.epoch_num, agent.frame = info["epoch_num"], info["env_steps"]
        agent.last_lr = info["last_lr"]
        agent.update_lr(agent.last_lr)
        self.iteration, self.wall_time_s = info["iteration"], info["wall_time_s"]

    def train(self, resume: bool = False) -> list[dict[str, Any]]:
        """Run to ``total_env_steps`` / ``max_wall_time_s``; metrics.csv, TensorBoard, checkpoints; returns rows."""
        cfg = self.config
        if resume and self.checkpoint_dirs():
            self.load(self.checkpoint_dirs()[-1])
            print(f"resumed from {self.checkpoint_dirs()[-1]} at iteration {self.iteration} "
                  f"({self.env_steps} env steps)", flush=True)
        elif resume:
            print(f"--resume: no checkpoint in {self.run_dir / 'checkpoints'}; starting fresh", flush=True)
        (self.run_dir / "train.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        record_segment(self.run_dir, self.iteration, self.env_steps)
        log = MetricsLog(self.run_dir / "metrics.csv", keep_until=self.iteration,
                         later_columns=VALIDATION_COLUMNS if cfg.validation_every else ())
        board = tensorboard_writer(self.run_dir / "tensorboard")
        rows = []
        try:
            while self.env_steps < cfg.total_env_steps:
                if cfg.max_wall_time_s and self.wall_time_s >= cfg.max_wall_time_s:
                    break
                row = self.iterate()
                if cfg.validation_every and self.iteration % cfg.validation_every == 0:
                    row.update(self.validate())
                record_row(log, board, row, self.env_steps)
                rows.append(row)
                if self.iteration % cfg.log_every == 0:
                    print(f"it {self.iteration} {self.env_steps} steps {row['env_steps_per_s']:.0f} steps/s | success "
                          f"{row['success_rate']:.3f} grasped {row['share_grasped']:.2f} lifted "
                          f"{row['share_lifted']:.2f} return {row['episode_return']:.2f} | kl {row['kl']:.4f} "
                          f"lr {row['learning_rate']:.2e} std {row['action_std']:.3f}", flush=True)
                if self.iteration % cfg.checkpoint_every == 0:
                    self._checkpoint()
        finally:
            if board is not None:
                board.close()
        if not self.checkpoint_dirs() or self.checkpoint_dirs()[-1].name != f"iter_{self.iteration:06d}":
            self._checkpoint()
        return rows

    def _checkpoint(self) -> None:
        save_periodic_checkpoint(self.save, self.run_dir, self.iteration, self.config.keep_checkpoints, "trainer.json")


TRAINER_FILE = "trainer.json"
"""A library checkpoint's marker, written last: the counters and the sha256 of every other file."""
_TRAINER_KEYS = ("iteration", "env_steps", "wall_time_s", "epoch_num", "last_lr")


def library_checkpoint_files(path: Path) -> list[str]:
    """The files of a library checkpoint whose sha256 ``trainer.json`` records (all but itself)."""
    return sorted(p.relative_to(path).as_posix() for p in Path(path).rglob("*")
                  if p.is_file() and p.name != TRAINER_FILE)


def read_library_checkpoint(path: Path) -> dict[str, Any]:
    """A library checkpoint's ``trainer.json``, once every file it records matches its sha256 and every
    file of the checkpoint is recorded; a CheckpointError naming the file otherwise."""
    path = Path(path)
    marker = path / TRAINER_FILE
    try:
        info = json.loads(marker.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CheckpointError(f"{marker} is unreadable ({exc}); restore the checkpoint") from exc
    if not isinstance(info, dict) or info.get("library") != "rl-games":
        raise CheckpointError(f"{marker} is not a library checkpoint's (no \"library\": \"rl-games\"); "
                              "pass a checkpoint written by training.library_ppo")
    missing = [key for key in _TRAINER_KEYS if not isinstance(info.get(key), (int, float))]
    if missing:
        raise CheckpointError(f"{marker} lacks {', '.join(missing)}; restore the checkpoint")
    check_hashes(path, info.get("sha256"), library_checkpoint_files(path), marker)
    return info


def seal_library_checkpoint(path: Path) -> dict[str, str]:
    """Record in ``trainer.json`` the sha256 of every other file of a library checkpoint as it is now."""
    path = Path(path)
    marker = path / TRAINER_FILE
    try:
        info = json.loads(marker.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CheckpointError(f"{marker} is unreadable ({exc}); restore the checkpoint") from exc
    if not isinstance(info, dict):
        raise CheckpointError(f"{marker} holds no JSON object; restore the checkpoint")
    info["sha256"] = {name: file_sha256(path / name) for name in library_checkpoint_files(path)}
    tmp = path / f".{TRAINER_FILE}.tmp"
    tmp.write_text(json.dumps(info))
    tmp.replace(marker)
    return info["sha256"]


def main(argv: list[str] | None = None) -> None:
    """CLI: train rl_games' recurrent PPO on a training config's env (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, help="training YAML (e.g. training/configs/experiments/ppo_vae_d2.yaml)")
    parser.add_argument("--run-dir", required=True, help="output directory (metrics.csv, checkpoints/, tensorboard/)")
    parser.add_argument("--total-env-steps", type=int, default=None, help="overrides the config's total_env_steps")
    parser.add_argument("--max-wall-time-s", type=float, default=None, help="overrides the config's max_wall_time_s")
    parser.add_argument("--resume", action="store_true", help="continue from the run dir's latest checkpoint")
    args = parser.parse_args(argv)
    cfg = load_train_config(args.config)
    if cfg.demos.source != "none":
        raise SystemExit(f"{args.config} uses demonstrations (demos.source {cfg.demos.source!r}); the library arm "
                         "runs PPO alone: pick a config with demos.source: none (e.g. ppo_vae_d2.yaml)")
    changes = {k: v for k, v in (("total_env_steps", args.total_env_steps),
                                 ("max_wall_time_s", args.max_wall_time_s)) if v is not None}
    if changes:
        cfg = override_config(cfg, **changes)
    from tog_policy.checkpoint import refuse_bad_checkpoint

    with refuse_bad_checkpoint("library_ppo"):
        trainer = LibraryTrainer(cfg, args.run_dir)
        rows = trainer.train(resume=args.resume)
    last = rows[-1] if rows else {}
    print(json.dumps({"iterations": trainer.iteration, "env_steps": trainer.env_steps,
                      "wall_time_s": round(trainer.wall_time_s, 1),
                      "env_steps_per_s": round(trainer.env_steps / max(trainer.wall_time_s, 1e-9), 1),
                      "success_rate": last.get("success_rate")}), file=sys.stdout, flush=True)


if __name__ == "__main__":
    main()
