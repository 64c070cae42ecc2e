"""Checkpoint directory: round trip gives identical actions, the policy loads without pickle (the
one pickle-format file, training_state/optimizer.pt, only through torch's restricted unpickler),
fingerprint refusal names the field."""

import json

import numpy as np
import pytest
import torch

from tog_policy.checkpoint import FingerprintMismatch, check_fingerprint, load_checkpoint, read_meta
from tog_policy.network import NetworkConfig
from tog_policy.policy import Policy
from training.config import PPOConfig, TrainConfig
from training.ppo import Trainer

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    cfg = TrainConfig(env_kind="toy", num_envs=8, total_env_steps=10_000,
                      ppo=PPOConfig(horizon=8, num_minibatches=2),
                      network=NetworkConfig(rnn_hidden=16, input_mlp=(16,), mlp=(16,)))
    trainer = Trainer(cfg)
    for _ in range(2):
        trainer.iterate()
    path = trainer.save(tmp_path_factory.mktemp("ckpt") / "policy")
    return trainer, path


class _NotATensor:
    """An arbitrary class: unpickling it would import and build code, which weights_only refuses."""


def _rollout(policy_like, obs_seq, starts):
    out = []
    for obs, start in zip(obs_seq, starts):
        policy_like.reset(start)
        out.append(policy_like.act(obs))
    return np.stack(out)


def test_directory_layout_and_what_is_pickle(trained):
    """The policy (weights, normalizer) and the training state are safetensors, JSON and YAML; the one
    pickle-format file is the optimizer state (torch.save), and it loads under weights_only=True,
    torch's restricted unpickler (tensors and plain containers, no code), as Trainer.load reads it."""
    import pickle
    import zipfile

    from safetensors import safe_open

    _, path = trained
    names = {p.name for p in path.iterdir()}
    assert {"meta.json", "model.safetensors", "normalizer.safetensors", "configs", "training_state"} <= names
    for file in path.rglob("*.safetensors"):
        with safe_open(str(file), "np") as opened:  # a real safetensors file, not a renamed pickle
            assert list(opened.keys()), file
    others = {p.relative_to(path).as_posix() for p in path.rglob("*")
              if p.is_file() and p.suffix not in (".safetensors", ".json", ".yaml")}
    assert others == {"training_state/optimizer.pt"}
    optimizer = path / "training_state" / "optimizer.pt"
    assert zipfile.is_zipfile(optimizer)  # torch.save's zip of a pickle and tensor blobs
    assert set(torch.load(optimizer, weights_only=True)) == {"state", "param_groups"}
    # the restricted unpickler refuses what a plain pickle of an object would run
    hostile = path.parent / "hostile.pt"
    torch.save({"x": _NotATensor()}, hostile)
    with pytest.raises(pickle.UnpicklingError, match="weights_only"):
        torch.load(hostile, weights_only=True)
    meta = read_meta(path)
    assert meta["observation_layout"][0] == ["hand_pos", 0, 3]
    assert meta["fingerprint"]["env_kind"] == "toy"
    assert {p.name for p in (path / "configs").iterdir()} == {"train.yaml", "env.yaml", "network.yaml", "ppo.yaml"}


def test_round_trip_gives_identical_actions(trained):
    trainer, path = trained
    rng = np.random.default_rng(0)
    obs_seq = rng.normal(size=(6, 8, trainer.env.obs_dim)).astype(np.float32)
    starts = np.zeros((6, 8), bool)
    starts[0] = True
    starts[3, 2] = True
    in_memory = Policy(trainer.policy_checkpoint(), batch_size=8)
    loaded = Policy.load(path, batch_size=8, expected_fingerprint=trainer.fingerprint)
    a, b = _rollout(in_memory, obs_seq, starts), _rollout(loaded, obs_seq, starts)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a) <= 1.0)
    # The normalizer is frozen: acting did not change its statistics.
    np.testing.assert_array_equal(loaded.normalizer.stats.mean, trainer.obs_normalizer.stats.mean)
    # Batch size 1 (the ROS node) gives the same actions as row 2 of the batch.
    single = Policy.load(path, batch_size=1)
    c = _rollout(single, obs_seq[:, 2], starts[:, 2:3])
    np.testing.assert_allclose(c, a[:, 2], atol=1e-6)


def test_fingerprint_mismatch_names_the_field(trained):
    trainer, path = trained
    wrong = dict(trainer.fingerprint, action_scale_m=0.5)
    with pytest.raises(FingerprintMismatch, match="action_scale_m") as err:
        load_checkpoint(path, expected_fingerprint=wrong)
    assert list(err.value.fields) == ["action_scale_m"]
    with pytest.raises(FingerprintMismatch, match="synergy_sha256"):
        check_fingerprint({"synergy_sha256": "ab"}, {"synergy_sha256": "cd"})
    check_fingerprint({"dt": 0.004, "layout": [["a", 0, 3]]}, {"dt": 0.004, "layout": (("a", 0, 3),)})


def test_policy_rejects_bad_observations(trained):
    _, path = trained
    policy = Policy.load(path, batch_size=1)
    with pytest.raises(ValueError, match="shape"):
        policy.act(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="NaN"):
        policy.act(np.full(policy.obs_dim, np.nan, np.float32))


def test_not_a_checkpoint(tmp_path):
    from tog_policy.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="not a checkpoint directory"):
        load_checkpoint(tmp_path)
    (tmp_path / "meta.json").write_text(json.dumps({"format_version": 99}))
    with pytest.raises(CheckpointError, match="format_version"):
        load_checkpoint(tmp_path)


def test_layout_check_names_the_layout(trained):
    trainer, path = trained
    policy = Policy.load(path)
    policy.check_layout(trainer.env.observation_layout, trainer.env.action_layout)
    swapped = [("hand_pos", slice(0, 3)), ("object_pos", slice(3, 6))]
    with pytest.raises(FingerprintMismatch, match="observation_layout"):
        policy.check_layout(swapped, trainer.env.action_layout)



_THREADS_PROBE = """
import json, os, sys, threading
import numpy as np, torch
from tog_policy.policy import Policy
torch.set_num_threads(1)  # the main thread's setting, as the node's
policy = Policy.load(sys.argv[1], batch_size=1, **json.loads(sys.argv[2]))
obs = np.linspace(-1.0, 1.0, policy.obs_dim, dtype=np.float32)
out = []
def run():
    before = len(os.listdir("/proc/self/task"))
    for _ in range(5):
        action = policy.act(obs)
    out.append((len(os.listdir("/proc/self/task")) - before, np.asarray(action).tolist()))
thread = threading.Thread(target=run)
thread.start()
thread.join()
print(json.dumps(out[0]))
"""
"""A fresh process acts 5 times in a new thread and prints the OS threads it gained meanwhile (besides
that thread) and the last action: in the suite's own process earlier tests' threads come and go."""


def _threads_started_by_acting(path, **policy_kwargs) -> tuple[int, np.ndarray]:
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", _THREADS_PROBE, str(path), json.dumps(policy_kwargs)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    started, action = json.loads(run.stdout.strip().splitlines()[-1])
    return started, np.asarray(action)


def test_torch_threads_apply_in_the_thread_that_acts():
    """The grasp node acts in its spin thread, where the main thread's torch.set_num_threads(1)
    does not hold: acting there started a worker thread that spun on after each act (5.1-5.3 CPU
    ms per act of the shipped policy 4 ms apart, against 0.5-0.8 with it). Policy(torch_threads=1)
    sets it in whichever thread acts, and acts the same. Each case runs in a process of its own."""
    import os

    if not os.path.isdir("/proc/self/task"):
        pytest.skip("needs /proc/self/task to count threads")
    from tog_policy.shipped import default_checkpoint_dir

    path = default_checkpoint_dir()  # the node's network: a toy one is too small for a worker
    started, action = _threads_started_by_acting(path, torch_threads=1)
    assert started == 0
    started_without, action_without = _threads_started_by_acting(path)
    np.testing.assert_array_equal(action, action_without)
    if (os.cpu_count() or 1) > 1:  # the defect this mends shows only where there is a second core
        assert started_without >= 1, \
            "acting in a thread without torch_threads started no worker: the test shows nothing here"
