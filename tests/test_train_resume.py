"""Exact resume: stop after 2 iterations, restart from the checkpoint, continue bit-identically."""

import numpy as np
import pytest
import torch

from tog_policy.network import NetworkConfig
from tog_sim.config import ConfigError
from training.config import PPOConfig, TrainConfig, override_config
from training.ppo import Trainer

torch.set_num_threads(1)

CFG = TrainConfig(env_kind="toy", env={"episode_steps": 7}, num_envs=8, total_env_steps=8 * 8 * 5,
                  checkpoint_every=2, keep_checkpoints=5,
                  ppo=PPOConfig(horizon=8, num_minibatches=2, bptt_length=4, lr_schedule="adaptive"),
                  network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))


def _params(trainer):
    return {k: v.clone() for k, v in trainer.model.state_dict().items()}


def test_resume_is_bit_identical(tmp_path):
    straight = Trainer(CFG, tmp_path / "a")
    rows_a = straight.train()
    assert straight.iteration == 5

    interrupted = Trainer(CFG, tmp_path / "b")
    interrupted.train(max_iterations=3)  # checkpoints at iterations 2 and 3 (the final one)
    resumed = Trainer(CFG, tmp_path / "b")  # a fresh process would build exactly this
    resumed.load(tmp_path / "b" / "checkpoints" / "iter_000002")
    rows_b = resumed.train()  # continues from 2 to 5
    assert resumed.iteration == 5
    for key, value in _params(straight).items():
        assert torch.equal(value, _params(resumed)[key]), key
    for a, b in zip(rows_a[2:], rows_b):
        for key in ("episode_return", "success_rate", "policy_loss", "value_loss", "kl", "learning_rate"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(straight.obs, resumed.obs)
    np.testing.assert_array_equal(straight.obs_normalizer.stats.mean, resumed.obs_normalizer.stats.mean)
    # The CSV holds each iteration exactly once after the resume.
    lines = (tmp_path / "b" / "metrics.csv").read_text().strip().splitlines()
    assert [int(line.split(",")[0]) for line in lines[1:]] == [1, 2, 3, 4, 5]


def test_resume_flag_picks_latest_and_refuses_changed_ppo(tmp_path):
    first = Trainer(override_config(CFG, total_env_steps=8 * 8 * 2), tmp_path / "run")
    first.train()
    again = Trainer(CFG, tmp_path / "run")
    again.train(resume=True, max_iterations=1)
    assert again.iteration == 3
    changed = override_config(CFG, ppo=PPOConfig(horizon=8, num_minibatches=2, bptt_length=4, clip_coef=0.1))
    with pytest.raises(ConfigError, match="ppo"):
        Trainer(changed, tmp_path / "run").train(resume=True)


def test_resume_without_env_state_starts_fresh_episodes(tmp_path, capsys):
    import json

    from tog_policy.checkpoint import seal

    trainer = Trainer(CFG, tmp_path / "c")
    trainer.train(max_iterations=2)
    ckpt = tmp_path / "c" / "checkpoints" / "iter_000002"
    info = json.loads((ckpt / "training_state" / "trainer.json").read_text())
    info["env_state_saved"] = False  # as for an env without state_dict()
    (ckpt / "training_state" / "trainer.json").write_text(json.dumps(info))
    seal(ckpt)  # the edited trainer.json vouched for, as training.export --reseal does
    resumed = Trainer(CFG, tmp_path / "c")
    resumed.load(ckpt)
    assert "fresh episodes" in capsys.readouterr().out
    assert resumed.iteration == 2 and bool(resumed.episode_starts.all())
    resumed.iterate()
    assert resumed.iteration == 3
