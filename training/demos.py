"""Scripted demonstrations for a behaviour-cloning warm start of PPO (``TrainConfig.demos``).

Why: on 2 CPU cores PPO from scratch found a local optimum within 4 M env steps (hand pressed
onto the object, which maximizes the reach terms) and did not lift in that time; the paper's
policy saw about a billion steps. A policy that starts from demonstrations of a grasp that
lifts sees the lift reward from its first rollout. The demonstrations come from
``tog_sim.scripted.ScriptedGrasp`` (no learning, no human data) acting in the training env
itself, through the same action space (the synergy latent in pca/vae modes); only the
episodes that end in success are kept. The method (DAPG-style, Rajeswaran et al. 2018): BC
pretraining of the actor, then a BC term added to the PPO loss whose weight decays linearly
to zero, after which training is plain PPO.

Seeds: the demonstration envs use ``training.seeds.demonstration_seeds`` (inside the training
range, never a validation or evaluation seed). Collection is deterministic for a config, so a
resumed run rebuilds the same scripted demonstrations instead of storing them in every
checkpoint. The DAgger episodes are not rebuilt (that would rerun the pretraining): a run
resumed while the BC term is still on uses the scripted demonstrations alone for it, so such a
resume is not bit-identical to an uninterrupted run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from training.config import DemoConfig


@dataclass
class Demonstrations:
    """Successful scripted episodes: raw observations (T, E, obs_dim) and actions (T, E, A) in [-1, 1]."""

    obs: np.ndarray
    actions: np.ndarray
    success_rate: float
    """Fraction of the collected episodes that succeeded (all kept ones did)."""
    collected: int
    """Episodes run."""

    @property
    def episodes(self) -> int:
        return self.obs.shape[1]


def _record_episode(env, obs: np.ndarray, steps: int, act, label=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """One episode of every env from ``obs`` (its reset): ``act(obs)`` drives and ``label(obs)``
    (default: the action taken) is recorded. Returns observations (T, N, obs_dim), labels
    (T, N, A) and the last step's info."""
    obs_seq = np.zeros((steps, env.num_envs, env.obs_dim), np.float32)
    lab_seq = np.zeros((steps, env.num_envs, env.action_dim), np.float32)
    info: dict = {}
    for t in range(steps):
        action = act(obs)
        obs_seq[t], lab_seq[t] = obs, action if label is None else label(obs)
        obs, _, _, _, info = env.step(action)
    return obs_seq, lab_seq, info


def dagger_round(policy_act, config: DemoConfig, env_kind: str, env_overrides: dict, seed: int, round_: int,
                 physics_threads: int = 2, synergy_path: str | None = None,
                 cell_weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float, dict]:
    """One DAgger round: ``policy_act(obs) -> actions`` drives; the scripted grasp labels each state.

    Returns the learner's observations (T, E, obs_dim), the expert's actions there (T, E, A), the
    learner's success rate in the round and its success per "object/intent" cell. Seeds: the
    demonstration range after the collection's, one block per round. ``cell_weights``
    (objects x intents) sets how often each cell is drawn (None: the env's uniform draw).
    """
    from tog_sim.constants import INTENTS
    from tog_sim.objects import OBJECT_NAMES
    from tog_sim.scripted import ScriptedGrasp
    from training.envs import make_env
    from training.seeds import demonstration_seeds

    env, env_cfg, _ = make_env(env_kind, env_overrides, config.dagger_envs, physics_threads, synergy_path)
    env.auto_reset = False
    first = config.num_envs * config.max_rounds + round_ * config.dagger_envs
    seeds = demonstration_seeds(seed, first + config.dagger_envs)[first:]
    try:
        objects = intents = None
        if cell_weights is not None:
            p = np.asarray(cell_weights, float).ravel()
            cells = np.random.default_rng(int(seeds[0])).choice(p.size, config.dagger_envs, p=p / p.sum())
            objects = [OBJECT_NAMES[c // len(INTENTS)] for c in cells]
            intents = [INTENTS[c % len(INTENTS)] for c in cells]
        obs = env.reset(seeds, objects=objects, intents=intents)
        expert = ScriptedGrasp(env, part_grasps=config.part_grasps())
        obs_seq, act_seq, info = _record_episode(env, obs, env_cfg.episode_steps, policy_act, expert.act)
        success = np.asarray(info["success"], bool)
        per_cell = {}
        for o, obj in enumerate(OBJECT_NAMES):
            for i, intent in enumerate(INTENTS):
                sel = (info["object_index"] == o) & (info["intent_index"] == i)
                per_cell[f"{obj}/{intent}"] = float(success[sel].mean()) if sel.any() else None
        return obs_seq, act_seq, float(success.mean()), per_cell
    finally:
        env.close()


def collect_demonstrations(config: DemoConfig, env_kind: str, env_overrides: dict, seed: int,
                           physics_threads: int = 2, synergy_path: str | None = None, log=print) -> Demonstrations:
    """Run the scripted grasp in the training env until ``config.episodes`` successes; deterministic."""
    from tog_sim.scripted import ScriptedGrasp
    from training.envs import make_env
    from training.seeds import demonstration_seeds

    if env_kind != "grasp":
        raise ValueError(f"demos.source 'scripted' needs env_kind 'grasp' (the scripted grasp), got {env_kind!r}")
    env, env_cfg, _ = make_env(env_kind, env_overrides, config.num_envs, physics_threads, synergy_path)
    env.auto_reset = False
    steps = env_cfg.episode_steps
    kept_obs, kept_act = [], []
    runs = successes = 0
    try:
        for round_ in range(config.max_rounds):
            seeds = demonstration_seeds(seed, config.num_envs * config.max_rounds)[round_ * config.num_envs:
                                                                                    (round_ + 1) * config.num_envs]
            obs = env.reset(seeds)
            policy = ScriptedGrasp(env, part_grasps=config.part_grasps())
            obs_seq, act_seq, info = _record_episode(env, obs, steps, policy.act)
            ok = np.asarray(info["success"], bool)
            runs += config.num_envs
            successes += int(ok.sum())
            kept_obs.append(obs_seq[:, ok])
            kept_act.append(act_seq[:, ok])
            if successes >= config.episodes:
                break
    finally:
        env.close()
    obs_all = np.concatenate(kept_obs, axis=1)[:, : config.episodes]
    act_all = np.concatenate(kept_act, axis=1)[:, : config.episodes]
    if obs_all.shape[1] == 0:
        raise RuntimeError(f"the scripted grasp succeeded in none of {runs} demonstration episodes; "
                           "check the env config (targets, hand mode) or set demos.source: none")
    demos = Demonstrations(obs_all, act_all, successes / runs, runs)
    log(f"demonstrations: kept {demos.episodes} successful scripted episodes of {runs} run "
        f"(success {demos.success_rate:.2f})")
    return demos
