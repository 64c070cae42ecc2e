"""rl_games' recurrent PPO on the grasp env (training.library_ppo): a tiny run, its CSV, an exact resume
(across stage switches: the library trainer applies ``TrainConfig.stages`` as ours does)."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from tog_sim.config import ConfigError
from training.config import load_train_config
from training.library_ppo import LibraryTrainer, main

REPO = Path(__file__).resolve().parents[1]
ARM = REPO / "training/configs/experiments/ppo_vae_d2.yaml"
TIMING = {"wall_time_s", "env_steps_per_s", "update_s", "iteration_s", "physics_s", "forward_s"}


def _tiny_config(tmp_path: Path, **top) -> Path:
    """The ppo_vae_d2 arm at 8 envs, horizon 8, 10-step episodes, validation every 2 iterations."""
    lines = [f"base: {ARM}", "num_envs: 8", "total_env_steps: 128", "validation_every: 2", "validation_trials: 6",
             "validation_envs: 6", "checkpoint_every: 1", "env:", "  episode_s: 0.4", "ppo:", "  horizon: 8"]
    lines += [f"{k}: {v}" for k, v in top.items()]
    path = tmp_path / "tiny.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


STAGES = ("[{from_env_steps: 128, env: {reward: {palm_to_target: 6.0}, start_curriculum: {pregrasp_fraction: 0.9}}},"
          " {from_env_steps: 192, env: {reward: {grasp: 4.0}}}]")
"""64 env steps per iteration: a switch at the iteration-2 checkpoint, another in the resumed part."""


def test_tiny_run_logs_our_columns_checkpoints_and_resumes_exactly(tmp_path, capsys):
    config = _tiny_config(tmp_path, stages=STAGES)
    main(["--config", str(config), "--run-dir", str(tmp_path / "straight"), "--total-env-steps", "256"])
    main(["--config", str(config), "--run-dir", str(tmp_path / "resumed")])           # 2 iterations
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["iterations"] == 2 and summary["env_steps"] == 128
    main(["--config", str(config), "--run-dir", str(tmp_path / "resumed"), "--total-env-steps", "256", "--resume"])
    out = capsys.readouterr().out
    assert "resumed from" in out and "stage 2/2 (from 192 env steps) in force at 192 env steps" in out

    straight, resumed = _rows(tmp_path / "straight"), _rows(tmp_path / "resumed")
    assert [int(r["iteration"]) for r in resumed] == [1, 2, 3, 4]  # one header, no row twice
    assert [int(r["env_steps"]) for r in resumed] == [64, 128, 192, 256]
    for column in ("env_steps", "wall_time_s", "success_rate", "episode_return", "share_grasped", "share_lifted",
                   "share_pressed", "term_palm_to_target", "term_object_height", "kl", "learning_rate",
                   "val_success_rate"):
        assert column in resumed[0], column
    assert resumed[1]["val_success_rate"] != "" and resumed[0]["val_success_rate"] == ""
    assert float(resumed[3]["episode_return"]) > 0.0
    assert [int(r["stage"]) for r in resumed] == [0, 0, 1, 2]
    # The resumed run continues bit for bit: every non-timing figure equals the straight run's.
    for a, b in zip(straight, resumed):
        assert {k: v for k, v in a.items() if k not in TIMING} == {k: v for k, v in b.items() if k not in TIMING}

    ckpt = tmp_path / "resumed" / "checkpoints" / "iter_000004"
    info = json.loads((ckpt / "trainer.json").read_text())
    assert info["env_steps"] == 256 and info["demonstrations"] == 0 and info["library"] == "rl-games"
    assert info["stage"] == 2
    for name in ("model.safetensors", "central_value.safetensors", "env.safetensors", "rollout.safetensors"):
        assert (ckpt / name).is_file(), name


def test_first_episodes_staggered_as_our_trainer_staggers_them(tmp_path):
    cfg = load_train_config(_tiny_config(tmp_path))
    assert cfg.stagger_episode_starts  # the arm's setting, which the tiny config inherits
    trainer = LibraryTrainer(cfg, tmp_path / "run")
    expected = np.random.default_rng(cfg.seed).integers(0, 10, cfg.num_envs)  # ours: Trainer.__init__
    np.testing.assert_array_equal(trainer.vec_env.env.env.episode_step, expected)
    assert len(set(expected.tolist())) > 1


def test_resume_refuses_another_config_and_demonstration_configs(tmp_path):
    run = tmp_path / "run"
    LibraryTrainer(load_train_config(_tiny_config(tmp_path)), run).train()
    other = load_train_config(_tiny_config(tmp_path, seed=3))
    with pytest.raises(ConfigError, match="'seed' differs"):
        LibraryTrainer(other, run).train(resume=True)
    with pytest.raises(SystemExit, match="demonstrations"):
        main(["--config", str(REPO / "training/configs/imitation.yaml"), "--run-dir", str(tmp_path / "x")])
