"""Every committed training config loads; unknown keys are rejected with the valid ones listed."""

from pathlib import Path

import pytest

from tog_sim.config import ConfigError, load_config
from training.ppo import TrainConfig, load_train_config

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "training" / "configs").glob("*.yaml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_committed_config_loads(path):
    cfg = load_train_config(path)
    assert cfg.num_envs % cfg.ppo.num_minibatches == 0
    if cfg.env_kind == "toy":
        from training.toy_env import ToyEnvConfig

        load_config(ToyEnvConfig, dict(cfg.env))
    else:
        env = pytest.importorskip("tog_sim.env")
        load_config(env.EnvConfig, dict(cfg.env))


def test_unknown_key_is_rejected():
    with pytest.raises(ConfigError, match="valid keys"):
        load_config(TrainConfig, {"ppo": {"horizn": 32}})
    with pytest.raises(ConfigError, match="divisible"):
        load_config(TrainConfig, {"num_envs": 10, "ppo": {"num_minibatches": 4}})
