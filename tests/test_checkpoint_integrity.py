"""Checkpoints load whole or not at all: every tensor file's sha256 is recorded (meta.json; a library
run's trainer.json) and required, and every load path (``grasp``, ``training.evaluate``,
``training.robust``, ``train --resume``, ``library_ppo --resume``) refuses a checkpoint without the
hashes, with a garbled tensor, a null network or a hostile ``optimizer.pt`` in one line naming the
file, exit 2, no traceback. A hostile pickle that carries its own hashes is refused by the project's
loaders through torch's restricted unpickler (``weights_only=True``), also where the environment
asks torch to unpickle anything (``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from rosutil import fresh_domain_id, ros_available, ros_env

from tog_policy.checkpoint import (
    META_FILE,
    MODEL_FILE,
    NORMALIZER_FILE,
    CheckpointError,
    file_sha256,
    load_checkpoint,
    seal,
)
from tog_policy.network import NetworkConfig
from tog_policy.policy import Policy
from tog_policy.shipped import default_checkpoint_dir
from tog_sim.config import to_dict
from training.config import PPOConfig, TrainConfig

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
OPTIMIZER = "training_state/optimizer.pt"
TOY = TrainConfig(env_kind="toy", env={"episode_steps": 7}, num_envs=8, total_env_steps=8 * 8 * 2,
                  checkpoint_every=1, ppo=PPOConfig(horizon=8, num_minibatches=2),
                  network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))
LIBRARY_ARM = REPO / "training/configs/experiments/ppo_vae_d2.yaml"


@pytest.fixture()
def checkpoint(tmp_path):
    """A copy of the shipped policy to damage."""
    out = tmp_path / "policy"
    shutil.copytree(default_checkpoint_dir(), out)
    return out


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory) -> tuple[Path, Path]:
    """A toy run of 2 iterations (checkpoints iter_000001, iter_000002) and its config as YAML."""
    from training.ppo import Trainer

    root = tmp_path_factory.mktemp("integrity")
    Trainer(TOY, root / "run").train()
    config = root / "toy.yaml"
    config.write_text(yaml.safe_dump(to_dict(TOY)))
    return root / "run", config


@pytest.fixture(scope="module")
def library_run(tmp_path_factory) -> tuple[Path, Path]:
    """A one-iteration rl_games run of the ppo_vae_d2 arm at 8 envs (checkpoint iter_000001) and its config."""
    from training.library_ppo import main

    root = tmp_path_factory.mktemp("library")
    config = root / "tiny.yaml"
    config.write_text("\n".join([f"base: {LIBRARY_ARM}", "num_envs: 8", "total_env_steps: 64", "validation_every: 0",
                                 "checkpoint_every: 1", "env:", "  episode_s: 0.4", "ppo:", "  horizon: 8"]) + "\n")
    main(["--config", str(config), "--run-dir", str(root / "run")])
    return root / "run", config


class _Hostile:
    """Unpickled without weights_only, this creates ``marker``: code a checkpoint must never run."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _hostile_pickle(path: Path, marker: Path) -> None:
    torch.save({"state": {}, "param_groups": [], "payload": _Hostile(marker)}, path)


def _truncate(path, keep: int) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:keep])


def _garble_header(path) -> None:
    data = bytearray(path.read_bytes())
    data[8:40] = b"{not json at all, not a header!"[:32]
    path.write_bytes(bytes(data))


def _garble_tensor_bytes(path) -> None:
    """Flip bytes well inside the tensor data: the header still parses, the values are wrong."""
    data = bytearray(path.read_bytes())
    header_len = int.from_bytes(data[:8], "little")
    start = 8 + header_len + (len(data) - 8 - header_len) // 2
    for k in range(start, start + 64):
        data[k] ^= 0x5A
    path.write_bytes(bytes(data))


def _edit_json(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


# --- the policy files -----------------------------------------------------------------------------

def test_the_shipped_policy_records_the_sha256_of_its_weights():
    shipped = default_checkpoint_dir()
    meta = json.loads((shipped / META_FILE).read_text())
    assert meta["sha256"] == {name: file_sha256(shipped / name) for name in (MODEL_FILE, NORMALIZER_FILE)}
    Policy.load(shipped)


DAMAGE = {
    "truncated_weights": (MODEL_FILE, lambda p: _truncate(p, 1000)),
    "garbled_weights_header": (MODEL_FILE, _garble_header),
    "garbled_weight_values": (MODEL_FILE, _garble_tensor_bytes),
    "truncated_normalizer": (NORMALIZER_FILE, lambda p: _truncate(p, 20)),
    "garbled_normalizer_values": (NORMALIZER_FILE, _garble_tensor_bytes),
    "truncated_meta": (META_FILE, lambda p: _truncate(p, 100)),
    "undecodable_meta": (META_FILE, lambda p: p.write_bytes(b'{"format_version": "\xff\xfe"}')),
    "non_object_meta": (META_FILE, lambda p: p.write_text("[1, 2, 3]")),
    "no_sha256": (META_FILE, lambda p: _edit_json(p, lambda m: m.pop("sha256"))),
    "null_network": (META_FILE, lambda p: _edit_json(p, lambda m: m.update(network=None))),
    "network_of_unknown_fields": (META_FILE, lambda p: _edit_json(p, lambda m: m.update(network={"wings": 2}))),
    "string_obs_dim": (META_FILE, lambda p: _edit_json(p, lambda m: m.update(obs_dim="many"))),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_file_is_refused_naming_it(checkpoint, damage):
    name, spoil = DAMAGE[damage]
    spoil(checkpoint / name)
    with pytest.raises(CheckpointError) as err:
        Policy.load(checkpoint)
    assert str(checkpoint / name) in str(err.value)


def test_without_its_hashes_a_checkpoint_is_refused_naming_training_export_to_reseal_it(checkpoint):
    """Garbled tensor bytes load silently without a recorded hash (safetensors has no checksum of its
    own): so a checkpoint without ``sha256`` is refused, and the message says how to re-seal it."""
    _edit_json(checkpoint / META_FILE, lambda m: m.pop("sha256"))
    with pytest.raises(CheckpointError, match=f"re-seal it .python -m training.export --reseal {checkpoint}"):
        Policy.load(checkpoint)
    run = subprocess.run([sys.executable, "-m", "training.export", "--reseal", str(checkpoint)], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["sha256"][MODEL_FILE] == file_sha256(checkpoint / MODEL_FILE)
    Policy.load(checkpoint)


def test_reseal_refuses_files_that_do_not_load_and_keeps_the_old_meta(checkpoint):
    _truncate(checkpoint / MODEL_FILE, 1000)
    before = (checkpoint / META_FILE).read_bytes()
    run = subprocess.run([sys.executable, "-m", "training.export", "--reseal", str(checkpoint)], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert run.stderr.startswith(f"export: error: {checkpoint / MODEL_FILE} cannot be read"), run.stderr
    assert (checkpoint / META_FILE).read_bytes() == before


def test_a_training_checkpoint_records_every_training_state_file(toy_run):
    run, _ = toy_run
    checkpoint = run / "checkpoints" / "iter_000002"
    recorded = json.loads((checkpoint / META_FILE).read_text())["sha256"]
    on_disk = sorted(p.relative_to(checkpoint).as_posix() for p in (checkpoint / "training_state").rglob("*"))
    assert set(on_disk) == {"training_state/" + n for n in ("optimizer.pt", "tensors.safetensors",
                                                            "arrays.safetensors", "env.safetensors", "trainer.json")}
    assert sorted(recorded) == sorted([MODEL_FILE, NORMALIZER_FILE, *on_disk])
    assert all(recorded[name] == file_sha256(checkpoint / name) for name in recorded)


def test_a_policy_copy_without_the_training_state_still_loads(toy_run, tmp_path):
    """A training checkpoint with training_state/ left out is a policy (what export writes)."""
    run, _ = toy_run
    copy = tmp_path / "policy"
    shutil.copytree(run / "checkpoints" / "iter_000002", copy)
    shutil.rmtree(copy / "training_state")
    load_checkpoint(copy)


def test_export_seals_the_copy_and_refuses_a_damaged_source(toy_run, tmp_path):
    from training.export import export_policy

    run, _ = toy_run
    out = export_policy(run / "checkpoints" / "iter_000002", tmp_path / "exported")
    assert sorted(json.loads((out / META_FILE).read_text())["sha256"]) == [MODEL_FILE, NORMALIZER_FILE]
    load_checkpoint(out)
    source = tmp_path / "source"
    shutil.copytree(run / "checkpoints" / "iter_000002", source)
    _garble_tensor_bytes(source / MODEL_FILE)
    with pytest.raises(CheckpointError, match="damaged or from another checkpoint"):
        export_policy(source, tmp_path / "again")
    assert not (tmp_path / "again").exists()


# --- every load path, as a user runs it ----------------------------------------------------------------

def _damage_training_checkpoint(checkpoint: Path, damage: str, tmp_path: Path) -> Path:
    """Spoil a checkpoint written by training.train; returns the file the refusal must name."""
    if damage == "no_sha256":
        _edit_json(checkpoint / META_FILE, lambda m: m.pop("sha256"))
        return checkpoint / META_FILE
    if damage == "garbled_tensor":
        _garble_tensor_bytes(checkpoint / MODEL_FILE)
        return checkpoint / MODEL_FILE
    if damage == "null_network":
        _edit_json(checkpoint / META_FILE, lambda m: m.update(network=None))
        return checkpoint / META_FILE
    assert damage == "hostile_optimizer"
    _hostile_pickle(checkpoint / OPTIMIZER, tmp_path / "pwned")
    return checkpoint / OPTIMIZER


def _damage_library_checkpoint(checkpoint: Path, damage: str, tmp_path: Path) -> Path:
    """Spoil a checkpoint written by training.library_ppo (its manifest is trainer.json)."""
    if damage == "no_sha256":
        _edit_json(checkpoint / "trainer.json", lambda m: m.pop("sha256"))
        return checkpoint / "trainer.json"
    if damage == "garbled_tensor":
        _garble_tensor_bytes(checkpoint / MODEL_FILE)
        return checkpoint / MODEL_FILE
    if damage == "null_network":  # its network is described by the run's train.yaml
        cfg = yaml.safe_load((checkpoint / "train.yaml").read_text())
        cfg["network"] = None
        (checkpoint / "train.yaml").write_text(yaml.safe_dump(cfg))
        return checkpoint / "train.yaml"
    assert damage == "hostile_optimizer"
    _hostile_pickle(checkpoint / "optimizer.pt", tmp_path / "pwned")
    return checkpoint / "optimizer.pt"


def _copy_run(run: Path, tmp_path: Path) -> Path:
    """The run directory with only its latest checkpoint (the one --resume picks)."""
    copy = tmp_path / "run"
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("tensorboard"))
    latest = sorted((copy / "checkpoints").iterdir())[-1]
    for older in sorted((copy / "checkpoints").iterdir())[:-1]:
        shutil.rmtree(older)
    return latest


def _load_path_command(path: str, toy_run, library_run, tmp_path: Path) -> tuple[list[str], Path, dict]:
    """(argv, the file the refusal must name, environment) for one load path on a damaged checkpoint."""
    env = {**os.environ, "TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD": "1"}
    python = [sys.executable, "-m"]
    if path == "library_ppo --resume":
        run, config = library_run
        return [*python, "training.library_ppo", "--config", str(config), "--run-dir", str(tmp_path / "run"),
                "--resume"], _copy_run(run, tmp_path), env
    run, config = toy_run
    if path == "train --resume":
        return ([*python, "training.train", "--config", str(config), "--run-dir", str(tmp_path / "run"), "--resume"],
                _copy_run(run, tmp_path), env)
    checkpoint = tmp_path / "checkpoint"
    shutil.copytree(run / "checkpoints" / "iter_000002", checkpoint)
    if path == "grasp":
        return (["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--checkpoint", str(checkpoint)],
                checkpoint, {**ros_env(fresh_domain_id()), "TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD": "1"})
    module = {"training.evaluate": "training.evaluate", "training.robust": "training.robust"}[path]
    return ([*python, module, "--checkpoint", str(checkpoint), "--trials", "6", "--num-envs", "6",
             "--out-dir", str(tmp_path / "out")], checkpoint, env)


LOAD_PATHS = ("grasp", "training.evaluate", "training.robust", "train --resume", "library_ppo --resume")
DAMAGES = ("no_sha256", "garbled_tensor", "null_network", "hostile_optimizer")


@pytest.mark.parametrize("damage", DAMAGES)
@pytest.mark.parametrize("path", LOAD_PATHS)
def test_every_load_path_refuses_a_damaged_checkpoint_in_one_line(path, damage, toy_run, request, tmp_path):
    if path == "grasp" and not ros_available():
        pytest.skip("needs the sourced workspace (make test)")
    library_run = request.getfixturevalue("library_run") if path == "library_ppo --resume" else None
    argv, checkpoint, env = _load_path_command(path, toy_run, library_run, tmp_path)
    spoil = _damage_library_checkpoint if path == "library_ppo --resume" else _damage_training_checkpoint
    named = spoil(checkpoint, damage, tmp_path)
    run = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr, run.stderr
    errors = [ln for ln in run.stderr.splitlines() if ": error: " in ln]
    assert len(errors) == 1 and str(named) in errors[0], run.stderr
    assert not (tmp_path / "pwned").exists()
    if path.endswith("--resume"):
        assert "resumed from" not in run.stdout


def test_the_no_sha256_refusal_names_training_export(toy_run, tmp_path):
    argv, checkpoint, env = _load_path_command("training.evaluate", toy_run, None, tmp_path)
    _damage_training_checkpoint(checkpoint, "no_sha256", tmp_path)
    run = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines()[-1] == (
        f"evaluate: error: {checkpoint / META_FILE} records no sha256 of the checkpoint's files, so damaged "
        f"weights would load unnoticed: if its files are intact, re-seal it (python -m training.export --reseal "
        f"{checkpoint})")


# --- a hostile pickle with its own hashes: the restricted unpickler is what refuses it ---------------

def test_train_resume_refuses_a_resealed_hostile_optimizer_through_weights_only(toy_run, tmp_path, monkeypatch):
    """The hostile optimizer.pt is re-sealed (its sha256 recorded, as an attacker who edits meta.json
    would), and the environment asks torch to unpickle anything not loaded with an explicit
    ``weights_only``: only the project's own ``weights_only=True`` stands between it and the code it
    carries. In process (Trainer.load) and as a user runs it (``train --resume``)."""
    from training.ppo import Trainer

    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")
    run, config = toy_run
    checkpoint = _copy_run(run, tmp_path)
    marker = tmp_path / "pwned"
    _hostile_pickle(checkpoint / OPTIMIZER, marker)
    seal(checkpoint)
    with pytest.raises(CheckpointError, match="weights_only refuses to unpickle") as err:
        Trainer(TOY).load(checkpoint)
    assert str(checkpoint / OPTIMIZER) in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists()
    cli = subprocess.run([sys.executable, "-m", "training.train", "--config", str(config), "--run-dir",
                          str(tmp_path / "run"), "--resume"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr, cli.stderr
    errors = [ln for ln in cli.stderr.splitlines() if ": error: " in ln]
    assert len(errors) == 1 and str(checkpoint / OPTIMIZER) in errors[0] and "weights_only" in errors[0], cli.stderr
    assert not marker.exists()


def test_library_resume_refuses_a_resealed_hostile_optimizer_through_weights_only(library_run, tmp_path,
                                                                                 monkeypatch):
    from training.config import load_train_config
    from training.library_ppo import LibraryTrainer, seal_library_checkpoint

    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")
    run, config = library_run
    checkpoint = _copy_run(run, tmp_path)
    marker = tmp_path / "pwned"
    _hostile_pickle(checkpoint / "optimizer.pt", marker)
    seal_library_checkpoint(checkpoint)
    with pytest.raises(CheckpointError, match="weights_only refuses to unpickle") as err:
        LibraryTrainer(load_train_config(config), tmp_path / "run").load(checkpoint)
    assert str(checkpoint / "optimizer.pt") in str(err.value)
    assert not marker.exists()


def test_the_hostile_pickle_does_run_code_without_weights_only(tmp_path, monkeypatch):
    """The control: the same file, unpickled as torch does without an explicit ``weights_only`` in
    this environment, creates the marker: the refusals above are the loaders', not the file's."""
    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")
    marker = tmp_path / "pwned"
    _hostile_pickle(tmp_path / "optimizer.pt", marker)
    with pytest.warns(UserWarning, match="TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD"):
        torch.load(tmp_path / "optimizer.pt")
    assert marker.exists()


@pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")
@pytest.mark.parametrize("damage", ["truncated_weights", "garbled_weights_header", "garbled_weight_values",
                                    "truncated_meta"])
def test_grasp_cli_refuses_a_damaged_checkpoint_in_one_line(checkpoint, damage):
    name, spoil = DAMAGE[damage]
    spoil(checkpoint / name)
    run = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--checkpoint", str(checkpoint)],
                         env=ros_env(fresh_domain_id()), capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    errors = [ln for ln in run.stderr.splitlines() if ln.startswith("grasp: error:")]
    assert len(errors) == 1 and str(checkpoint / name) in errors[0], run.stderr
