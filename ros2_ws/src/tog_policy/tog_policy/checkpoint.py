"""A policy checkpoint is a directory; loading it never executes pickled code.

Layout (``FORMAT_VERSION`` 1)::

    <dir>/
      meta.json               format version, obs/action dims, observation and action layout
                              ([name, start, stop] per entry), action squash, network config,
                              fingerprint dict, training figures (iteration, env steps, wall time),
                              ``sha256`` of every tensor file (the weights, the normalizer and,
                              in a training checkpoint, each training_state/ file), required
                              and checked on every load
      model.safetensors       network weights (RecurrentActorCritic state dict; a separate
                              critic's under ``critic.``, which the policy node does not load)
      normalizer.safetensors  observation normalizer statistics: mean, var, count (float64)
      configs/*.yaml          the resolved configs it was trained with (train, env, network, ppo)
      evaluation.json         written by training.evaluate (optional)
      training_state/         only in training checkpoints: optimizer, RNG, env and rollout state

A checkpoint loads whole or not at all: a file without its recorded sha256 is refused (a
checkpoint written before the hashes, or one whose files were replaced, is re-sealed by
``python -m training.export --reseal DIR`` once its files are known to be intact), and so is a
file whose bytes differ from it. The one pickle-format file, ``training_state/optimizer.pt``, is
read only by :func:`load_torch_state`: torch's restricted unpickler (``weights_only=True``:
tensors and plain containers, never code).

The fingerprint is a flat dict of everything the policy's behaviour depends on outside its
weights (synergy artifact sha256, MJCF sha256, physics dt, substeps, control rate, episode
length, OSC gains, action scales, layouts). :func:`check_fingerprint` refuses a mismatch and
names every differing field.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import re
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from safetensors.numpy import load_file as load_numpy
from safetensors.numpy import save_file as save_numpy
from safetensors.torch import load_file as load_torch
from safetensors.torch import save_file as save_torch

from tog_policy.network import NetworkConfig, RecurrentActorCritic
from tog_policy.normalization import ObservationNormalizer

FORMAT_VERSION = 1
META_FILE = "meta.json"
MODEL_FILE = "model.safetensors"
NORMALIZER_FILE = "normalizer.safetensors"

Layout = list[tuple[str, slice]]


class CheckpointError(ValueError):
    """The checkpoint directory is missing, incomplete, damaged or of another format; the message
    names the file and what to do."""


class FingerprintMismatch(CheckpointError):
    """The checkpoint was trained against a different env / synergy / controller; ``fields`` names them."""

    def __init__(self, fields: dict[str, tuple[Any, Any]]):
        self.fields = fields
        lines = [f"  {name}: checkpoint has {saved!r}, running setup has {current!r}"
                 for name, (saved, current) in fields.items()]
        super().__init__(
            "checkpoint does not match the running setup in field(s) "
            f"{', '.join(fields)}:\n" + "\n".join(lines)
            + "\nRetrain for this setup or run the setup the checkpoint was trained for."
        )


def layout_to_json(layout: Layout) -> list[list]:
    """[(name, slice)] -> [[name, start, stop]] (JSON-friendly)."""
    return [[name, int(s.start), int(s.stop)] for name, s in layout]


def layout_from_json(data: list[list]) -> Layout:
    """Inverse of :func:`layout_to_json`."""
    return [(str(name), slice(int(start), int(stop))) for name, start, stop in data]


def _plain(value: Any) -> Any:
    """JSON-comparable form (tuples -> lists, numpy scalars -> Python)."""
    return json.loads(json.dumps(value, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


def check_fingerprint(saved: dict[str, Any], current: dict[str, Any]) -> None:
    """Raise :class:`FingerprintMismatch` naming every field whose value differs or is missing on one side."""
    saved, current = _plain(saved), _plain(current)
    diff: dict[str, tuple[Any, Any]] = {}
    for key in sorted(set(saved) | set(current)):
        a, b = saved.get(key, "<missing>"), current.get(key, "<missing>")
        if isinstance(a, float) and isinstance(b, float):
            if abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b)):
                continue
        if a != b:
            diff[key] = (a, b)
    if diff:
        raise FingerprintMismatch(diff)


@dataclass
class Checkpoint:
    """A loaded checkpoint: the model (eval mode), the frozen normalizer and the metadata."""

    model: RecurrentActorCritic
    normalizer: ObservationNormalizer
    meta: dict[str, Any]
    path: Path

    @property
    def observation_layout(self) -> Layout:
        return layout_from_json(self.meta["observation_layout"])

    @property
    def action_layout(self) -> Layout:
        return layout_from_json(self.meta["action_layout"])

    @property
    def fingerprint(self) -> dict[str, Any]:
        return self.meta["fingerprint"]

    @property
    def action_squash(self) -> str:
        return self.meta["action_squash"]


def save_checkpoint(
    path: str | Path,
    model: RecurrentActorCritic,
    normalizer: ObservationNormalizer,
    *,
    observation_layout: Layout,
    action_layout: Layout,
    action_squash: str,
    fingerprint: dict[str, Any],
    configs: dict[str, dict] | None = None,
    extra_meta: dict[str, Any] | None = None,
) -> Path:
    """Write the policy part of a checkpoint into directory ``path`` (created); returns it."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_torch(state, str(path / MODEL_FILE))
    save_numpy({k: np.ascontiguousarray(v) for k, v in normalizer.state_dict().items()},
               str(path / NORMALIZER_FILE))
    meta = {
        "format_version": FORMAT_VERSION,
        "obs_dim": model.obs_dim,
        "action_dim": model.action_dim,
        **({"privileged_dim": model.privileged_dim} if model.privileged_dim else {}),
        "observation_layout": layout_to_json(observation_layout),
        "action_layout": layout_to_json(action_layout),
        "action_squash": action_squash,
        "network": _plain(asdict(model.config)),
        "normalizer": {"clip": normalizer.clip, "epsilon": normalizer.epsilon},
        "fingerprint": _plain(fingerprint),
        **_plain(extra_meta or {}),
    }
    meta["sha256"] = {name: file_sha256(path / name) for name in (MODEL_FILE, NORMALIZER_FILE)}
    _write_meta(path, meta)
    if configs:
        (path / "configs").mkdir(exist_ok=True)
        for name, cfg in configs.items():
            (path / "configs" / f"{name}.yaml").write_text(yaml.safe_dump(_plain(cfg), sort_keys=False))
    return path


REQUIRED_META_KEYS = ("obs_dim", "action_dim", "observation_layout", "action_layout", "action_squash",
                      "network", "normalizer", "fingerprint")
"""The meta.json fields a checkpoint is loaded and checked by."""
_META_TYPES = {"obs_dim": (int, "a positive integer"), "action_dim": (int, "a positive integer"),
               "observation_layout": (list, "a list of [name, start, stop]"),
               "action_layout": (list, "a list of [name, start, stop]"), "action_squash": (str, "a string"),
               "network": (dict, "a mapping of network config fields"),
               "normalizer": (dict, "a mapping with clip and epsilon"), "fingerprint": (dict, "a mapping")}
TRAINING_STATE_DIR = "training_state"
RESEAL_HINT = "python -m training.export --reseal"
"""The command that records the sha256 of a checkpoint's files as they are (named in refusals)."""


def read_meta(path: str | Path) -> dict[str, Any]:
    """meta.json of a checkpoint directory, with a message that says what is wrong if it is not one."""
    path = Path(path)
    if not (path / META_FILE).is_file():
        raise CheckpointError(f"{path} is not a checkpoint directory (no {META_FILE}); "
                              "pass a directory written by training.train")
    try:
        meta = json.loads((path / META_FILE).read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CheckpointError(f"{path / META_FILE} is unreadable ({exc}); restore the checkpoint") from exc
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path / META_FILE} holds no JSON object; restore the checkpoint")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: format_version {meta.get('format_version')!r}, "
                              f"this code reads {FORMAT_VERSION}")
    missing = [key for key in REQUIRED_META_KEYS if key not in meta]
    if missing:
        raise CheckpointError(f"{path / META_FILE} lacks {', '.join(missing)} (a checkpoint written by "
                              "training.train has them all); restore the checkpoint")
    for key, (kind, what) in _META_TYPES.items():
        value = meta[key]
        if not isinstance(value, kind) or isinstance(value, bool) or (kind is int and value <= 0):
            raise CheckpointError(f"{path / META_FILE}: {key} is {_short(value)}, not {what}; restore the checkpoint")
    return meta


def _short(value: Any, limit: int = 60) -> str:
    text = json.dumps(value) if isinstance(value, (dict, list, str, int, float, type(None))) else repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def load_checkpoint(path: str | Path, expected_fingerprint: dict[str, Any] | None = None,
                    with_critic: bool = True) -> Checkpoint:
    """Load a checkpoint directory (weights via safetensors: no pickle).

    With ``expected_fingerprint`` the saved fingerprint must match it field by field, else
    :class:`FingerprintMismatch` names the fields. The normalizer comes back frozen.
    ``with_critic=False`` builds and loads the actor alone (a separate critic's weights, if
    any, are left on disk): what the policy node needs.
    """
    path = Path(path)
    meta = read_meta(path)
    verify_files(path, meta)
    if expected_fingerprint is not None:
        check_fingerprint(meta["fingerprint"], expected_fingerprint)
    model = build_model(path, meta, with_critic=with_critic)
    weights = _read_tensors(load_torch, path / MODEL_FILE)
    if not with_critic:
        weights = {k: v for k, v in weights.items() if not k.startswith("critic.")}
    try:
        model.load_state_dict(weights)
    except RuntimeError as exc:
        raise CheckpointError(f"{path / MODEL_FILE} does not fit the network in {META_FILE}: {exc}") from exc
    model.eval()
    try:
        normalizer = ObservationNormalizer(meta["obs_dim"], **meta["normalizer"])
        normalizer.load_state_dict(_read_tensors(load_numpy, path / NORMALIZER_FILE))
    except (TypeError, KeyError, ValueError) as exc:
        if isinstance(exc, CheckpointError):
            raise
        raise CheckpointError(f"{path / NORMALIZER_FILE} does not fit the normalizer in {META_FILE} "
                              f"({type(exc).__name__}: {exc}); restore the checkpoint") from exc
    normalizer.training = False
    return Checkpoint(model=model, normalizer=normalizer, meta=meta, path=path)


def build_model(path: Path, meta: dict[str, Any], with_critic: bool = True) -> RecurrentActorCritic:
    """The untrained network that ``meta.json`` describes; a CheckpointError naming it if it describes none."""
    from tog_sim.config import ConfigError, from_dict

    try:
        config = from_dict(NetworkConfig, meta["network"], where=f"{path / META_FILE} network")
        return RecurrentActorCritic(meta["obs_dim"], meta["action_dim"], config,
                                    privileged_dim=int(meta.get("privileged_dim", 0)), with_critic=with_critic)
    except (ConfigError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path / META_FILE} describes no network this code builds ({exc}); "
                              "restore the checkpoint") from exc


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def checkpoint_files(path: Path) -> list[str]:
    """The files a checkpoint's ``sha256`` must cover, relative to ``path``: the weights, the normalizer
    and every file under training_state/ (a training checkpoint's optimizer, RNG, env and rollout state)."""
    names = [MODEL_FILE, NORMALIZER_FILE]
    state = path / TRAINING_STATE_DIR
    if state.is_dir():
        names += sorted(p.relative_to(path).as_posix() for p in state.rglob("*") if p.is_file())
    return names


def verify_files(path: Path, meta: dict[str, Any], required: list[str] | tuple[str, ...] | None = None) -> None:
    """Refuse a checkpoint that would not load whole: a ``required`` file (default: the weights and
    the normalizer, what a policy loads) missing or without a sha256 in ``meta.json``, or any recorded
    file present whose sha256 differs from the one recorded. A recorded file that is not required
    may be absent (a training checkpoint's training_state/ left out of a policy copy)."""
    path = Path(path)
    check_hashes(path, meta.get("sha256"), required if required is not None else (MODEL_FILE, NORMALIZER_FILE),
                 path / META_FILE)


def check_hashes(path: Path, recorded: Any, required, manifest: Path) -> None:
    """:func:`verify_files` for any directory whose ``manifest`` file records ``{name: sha256}`` of its
    files relative to ``path`` (``recorded``)."""
    if not isinstance(recorded, dict) or not recorded:
        raise CheckpointError(f"{manifest} records no sha256 of the checkpoint's files, so damaged weights "
                              f"would load unnoticed: if its files are intact, re-seal it ({RESEAL_HINT} {path})")
    required = list(required)
    for name in required:
        if not (path / name).is_file():
            raise CheckpointError(f"{path / name} is missing; restore the checkpoint")
        if name not in recorded:
            raise CheckpointError(f"{manifest} records no sha256 of {name}: if the checkpoint is intact, "
                                  f"re-seal it ({RESEAL_HINT} {path})")
    for name, expected in recorded.items():
        file = path / str(name)
        if not file.is_file():
            if name in required:
                raise CheckpointError(f"{file} is missing; restore the checkpoint")
            continue
        actual = file_sha256(file)
        if actual != expected:
            raise CheckpointError(f"{file} has sha256 {actual[:16]}..., {manifest.name} recorded "
                                  f"{str(expected)[:16]}...: the file is damaged or from another checkpoint; restore it")


def seal(path: str | Path, names: list[str] | None = None) -> dict[str, str]:
    """Record the sha256 of ``names`` (default :func:`checkpoint_files`) in ``path``'s meta.json, as the
    files are now; returns the recorded hashes. Vouches for the files: only for intact ones."""
    path = Path(path)
    meta = read_meta(path)
    names = checkpoint_files(path) if names is None else names
    meta["sha256"] = {name: file_sha256(path / name) for name in names}
    _write_meta(path, meta)
    return meta["sha256"]


def _write_meta(path: Path, meta: dict[str, Any]) -> None:
    tmp = path / f".{META_FILE}.tmp"
    tmp.write_text(json.dumps(meta, indent=2))
    tmp.replace(path / META_FILE)


def _read_tensors(load, file: Path):
    """safetensors ``load(file)``; any failure (missing, truncated, garbled header) as one CheckpointError."""
    try:
        return load(str(file))
    except Exception as exc:  # noqa: BLE001 - safetensors raises its own SafetensorError (no public base)
        raise CheckpointError(f"{file} cannot be read as safetensors ({exc}); restore the checkpoint") from exc


def save_tensors(path: str | Path, tensors: dict[str, torch.Tensor]) -> None:
    """Save a flat dict of tensors with safetensors (helper for training state)."""
    save_torch({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(path))


def load_tensors(path: str | Path) -> dict[str, torch.Tensor]:
    """Load a flat dict of tensors saved by :func:`save_tensors` (a CheckpointError naming the file if it cannot)."""
    return _read_tensors(load_torch, Path(path))


def load_arrays(path: str | Path) -> dict[str, np.ndarray]:
    """Load a flat dict of numpy arrays from a safetensors file (a CheckpointError naming the file if it cannot)."""
    return _read_tensors(load_numpy, Path(path))


def load_torch_state(path: str | Path) -> Any:
    """A ``torch.save`` file (an optimizer's state dict) through torch's restricted unpickler,
    ``weights_only=True``: tensors and plain containers load, a pickle that would build any other
    object (run code) is refused. Any failure is one CheckpointError naming the file."""
    import pickle

    path = Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"WeightsUnpickler error: ([^\n]*?)(\. |\.?$)", str(exc), re.MULTILINE)
        detail = found.group(1) if found else type(exc).__name__
        raise CheckpointError(f"{path} holds more than tensors and plain containers ({detail[:160]}), which "
                              "weights_only refuses to unpickle; restore the checkpoint") from exc
    except Exception as exc:  # noqa: BLE001 - torch.load raises RuntimeError, EOFError, zipfile errors, ...
        raise CheckpointError(f"{path} cannot be read as a torch state ({type(exc).__name__}: "
                              f"{str(exc).strip().splitlines()[0][:160] if str(exc).strip() else ''}); "
                              "restore the checkpoint") from exc


def load_state_dict(module, state: dict, file: Path) -> None:
    """``module.load_state_dict(state)``; a state that does not fit is a CheckpointError naming ``file``."""
    try:
        module.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError, TypeError, IndexError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{file} does not fit the run that loads it ({first[:200]}); "
                              "restore the checkpoint") from exc


@contextlib.contextmanager
def refuse_bad_checkpoint(prog: str):
    """A command line's checkpoint loading: a CheckpointError or ConfigError inside the block ends the
    process with one line on stderr, ``<prog>: error: <file and problem>``, and exit code 2."""
    from tog_sim.config import ConfigError

    try:
        yield
    except (CheckpointError, ConfigError) as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None


def one_line(exc: BaseException) -> str:
    """An error's message on one line (a FingerprintMismatch lists its fields on several)."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
