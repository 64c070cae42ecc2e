"""The learning instruments: pressed/grasped/lifted shares, per-dimension std, KL, clip fraction,
explained variance in metrics.csv and TensorBoard; training progress told to the env; nominal validation."""

import csv

import numpy as np
import pytest
import torch

from tog_policy.network import NetworkConfig
from training.config import PPOConfig, TrainConfig
from training.ppo import Trainer
from training.toy_env import ToyGraspEnv

torch.set_num_threads(1)

CFG = TrainConfig(env_kind="toy", env={"episode_steps": 6}, num_envs=8, total_env_steps=8 * 8 * 4,
                  checkpoint_every=2, validation_every=2, validation_trials=6, validation_envs=6,
                  ppo=PPOConfig(horizon=8, num_minibatches=2),
                  network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))


def _read_csv(path):
    with path.open() as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


def test_metrics_csv_has_the_instruments_and_one_header(tmp_path):
    trainer = Trainer(CFG, tmp_path)
    rows = trainer.train()
    header, lines = _read_csv(tmp_path / "metrics.csv")
    text = (tmp_path / "metrics.csv").read_text().splitlines()
    assert sum(line.startswith("iteration,") for line in text) == 1
    for key in ("share_pressed", "share_grasped", "share_lifted", "approx_kl", "kl", "clip_fraction",
                "explained_variance", "term_reach", "term_lift", "val_success_rate",
                "std/eef_displacement[0]", "std/eef_displacement[2]", "std/hand_closure"):
        assert key in header, key
    assert "bc_loss" not in header  # plain PPO: no auxiliary loss columns
    # validation columns exist from the first row on; filled only where validation ran
    assert [bool(r["val_success_rate"]) for r in lines] == [False, True, False, True]
    # and per object and intent, the task success of each validation (one trial per cell here)
    from training.envs import intent_names, object_names

    env = trainer._validation_env
    cells = [k for k in header if k.startswith("val_task_success_") and k != "val_task_success_rate"]
    assert sorted(cells) == sorted(f"val_task_success_{o}_{i}" for o in object_names(env) for i in intent_names(env))
    assert len(cells) == CFG.validation_trials
    for r in (r for r in lines if r["val_success_rate"]):
        assert np.mean([float(r[c]) for c in cells]) == pytest.approx(float(r["val_task_success_rate"]))
    std = trainer.model.action_std().detach().numpy()
    assert rows[-1]["std/hand_closure"] == pytest.approx(std[3])
    assert rows[-1]["std/eef_displacement[1]"] == pytest.approx(std[1])
    # (the shares' values: test_episode_shares_count_a_flag_seen_at_any_step, against hand counts)


def test_episode_shares_count_a_flag_seen_at_any_step():
    trainer = Trainer(CFG)
    n = CFG.num_envs
    no, yes = np.zeros(n, bool), np.ones(n, bool)
    first = no.copy()
    first[0] = True  # env 0 presses at the first step only
    grasp = no.copy()
    grasp[1] = True  # env 1 grasps at the second step only
    trainer._track_flags({"pressing": first, "grasping": no, "lifted": no}, no)
    done = no.copy()
    done[:3] = True
    trainer._track_flags({"pressing": no, "grasping": grasp, "lifted": no}, done)
    rows = np.array(trainer.recent_flags)
    np.testing.assert_array_equal(rows, [[1, 0, 0], [0, 1, 0], [0, 0, 0]])
    assert not trainer.episode_flags[:3].any()  # finished episodes start clean
    shares = trainer._flag_shares()
    assert shares == {"share_pressed": pytest.approx(1 / 3), "share_grasped": pytest.approx(1 / 3),
                      "share_lifted": 0.0}
    trainer._track_flags({"pressing": yes, "grasping": no, "lifted": no}, no)
    assert trainer.episode_flags[:, 0].all() and len(trainer.recent_flags) == 3  # nothing new finished


class _NoContactFlagsEnv(ToyGraspEnv):
    """The toy env without the grasp env's pressing/grasping info keys."""

    def step(self, actions):
        obs, reward, terms, done, info = super().step(actions)
        info.pop("pressing")
        info.pop("grasping")
        return obs, reward, terms, done, info


def test_shares_of_flags_the_env_lacks_are_left_out():
    trainer = Trainer(CFG)
    trainer.env = _NoContactFlagsEnv(trainer.env.config, CFG.num_envs)
    trainer.obs = trainer.env.reset(np.arange(CFG.num_envs))
    row = trainer.iterate()
    assert "share_lifted" in row and "share_pressed" not in row and "share_grasped" not in row


def test_tensorboard_gets_every_scalar(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    trainer = Trainer(CFG, tmp_path)
    rows = trainer.train(max_iterations=3)
    events = EventAccumulator(str(tmp_path / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    for key in ("success_rate", "share_grasped", "std/hand_closure", "approx_kl", "explained_variance",
                "term_reach", "val_success_rate"):
        assert key in tags, key
    steps = [e.step for e in events.Scalars("episode_return")]
    assert steps == [r["env_steps"] for r in rows]
    assert events.Scalars("kl")[-1].value == pytest.approx(rows[-1]["kl"])


def test_env_is_told_the_training_progress_also_after_a_resume(tmp_path):
    trainer = Trainer(CFG, tmp_path)
    trainer.train(max_iterations=3)
    assert trainer.env.training_env_steps == 2 * 64  # told before the third rollout
    resumed = Trainer(CFG, tmp_path)
    assert resumed.env.training_env_steps == 0
    resumed.load(tmp_path / "checkpoints" / "iter_000002")
    assert resumed.env.training_env_steps == 2 * 64
    resumed.iterate()
    assert resumed.env.training_env_steps == 2 * 64 and resumed.env_steps == 3 * 64


def test_validation_and_evaluation_start_nominal():
    from tog_sim.config import load_config
    from tog_sim.env import EnvConfig
    from training.envs import nominal_start

    train_env = {"hand_action_mode": "vae", "start_curriculum": {"pregrasp_fraction": 0.6, "anneal_env_steps": 10}}
    nominal = nominal_start("grasp", train_env)
    assert load_config(EnvConfig, nominal).start_curriculum.pregrasp_fraction == 0.0
    assert load_config(EnvConfig, train_env).start_curriculum.pregrasp_fraction == 0.6  # input untouched
    assert nominal["hand_action_mode"] == "vae"
    assert nominal_start("toy", {"episode_steps": 5}) == {"episode_steps": 5}  # no curriculum field there


def test_a_resume_keeps_the_csv_header(tmp_path):
    first = Trainer(CFG, tmp_path)
    first.train(max_iterations=3)  # checkpoints at 2 and 3
    header, _ = _read_csv(tmp_path / "metrics.csv")
    again = Trainer(CFG, tmp_path)
    again.train(resume=True)
    after, lines = _read_csv(tmp_path / "metrics.csv")
    assert after == header and [int(r["iteration"]) for r in lines] == [1, 2, 3, 4]
    assert lines[3]["share_grasped"] != "" and lines[3]["val_success_rate"] != ""


def test_the_initial_log_std_can_differ_per_action_group():
    import dataclasses

    from training.config import load_train_config

    net = dataclasses.replace(CFG.network, init_log_std=-0.7, init_log_std_by_action={"hand_closure": -1.2})
    trainer = Trainer(dataclasses.replace(CFG, network=net))
    log_std = trainer.model.log_std.detach().numpy()
    np.testing.assert_allclose(log_std, [-0.7, -0.7, -0.7, -1.2], rtol=0, atol=1e-7)  # toy layout: 3 arm, 1 hand
    # unset, the net is drawn exactly as before (the option consumes no random numbers)
    plain, again = Trainer(CFG), Trainer(dataclasses.replace(CFG, network=dataclasses.replace(
        CFG.network, init_log_std_by_action={})))
    for a, b in zip(plain.model.state_dict().values(), again.model.state_dict().values()):
        assert torch.equal(a, b)
    bad = dataclasses.replace(CFG.network, init_log_std_by_action={"synergy_latent": -1.0})
    with pytest.raises(ValueError, match="synergy_latent, not in this env's action layout; its groups: "
                                         "eef_displacement, hand_closure"):
        Trainer(dataclasses.replace(CFG, network=bad))
    # from YAML, as a probe writes it
    cfg = load_train_config({"env_kind": "toy", "network": {"init_log_std_by_action": {"hand_closure": -1.0}}})
    assert cfg.network.init_log_std_by_action == {"hand_closure": -1.0}
