"""The imitation recipe's experiments (and the earlier one-seed PPO arms): train what is missing,
evaluate, write docs/results_imitation.md.

    python -m training.experiments_imitation --arms vae_d1 joint_s0   # train, evaluate, report those arms
    python -m training.experiments_imitation --report-only            # regenerate docs/results_imitation.md

The paper's tables by PPO alone, across seeds, are the sweep's (``training.experiments``,
``make experiments``, docs/results.md). The arms here are committed configs in
``training/configs/experiments/``: deltas of the imitation recipe's ``imitation.yaml`` (2 M env steps,
demonstrations included), and the ``ppo_*`` arms (PPO alone, one seed, the grasp point observed,
17.5 M env steps). For each arm, in order:
1. train into ``runs/experiments/<arm>`` with ``--resume`` semantics (an arm that has reached
   its budget is left alone, so the command can run over several days, stopped and restarted);
2. evaluate the arm's ``best/`` checkpoint, the one chosen on validation seeds during training
   (never on evaluation seeds), with the evaluation harness (``training.evaluate``: 6000
   trials, 1000 per object x intent); an evaluation newer than its checkpoint is reused;
3. check the arm's scripted demonstrator (its action space, its swept offsets) on 40 fresh seeds
   per cell, so the report can tell the demonstrator's share of the arm's success from learning's;
4. copy the arm's report (without per-trial arrays) to ``docs/results/arms/<arm>.json`` and
   its distance-to-target figure to ``docs/results/figures/``.
Then ``docs/results_imitation.md`` is regenerated from the reports on disk: the paper's tables side
by side with ours (95% intervals, intent accuracy, posture distance to the human grasps), the
training curves (mean and spread over seeds) and the distance figures with and without the
object category. Arms without a report are listed as not run, with the command that runs them.
Only reports and figures go into docs/; checkpoints stay under runs/ (not committed).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from training.arm_run import ArmConfigChanged, EvalSettings, check_run_config, evaluate_best
from training.imitation_report import (  # noqa: F401  (re-exported: the report's names, for callers and tests)
    ARMS_DIR,
    DISCUSSION,
    DOC,
    DOCS_DIR,
    IMITATION_POLICY,
    REPO,
    RUN_COMMAND,
    RUNS_DIR,
    SHIPPED_CONFIG,
    TABLES,
    Row,
    _imitation_table,
    _load_reports,
    _reproduction,
    arm_configs,
    ordering,
    write_results,
)
from training.run_records import run_budget, validation_summary


# ---------------------------------------------------------------------------------------------
# Training and evaluation of one arm
# ---------------------------------------------------------------------------------------------
def train_arm(config: Path, run_dir: Path, log=print) -> dict[str, Any]:
    """Train (or resume) one arm up to its budget; returns the run's training figures.
    Raises ``ArmConfigChanged`` when the run directory holds a run of another config."""
    from training.config import load_train_config
    from training.ppo import Trainer

    check_run_config(config, run_dir)
    cfg = load_train_config(config)
    trainer = Trainer(cfg, run_dir)
    t0 = time.perf_counter()
    trainer.train(resume=True)
    log(f"{config.stem}: {trainer.env_steps} env steps, {trainer.wall_time_s:.0f} s training wall time "
        f"(this call {time.perf_counter() - t0:.0f} s)")
    if hasattr(trainer.env, "close"):
        trainer.env.close()
    return {"env_steps": trainer.env_steps, "wall_time_s": trainer.wall_time_s}


def evaluate_arm(run_dir: Path, trials: int, seed: int, num_envs: int, log=print) -> dict[str, Any] | None:
    """Evaluate ``run_dir/best`` (chosen on validation seeds); reuse an evaluation newer than it."""
    return evaluate_best(run_dir, EvalSettings(trials, seed, num_envs), log)


DEMONSTRATOR_SEEDS_PER_CELL = 40


def demonstrator_check(config: Path, run_dir: Path, per_cell: int = DEMONSTRATOR_SEEDS_PER_CELL) -> dict | None:
    """The arm's scripted demonstrator (its action space, its offsets) on fresh seeds: task success
    per cell (``training.sweep_scripted.check``); kept in the run's evaluation/ and reused. None when
    the arm has no scripted demonstrator."""
    from training.config import load_train_config

    cfg = load_train_config(config)
    if cfg.env_kind != "grasp" or cfg.demos.source != "scripted":
        return None
    path = run_dir / "evaluation" / "demonstrator_check.json"
    if path.is_file():
        data = json.loads(path.read_text())
        if data.get("seeds_per_cell") == per_cell:
            return data
    from tog_sim.constants import INTENTS
    from tog_sim.objects import OBJECT_NAMES
    from training.sweep_scripted import check

    data = check(cfg, [(o, i) for o in OBJECT_NAMES for i in INTENTS], per_cell, cfg.physics_threads)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
    return data


def publish_arm(name: str, run_dir: Path, docs: Path, demonstrator: dict | None = None) -> None:
    """Copy an arm's evaluation report, figure and training curve (not its checkpoint) under docs/results/."""
    report = run_dir / "evaluation" / "evaluation.json"
    if not report.is_file():
        return
    (docs / "results" / "arms").mkdir(parents=True, exist_ok=True)
    (docs / "results" / "figures").mkdir(parents=True, exist_ok=True)
    data = json.loads(report.read_text())
    data["arm"] = name
    data["config"] = f"training/configs/experiments/{name}.yaml"
    data["checkpoint"] = f"runs/experiments/{name}/best (not committed; rerun: {RUN_COMMAND} --arms {name})"
    figure = run_dir / "evaluation" / "distance_to_targets.png"
    if figure.is_file():
        shutil.copy2(figure, docs / "results" / "figures" / f"distance_{name}.png")
    data.update(_imitation_and_validation(run_dir, data.get("training", {}).get("iteration")))
    data.update(run_budget(run_dir))
    if demonstrator is not None:
        data["demonstrator_check"] = demonstrator
    weights = run_dir / "best" / "model.safetensors"
    if weights.is_file():
        from tog_synergy.models import file_sha256

        data["weights_sha256"] = file_sha256(weights)
    (docs / "results" / "arms" / f"{name}.json").write_text(json.dumps(data, indent=2))
    curve = run_dir / "metrics.csv"
    if curve.is_file():
        with curve.open() as f:
            _write_curve(list(csv.DictReader(f)), docs / "results" / "curves" / f"{name}.csv")


def _imitation_and_validation(run_dir: Path, chosen_iteration: int | None) -> dict[str, Any]:
    """What the imitation phase reached and what validation chose, from the run's own records.

    ``imitation``: the scripted demonstrator's success in the arm's action space and the cloned
    policy's success in the last DAgger round (``pretrain.json``). ``validation``: the first
    validation's success (after imitation and the critic warm-up, before PPO moves the actor
    much), the best one and the chosen checkpoint's (``metrics.csv``)."""
    out: dict[str, Any] = {}
    pretrain = run_dir / "pretrain.json"
    if pretrain.is_file():
        p = json.loads(pretrain.read_text())
        rounds = p.get("dagger_rounds") or []
        out["imitation"] = {
            "demonstrator_success_rate": p.get("demo_success_rate"),
            "dagger_rounds": sum(1 for r in rounds if not r.get("measurement_only")),
            "last_dagger_learner_success": rounds[-1]["learner_success"] if rounds else None,
            "env_steps": p.get("env_steps"),
            "wall_time_s": p.get("bc_pretrain_s"),
        }
    metrics = run_dir / "metrics.csv"
    if metrics.is_file():
        with metrics.open() as f:
            validation = validation_summary(list(csv.DictReader(f)), chosen_iteration)
        if validation:
            out["validation"] = validation
    return out


CURVE_COLUMNS = ("env_steps", "episode_return", "success_rate", "val_success_rate")


def _write_curve(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r.get(k, "") for k in CURVE_COLUMNS})


# ---------------------------------------------------------------------------------------------
# Arms trained in warm-started stages (before TrainConfig.stages existed)
# ---------------------------------------------------------------------------------------------
RUNS_SAVED = REPO / "training" / "runs_saved"
POINT_POLICY = REPO / "ros2_ws" / "src" / "tog_policy" / "tog_policy" / "policies" / "point"
"""The retired point-observing policy: the ppo_vae_d2 arm's four warm-started stage runs exported."""


@dataclass(frozen=True)
class StagedArm:
    """An arm whose recipe was first trained as warm-started runs, one per stage, each starting
    from the last one's checkpoint (``init_from``); its chosen checkpoint ships as ``policy``.
    Until the arm's one-run config has been trained and evaluated (``python -m
    training.experiments_imitation --arms <arm>``, whose report then takes the arm's place), the
    arm's row reports this policy, saying so."""

    policy: Path
    stages: tuple[Path, ...]  # run directories in order (metrics.csv, train.yaml each)

    def metrics_rows(self) -> list[dict]:
        """The stages' metrics.csv rows end to end: each stage up to the iteration the next began at
        (a stage that ran past the checkpoint its successor started from keeps those rows in its own
        file; they are not part of the path to the chosen checkpoint)."""
        per_stage = []
        for run in self.stages:
            with (run / "metrics.csv").open() as f:
                per_stage.append(list(csv.DictReader(f)))
        rows = []
        for k, stage in enumerate(per_stage):
            stop = int(per_stage[k + 1][0]["iteration"]) if k + 1 < len(per_stage) else None
            rows += [r for r in stage if stop is None or int(r["iteration"]) < stop]
        return rows


STAGED_ARMS: dict[str, StagedArm] = {
    "ppo_vae_d2": StagedArm(POINT_POLICY, tuple(RUNS_SAVED / n for n in (
        "ppo_vae_d2", "ppo_vae_d2_stage2", "ppo_vae_d2_stage3", "ppo_vae_d2_stage4"))),
}
"""The point-observing policy (``policies/point``, shipped before the paper's) is ``ppo_vae_d2``'s
recipe trained as four warm-started runs (``training/configs/ppo_vae_d2_stage{1,2,3,4}.yaml``,
docs/training.md)."""


def _repo_relative(path: Path) -> str:
    """``path`` relative to the repository when it is inside it (reports name committed paths)."""
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def publish_staged_arm(name: str, staged: StagedArm, docs: Path) -> bool:
    """Write ``docs/results/arms/<name>.json`` from the staged arm's exported policy and stage runs,
    unless the arm already has a report of its own one-run training. Returns whether it wrote."""
    from training.config import load_train_config
    from training.run_dir import read_segments

    path = docs / "results" / "arms" / f"{name}.json"
    if path.is_file() and "trained_as" not in json.loads(path.read_text()):
        return False  # the one-run arm's own report: never overwritten
    evaluation = staged.policy / "evaluation" / "evaluation.json"
    if not evaluation.is_file():
        return False
    data = json.loads(evaluation.read_text())
    rows = staged.metrics_rows()
    cfgs = [load_train_config(run / "train.yaml") for run in staged.stages]
    data.update({
        "arm": name,
        "config": f"training/configs/experiments/{name}.yaml (its recipe; trained as the {len(cfgs)} stage runs below)",
        "trained_as": (f"{len(cfgs)} warm-started runs, each from the last checkpoint of the one before: "
                       + ", ".join(_repo_relative(run) for run in staged.stages)
                       + "; the chosen checkpoint is the point-observing policy"),
        "checkpoint": _repo_relative(staged.policy),
        "demonstrations": 0 if all(c.demos.source == "none" for c in cfgs) else sum(
            c.demos.episodes for c in cfgs if c.demos.source != "none"),
        "run_env_steps": int(float(rows[-1]["env_steps"])),
        "run_wall_time_s": round(float(rows[-1]["wall_time_s"]), 1),
    })
    validation = validation_summary(rows, data.get("training", {}).get("iteration"))
    if validation:
        data["validation"] = validation
    segments = [s for run in staged.stages for s in read_segments(run)]
    if segments:
        data["training_segments"] = segments
    weights = staged.policy / "model.safetensors"
    if weights.is_file():
        from tog_synergy.models import file_sha256

        data["weights_sha256"] = file_sha256(weights)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
    figure = staged.policy / "evaluation" / "distance_to_targets.png"
    if figure.is_file():
        (docs / "results" / "figures").mkdir(parents=True, exist_ok=True)
        shutil.copy2(figure, docs / "results" / "figures" / f"distance_{name}.png")
    _write_curve(rows, docs / "results" / "curves" / f"{name}.csv")
    return True



def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--arms", nargs="*", default=None, help="arm names (default: every committed arm)")
    parser.add_argument("--arms-dir", type=Path, default=ARMS_DIR, help="folder of arm configs")
    parser.add_argument("--runs", type=Path, default=RUNS_DIR, help="folder of the arms' run directories")
    parser.add_argument("--docs", type=Path, default=DOCS_DIR, help=f"docs folder ({DOC}, results/)")
    parser.add_argument("--trials", type=int, default=6000, help="evaluation trials per arm")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed")
    parser.add_argument("--num-envs", type=int, default=200, help="envs stepped in parallel when evaluating")
    parser.add_argument("--no-train", action="store_true", help="evaluate and report only what is trained")
    parser.add_argument("--report-only", action="store_true", help=f"only regenerate docs/{DOC}")
    args = parser.parse_args(argv)
    arms = arm_configs(args.arms_dir)
    chosen = list(arms) if args.arms is None else args.arms
    unknown = [a for a in chosen if a not in arms]
    if unknown:
        raise SystemExit(f"unknown arm(s) {', '.join(unknown)}; committed arms: {', '.join(arms)}")
    refused = {}
    if not args.report_only and chosen:
        from training.progress import ProgressBar

        bar = ProgressBar(len(chosen), "experiments", stream=sys.stderr, unit="arms")
        for done, name in enumerate(chosen):
            bar.update(done, detail=f"arm {name}")
            run_dir = args.runs / name
            try:
                if args.no_train:
                    check_run_config(arms[name], run_dir)
                else:
                    train_arm(arms[name], run_dir)
            except ArmConfigChanged as err:
                print(f"{name}: skipped: {err}", flush=True)
                refused[name] = str(err)
                continue
            if evaluate_arm(run_dir, args.trials, args.seed, args.num_envs) is not None:
                publish_arm(name, run_dir, args.docs, demonstrator_check(arms[name], run_dir))
        bar.update(len(chosen), detail="reports")
        bar.close()
    for name, staged in STAGED_ARMS.items():
        if name in arms:
            publish_staged_arm(name, staged, args.docs)
    path = write_results(args.docs, arms)
    reports = _load_reports(args.docs)
    print(json.dumps({"results": str(path), "arms_reported": sorted(reports),
                      "success_rate": {a: r["success_rate"] for a, r in reports.items()},
                      "refused": sorted(refused)}))
    if refused:
        raise SystemExit(f"{len(refused)} arm(s) refused (their run directories hold runs of another config): "
                         + ", ".join(sorted(refused)))


if __name__ == "__main__":
    main()
