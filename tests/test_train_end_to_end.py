"""A tiny training run through the CLI improves its reward (TEST ENV); evaluate prints JSON last."""

import csv
import json

import numpy as np
import torch
import yaml

from training import evaluate, train

torch.set_num_threads(1)

CONFIG = {
    "env_kind": "toy",
    "env": {"episode_steps": 20, "position_noise_m": 0.0, "yaw_noise_rad": 0.0},
    "num_envs": 32,
    "total_env_steps": 32 * 16 * 40,
    "checkpoint_every": 20,
    "validation_every": 20,
    "validation_trials": 12,
    "validation_envs": 6,
    "log_every": 10,
    "ppo": {"horizon": 16, "num_minibatches": 2, "learning_rate": 0.001, "lr_schedule": "constant"},
    "network": {"rnn_hidden": 32, "input_mlp": [32], "mlp": [32]},
}


def test_tiny_training_improves_and_evaluates(tmp_path, capsys):
    config = tmp_path / "toy.yaml"
    config.write_text(yaml.safe_dump(CONFIG))
    run = tmp_path / "run"
    train.main(["--config", str(config), "--run-dir", str(run)])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["iteration"] == 40 and summary["env_steps"] == 32 * 16 * 40
    with (run / "metrics.csv").open() as f:
        reward = np.array([float(r["step_reward"]) for r in csv.DictReader(f)])
    first, last = reward[:3].mean(), reward[-5:].mean()
    assert last > 3 * first and last > 0.15, (first, last)

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run / "tensorboard"))  # what `tensorboard --logdir runs/` shows
    events.Reload()
    np.testing.assert_allclose([e.value for e in events.Scalars("step_reward")], reward, rtol=1e-6)

    assert (run / "best" / "meta.json").is_file()  # selected on validation seeds
    with (run / "metrics.csv").open() as f:
        validated = [r for r in csv.DictReader(f) if r["val_success_rate"]]
    assert [int(r["iteration"]) for r in validated] == [20, 40]
    checkpoint = run / "checkpoints" / "iter_000040"
    out = tmp_path / "eval"
    evaluate.main(["--checkpoint", str(checkpoint), "--trials", "12", "--num-envs", "6", "--out-dir", str(out)])
    captured = capsys.readouterr()
    report = json.loads(captured.out.strip().splitlines()[-1])
    assert "eval [####################] 100.0% 12/12 trials" in captured.err  # plain progress lines off a TTY
    for key in ("trials", "success_rate", "intent_accuracy", "task_success_rate", "posture_distance_to_human",
                "cells", "mean_final_distance_m", "success_rate_ci95"):
        assert key in report
    assert report["trials"] == 12 and len(report["cells"]) == 6
    assert (out / "distance_to_targets.png").stat().st_size > 0
    assert (out / "training_curves.png").stat().st_size > 0
    assert json.loads((out / "evaluation.json").read_text())["trials"] == 12
    assert not (checkpoint / "evaluation").exists()  # the checkpoint is left as it was
