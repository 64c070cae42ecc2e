"""TrainConfig.init_from: a second stage starts from another run's weights, normalizers and counters."""

import json

import pytest
import torch

from tog_policy.network import NetworkConfig
from tog_sim.config import ConfigError
from training.config import PPOConfig, TrainConfig, override_config
from training.ppo import Trainer

torch.set_num_threads(1)

CFG = TrainConfig(env_kind="toy", env={"episode_steps": 7}, num_envs=8, total_env_steps=8 * 8 * 6,
                  checkpoint_every=2, keep_checkpoints=5,
                  ppo=PPOConfig(horizon=8, num_minibatches=2, bptt_length=4),
                  network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))


def test_a_warm_start_takes_the_weights_normalizer_and_counters_and_trains_on(tmp_path):
    stage1 = Trainer(CFG, tmp_path / "stage1")
    stage1.train(max_iterations=2)
    source = tmp_path / "stage1" / "checkpoints" / "iter_000002"
    info = json.loads((source / "training_state" / "trainer.json").read_text())
    stage2 = Trainer(override_config(CFG, init_from=str(source)), tmp_path / "stage2")
    for key, value in stage1.model.state_dict().items():
        assert torch.equal(value, stage2.model.state_dict()[key]), key
    assert (stage2.iteration, stage2.env_steps) == (info["iteration"], info["env_steps"]) == (2, 2 * 8 * 8)
    assert stage2.wall_time_s == info["wall_time_s"] > 0
    assert (stage2.obs_normalizer.stats.count == stage1.obs_normalizer.stats.count)
    rows = stage2.train(max_iterations=2)
    assert [r["iteration"] for r in rows] == [3, 4]
    # A resume of stage 2 needs no stage-1 checkpoint any more (it may be gone in a fresh checkout).
    import shutil
    shutil.rmtree(tmp_path / "stage1")
    resumed = Trainer(override_config(CFG, init_from=str(source)), tmp_path / "stage2")
    rows = resumed.train(resume=True)
    assert [r["iteration"] for r in rows] == [5, 6]  # the budget counts both stages
    assert any(not torch.equal(v, stage1.model.state_dict()[k]) for k, v in stage2.model.state_dict().items())


def test_a_warm_start_refuses_another_network_or_a_policy_only_checkpoint(tmp_path):
    Trainer(CFG, tmp_path / "stage1").train(max_iterations=2)
    source = tmp_path / "stage1" / "checkpoints" / "iter_000002"
    other = override_config(CFG, init_from=str(source), network=NetworkConfig(rnn_hidden=32, input_mlp=(16,), mlp=(16,)))
    with pytest.raises(ConfigError, match="network"):
        Trainer(other, tmp_path / "x")
    with pytest.raises(Exception, match="training_state"):
        Trainer(override_config(CFG, init_from=str(tmp_path / "nowhere")), tmp_path / "y")
