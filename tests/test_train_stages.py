"""Stage schedules (``TrainConfig.stages``): the env swaps its reward and curriculum
mid-run (``BatchedGraspEnv.set_config``), and the trainer switches stage at the iteration boundary
where the env steps reach a threshold, in the training env, the validation env (its start kept
nominal), metrics.csv, the checkpoint and the log. The exact resume across a switch is in
tests/test_train_grasp_resume.py; the library trainer's in tests/test_library_ppo.py."""

import csv
import dataclasses
import json

import numpy as np
import pytest
import torch
import yaml

from tog_policy.network import NetworkConfig
from tog_sim.config import ConfigError, load_config
from tog_sim.env import BatchedGraspEnv, EnvConfig
from training.config import PPOConfig, TrainConfig, TrainStage
from training.ppo import StageSchedule, Trainer

torch.set_num_threads(1)

ENV = {"episode_s": 0.6, "reward": {"palm_to_target": 2.0, "fingertips_to_target": 2.0}}


def _pair(config: EnvConfig, n: int = 3):
    envs = [BatchedGraspEnv(config, n, num_threads=1) for _ in range(2)]
    for env in envs:
        env.reset(np.arange(n))
    return envs


def test_set_config_changes_the_reward_from_the_next_step_and_the_curriculum_from_the_next_reset():
    base = load_config(EnvConfig, ENV)
    kept, swapped = _pair(base)
    actions = np.random.default_rng(0).uniform(-1, 1, (4, 3, kept.action_dim))
    first_kept, first_swapped = kept.step(actions[0]), swapped.step(actions[0])
    np.testing.assert_array_equal(first_kept.reward, first_swapped.reward)
    swapped.set_config(dataclasses.replace(base, reward=dataclasses.replace(base.reward, palm_to_target=6.0)))
    for a in actions[1:]:
        k, s = kept.step(a), swapped.step(a)
        np.testing.assert_array_equal(k.obs, s.obs)  # the physics is untouched
        np.testing.assert_allclose(s.reward_terms["palm_to_target"], 3.0 * k.reward_terms["palm_to_target"])
        assert (k.reward_terms["palm_to_target"] > 0).all()
        np.testing.assert_array_equal(s.reward_terms["fingertips_to_target"], k.reward_terms["fingertips_to_target"])
    assert swapped.task.config.reward.palm_to_target == 6.0

    assert kept.pregrasp_fraction == 0.0
    curriculum = dataclasses.replace(base.start_curriculum, pregrasp_fraction=1.0)
    kept.set_config(dataclasses.replace(base, start_curriculum=curriculum))
    assert kept.pregrasp_fraction == 1.0
    assert not kept.pregrasp_start.any()  # episodes in progress carry on
    kept.reset(np.arange(3))
    assert kept.pregrasp_start.any()  # IK may reject a draw; most are accepted
    for env in (kept, swapped):
        env.close()


def test_set_config_refuses_fields_a_running_env_cannot_change():
    env = BatchedGraspEnv(load_config(EnvConfig, ENV), 1, num_threads=1)
    with pytest.raises(ValueError, match="only reward, start_curriculum.*episode_s differ: build a new env"):
        env.set_config(dataclasses.replace(env.config, episode_s=1.0))
    with pytest.raises(TypeError, match="EnvConfig"):
        env.set_config({"reward": {}})
    env.close()


def test_a_stage_with_a_bad_value_fails_when_the_run_starts():
    cfg = load_config(TrainConfig, {"env": ENV, "stages": [
        {"from_env_steps": 10, "env": {"reward": {"grasp": 1.0}}},
        {"from_env_steps": 20, "env": {"start_curriculum": {"pregrasp_fraction": 1.5}}}]})
    with pytest.raises(ConfigError, match=r"stages\[2\] \(from 20 env steps\).*pregrasp_fraction must be in \[0, 1\]"):
        StageSchedule(cfg, load_config(EnvConfig, ENV))
    typo = load_config(TrainConfig, {"env": ENV, "stages": [{"from_env_steps": 10, "env": {"reward": {"grsp": 1.0}}}]})
    with pytest.raises(ConfigError, match=r"stages\[1\].*'grsp'.*valid keys"):
        StageSchedule(typo, load_config(EnvConfig, ENV))


STAGED = TrainConfig(
    env_kind="grasp", num_envs=4, physics_threads=2, total_env_steps=4 * 8 * 4, checkpoint_every=2,
    validation_every=2, validation_trials=6, validation_envs=6,
    env={**ENV, "start_curriculum": {"pregrasp_fraction": 0.5}},
    stages=(TrainStage(64, {"reward": {"palm_to_target": 5.0}, "start_curriculum": {"pregrasp_fraction": 1.0}}),),
    ppo=PPOConfig(horizon=8, num_minibatches=2, bptt_length=4),
    network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))
"""32 env steps per iteration: stage 0 for iterations 1-2, stage 1 (reward and curriculum) from 64 steps."""


def test_a_run_switches_stage_at_the_threshold_in_both_envs_the_metrics_and_the_checkpoint(tmp_path, capsys):
    trainer = Trainer(STAGED, tmp_path / "run")
    rows = trainer.train()
    out = capsys.readouterr().out
    assert "stage 1/1 (from 64 env steps) in force at 64 env steps" in out
    assert [r["stage"] for r in rows] == [0, 0, 1, 1]
    with (tmp_path / "run" / "metrics.csv").open() as f:
        assert [int(r["stage"]) for r in csv.DictReader(f)] == [0, 0, 1, 1]
    # Stage 1 was in force in iterations 3-4: more palm reward per unit of distance term.
    assert trainer.env.config.reward.palm_to_target == trainer.env.task.config.reward.palm_to_target == 5.0
    assert trainer.env.config.reward.fingertips_to_target == 2.0  # merged over the env, not replacing it
    assert trainer.env.pregrasp_fraction == 1.0
    validation = trainer._validation_env  # built at iteration 2 in stage 0, then switched
    assert validation.config.reward.palm_to_target == 5.0 and validation.pregrasp_fraction == 0.0
    checkpoint = tmp_path / "run" / "checkpoints" / "iter_000004"
    env_yaml = yaml.safe_load((checkpoint / "configs" / "env.yaml").read_text())
    assert env_yaml["reward"]["palm_to_target"] == 5.0 and env_yaml["start_curriculum"]["pregrasp_fraction"] == 1.0
    assert json.loads((checkpoint / "meta.json").read_text())["training"]["stage"] == 1
    before = tmp_path / "run" / "checkpoints" / "iter_000002"  # saved after the switch at its own step count
    assert yaml.safe_load((before / "configs" / "env.yaml").read_text())["reward"]["palm_to_target"] == 5.0
    trainer.env.close()
    validation.close()

    # A warm start (init_from) carries the env steps on, and with them the stage.
    warm = Trainer(dataclasses.replace(STAGED, init_from=str(before)), tmp_path / "warm")
    assert warm.env_steps == 64 and warm.stages.stage == 1
    assert warm.env.config.reward.palm_to_target == 5.0 and warm.env.pregrasp_fraction == 1.0
    warm.env.close()
