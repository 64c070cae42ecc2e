"""Checkpoints that cannot load wrong: the weights are checked against the sha256 that meta.json
recorded, and every damaged file is refused with one error naming it (the grasp CLI: one line,
exit 1, no traceback)."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest
from rosutil import ros_available

from tog_policy.checkpoint import META_FILE, MODEL_FILE, NORMALIZER_FILE, CheckpointError, file_sha256
from tog_policy.policy import Policy
from tog_policy.shipped import default_checkpoint_dir


@pytest.fixture()
def checkpoint(tmp_path):
    """A copy of the shipped policy to damage."""
    out = tmp_path / "policy"
    shutil.copytree(default_checkpoint_dir(), out)
    return out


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
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_file_is_refused_naming_it(checkpoint, damage):
    name, spoil = DAMAGE[damage]
    spoil(checkpoint / name)
    with pytest.raises(CheckpointError) as err:
        Policy.load(checkpoint)
    assert str(checkpoint / name) in str(err.value)


def test_garbled_values_are_caught_only_by_the_hash(checkpoint):
    """Without the recorded hash, garbled tensor bytes would load silently: the hash is what refuses them."""
    _garble_tensor_bytes(checkpoint / MODEL_FILE)
    meta = json.loads((checkpoint / META_FILE).read_text())
    del meta["sha256"]
    (checkpoint / META_FILE).write_text(json.dumps(meta))
    Policy.load(checkpoint)  # loads: safetensors has no checksum of its own


@pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")
@pytest.mark.parametrize("damage", ["truncated_weights", "garbled_weights_header", "garbled_weight_values",
                                    "truncated_meta"])
def test_grasp_cli_refuses_a_damaged_checkpoint_in_one_line(checkpoint, damage):
    name, spoil = DAMAGE[damage]
    spoil(checkpoint / name)
    run = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--checkpoint", str(checkpoint)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert "Traceback" not in run.stderr
    errors = [ln for ln in run.stderr.splitlines() if ln.startswith("grasp: error:")]
    assert len(errors) == 1 and str(checkpoint / name) in errors[0], run.stderr
