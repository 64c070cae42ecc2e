"""Training on the real grasp env under domain randomization.

- Exact resume: 3 iterations, save, a fresh trainer resumes and runs 2 more: bit-identical to 5
  straight iterations (``BatchedGraspEnv.state_dict``: MuJoCo state, sleep arrays, RNG streams,
  episode bookkeeping; per-env model parameters re-derived), and not without the env state.
- Exact resume across stage switches (``TrainConfig.stages``): one at the checkpoint's own step
  count, one between the resume and the end; the stage is recomputed from the saved env steps.
- The randomized checkpoint loads where the nominal env runs (randomization is not in the
  fingerprint) and records the profile it was trained with.
- ``training.robust`` (make eval-robust): the report, the verdict, the heat map, bad conditions.
"""

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from tog_policy.checkpoint import seal
from tog_policy.network import NetworkConfig
from training.config import PPOConfig, TrainConfig, TrainStage
from training.ppo import Trainer

torch.set_num_threads(1)

ENV = {"episode_s": 0.6, "randomization": {"profile": "robust"},
       "start_curriculum": {"pregrasp_fraction": 0.5, "anneal_env_steps": 200}}
"""15-step episodes (auto-resets inside the 8-step rollouts), every randomization on, the curriculum annealing."""

CFG = TrainConfig(env_kind="grasp", env=ENV, num_envs=4, physics_threads=2, total_env_steps=4 * 8 * 5,
                  checkpoint_every=3, keep_checkpoints=5, stagger_episode_starts=True,
                  ppo=PPOConfig(horizon=8, num_minibatches=2, bptt_length=4, lr_schedule="adaptive"),
                  network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))


def _params(trainer):
    return {k: v.clone() for k, v in trainer.model.state_dict().items()}


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    run = tmp_path_factory.mktemp("straight")
    trainer = Trainer(CFG, run)
    rows = trainer.train()
    trainer.env.close()
    return trainer, rows, run


def test_a_resumed_grasp_run_is_bit_identical(straight, tmp_path):
    trainer_a, rows_a, _ = straight
    assert trainer_a.iteration == 5
    interrupted = Trainer(CFG, tmp_path / "b")
    interrupted.train(max_iterations=3)
    interrupted.env.close()
    checkpoint = tmp_path / "b" / "checkpoints" / "iter_000003"
    assert (checkpoint / "training_state" / "env.safetensors").is_file()
    resumed = Trainer(CFG, tmp_path / "b")  # what a fresh process builds
    resumed.load(checkpoint)
    rows_b = resumed.train()
    assert resumed.iteration == 5
    for key, value in _params(trainer_a).items():
        assert torch.equal(value, _params(resumed)[key]), key
    for a, b in zip(rows_a[3:], rows_b):
        for key in ("episode_return", "policy_loss", "value_loss", "kl"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(trainer_a.obs, resumed.obs)
    state_a, state_b = trainer_a.env.state_dict(), resumed.env.state_dict()
    assert state_a.keys() == state_b.keys()
    for key in state_a:
        np.testing.assert_array_equal(state_a[key], state_b[key], err_msg=key)
    assert not np.all(state_a["env.physics_factors"] == 1.0)  # randomized physics was restored, not nominal
    for ma, mb in zip(trainer_a.env.models, resumed.env.models):
        for name in ("body_mass", "geom_friction", "actuator_gainprm", "dof_damping", "dof_invweight0"):
            np.testing.assert_array_equal(getattr(ma, name), getattr(mb, name), err_msg=name)
    resumed.env.close()


STAGED = dataclasses.replace(CFG, stages=(
    TrainStage(96, {"reward": {"palm_to_target": 40.0}, "start_curriculum": {"pregrasp_fraction": 0.9}}),
    TrainStage(128, {"reward": {"grasp": 3.0, "lift_requires_intent": True},
                     "start_curriculum": {"anneal_start_env_steps": 128}})))
"""32 env steps per iteration: stage 1 from iteration 4 (a switch at the iteration-3 checkpoint), stage 2 from 5."""


def test_a_grasp_run_resumed_across_stage_switches_is_bit_identical(straight, tmp_path, capsys):
    plain, _, _ = straight
    trainer_a = Trainer(STAGED, tmp_path / "a")
    rows_a = trainer_a.train()
    assert [r["stage"] for r in rows_a] == [0, 0, 0, 1, 2]
    assert any(not torch.equal(v, _params(trainer_a)[k]) for k, v in _params(plain).items())  # the stages mattered
    interrupted = Trainer(STAGED, tmp_path / "b")
    interrupted.train(max_iterations=3)  # its last checkpoint: iteration 3, 96 env steps, stage 1 already in force
    interrupted.env.close()
    capsys.readouterr()
    resumed = Trainer(STAGED, tmp_path / "b")  # what a fresh process builds: stage 0 until the checkpoint loads
    rows_b = resumed.train(resume=True)
    out = capsys.readouterr().out
    assert "stage 1/2 (from 96 env steps) in force at 96 env steps" in out
    assert "stage 2/2 (from 128 env steps) in force at 128 env steps" in out
    assert [r["stage"] for r in rows_b] == [1, 2]
    for key, value in _params(trainer_a).items():
        assert torch.equal(value, _params(resumed)[key]), key
    for a, b in zip(rows_a[3:], rows_b):
        for key in ("episode_return", "policy_loss", "value_loss", "kl", "term_palm_to_target", "term_grasp"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    state_a, state_b = trainer_a.env.state_dict(), resumed.env.state_dict()
    for key in state_a:
        np.testing.assert_array_equal(state_a[key], state_b[key], err_msg=key)
    assert resumed.env.config == trainer_a.env.config and resumed.env.config.reward.lift_requires_intent
    for trainer in (trainer_a, resumed):
        trainer.env.close()


def test_without_the_env_state_a_grasp_resume_differs(straight, tmp_path):
    """The control: the same resume with fresh episodes (as before state_dict) is not bit-identical."""
    trainer_a, _, run = straight
    checkpoint = run / "checkpoints" / "iter_000003"
    resumed = Trainer(CFG, tmp_path / "c")
    info_path = checkpoint / "training_state" / "trainer.json"
    info = json.loads(info_path.read_text())
    copy = tmp_path / "iter_000003"
    shutil.copytree(checkpoint, copy)
    info["env_state_saved"] = False
    (copy / "training_state" / "trainer.json").write_text(json.dumps(info))
    seal(copy)  # the edited trainer.json vouched for, as training.export --reseal does
    resumed.load(copy)
    resumed.train()
    assert resumed.iteration == 5
    assert any(not torch.equal(v, _params(resumed)[k]) for k, v in _params(trainer_a).items())
    resumed.env.close()


def test_the_env_state_refuses_another_randomization_or_size():
    from tog_sim.config import load_config
    from tog_sim.env import BatchedGraspEnv, EnvConfig

    env = BatchedGraspEnv(load_config(EnvConfig, ENV), 2, num_threads=1)
    env.reset(np.arange(2))
    state = env.state_dict()
    nominal = BatchedGraspEnv(load_config(EnvConfig, {"episode_s": 0.6}), 2, num_threads=1)
    nominal.reset(np.arange(2))
    with pytest.raises(ValueError, match="randomization / start_curriculum"):
        nominal.load_state_dict(state)
    bigger = BatchedGraspEnv(load_config(EnvConfig, ENV), 3, num_threads=1)
    with pytest.raises(ValueError, match="num_envs 3"):
        bigger.load_state_dict(state)


def test_the_env_state_of_a_run_saved_before_a_new_curriculum_field_still_loads():
    """A committed run's env state (ppo_pca_d2's best/, saved before start_curriculum.cell_scale
    existed) loads into an env built from that checkpoint's own configs/env.yaml: a new field at its
    default leaves the resume hash alone (make experiments refused to resume ppo_joint until it did).
    Set, the new field is a different curriculum, and the state is refused."""
    from safetensors.numpy import load_file

    from tog_sim.config import load_config, override
    from tog_sim.env import BatchedGraspEnv, EnvConfig

    best = Path(__file__).resolve().parents[1] / "training" / "runs_saved" / "ppo_pca_d2" / "best"
    state = load_file(str(best / "training_state" / "env.safetensors"))
    cfg = load_config(EnvConfig, best / "configs" / "env.yaml")
    n = state["mj.state"].shape[0]
    env = BatchedGraspEnv(cfg, n, num_threads=1)
    env.load_state_dict(state)
    assert env._training_env_steps == 9_625_600
    env.close()
    aimed = BatchedGraspEnv(override(cfg, {"start_curriculum": {"cell_scale": {"light_bulb/handoff": 1.5}}}), n,
                            num_threads=1)
    with pytest.raises(ValueError, match="randomization / start_curriculum"):
        aimed.load_state_dict(state)
    aimed.close()


def test_a_randomized_checkpoint_loads_in_the_nominal_env_and_records_its_profile(straight):
    from tog_policy.checkpoint import FingerprintMismatch
    from tog_policy.policy import Policy
    from training.envs import env_fingerprint, make_env

    _, _, run = straight
    checkpoint = run / "checkpoints" / "iter_000005"
    meta = json.loads((checkpoint / "meta.json").read_text())
    trained = meta["training"]["randomization"]
    assert trained["profile"] == "robust" and trained["enabled"] is True
    assert trained["object_mass_scale"] == [0.6, 1.7] and trained["observation_noise_std"] == 0.002
    assert not any("random" in key or "curriculum" in key for key in meta["fingerprint"])
    env_yaml = yaml.safe_load((checkpoint / "configs" / "env.yaml").read_text())
    assert env_yaml["randomization"]["profile"] == "robust"
    assert env_yaml["randomization"]["friction_scale"] == [0.5, 1.5]
    assert env_yaml["start_curriculum"]["pregrasp_fraction"] == 0.5

    def nominal_env(overrides):
        env, env_cfg, decoder = make_env("grasp", overrides, 1, 1)
        fp = env_fingerprint(env, env_cfg, decoder)
        fp["env_kind"] = "grasp"
        return env, fp

    env, nominal = nominal_env({"episode_s": 0.6})  # the graph's env: no randomization, no curriculum
    policy = Policy.load(checkpoint, batch_size=1, expected_fingerprint=nominal)
    action = policy.act(env.reset(np.array([0])), deterministic=True)
    assert action.shape == (1, env.action_dim) and np.isfinite(action).all()
    env.close()
    other, fingerprint = nominal_env({"episode_s": 0.6, "observe_object_category": False})
    other.close()
    with pytest.raises(FingerprintMismatch):  # the check is live: another env is refused
        Policy.load(checkpoint, batch_size=1, expected_fingerprint=fingerprint)


def test_robust_evaluation_of_the_randomized_checkpoint(straight, tmp_path, capsys):
    from training import robust

    _, _, run = straight
    out = tmp_path / "ckpt"
    robust.main(["--checkpoint", str(run / "checkpoints" / "iter_000005"), "--trials", "6", "--num-envs", "6",
                 "--conditions", "nominal", "mass_x1.3", "--out-dir", str(out)])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert list(report["results"]) == ["nominal", "mass_x1.3"]
    assert all(r["trials"] == 6 for r in report["results"].values())


def test_training_robust_reports_every_condition_with_intervals_a_verdict_and_a_heat_map(tmp_path, capsys):
    from training import robust

    out = tmp_path / "robust"
    robust.main(["--scripted", "--config", "training/configs/imitation.yaml", "--trials", "12", "--num-envs", "12",
                 "--conditions", "nominal", "mass_x1.5", "--out-dir", str(out)])
    captured = capsys.readouterr()
    printed = json.loads(captured.out.strip().splitlines()[-1])
    saved = json.loads((out / "robustness.json").read_text())
    assert printed == saved
    assert list(saved["results"]) == ["nominal", "mass_x1.5"]
    assert saved["conditions"]["mass_x1.5"] == {"randomization": {"profile": "custom", "object_mass_scale": [1.5, 1.5]}}
    for name, result in saved["results"].items():
        assert result["trials"] == 12 and len(result["cells"]) == 6
        for cell in [result, *result["cells"].values()]:
            for key in ("success_rate", "task_success_rate", "intent_accuracy"):
                if cell[key] is None:
                    continue
                low, high = cell[f"{key}_ci95"]
                assert 0.0 <= low <= cell[key] <= high <= 1.0, (name, key, cell[key], low, high)
        assert sum(c["trials"] for c in result["cells"].values()) == 12
    nominal, heavy = saved["results"]["nominal"], saved["results"]["mass_x1.5"]
    assert nominal["success_rate"] >= 0.75, nominal["success_rate"]  # the scripted grasp works nominally
    verdict = saved["verdict"]
    assert verdict["meets_bar"] == (not verdict["failures"])
    assert all(f.startswith("mass_x1.5") for f in verdict["failures"])  # nominal is not judged
    assert (heavy["success_rate"] < 0.85) == any(f.startswith("mass_x1.5: success") for f in verdict["failures"])
    png = (out / "robustness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert "robust nominal [####################] 100.0% 12/12 trials" in captured.err
    assert "robust mass_x1.5 [####################] 100.0% 12/12 trials" in captured.err


def test_training_robust_refuses_an_unknown_condition_listing_the_valid_ones(capsys):
    from training import robust

    with pytest.raises(SystemExit) as exit_info:
        robust.main(["--scripted", "--config", "training/configs/imitation.yaml", "--conditions", "nominal", "mass_x9"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "unknown condition(s) mass_x9" in err
    assert "valid: " + ", ".join(robust.CONDITIONS) in err
