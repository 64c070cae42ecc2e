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

import numpy as np

from training.arm_run import ArmConfigChanged, EvalSettings, check_run_config, evaluate_best
from training.run_records import run_budget, validation_summary

REPO = Path(__file__).resolve().parents[1]
ARMS_DIR = REPO / "training" / "configs" / "experiments"
RUNS_DIR = REPO / "runs" / "experiments"
DOCS_DIR = REPO / "docs"
RUN_COMMAND = "python -m training.experiments_imitation"
DOC = "results_imitation.md"
DISCUSSION = DOCS_DIR / "results_discussion.md"  # hand-written: where our order agrees with the paper's, and why
SHIPPED_CONFIG = REPO / "training" / "configs" / "imitation.yaml"
IMITATION_POLICY = REPO / "ros2_ws" / "src" / "tog_policy" / "tog_policy" / "policies" / "imitation"
"""The policy of the imitation recipe (``training/configs/imitation.yaml``: BC, DAgger, PPO fine-tuning),
the shipped policy before the PPO-only ``ppo_vae_d2`` (docs/training.md). The
``vae_d2_s0`` arm is its config and seed: the reproduction check compares the two."""


@dataclass(frozen=True)
class Row:
    """One row of a results table: a method, the arms (seeds) behind it, the paper's success."""

    label: str
    arms: tuple[str, ...]
    paper_success: float
    paper_note: str = ""


TABLES: dict[str, tuple[str, tuple[Row, ...]]] = {
    "action_space": ("Action space (latent dim 2 for the synergies)", (
        Row("joint (16 finger joints)", ("joint_s0", "joint_s1"), 0.66),
        Row("PCA synergy", ("pca_d2_s0", "pca_d2_s1"), 0.71),
        Row("VAE synergy", ("vae_d2_s0", "vae_d2_s1"), 0.83),
    )),
    "action_space_rl": ("Action space, PPO without demonstrations, one seed, the grasp point observed (the "
                        "sweep's tables in results.md supersede it)", (
        Row("joint (16 finger joints)", ("ppo_joint",), 0.66),
        Row("PCA synergy", ("ppo_pca_d2",), 0.71),
        Row("VAE synergy", ("ppo_vae_d2",), 0.83),
    )),
    "object_category_rl": ("Object-category observation, PPO without demonstrations, one seed, the grasp point "
                           "observed (VAE, latent dim 2; without it, the object z is observed from its own "
                           "resting height)", (
        Row("with the object category", ("ppo_vae_d2",), 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without the object category", ("ppo_vae_d2_no_category",), 0.82,
            "both intents end near the handoff target"),
    )),
    "latent_dims": ("VAE latent dimension", (
        Row("1", ("vae_d1",), 0.59),
        Row("2", ("vae_d2_s0", "vae_d2_s1"), 0.83),
        Row("3", ("vae_d3", "vae_d3_s1"), 0.68),
        Row("4", ("vae_d4", "vae_d4_s1"), 0.84),
        Row("5", ("vae_d5",), 0.81),
    )),
    "object_category": ("Object-category observation (VAE, latent dim 2)", (
        Row("with the object category", ("vae_d2_s0", "vae_d2_s1"), 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without the object category", ("vae_d2_no_category",), 0.82,
            "both intents end near the handoff target"),
    )),
    "intent_target": ("Without the target point in the observation, as the paper observes (VAE, latent dim 2)", (
        Row("with the object category", ("vae_d2_no_target",), 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without the object category", ("vae_d2_no_category_no_target",), 0.82,
            "both intents end near the handoff target"),
    )),
}


def arm_configs(arms_dir: Path = ARMS_DIR) -> dict[str, Path]:
    """Arm name -> config path, every committed arm."""
    return {p.stem: p for p in sorted(arms_dir.glob("*.yaml"))}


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
SHIPPED_POLICY = REPO / "ros2_ws" / "src" / "tog_policy" / "tog_policy" / "policies" / "default"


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
    "ppo_vae_d2": StagedArm(SHIPPED_POLICY, tuple(RUNS_SAVED / n for n in (
        "ppo_vae_d2", "ppo_vae_d2_stage2", "ppo_vae_d2_stage3", "ppo_vae_d2_stage4"))),
}
"""The shipped policy is ``ppo_vae_d2``'s recipe trained as four warm-started runs
(``training/configs/ppo_vae_d2_stage{1,2,3,4}.yaml``, docs/training.md)."""


def _repo_relative(path: Path) -> str:
    """``path`` relative to the repository when it is inside it (reports name committed paths)."""
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def publish_staged_arm(name: str, staged: StagedArm, docs: Path) -> bool:
    """Write ``docs/results/arms/<name>.json`` from the staged arm's shipped policy and stage runs,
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
                       + "; the chosen checkpoint is the shipped policy"),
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


# ---------------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------------
def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def _ci(ci: list[float] | None) -> str:
    return "" if not ci else f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def _num(x: float | None, fmt: str = "{:.3f}") -> str:
    return "n/a" if x is None else fmt.format(x)


def _load_reports(docs: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((docs / "results" / "arms").glob("*.json"))}


def _row_cells(row: Row, reports: dict[str, dict]) -> list[str]:
    have = [a for a in row.arms if a in reports]
    if not have:
        return [f"not run: `{RUN_COMMAND} --arms {' '.join(row.arms)}`", "", "", "", "", ""]
    seeds = []
    for a in have:
        r = reports[a]
        seeds.append(f"{a}: {_pct(r['success_rate'])}{_ci(r.get('success_rate_ci95'))}")
    mean = float(np.mean([reports[a]["success_rate"] for a in have]))
    best = max(have, key=lambda a: reports[a]["success_rate"])
    rb = reports[best]
    steps = ", ".join(f"{reports[a]['training'].get('env_steps', 0) / 1e6:.1f} M" for a in have)
    return [
        f"{_pct(rb['success_rate'])}{_ci(rb.get('success_rate_ci95'))} ({best})" + (f"; mean over seeds {_pct(mean)}" if len(have) > 1 else ""),
        "<br>".join(seeds) if len(have) > 1 else "",
        f"{_num(rb.get('intent_accuracy'))}",
        f"{_pct(rb.get('task_success_rate'))}",
        _num(rb.get("posture_distance_to_human")),
        steps,
    ]


ARM_ORDER = ("joint_s0", "joint_s1", "joint_s0_vae_offsets", "pca_d2_s0", "pca_d2_s1", "vae_d1", "vae_d2_s0", "vae_d2_s1",
             "vae_d3", "vae_d3_s1", "vae_d4", "vae_d4_s1", "vae_d5", "vae_d2_no_category", "vae_d2_no_target",
             "vae_d2_no_category_no_target")


def _ordered(reports: dict[str, dict]) -> list[str]:
    known = [a for a in ARM_ORDER if a in reports]
    return known + sorted(a for a in reports if a not in ARM_ORDER)


def ordering(rows: tuple[Row, ...], reports: dict[str, dict], key: str = "success_rate") -> str | None:
    """Our order of a table's rows (best seed's ``key``, success or task success; ">" where the 95%
    intervals are disjoint, "≈" where they overlap) next to the paper's order of the same rows (the
    paper reports success only)."""
    ours = []
    for row in rows:
        have = [a for a in row.arms if a in reports and reports[a].get(key) is not None]
        if have:
            best = max(have, key=lambda a: reports[a][key])
            r = reports[best]
            ci = r.get(f"{key}_ci95") or [r[key], r[key]]
            ours.append((r[key], ci, row))
    if len(ours) < 2:
        return None
    ours.sort(key=lambda t: -t[0])
    text = ours[0][2].label
    group = [0]  # rows joined by "≈" share a group: our data does not order them
    for (_, ci_above, _), (_, ci_below, row) in zip(ours, ours[1:]):
        apart = ci_below[1] < ci_above[0]
        text += (" > " if apart else " ≈ ") + row.label
        group.append(group[-1] + apart)
    paper = sorted((t[2] for t in ours), key=lambda row: -row.paper_success)
    same = [t[2].label for t in ours] == [row.label for row in paper]
    conflict = any(group[i] < group[j] and ours[i][2].paper_success < ours[j][2].paper_success
                   for i in range(len(ours)) for j in range(len(ours)))
    what = "task success (lifted and at the commanded intent's target)" if key == "task_success_rate" else "success"
    seeds = " (best seed per row)" if any(sum(a in reports for a in t[2].arms) > 1 for t in ours) else ""
    return (f"Order by {what}, ours{seeds}: {text}. The paper's (success), same rows: "
            + " > ".join(f"{row.label} ({100 * row.paper_success:.0f}%)" for row in paper)
            + (". Same order." if same else
               ". Consistent with it within the 95% intervals (rows joined by ≈ are not told apart)." if not conflict
               else f". The order differs (why: [{DISCUSSION.name}]({DISCUSSION.name}))."))


def _cells_table(reports: dict[str, dict]) -> list[str]:
    """Success per object x intent, then task success (lifted by the commanded intent's part) per cell."""
    arms = _ordered(reports)
    if not arms:
        return []
    cells = list(next(iter(reports.values())).get("cells", {}))
    lines = []
    for key, title in (("success_rate", "Success per object and intent"),
                       ("task_success_rate", "Task success per object and intent (lifted, and closer to the "
                                             "commanded intent's target)")):
        lines += [f"## {title}", "", "| arm | all | " + " | ".join(cells) + " |", "|" + "---|" * (len(cells) + 2)]
        for a in arms:
            c = reports[a].get("cells", {})
            lines.append(f"| {a} | {_pct(reports[a].get(key))} | "
                         + " | ".join(_pct(c.get(k, {}).get(key)) for k in cells) + " |")
        lines.append("")
    return lines


def _imitation_table(reports: dict[str, dict]) -> list[str]:
    from training.config import load_train_config

    arms = [a for a in _ordered(reports) if "imitation" in reports[a]
            or ("validation" in reports[a] and reports[a].get("demonstrations") != 0)]  # PPO-only arms: no imitation
    if not arms:
        return []
    shipped = load_train_config(SHIPPED_CONFIG)  # the settings every arm inherits
    every, trials, warmup = shipped.validation_every, shipped.validation_trials, shipped.demos.critic_warmup_iterations
    lines = ["## Where each arm's success comes from: imitation, then PPO fine-tuning", "",
             "The scripted demonstrator acts in the arm's own action space, so its success roughly bounds "
             f"what cloning it gives. Validation: deterministic actions on {trials} validation-seed trials "
             f"(`validation_trials`) every {every} iterations (`validation_every`). With the shipped "
             f"settings the first check (iteration {every}) falls inside the critic warm-up ({warmup} "
             "iterations, actor frozen), so it measures the cloned policy before PPO; the chosen checkpoint "
             "is the best check (task success first). The task-success column shows what PPO did to the "
             "policy over the whole budget: the first check (before PPO), the best, and the last check (the "
             f"end of training); each check is {trials} trials, so differences under about "
             f"{1.96 * (0.5 / trials) ** 0.5:.2f} (the 95% margin of a difference of two such rates near 50%) "
             "can be noise.", "",
             "| arm | demonstrator: success while collecting | demonstrator: task success, fresh seeds | "
             "cloned policy: success in the last DAgger round (cells drawn by failure rate) | "
             "first validation: success | best validation: success | "
             "validation task success: first → best → last | "
             "evaluation of the chosen checkpoint: success | chosen at iteration |",
             "|" + "---|" * 9]
    for a in arms:
        r = reports[a]
        im, va = r.get("imitation", {}), r.get("validation", {})
        lines.append(f"| {a} | {_pct(im.get('demonstrator_success_rate'))} | "
                     f"{_pct(r.get('demonstrator_check', {}).get('task_success'))} | "
                     f"{_pct(im.get('last_dagger_learner_success'))} | "
                     f"{_pct(va.get('first_success_rate'))} (it {va.get('first_iteration', 'n/a')}) | "
                     f"{_pct(va.get('best_success_rate'))} | "
                     f"{_pct(va.get('first_task_success_rate'))} → {_pct(va.get('best_task_success_rate'))} → "
                     f"{_pct(va.get('last_task_success_rate'))} (it {va.get('last_iteration', 'n/a')}) | "
                     f"{_pct(r['success_rate'])} | "
                     f"{r.get('training', {}).get('iteration', 'n/a')} |")
    checked = [a for a in arms if "demonstrator_check" in reports[a]]
    if checked:
        cells = list(reports[checked[0]]["demonstrator_check"]["cells"])
        n = reports[checked[0]]["demonstrator_check"]["seeds_per_cell"]
        lines += ["", f"The scripted demonstrator per cell (task success: lifted, and closer to the commanded "
                  f"intent's target; {n} fresh seeds per cell, `python -m training.sweep_scripted --config "
                  "<arm config> --check N`):", "",
                  "| arm | all | " + " | ".join(cells) + " |", "|" + "---|" * (len(cells) + 2)]
        for a in checked:
            d = reports[a]["demonstrator_check"]
            lines.append(f"| {a} | {_pct(d['task_success'])} | " + " | ".join(_pct(d["cells"].get(c)) for c in cells) + " |")
    return lines + [""]


def _reproduction(reports: dict[str, dict], shipped: dict, shipped_dir: Path) -> str:
    """Does the ``vae_d2_s0`` arm (the imitation config, same seed) reproduce the imitation policy?"""
    arm = reports.get("vae_d2_s0")
    if arm is None:
        return (f"The `vae_d2_s0` arm has not run yet (`{RUN_COMMAND} --arms vae_d2_s0`), so whether "
                "training reproduces the imitation policy is not checked.")
    same_eval = arm.get("trials") == shipped.get("trials") and arm.get("seed") == shipped.get("seed")
    cells = {k: v.get("success_rate") for k, v in arm.get("cells", {}).items()}
    shipped_cells = {k: v.get("success_rate") for k, v in shipped.get("cells", {}).items()}
    weights = shipped_dir / "model.safetensors"
    sha = arm.get("weights_sha256")
    if sha and weights.is_file():
        from tog_synergy.models import file_sha256

        same_weights = sha == file_sha256(weights)
        weights_text = ("its chosen checkpoint's weights are byte-identical to the imitation policy's (sha256)"
                        if same_weights else "its chosen checkpoint's weights differ from the imitation policy's")
    else:
        weights_text = "its weights were not hashed"
    if same_eval and cells == shipped_cells:
        verdict = ("The `vae_d2_s0` arm reproduces the imitation policy: the same success in every cell of the "
                   f"same {arm.get('trials')} trials")
    else:
        verdict = (f"The `vae_d2_s0` arm does not reproduce the imitation policy exactly: success "
                   f"{_pct(arm['success_rate'])} against {_pct(shipped['success_rate'])}")
    return f"{verdict}, and {weights_text}."


def plot_curves(docs: Path, table: str) -> str | None:
    """Training return and success per row of ``table``: mean over seeds, shaded min..max."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.5))
    drawn = False
    for row in TABLES[table][1]:
        curves = []
        for arm in row.arms:
            path = docs / "results" / "curves" / f"{arm}.csv"
            if not path.is_file():
                continue
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if r["episode_return"] not in ("", "nan")]
            if rows:
                curves.append(np.array([[float(r["env_steps"]), float(r["episode_return"]),
                                         float(r["success_rate"]) if r["success_rate"] not in ("", "nan") else 0.0]
                                        for r in rows]))
        if not curves:
            continue
        grid = np.linspace(max(c[0, 0] for c in curves), min(c[-1, 0] for c in curves), 200)
        for ax, col in ((ax1, 1), (ax2, 2)):
            ys = np.stack([np.interp(grid, c[:, 0], c[:, col]) for c in curves])
            line = ax.plot(grid / 1e6, ys.mean(0), label=f"{row.label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
            if len(curves) > 1:
                ax.fill_between(grid / 1e6, ys.min(0), ys.max(0), color=line[0].get_color(), alpha=0.2)
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax1.set_xlabel("M env steps")
    ax1.set_ylabel("episode return (training)")
    ax2.set_xlabel("M env steps")
    ax2.set_ylabel("success rate (training, stochastic)")
    ax2.set_ylim(0, 1)
    ax2.legend(fontsize=7)
    fig.suptitle(TABLES[table][0])
    fig.tight_layout()
    name = f"figures/curves_{table}.png"
    fig.savefig(docs / "results" / name, dpi=100)
    plt.close(fig)
    return name


def write_results(docs: Path = DOCS_DIR, arms: dict[str, Path] | None = None) -> Path:
    """Regenerate ``docs/results_imitation.md`` from the reports under ``docs/results/``; returns its path."""
    arms = arm_configs() if arms is None else arms
    reports = _load_reports(docs)
    (docs / "results" / "figures").mkdir(parents=True, exist_ok=True)
    lines = [
        "# Results of the imitation recipe: the paper's experiments with demonstrations, and the earlier one-seed PPO arms",
        "",
        f"Generated by `make experiments` (from the committed reports) and by `{RUN_COMMAND}` (which also",
        "trains and evaluates these arms); do not edit by hand. The paper's tables by PPO alone, its method,",
        "with seeds and across-seed intervals, are in [results.md](results.md).",
        "",
        "**The human-grasp data behind the synergies and the grasp targets is synthetic**: our seeded",
        "generator writing the ContactPose layout (`docs/synergy/README.md`), because ContactPose cannot",
        "be downloaded on the machines this was built on. No number here is a ContactPose result. To",
        "rerun everything on the real data: download ContactPose, set `data_source: contactpose` and",
        "`contactpose_root:` in `ros2_ws/src/tog_synergy/tog_synergy/config/pipeline.yaml`, run",
        "`make synergy` (new synergy artifacts and targets), then `make train` and `make experiments`",
        "(the checkpoints' fingerprints include the synergy sha256, so old ones are refused).",
        "",
        "Method: every arm is a committed config in `training/configs/experiments/`, a delta of the",
        "imitation recipe's `training/configs/imitation.yaml` (the shipped policy's until 2026-12-18), trained for the same budget (its",
        "`total_env_steps`) on 2 CPU cores. Its evaluated checkpoint is the arm's best on validation",
        "seeds during training (never the evaluation seeds), evaluated with `make eval` semantics:",
        "6000 trials (1000 per object x intent), deterministic actions, evaluation seeds. Success",
        "rates carry 95% Wilson intervals. Intent accuracy: among successful trials, the fraction",
        "whose final grasp point is closer to the commanded intent's target. Posture distance: RMSE",
        "(rad) between the final finger posture and the nearest retargeted human grasp of that",
        "object and intent (the paper's \"human-like grasps\", as a number). The paper evaluated",
        "5000 trials of its best policy per method after about a billion GPU env steps.",
        "",
        "**Not the paper's training method, except in the PPO-only tables.** The other arms inherit the",
        "imitation recipe (`training/configs/imitation.yaml`, `docs/training.md`): scripted demonstrations",
        "in the arm's own action space, behaviour cloning and DAgger, then PPO fine-tuning, with the",
        "checkpoint chosen on validation seeds. So those tables compare how well each action space and",
        "latent dimension carries that recipe, not PPO from scratch as in the paper. PPO alone now learns",
        "the task here (the shipped policy, 17.4 M env steps, `docs/training.md`, which is the VAE row of",
        "the PPO-only tables until its one-run config is trained); the other arms (`ppo_*`, 17.5",
        "M env steps each, about 3 h here) fill the PPO-only table as they are run. Arms without a",
        "learned synergy (joint) clone the scripted grasp's hand-tuned joint postures directly; the",
        "synergy arms close the hand at the latent whose decoded posture is nearest to them.",
        "",
        "**Each arm's demonstrator is tuned in its own action space.** The scripted grasp's per-part",
        "offsets are swept for each action space by the same procedure that tuned the shipped config's",
        "(`python -m training.sweep_scripted --config <arm> --refine-below 0.75`: a 5 x 5 x 3 grid, 4 seeds",
        "per point, and a wide 7 x 7 x 4 grid for cells below 0.75), and written into the arm's config.",
        "Because cloning cannot do much better than its demonstrator, an arm's result is partly its",
        "demonstrator's: the table \"Where each arm's success comes from\" below separates the two, and",
        "`joint_s0_vae_offsets` (the joint arm with the VAE's offsets) measures how much tuning alone moves it.",
        "",
        f"**Where our order agrees with the paper's, where it does not, and why**: [{DISCUSSION.name}]"
        f"({DISCUSSION.name}) (written by hand from these tables).",
        "",
    ]
    header = ("| {} | paper success | our success, best seed [95% CI] | per seed | intent accuracy | "
              "task success | posture distance (rad) | env steps of the chosen checkpoint |")
    for key, (title, rows) in TABLES.items():
        lines += [f"## {title}", "", header.format("setting"), "|" + "---|" * 8]
        for row in rows:
            cells = _row_cells(row, reports)
            paper = f"{100 * row.paper_success:.0f}%" + (f" ({row.paper_note})" if row.paper_note else "")
            lines.append(f"| {row.label} | {paper} | " + " | ".join(cells) + " |")
        lines.append("")
        for arm in dict.fromkeys(a for row in rows for a in row.arms if "trained_as" in reports.get(a, {})):
            r = reports[arm]
            t = r.get("training", {})
            lines += [f"`{arm}` is its recipe trained as {r['trained_as']} (chosen at "
                      f"{t.get('env_steps', 0) / 1e6:.2f} M env steps, {t.get('wall_time_s', 0) / 3600:.2f} h of "
                      f"training wall time; {r.get('demonstrations')} demonstrations). Its one-run config has not "
                      f"been trained yet: `{RUN_COMMAND} --arms {arm}`, whose report then takes this row.", ""]
        for metric in ("success_rate", "task_success_rate"):
            order = ordering(rows, reports, metric)
            if order:
                lines += [order, ""]
        curve = plot_curves(docs, key)
        if curve:
            lines += [f"![training curves: {title}](results/{curve})", "",
                      "Training curves from the first PPO iteration (the env steps before it went to the "
                      "demonstrations and DAgger rounds): return and success of the stochastic training "
                      "episodes, mean over seeds, shaded from the lowest to the highest seed.", ""]
    lines += ["## Distance to each target, with and without the object category (and the target point)", ""]
    for arm in [row.arms[0] for table in ("object_category", "intent_target") for row in TABLES[table][1]]:
        fig = docs / "results" / "figures" / f"distance_{arm}.png"
        lines.append(f"![{arm}](results/figures/distance_{arm}.png)" if fig.is_file() else f"- {arm}: not run yet.")
    lines.append("")
    lines += _cells_table(reports)
    lines += _imitation_table(reports)
    shipped = IMITATION_POLICY / "evaluation" / "evaluation.json"
    if shipped.is_file():
        s = json.loads(shipped.read_text())
        t = s.get("training", {})
        lines += ["## The imitation policy (`policies/imitation`, shipped until 2026-12-18)", "",
                  f"`training/configs/imitation.yaml`, chosen at {t.get('env_steps', 0) / 1e6:.1f} M env steps, "
                  f"{t.get('wall_time_s', 0) / 3600:.2f} h: success {_pct(s['success_rate'])}"
                  f"{_ci(s.get('success_rate_ci95'))}, intent accuracy {_num(s.get('intent_accuracy'))}, "
                  f"posture distance {_num(s.get('posture_distance_to_human'))} rad "
                  f"({s['trials']} trials); the checkpoint chosen on validation in a run of the full "
                  "2 M env-step budget. The `vae_d2_s0` arm is the same config and seed at the same budget: if "
                  "training is deterministic, that arm's run reproduces the imitation policy. "
                  + _reproduction(reports, s, IMITATION_POLICY), ""]
    missing = [a for a in arms if a not in reports]
    lines += ["## Arms", "", f"{len(arms) - len(missing)} of {len(arms)} arms have an evaluation report "
              "(`docs/results/arms/<arm>.json`)."]
    if missing:
        lines.append("Not run yet: " + ", ".join(f"`{a}`" for a in missing) + f". Run them with `{RUN_COMMAND} --arms ...`.")
    lines.append("")
    path = docs / DOC
    path.write_text("\n".join(lines))
    return path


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
