"""The training config schema: one YAML file is one TrainConfig (env, network, PPO, imitation, run).

``TrainConfig`` holds the run; ``PPOConfig`` the PPO hyperparameters; ``DemoConfig`` the optional
imitation warm start (``training.imitation``); the network's ``NetworkConfig`` lives with the
network (``tog_policy.network``), which the policy node loads without the trainer. Unknown keys
are rejected with the valid ones listed (``tog_sim.config.load_config``); a file may start from
another one (``base:``, see :func:`load_train_config`). ``TrainStage`` is one step of a run's stage
schedule (``TrainConfig.stages``): env overrides that apply from a given env step on.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import yaml

from tog_policy.network import NetworkConfig
from tog_sim.config import ConfigError, load_config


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
class DemoConfig:
    """Behaviour-cloning warm start from scripted demonstrations (off by default)."""

    source: Literal["none", "scripted"] = "none"
    """none: plain PPO; scripted: demonstrations of tog_sim.scripted.ScriptedGrasp."""
    scripted_offsets: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    """Per "object/intent": the scripted grasp's (offset_along_fingers_m, offset_across_m,
    height_offset_m) for this env's targets (tog_sim.scripted.PART_GRASPS is tuned for the
    placeholder targets); chosen with ``python -m training.sweep_scripted``."""
    episodes: int = 256
    """Successful demonstration episodes to keep (collection stops there or at max_rounds)."""
    num_envs: int = 128
    """Envs of the collection env (one round = one episode of each)."""
    max_rounds: int = 10
    """Collection rounds at most."""
    pretrain_updates: int = 400
    """Gradient steps of pure behaviour cloning before the first PPO iteration."""
    pretrain_batch: int = 32
    """Demonstration episodes per pretraining gradient step."""
    pretrain_learning_rate: float = 1e-3
    """Adam learning rate of the pretraining (a fresh optimizer; PPO's is untouched)."""
    bc_coef: float = 1.0
    """Weight of the behaviour-cloning loss added to the PPO loss at the first iteration."""
    bc_decay_iterations: int = 300
    """The BC weight decays linearly to 0 over this many PPO iterations (then plain PPO)."""
    bc_batch: int = 8
    """Demonstration episodes in the BC term of each PPO minibatch."""
    dagger_rounds: int = 0
    """DAgger rounds after the BC pretraining (Ross et al. 2011): the cloned policy acts, the
    scripted grasp labels every state it visits, the labelled episodes join the data set, and
    BC runs again (``dagger_updates``). Plain BC drifts off the demonstrated states and fails
    there; DAgger teaches it the expert's correction from the states it reaches itself."""
    dagger_envs: int = 128
    """Episodes the cloned policy runs per DAgger round."""
    dagger_updates: int = 300
    """BC gradient steps after each DAgger round."""
    dagger_focus: bool = False
    """Draw each DAgger round's (object, intent) cells in proportion to the cloned policy's
    failure rate per cell in the previous round (plus 0.1), instead of uniformly: the data goes
    where the policy still fails (the first round is uniform)."""
    dagger_keep_best: bool = False
    """Keep the cloned policy with the best cell-balanced success (mean over object x intent cells)
    seen in the DAgger rounds: each round measures the policy the previous one left, and one last
    round (no data added) measures the final one. Retraining moves the policy a lot between rounds
    (measured per cell: flashlight/use 0.95, 0.60, 0.01 in three successive rounds)."""
    critic_warmup_iterations: int = 30
    """First PPO iterations that fit only the value head (actor and trunk frozen, BC weight
    schedule paused): advantages from an untrained critic are noise, and PPO steps on noise
    random-walk the cloned policy away (measured: validation success 0.48 -> 0 in 10
    iterations, also at lr 2e-5)."""
    critic_warmup_learning_rate: float = 1e-3
    """Adam learning rate of the value head during the warm-up."""
    value_detached: bool = True
    """The value loss trains the value head only, not the trunk it shares with the actor: value
    gradients through the shared trunk moved the cloned policy's features (measured: reach and
    lift rewards both collapsed 20 iterations after the warm-up at lr 1e-5, KL 5e-4 per iteration)."""
    freeze_normalizer: bool = True
    """Keep the observation normalizer fitted on the demonstrations (no running updates in PPO):
    updating it on the first rollouts shifts every input of the cloned policy (measured: the
    cloned policy's validation success fell from 0.48 to 0 within 25 iterations with updates on)."""

    def __post_init__(self) -> None:
        if self.episodes <= 0 or self.num_envs <= 0 or self.max_rounds <= 0:
            raise ValueError("demos: episodes, num_envs and max_rounds must be positive")
        if self.pretrain_batch <= 0 or self.bc_batch <= 0:
            raise ValueError("demos: pretrain_batch and bc_batch must be positive")

    def part_grasps(self) -> dict:
        """PART_GRASPS entries with ``scripted_offsets`` applied, for ScriptedGrasp(part_grasps=...)."""
        from tog_sim.scripted import PART_GRASPS

        out = {}
        for key, (along, across, height) in self.scripted_offsets.items():
            cell = tuple(key.split("/"))
            if cell not in PART_GRASPS:
                raise ValueError(f"demos.scripted_offsets: unknown cell {key!r}; valid: "
                                 f"{', '.join('/'.join(c) for c in PART_GRASPS)}")
            out[cell] = replace(PART_GRASPS[cell], offset_along_fingers_m=along, offset_across_m=across,
                                height_offset_m=height)
        return out

    def bc_weight(self, iteration: int) -> float:
        """BC loss weight at PPO iteration ``iteration`` (0-based; decay starts after the warm-up)."""
        if self.source == "none" or self.bc_decay_iterations <= 0:
            return 0.0
        after = max(0, iteration - self.critic_warmup_iterations)
        return self.bc_coef * max(0.0, 1.0 - after / self.bc_decay_iterations)


@dataclass(frozen=True)
class TrainStage:
    """One stage of a run's schedule: env overrides in force from ``from_env_steps`` on."""

    from_env_steps: int
    """The training env step from which this stage applies (> 0; the stage before it, or the
    config's own ``env``, runs until then). Applied at the first iteration boundary at or after it."""
    env: dict[str, Any] = field(default_factory=dict)
    """Partial overrides of the env config, merged key by key over the config's ``env`` and every
    earlier stage's (as a ``base:`` chain merges), so a stage states only what changes. Only the
    fields a running env can swap (grasp: ``reward``, ``start_curriculum``) may appear."""

    def __post_init__(self) -> None:
        if isinstance(self.from_env_steps, bool) or not isinstance(self.from_env_steps, int) \
                or self.from_env_steps <= 0:
            raise ConfigError(f"stage from_env_steps must be a positive integer, got {self.from_env_steps!r}; "
                              "settings from step 0 belong in the config's env section")
        if not isinstance(self.env, dict) or not self.env:
            raise ConfigError(f"the stage from {self.from_env_steps} env steps has no env overrides; give it "
                              "env: {...} (e.g. env: {reward: {height_requires_clearance: true}}) or drop it")


def runtime_env_fields(env_kind: str) -> tuple[str, ...]:
    """The env config fields a running env of ``env_kind`` can swap (``BatchedGraspEnv.set_config``);
    () for an env without ``set_config`` (the toy env)."""
    if env_kind == "grasp":
        from tog_sim.env_config import EnvConfig

        return tuple(EnvConfig.runtime_fields)
    return ()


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
    """torch intra-op threads while collecting (1: physics gets the other core)."""
    update_torch_threads: int = 0
    """Threads of the PPO update, which runs while the physics threads idle (0: torch_threads). With a
    separate critic and ``update_side_by_side``, 2 or more run the actor's and the critic's passes
    side by side, one torch thread each; otherwise they are torch's intra-op threads (bench_train on
    the arms' config, 2 idle cores: 2 intra-op threads give 1.12-1.19x env steps/s, the update ~1.25x)."""
    update_precision: Literal["float32", "bfloat16"] = "float32"
    """Arithmetic of the PPO update's forward and backward passes: ``float32``, or ``bfloat16``
    (torch CPU autocast: matrix products in bfloat16, weights, optimizer, losses and the acting
    policy in float32). The update is matrix arithmetic on CPUs with bfloat16 instructions
    (AVX512-BF16, AMX), where bfloat16 runs the minibatch's passes about 2x faster; its gradients are
    rounded to 8 bits of mantissa, so a config that uses it states its learning curve against
    float32's."""
    update_side_by_side: bool = True
    """With a separate critic and ``update_torch_threads`` >= 2, each minibatch's actor pass (forward,
    policy loss, backward) and critic pass (forward, value loss, backward) run on two threads at once:
    the two share no parameter, so this is bit for bit the one-thread update. The update is
    arithmetic (about 70 GFLOP per iteration on the arms' config), which intra-op threads split
    poorly at these matrix sizes and which they slow down on a loaded machine (their waiting
    threads spin). False: torch's intra-op threads instead."""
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
    validation_select: Literal["task_success", "worst_cell"] = "task_success"
    """How validation picks ``best/``: ``task_success`` (task success, then success, then return) or
    ``worst_cell`` (the lowest object x intent cell's task success first, then the same order): the
    one that matches a per-cell bar such as every cell >= 0.80."""
    validation_trials: int = 60
    """Trials per validation (spread evenly over object x intent cells)."""
    validation_envs: int = 60
    """Envs of the separate validation env."""
    log_every: int = 1
    """Print a progress line every this many iterations (the CSV gets every iteration)."""
    init_from: str = ""
    """Warm start: a checkpoint directory of an earlier run of the same env kind, network and env
    count whose weights, normalizers and return scaler this run starts from, with a fresh optimizer;
    its iteration, env-step and wall-time counters carry on, so budgets and schedules (the start-state
    curriculum, ``stages``) count both runs. "" = start from scratch. Paths are relative to the
    repository root. A recipe of several stages is one run with ``stages``; a warm start is for what a
    running env cannot change (the ppo_vae_d2_stage2-4 configs record how four runs were chained)."""
    stages: tuple[TrainStage, ...] = ()
    """A stage schedule in one run: each ``{from_env_steps: N, env: {...}}`` changes the training
    env's reward and start-state curriculum from env step N on (increasing N; see TrainStage), so
    a recipe of several stages is one config run from scratch (or resumed: the stage is recomputed
    from the saved env steps). The validation env follows with its start kept nominal. metrics.csv
    gets the stage in force per iteration (``stage``: 0 = the config's own env, k = the k-th stage)."""
    stagger_episode_starts: bool = False
    """Start each env's first episode at a random step of its time limit, so that the envs'
    episodes are out of phase and every rollout holds every phase of the task (IsaacGymEnvs
    randomizes its progress buffer the same way); only the first episode of each env is shorter."""
    ppo: PPOConfig = PPOConfig()
    """PPO hyperparameters."""
    demos: DemoConfig = DemoConfig()
    """Imitation warm start from scripted demonstrations (training.imitation; off by default)."""
    network: NetworkConfig = NetworkConfig()
    """Actor-critic network."""

    def __post_init__(self) -> None:
        if self.num_envs % self.ppo.num_minibatches:
            raise ValueError(f"num_envs {self.num_envs} must be divisible by "
                             f"ppo.num_minibatches {self.ppo.num_minibatches}")
        if self.stages:
            self._check_stages()

    def _check_stages(self) -> None:
        thresholds = [s.from_env_steps for s in self.stages]
        if any(b <= a for a, b in zip(thresholds, thresholds[1:])):
            raise ConfigError(f"stages: from_env_steps must increase from stage to stage, got {thresholds}; "
                              "list the stages in the order they start")
        allowed = runtime_env_fields(self.env_kind)
        for k, stage in enumerate(self.stages, start=1):
            fixed = sorted(set(stage.env) - set(allowed))
            if fixed and not allowed:
                raise ConfigError(f"stages: env_kind {self.env_kind!r} has no env fields that can change mid-run; "
                                  "stages need env_kind: grasp (or run the stages as separate runs with init_from)")
            if fixed:
                raise ConfigError(f"stages[{k}] (from {stage.from_env_steps} env steps) changes "
                                  f"{', '.join(map(repr, fixed))}, which a running env cannot change; a stage may "
                                  f"change only {', '.join(allowed)}. For the others start a new run warm-started "
                                  "from this one's checkpoint (init_from)")

    def stage_at(self, env_steps: int) -> int:
        """The stage in force after ``env_steps`` training env steps: 0 = the config's own env, k = stages[k-1]."""
        return sum(1 for s in self.stages if s.from_env_steps <= env_steps)

    def env_at(self, env_steps: int) -> dict[str, Any]:
        """The env overrides in force after ``env_steps`` env steps: ``env`` with every stage reached
        merged over it in order."""
        out = dict(self.env)
        for stage in self.stages[:self.stage_at(env_steps)]:
            out = _merge(out, stage.env)
        return out


def checkpoint_train_config(checkpoint: str | Path) -> TrainConfig:
    """A checkpoint's ``configs/train.yaml`` with the stage in force when it was saved flattened into
    ``env`` (``stages`` emptied): the env the checkpoint was trained in at the end, which evaluation,
    robustness and diagnosis tools build (from ``meta.json``'s ``training.env_steps``; 0 without it)."""
    import dataclasses
    import json

    from tog_sim.config import load_config

    checkpoint = Path(checkpoint)
    cfg = load_config(TrainConfig, checkpoint / "configs" / "train.yaml")
    if not cfg.stages:
        return cfg
    meta = checkpoint / "meta.json"
    steps = int(json.loads(meta.read_text()).get("training", {}).get("env_steps", 0)) if meta.is_file() else 0
    return dataclasses.replace(cfg, env=cfg.env_at(steps), stages=())


def load_train_config(path: str | Path | dict | None) -> TrainConfig:
    """Load a TrainConfig from YAML (unknown keys rejected, listing the valid ones).

    A file may start from another: ``base: ../paper_policy.yaml`` (relative to the file) loads that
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


def override_config(config: TrainConfig, **changes: Any) -> TrainConfig:
    """A copy of ``config`` with top-level fields replaced (tests, benchmarks)."""
    return replace(config, **changes)
