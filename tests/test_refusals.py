"""Refusals that say what to do: a malformed meta.json, each resume refusal of the trainer, and
`make eval` asked to write inside an installed package or the shipped policy's directory."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
from pathlib import Path

import pytest
import torch

from tog_policy.checkpoint import CheckpointError, FingerprintMismatch, load_checkpoint
from tog_policy.network import NetworkConfig
from tog_sim.config import ConfigError
from training.config import PPOConfig, TrainConfig, override_config
from training.ppo import Trainer

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]

CFG = TrainConfig(env_kind="toy", env={"episode_steps": 7}, num_envs=8, total_env_steps=8 * 8 * 2,
                  checkpoint_every=1, ppo=PPOConfig(horizon=8, num_minibatches=2),
                  network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """A toy run of 2 iterations with its checkpoints (iter_000001, iter_000002)."""
    run_dir = tmp_path_factory.mktemp("refusals") / "run"
    Trainer(CFG, run_dir).train()
    return run_dir


def _copy_checkpoint(run: Path, tmp_path: Path) -> Path:
    checkpoint = tmp_path / "ckpt"
    shutil.copytree(run / "checkpoints" / "iter_000002", checkpoint)
    return checkpoint


# --- malformed meta.json ---------------------------------------------------------------------

# (a truncated or undecodable meta.json: tests/test_checkpoint_integrity.py)
def test_a_meta_json_of_another_format_version_is_refused_naming_the_checkpoint(run, tmp_path):
    checkpoint = _copy_checkpoint(run, tmp_path)
    (checkpoint / "meta.json").write_text('{"format_version": 2}')
    with pytest.raises(CheckpointError, match="format_version 2, this code reads 1") as info:
        load_checkpoint(checkpoint)
    assert str(checkpoint) in str(info.value)


@pytest.mark.parametrize("key", ["network", "obs_dim", "normalizer", "fingerprint", "action_squash"])
def test_a_meta_json_without_a_field_is_refused_naming_the_field(run, tmp_path, key):
    checkpoint = _copy_checkpoint(run, tmp_path)
    meta = json.loads((checkpoint / "meta.json").read_text())
    del meta[key]
    (checkpoint / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=f"meta.json lacks {key} .*restore the checkpoint"):
        load_checkpoint(checkpoint)


# --- resume refusals (Trainer.load) ----------------------------------------------------------

def test_resume_refuses_a_policy_only_checkpoint(run, tmp_path):
    checkpoint = _copy_checkpoint(run, tmp_path)
    shutil.rmtree(checkpoint / "training_state")
    load_checkpoint(checkpoint)  # still a loadable policy
    with pytest.raises(CheckpointError, match="has no training_state/ .a policy-only checkpoint cannot be resumed"):
        Trainer(CFG).load(checkpoint)


@pytest.mark.parametrize("change, field", [
    ({"env": {"episode_steps": 9}}, "episode_steps"),
    ({"env_kind": "grasp", "env": {}, "physics_threads": 1}, "env_kind"),
])
def test_resume_refuses_a_checkpoint_of_another_env_naming_the_field(run, change, field):
    trainer = Trainer(dataclasses.replace(CFG, **change))
    with pytest.raises(FingerprintMismatch, match=field) as info:
        trainer.load(run / "checkpoints" / "iter_000002")
    assert field in info.value.fields


@pytest.mark.parametrize("field, value", [
    ("network", NetworkConfig(rnn_hidden=8, input_mlp=(16,), mlp=(16,))),
    ("ppo", PPOConfig(horizon=8, num_minibatches=2, clip_coef=0.1)),
    ("num_envs", 4),
    ("seed", 1),
])
def test_resume_refuses_a_changed_training_config_naming_the_field(run, field, value):
    trainer = Trainer(override_config(CFG, **{field: value}))
    with pytest.raises(ConfigError, match=f"cannot resume .*config field {field!r} differs"):
        trainer.load(run / "checkpoints" / "iter_000002")


def test_resume_with_nothing_to_resume_says_so_and_starts_fresh(tmp_path, capsys):
    trainer = Trainer(override_config(CFG, total_env_steps=8 * 8), tmp_path / "empty")
    trainer.train(resume=True)
    assert "--resume: no checkpoint in" in capsys.readouterr().out and trainer.iteration == 1


# --- make eval --------------------------------------------------------------------------------

def _snapshot(directory: Path) -> dict[str, tuple[int, int]]:
    return {p.relative_to(directory).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in directory.rglob("*") if p.is_file()}


def _installed_policy_dirs() -> list[Path]:
    import numpy

    import tog_policy

    return [Path(tog_policy.__file__).resolve().parent / "policies" / "default" / "evaluation",  # as imported
            Path(numpy.__file__).resolve().parent / "tog_eval_probe"]  # a pip-installed package


@pytest.mark.parametrize("which", ["tog_policy as imported", "site-packages"])
def test_make_eval_refuses_to_write_inside_an_installed_package(which):
    """The README's `make eval` (its recipe as written, setup taken as done: -o setup) refuses an
    --out-dir in the installed tog_policy (the shipped policy's evaluation) or in site-packages,
    before evaluating anything, and leaves the directory as it was."""
    import tog_policy

    shipped = Path(tog_policy.__file__).resolve().parent / "policies" / "default"
    out = _installed_policy_dirs()[["tog_policy as imported", "site-packages"].index(which)]
    before = _snapshot(shipped)
    run = subprocess.run(["make", "-s", "-o", "setup", "eval", f"CHECKPOINT={shipped}", "TRIALS=6", f"OUT={out}"],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode != 0, run.stdout
    assert f"refusing to write an evaluation into {out}" in run.stderr, run.stderr
    assert "pass --out-dir elsewhere" in run.stderr and "Traceback" not in run.stderr
    assert _snapshot(shipped) == before
    if which == "site-packages":
        assert not out.exists()
