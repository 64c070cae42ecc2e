"""A run's stage schedule (``TrainConfig.stages``), shared by our trainer and ``training.library_ppo``.

When the env steps reach a stage's ``from_env_steps``, the training env (and the validation env,
its start kept nominal) swaps in that stage's reward and start-state curriculum before the next
iteration. The stage in force is a function of the env steps alone, so a resume recomputes it
from the saved env steps and a resumed run equals a straight one.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from tog_sim.config import ConfigError, load_config
from training.config import TrainConfig
from training.env_protocol import StagedEnv
from training.envs import nominal_start


def stage_env_config(env_config: Any, env_overrides: dict[str, Any]) -> Any:
    """``env_config`` with its runtime fields (``type(env_config).runtime_fields``: reward,
    start_curriculum) parsed from ``env_overrides``, a full env section; every other field kept."""
    parsed = load_config(type(env_config), dict(env_overrides))
    return replace(env_config, **{name: getattr(parsed, name) for name in type(env_config).runtime_fields})


class StageSchedule:
    """Applies ``TrainConfig.stages`` to a running training env and validation env. ``stage`` is
    the stage in force: 0 = the config's env, k = ``stages[k - 1]``."""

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

    def apply(self, env_steps: int, env: StagedEnv, validation_env: StagedEnv | None = None) -> bool:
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
