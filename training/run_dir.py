"""A training run's directory: checkpoints, exact resume, metrics, validation and the training loop.

    run_dir/train.yaml                  the resolved config
    run_dir/segments.jsonl              one line per start or resume: where, and the code's commit
    run_dir/metrics.csv, tensorboard/   one row per iteration
    run_dir/checkpoints/iter_NNNNNN/    periodic checkpoints (the last ``keep_checkpoints``)
    run_dir/best/                       the best checkpoint on validation seeds
    run_dir/pretrain.json               the imitation's pre-training figures, when it ran

The helpers (segments, periodic checkpoints, the metrics log, validation rows) serve both our
trainer and ``training.library_ppo``. :class:`RunDirectory` is the run-directory half of
``training.ppo.Trainer``: its training loop, its checkpoint (a ``tog_policy.checkpoint`` policy
directory plus ``training_state/``: ``optimizer.pt``, ``tensors.safetensors``,
``arrays.safetensors``, ``env.safetensors`` and ``trainer.json``, written last), the exact
resume from it, the warm start (``TrainConfig.init_from``) and validation.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from safetensors.numpy import save_file as save_numpy

from tog_policy.checkpoint import (
    Checkpoint,
    CheckpointError,
    check_fingerprint,
    checkpoint_files,
    load_arrays,
    load_state_dict,
    load_tensors,
    load_torch_state,
    read_meta,
    save_checkpoint,
    save_tensors,
    seal,
    verify_files,
)
from tog_policy.network import RecurrentActorCritic
from tog_policy.normalization import ObservationNormalizer
from tog_sim.config import ConfigError, load_config, to_dict
from training.config import TrainConfig
from training.envs import intent_names, make_env, nominal_start, object_names
from training.instruments import SHARE_COLUMNS
from training.progress import ProgressBar
from training.seeds import training_seeds

VALIDATION_COLUMNS = ("val_success_rate", "val_task_success_rate", "val_intent_accuracy", "val_episode_return")
"""The validation figures of metrics.csv (columns from the first row on, filled where validation ran)."""
TRAINER_MARKER = "training_state/trainer.json"
"""The file our trainer's checkpoint writes last: a checkpoint without it was cut short."""
RESUME_FIELDS = ("network", "ppo", "num_envs", "seed", "env_kind")
"""Config fields a resumed run must share with its checkpoint."""
WARM_START_FIELDS = ("network", "num_envs", "env_kind")
"""Config fields a warm-started run must share with its source checkpoint."""
SEGMENTS_FILE = "segments.jsonl"
"""One JSON line per start or resume of a run: where it began and the code that trained it."""
CODE_COMMIT_ENV = "TOG_CODE_COMMIT"
"""The commit of a code snapshot without .git (``git archive`` of a commit, as a long run's frozen copy)."""


# ---------------------------------------------------------------------------------------------
# Segments: who trained which part of a run
# ---------------------------------------------------------------------------------------------
def code_commit() -> dict[str, Any]:
    """``{"commit", "dirty"}`` of the code this trainer runs: git's HEAD of the checkout holding
    this file (dirty: uncommitted changes under it), else $TOG_CODE_COMMIT (a frozen snapshot of
    that commit), else commit "unknown"."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
        return {"commit": head, "dirty": bool(status.strip())}
    except (OSError, subprocess.SubprocessError):
        pass
    return {"commit": os.environ.get(CODE_COMMIT_ENV) or "unknown", "dirty": False}


def record_segment(run_dir: Path, iteration: int, env_steps: int) -> None:
    """Append this start (or resume) of a run to ``run_dir/segments.jsonl``."""
    line = {"started_at_iteration": iteration, "started_at_env_steps": env_steps,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **code_commit()}
    with (run_dir / SEGMENTS_FILE).open("a") as f:
        f.write(json.dumps(line) + "\n")


def read_segments(run_dir: Path) -> list[dict[str, Any]]:
    """The run's segments (see ``record_segment``); unreadable lines are skipped, not fatal."""
    path = Path(run_dir) / SEGMENTS_FILE
    out = []
    if path.is_file():
        for ln in path.read_text().splitlines():
            try:
                out.append(json.loads(ln))
            except json.JSONDecodeError:
                continue
    return out


# ---------------------------------------------------------------------------------------------
# Periodic checkpoints
# ---------------------------------------------------------------------------------------------
def periodic_checkpoints(run_dir: Path, marker: str) -> list[Path]:
    """``run_dir/checkpoints/iter_*`` holding ``marker`` (the file a checkpoint writes last, so one
    cut short by a kill does not count), oldest first; the trainers' and the library run's layout."""
    root = Path(run_dir) / "checkpoints"
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.name.startswith("iter_") and (p / marker).is_file())


def save_periodic_checkpoint(save: Callable[[Path], Any], run_dir: Path, iteration: int, keep: int,
                             marker: str) -> None:
    """``save(run_dir/checkpoints/iter_NNNNNN)``, then remove all but the newest ``keep`` complete ones."""
    save(Path(run_dir) / "checkpoints" / f"iter_{iteration:06d}")
    for old in periodic_checkpoints(run_dir, marker)[:-keep]:
        shutil.rmtree(old)


# ---------------------------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------------------------
def validation_row(records: dict, env) -> dict[str, float]:
    """A validation's figures for metrics.csv from its trial records (``training.evaluate.run_trials``):
    ``VALIDATION_COLUMNS`` and, per object and intent, ``val_task_success_<object>_<intent>`` (a
    cell that one intent's part fails shows there during training, not only in the final
    evaluation: the bulb's handoff under PCA d2, its use under joint)."""
    from training.evaluate import summarize

    summary = summarize(records, None, object_names(env), intent_names(env), cells=True)
    row = {"val_success_rate": summary["success_rate"], "val_task_success_rate": summary["task_success_rate"],
           "val_intent_accuracy": summary["intent_accuracy"], "val_episode_return": summary["mean_episode_return"]}
    for cell, figures in summary["cells"].items():
        row["val_task_success_" + cell.replace("/", "_")] = figures["task_success_rate"]
    return row


def validation_score(row: dict[str, float], select: str = "task_success") -> list[float]:
    """A validation row's rank for ``best/``, compared as a list: task success, then success, then
    return (early on every rate is 0); ``worst_cell`` puts the lowest cell's task success first."""
    score = [row["val_task_success_rate"], row["val_success_rate"], row["val_episode_return"]]
    if select == "worst_cell":
        cells = [v for k, v in row.items() if k.startswith("val_task_success_") and k != "val_task_success_rate"]
        score.insert(0, min(cells) if cells else 0.0)
    return score


def record_row(log: MetricsLog, board, row: dict, env_steps: int) -> None:
    """One iteration's row into metrics.csv and, when there is a writer, TensorBoard (its set
    values, at ``env_steps``): both trainers' way of logging an iteration."""
    log.write(row)
    if board is not None:
        for key, value in row.items():
            if value is not None:
                board.add_scalar(key, value, env_steps)


def tensorboard_writer(path: Path):
    """A TensorBoard SummaryWriter (``tensorboard --logdir runs/``); None, saying so once, when the
    ``tensorboard`` package is missing (it is in requirements.txt; the CSV is always written)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as exc:
        print(f"warning: no TensorBoard logging ({exc}); pip install -r requirements.txt", flush=True)
        return None
    return SummaryWriter(str(path))


class MetricsLog:
    """metrics.csv, one row per iteration; on resume, rows after the resumed iteration are dropped.

    The header is the first row's keys plus ``later_columns`` (keys that appear only in some rows,
    e.g. validation figures), written once; a missing value is an empty cell. A key the header
    lacks (a resumed run whose instruments grew) extends the header, rewriting the file once.
    """

    def __init__(self, path: Path, keep_until: int, later_columns: tuple[str, ...] = ()):
        self.path = path
        self.later_columns = tuple(later_columns)
        self.fields: list[str] | None = None
        if path.is_file():
            with path.open() as f:
                reader = csv.DictReader(f)
                self.fields = reader.fieldnames
                rows = [r for r in reader if int(r["iteration"]) <= keep_until]
            with path.open("w", newline="") as f:
                writer = csv.DictWriter(f, self.fields)
                writer.writeheader()
                writer.writerows(rows)

    def write(self, row: dict[str, float]) -> None:
        """Append a row (the header is fixed when the file is created; see the class docstring)."""
        if self.fields is None or not set(row) <= set(self.fields):
            old = []
            if self.path.is_file() and self.fields is not None:
                with self.path.open() as f:
                    old = list(csv.DictReader(f))
            wanted = list(row) + [k for k in self.later_columns if k not in row]
            self.fields = list(self.fields or []) + [k for k in wanted if k not in (self.fields or [])]
            with self.path.open("w", newline="") as f:
                writer = csv.DictWriter(f, self.fields, restval="")
                writer.writeheader()
                writer.writerows(old)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields, restval="").writerow(row)


def progress_line(row: dict[str, float]) -> str:
    """One line: iteration, env-steps/s, success, shares, episode return, reward terms, KL, LR, time shares."""
    terms = " ".join(f"{k[5:]}={v:.3f}" for k, v in row.items() if k.startswith("term_"))
    shares = " ".join(f"{k[6:]} {row[k]:.2f}" for k in SHARE_COLUMNS if k in row)
    it_s = row["iteration_s"]
    line = (f"it {row['iteration']} {row['env_steps'] / 1e6:.2f}M steps "
            f"{row['env_steps_per_s']:.0f} steps/s | success {row['success_rate']:.3f} "
            f"lifted {row['lifted_rate']:.3f} {shares + ' ' if shares else ''}return {row['episode_return']:.2f} | "
            f"{terms} | kl {row['kl']:.4f} clip {row['clip_fraction']:.3f} ev {row['explained_variance']:.2f} "
            f"lr {row['learning_rate']:.2e} std {row['action_std']:.3f} | "
            f"physics {100 * row['physics_s'] / it_s:.0f}% forward {100 * row['forward_s'] / it_s:.0f}% "
            f"update {100 * row['update_s'] / it_s:.0f}%")
    if "val_success_rate" in row:
        line += f" | val success {row['val_success_rate']:.3f} task {row['val_task_success_rate']:.3f}"
    return line


# ---------------------------------------------------------------------------------------------
# Our trainer's run directory
# ---------------------------------------------------------------------------------------------
class RunDirectory:
    """The run-directory half of ``training.ppo.Trainer``: the training loop, checkpoints, the exact
    resume, the warm start and validation. It reads and restores the trainer's state: config, env,
    env_config, fingerprint, stages, model, optimizer, obs / privileged normalizers, return_scaler,
    np_rng, torch_rng, the rollout's carry (obs, privileged, state, episode_starts), episodes
    (``training.instruments.EpisodeLog``), the counters (iteration, env_steps, wall_time_s) and
    best_validation; it calls ``iterate``, ``apply_stage`` and the imitation's pre-training step."""

    # --- the loop -----------------------------------------------------------------------------
    def train(self, resume: bool = False, max_iterations: int | None = None) -> list[dict[str, float]]:
        """Run until total_env_steps / max_wall_time_s / max_iterations; log CSV, checkpoint; returns rows."""
        cfg = self.config
        if self.run_dir is None:
            raise ValueError("train() needs a run_dir for logs and checkpoints")
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "checkpoints").mkdir(exist_ok=True)
        if resume and self.checkpoint_dirs():
            latest = self.checkpoint_dirs()[-1]
            self.load(latest)
            print(f"resumed from {latest} at iteration {self.iteration} ({self.env_steps} env steps)", flush=True)
        elif resume:
            print(f"--resume: no checkpoint in {self.run_dir / 'checkpoints'}; starting fresh", flush=True)
        (self.run_dir / "train.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        record_segment(self.run_dir, self.iteration, self.env_steps)
        self._pretrain()
        log = MetricsLog(self.run_dir / "metrics.csv", keep_until=self.iteration,
                         later_columns=VALIDATION_COLUMNS if cfg.validation_every else ())
        board = tensorboard_writer(self.run_dir / "tensorboard")
        bar = ProgressBar(cfg.total_env_steps, "train", stream=sys.stdout, unit="env steps",
                          time_limit_s=cfg.max_wall_time_s or None)
        bar.start(self.env_steps, self.wall_time_s)
        rows = []
        try:
            while self.env_steps < cfg.total_env_steps:
                if cfg.max_wall_time_s and self.wall_time_s >= cfg.max_wall_time_s:
                    break
                if max_iterations is not None and len(rows) >= max_iterations:
                    break
                row = self.iterate()
                if cfg.validation_every and self.iteration % cfg.validation_every == 0:
                    row.update(self.validate())
                    self._keep_if_best(row)
                record_row(log, board, row, self.env_steps)
                rows.append(row)
                if self.iteration % cfg.log_every == 0:
                    bar.update(self.env_steps, self.wall_time_s, progress_line(row))
                if self.iteration % cfg.checkpoint_every == 0:
                    self._periodic_checkpoint()
        finally:
            bar.close()
            if board is not None:
                board.close()
        if not self.checkpoint_dirs() or self.checkpoint_dirs()[-1].name != f"iter_{self.iteration:06d}":
            self._periodic_checkpoint()
        return rows

    def _pretrain(self) -> None:
        """The imitation's pre-training step, when there is one: its env steps and wall time count."""
        if self.imitation is None:
            return
        t0 = time.perf_counter()
        stats = self.imitation.before_training()
        if stats is not None:
            self.env_steps += stats.get("env_steps", 0)
            (self.run_dir / "pretrain.json").write_text(json.dumps(stats, indent=2))
        self.wall_time_s += time.perf_counter() - t0

    def _keep_if_best(self, row: dict[str, float]) -> None:
        """Save ``best/`` when this validation beats the best (``validation_score``)."""
        score = validation_score(row, self.config.validation_select)
        best = self.best_validation if isinstance(self.best_validation, list) else None
        if best is None or score > best:
            self.best_validation = score
            self.save(self.run_dir / "best")

    def _periodic_checkpoint(self) -> None:
        save_periodic_checkpoint(self.save, self.run_dir, self.iteration, self.config.keep_checkpoints,
                                 TRAINER_MARKER)

    def checkpoint_dirs(self) -> list[Path]:
        """Complete periodic checkpoints of this run, oldest first."""
        return periodic_checkpoints(self.run_dir, TRAINER_MARKER)

    # --- validation ---------------------------------------------------------------------------
    def validate(self) -> dict[str, float]:
        """Deterministic policy on validation seeds (never the evaluation seeds), from the nominal
        start (a start-state curriculum is off there); success and task success."""
        from tog_policy.policy import Policy
        from training.evaluate import run_trials
        from training.seeds import validation_seeds

        if self._validation_env is None:
            cfg = self.config
            self._validation_env, _, _ = make_env(cfg.env_kind, nominal_start(cfg.env_kind, cfg.env_at(self.env_steps)),
                                                  cfg.validation_envs, cfg.physics_threads, cfg.synergy_path)
        env = self._validation_env
        policy = Policy(self.policy_checkpoint(), batch_size=env.num_envs)
        records = run_trials(policy, env, validation_seeds(self.config.seed, self.config.validation_trials))
        return validation_row(records, env)

    # --- checkpoints --------------------------------------------------------------------------
    def policy_checkpoint(self) -> Checkpoint:
        """The current policy as an in-memory Checkpoint (copied net, frozen normalizer copy)."""
        model = RecurrentActorCritic(self.env.obs_dim, self.env.action_dim, self.config.network,
                                     privileged_dim=self.privileged_dim)
        model.load_state_dict(self.model.state_dict())
        model.eval()
        normalizer = ObservationNormalizer(self.env.obs_dim, clip=self.config.ppo.observation_clip)
        normalizer.load_state_dict(self.obs_normalizer.state_dict())
        if not self.config.ppo.normalize_observations:
            normalizer.stats.mean[:] = 0.0
            normalizer.stats.var[:] = 1.0 - normalizer.epsilon
            normalizer.clip = float("inf")
        normalizer.training = False
        meta = {"action_squash": self.config.ppo.action_squash, "fingerprint": self.fingerprint,
                "observation_layout": [[n, s.start, s.stop] for n, s in self.env.observation_layout],
                "action_layout": [[n, s.start, s.stop] for n, s in self.env.action_layout]}
        return Checkpoint(model=model, normalizer=normalizer, meta=meta, path=Path("."))

    def _trained_randomization(self) -> dict[str, Any] | None:
        """The domain randomization this policy trained under (profile and resolved ranges), or None
        for an env without one (the toy env)."""
        rand = getattr(self.env_config, "randomization", None)
        return None if rand is None else {**to_dict(rand), "enabled": rand.enabled}

    def save(self, path: str | Path) -> Path:
        """Write a full checkpoint directory (policy + training state) atomically; returns its path."""
        path = Path(path)
        tmp = path.with_name(f".tmp-{path.name}")
        if tmp.exists():
            shutil.rmtree(tmp)
        policy = self.policy_checkpoint()
        save_checkpoint(
            tmp, policy.model, policy.normalizer,
            observation_layout=self.env.observation_layout, action_layout=self.env.action_layout,
            action_squash=self.config.ppo.action_squash, fingerprint=self.fingerprint,
            configs={"train": to_dict(self.config), "env": to_dict(self.env_config),
                     "network": to_dict(self.config.network), "ppo": to_dict(self.config.ppo)},
            extra_meta={"training": {"env_kind": self.config.env_kind, "iteration": self.iteration,
                                     "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
                                     "seed": self.config.seed, "stage": self.stages.stage,
                                     # randomization is not in the fingerprint (the nominal graph runs it)
                                     "randomization": self._trained_randomization()}},
        )
        ts = tmp / "training_state"
        ts.mkdir()
        # A torch.save file: loaded with weights_only=True (torch's restricted unpickler: tensors and
        # plain containers only, no code), the one pickle-format file of a training checkpoint.
        torch.save(self.optimizer.state_dict(), ts / "optimizer.pt")
        save_tensors(ts / "tensors.safetensors", {
            "torch_rng": self.torch_rng.get_state(), "state": self.state,
            "episode_starts": self.episode_starts.to(torch.uint8),
        })
        arrays = {"obs": np.asarray(self.obs), **self.episodes.state_arrays(),
                  "obs_normalizer_raw.mean": self.obs_normalizer.stats.mean,
                  "obs_normalizer_raw.var": self.obs_normalizer.stats.var,
                  "obs_normalizer_raw.count": np.array(self.obs_normalizer.stats.count)}
        if self.privileged_dim:
            arrays["privileged"] = np.asarray(self.privileged)
            arrays.update({f"privileged_normalizer.{k}": v
                           for k, v in self.privileged_normalizer.stats.state_dict().items()})
        arrays.update({f"return_scaler.{k}": v for k, v in self.return_scaler.state_dict().items()})
        save_numpy({k: np.ascontiguousarray(v) for k, v in arrays.items()}, str(ts / "arrays.safetensors"))
        save_numpy({k: np.ascontiguousarray(v) for k, v in self.env.state_dict().items()},
                   str(ts / "env.safetensors"))
        flags = self.episodes.flags_reported
        (ts / "trainer.json").write_text(json.dumps({
            "iteration": self.iteration, "env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
            "np_rng": self.np_rng.bit_generator.state, "env_state_saved": True,
            "best_validation": self.best_validation, "flags_reported": list(flags) if flags is not None else None,
        }))
        seal(tmp)  # meta.json's sha256: the weights, the normalizer and every training_state/ file
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
        return path

    def _read_training_checkpoint(self, path: Path, fields: tuple[str, ...], what: str) -> tuple[dict, dict]:
        """Check a full training checkpoint against this run (every file's sha256, the fingerprint, the
        config ``fields``), load its weights, observation / privileged normalizers and return scaler;
        returns (trainer.json, arrays). Every refusal is one CheckpointError or ConfigError naming the file."""
        from safetensors.torch import load_file

        ts = path / "training_state"
        if not (ts / "trainer.json").is_file():
            raise CheckpointError(f"{path} has no training_state/ (a policy-only checkpoint cannot be resumed "
                                  "or warm-started from)")
        meta = read_meta(path)
        recorded = meta.get("sha256") if isinstance(meta.get("sha256"), dict) else {}
        verify_files(path, meta, required=sorted(set(checkpoint_files(path)) | set(recorded)))
        check_fingerprint(meta["fingerprint"], self.fingerprint)
        saved = load_config(TrainConfig, path / "configs" / "train.yaml")
        for name in fields:
            if getattr(saved, name) != getattr(self.config, name):
                raise ConfigError(f"cannot {what} {path}: config field {name!r} differs "
                                  f"(checkpoint {getattr(saved, name)!r}, now {getattr(self.config, name)!r})")
        model_file = path / "model.safetensors"
        try:
            weights = load_file(str(model_file))
        except Exception as exc:  # noqa: BLE001 - safetensors raises its own SafetensorError (no public base)
            raise CheckpointError(f"{model_file} cannot be read as safetensors ({exc}); restore the checkpoint") from exc
        load_state_dict(self.model, weights, model_file)
        arrays_file = ts / "arrays.safetensors"
        arrays = load_arrays(arrays_file)
        load_state_dict(self.obs_normalizer, {k.split(".")[1]: v for k, v in arrays.items()
                                              if k.startswith("obs_normalizer_raw.")}, arrays_file)
        if self.privileged_dim:
            load_state_dict(self.privileged_normalizer, {k.split(".")[1]: v for k, v in arrays.items()
                                                         if k.startswith("privileged_normalizer.")}, arrays_file)
        load_state_dict(self.return_scaler, {k.split(".")[1]: v for k, v in arrays.items()
                                             if k.startswith("return_scaler.")}, arrays_file)
        try:
            info = json.loads((ts / "trainer.json").read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise CheckpointError(f"{ts / 'trainer.json'} is unreadable ({exc}); restore the checkpoint") from exc
        if not isinstance(info, dict):
            raise CheckpointError(f"{ts / 'trainer.json'} holds no JSON object; restore the checkpoint")
        return info, arrays

    def _warm_start(self, path: Path) -> None:
        """Start from another run's checkpoint (``TrainConfig.init_from``): weights, normalizers, return
        scaler and the iteration / env-step / wall-time counters; optimizer and episodes fresh."""
        if not path.is_absolute() and not path.exists():
            path = Path(__file__).resolve().parent.parent / path
        info, _ = self._read_training_checkpoint(path, WARM_START_FIELDS, "warm-start from")
        self.iteration, self.env_steps = info["iteration"], info["env_steps"]
        self.wall_time_s = info["wall_time_s"]
        self.apply_stage()
        self.env.set_training_progress(int(self.env_steps))
        print(f"warm start from {path}: iteration {self.iteration}, {self.env_steps} env steps, "
              f"{self.wall_time_s:.0f} s of training so far", flush=True)

    def load(self, path: str | Path) -> None:
        """Restore a full checkpoint written by :meth:`save` (exact resume); one that cannot be restored
        whole is refused with a CheckpointError or ConfigError naming the file."""
        path = Path(path)
        ts = path / "training_state"
        info, arrays = self._read_training_checkpoint(path, RESUME_FIELDS, "resume")
        load_state_dict(self.optimizer, load_torch_state(ts / "optimizer.pt"), ts / "optimizer.pt")
        tensors = load_tensors(ts / "tensors.safetensors")
        env_state = load_arrays(ts / "env.safetensors") if info.get("env_state_saved") else None
        try:
            self._restore(info, arrays, tensors, env_state)
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as exc:
            if isinstance(exc, CheckpointError):
                raise
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise CheckpointError(f"{ts} does not fit this run ({type(exc).__name__}: {first[:200]}); "
                                  "restore the checkpoint or start a new run dir") from exc

    def _restore(self, info: dict, arrays: dict, tensors: dict, env_state: dict | None) -> None:
        """The rollout, RNG and env state of :meth:`load`, from its files' contents."""
        self.torch_rng.set_state(tensors["torch_rng"])
        self.state = tensors["state"].clone()
        self.episode_starts = tensors["episode_starts"].bool()
        self.obs = arrays["obs"]
        self.episodes.load_state_arrays(arrays, info.get("flags_reported"))
        if self.privileged_dim:
            self.privileged = arrays["privileged"]
        self.np_rng.bit_generator.state = info["np_rng"]
        self.iteration, self.env_steps = info["iteration"], info["env_steps"]
        self.wall_time_s = info["wall_time_s"]
        self.best_validation = info.get("best_validation")
        self.apply_stage()  # before the env state: it was saved in this stage's curriculum
        self.env.set_training_progress(int(self.env_steps))
        if env_state is not None:
            self.env.load_state_dict(env_state)
            return
        # A checkpoint without the env's state: fresh episodes from resume-specific seeds.
        self.obs = self.env.reset(training_seeds(self.config.seed, self.config.num_envs) + 1 + info["iteration"])
        self.privileged = self.env.privileged_observation() if self.privileged_dim else None
        self.state = self.model.initial_state(self.config.num_envs)
        self.episode_starts[:] = True
        self.episodes.start_fresh()
        print("warning: the checkpoint holds no env state (env_state_saved false); resumed with fresh "
              "episodes (resume is exact except for the env state)", flush=True)
