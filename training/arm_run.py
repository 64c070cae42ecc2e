"""One (arm, seed) run of the sweep, start to end: train it to its budget (resuming), evaluate its
validation-chosen ``best/``, and bundle what git keeps (``training.run_bundle``).

Every step picks up where an earlier attempt stopped, so the same call serves a first start, a
resume after a killed worker or a stopped sweep, and a run that only needs its report again:
- training resumes exactly from the run's latest checkpoint (``Trainer.train(resume=True)``, the
  ``python -m training.train --resume`` semantics); a run whose latest checkpoint has reached its
  budget is not started at all (no new segment, no env built);
- an evaluation newer than ``best/`` with the same trials and seed is reused;
- a run directory trained from another config than the run's is refused (``ArmConfigChanged``),
  never resumed or reused.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from training.arms import ARMS_DIR, RUNS_DIR, RunSpec, arm_config_path
from training.config import TrainConfig
from training.run_bundle import RunBundle, make_bundle
from training.seeds import REPORTING_SEED


@dataclass(frozen=True)
class EvalSettings:
    """How each run's ``best/`` is evaluated (``training.evaluate``)."""

    trials: int = 6000
    """Trials, spread evenly over object x intent cells (1000 per cell)."""
    seed: int = REPORTING_SEED
    """Evaluation run seed: the reporting seed, which no development step reads (``docs/evaluation.md``)."""
    num_envs: int = 200
    """Envs stepped in parallel."""


@dataclass(frozen=True)
class RunPaths:
    """Where the sweep finds the arms' configs and keeps its run directories."""

    arms_dir: Path = ARMS_DIR
    runs: Path = RUNS_DIR


class ArmConfigChanged(RuntimeError):
    """A run directory was trained from another config than the one its run resolves to now."""


def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            out += _differences(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [f"{prefix.rstrip('.')}: {old!r} -> {new!r}"]


def config_differences(old: TrainConfig, new: TrainConfig) -> list[str]:
    """``field: old -> new`` for every config field that differs (nested fields dotted)."""
    from tog_sim.config import to_dict

    return _differences(to_dict(old), to_dict(new))


def check_run_config(config: TrainConfig | Path, run_dir: Path, name: str | None = None) -> None:
    """Refuse ``run_dir`` when ``config`` (a TrainConfig, or a config file) no longer resolves to what
    trained it (``run_dir/train.yaml``): a resumed or reused run would report numbers of another config."""
    from training.config import load_train_config

    saved = Path(run_dir) / "train.yaml"
    if not saved.is_file():
        return
    if not isinstance(config, TrainConfig):
        name = name or Path(config).name
        config = load_train_config(config)
    diffs = config_differences(load_train_config(saved), config)
    if diffs:
        shown = "; ".join(diffs[:4]) + (f"; and {len(diffs) - 4} more" if len(diffs) > 4 else "")
        raise ArmConfigChanged(
            f"{run_dir} was trained from another config than {name or 'its run'}'s ({shown}). Nothing was "
            f"changed: move or delete {run_dir} to retrain it, or restore its config.")


def latest_checkpoint_state(run_dir: Path) -> dict[str, Any] | None:
    """The trainer state (iteration, env steps, wall time) of the run's latest complete checkpoint;
    None before its first."""
    from training.run_dir import periodic_checkpoints

    checkpoints = periodic_checkpoints(run_dir, "training_state/trainer.json")
    if not checkpoints:
        return None
    state = json.loads((checkpoints[-1] / "training_state" / "trainer.json").read_text())
    return {k: state[k] for k in ("iteration", "env_steps", "wall_time_s")}


def trained_to_budget(cfg: TrainConfig, run_dir: Path) -> bool:
    """Whether the run's latest complete checkpoint has reached ``cfg``'s budget (env steps, or its
    wall-time cap when it has one)."""
    state = latest_checkpoint_state(run_dir)
    if state is None:
        return False
    return state["env_steps"] >= cfg.total_env_steps or bool(
        cfg.max_wall_time_s and state["wall_time_s"] >= cfg.max_wall_time_s)


def train_run(cfg: TrainConfig, run_dir: Path, log: Callable[[str], None] = print) -> None:
    """Train (or resume) the run up to its budget; a run already there is left alone."""
    from training.ppo import Trainer

    if trained_to_budget(cfg, run_dir):
        return
    t0 = time.perf_counter()
    trainer = Trainer(cfg, run_dir)
    try:
        trainer.train(resume=True)
    finally:
        if hasattr(trainer.env, "close"):
            trainer.env.close()
    log(f"{run_dir}: {trainer.env_steps} env steps, {trainer.wall_time_s:.0f} s training wall time "
        f"(this call {time.perf_counter() - t0:.0f} s)")


def evaluate_best(run_dir: Path, settings: EvalSettings, log: Callable[[str], None] = print) -> dict[str, Any] | None:
    """Evaluate ``run_dir/best`` (chosen on validation seeds) into ``run_dir/evaluation``; reuse an
    evaluation newer than it with the same trials and seed. None when there is no best/ yet."""
    from training.evaluate import evaluate_checkpoint

    best = Path(run_dir) / "best"
    if not (best / "meta.json").is_file():
        log(f"{run_dir}: no best/ checkpoint yet (validation has not run); not evaluated")
        return None
    out = Path(run_dir) / "evaluation"
    report_path = out / "evaluation.json"
    if report_path.is_file() and report_path.stat().st_mtime > (best / "meta.json").stat().st_mtime:
        report = json.loads(report_path.read_text())
        if report.get("trials") == settings.trials and report.get("seed") == settings.seed:
            return report
    report = evaluate_checkpoint(best, settings.trials, settings.seed, settings.num_envs, out, progress=True)
    log(f"{run_dir}: success {report['success_rate']:.3f}, task success {report.get('task_success_rate')}, "
        f"{report['trials']} trials in {report['eval_wall_time_s']:.0f} s")
    return report


class RunNotEvaluated(RuntimeError):
    """A run reached its budget without a validation-chosen checkpoint to evaluate."""


def run_one(spec: RunSpec, paths: RunPaths = RunPaths(), settings: EvalSettings = EvalSettings(),
            log: Callable[[str], None] = print) -> RunBundle:
    """Train, evaluate and bundle one run (see the module docstring); the sweep's task."""
    cfg = spec.config(paths.arms_dir)
    run_dir = spec.run_dir(paths.runs)
    check_run_config(cfg, run_dir, spec.key)
    train_run(cfg, run_dir, log)
    evaluation = evaluate_best(run_dir, settings, log)
    if evaluation is None:
        raise RunNotEvaluated(f"{spec.key} trained to its budget in {run_dir} without a best/ checkpoint: "
                              "its config needs validation_every > 0 (validation chooses the checkpoint)")
    return make_bundle(spec, run_dir, evaluation, arm_config_path(spec.arm, paths.arms_dir))
