"""Evaluation harness: N trials of a checkpoint on evaluation seeds; the JSON report is the LAST line.

    python -m training.evaluate --checkpoint runs/x/best --trials 6000 --seed 0 [--out-dir DIR]

The report, plots and per-trial arrays go to ``--out-dir``, by default
``runs/eval/<checkpoint name>-<seed>-<trials>/`` (``default_eval_dir``); never into an installed
package or the shipped policy's directory (``make ship`` writes the shipped evaluation: it
evaluates the run's checkpoint into ``<checkpoint>/evaluation/`` and exports that).
Every trial starts from the nominal start (a training start-state curriculum is switched off).

Trials are spread evenly over the object x intent cells (6000 = 1000 per cell), each on its
own seed from the evaluation range (``training.seeds``: disjoint from training and
validation seeds). The policy acts with the deterministic (mean) action and the normalizer
frozen; each trial is the first episode of an env after ``reset``.

Metrics (over all trials unless said otherwise), each overall and per cell, with 95% Wilson
intervals for the rates:
- ``success_rate``: lifted, as the env defines success;
- ``intent_accuracy``: among successful trials, the final grasp point is closer to the
  commanded intent's target than to the other one;
- ``task_success_rate``: successful and at the right target;
- ``intent_accuracy_all_trials``: the same closeness test over every trial, lifted or not (a
  diagnostic for policies that reach the right part but do not lift yet);
- ``posture_distance_to_human``: over successful trials, the RMSE (rad) between the final
  finger posture and the nearest retargeted human grasp of that object and intent;
- ``mean_final_distance_m``: mean distance of the final grasp point to each target;
- ``mean_episode_return``: the env's (unscaled) reward summed over the trial.
Per-trial arrays go to ``trials.npz``. PNG plots: distance to each target per commanded intent per object; training reward and
success curves from the run's metrics.csv.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tog_sim.robot import intent_correct

REPO = Path(__file__).resolve().parents[1]
EVAL_RUNS = REPO / "runs" / "eval"

RECORD_KEYS = ("success", "lifted", "object_index", "intent_index", "grasp_point_obj", "dist_to_targets",
               "lift_height_m", "finger_qpos", "diverged")


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> list[float] | None:
    """95% Wilson score interval [low, high] of a binomial rate; None when there are no trials."""
    if trials == 0:
        return None
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return [max(0.0, centre - half), min(1.0, centre + half)]


def trial_cells(num_trials: int, num_objects: int, num_intents: int) -> tuple[np.ndarray, np.ndarray]:
    """(object_index, intent_index) per trial: trial i is cell i mod (objects x intents)."""
    cell = np.arange(num_trials) % (num_objects * num_intents)
    return cell // num_intents, cell % num_intents


def run_trials(policy, env, seeds: np.ndarray, max_steps: int = 100_000, progress=None) -> dict[str, np.ndarray]:
    """Run one episode per seed (cells assigned by :func:`trial_cells`); returns per-trial arrays.

    ``policy`` has ``reset(mask)`` and ``act(obs, deterministic=True)`` over ``env.num_envs`` envs;
    ``progress`` (a ``training.progress.ProgressBar`` over the trials) is updated per batch.
    """
    from training.envs import intent_names, object_names

    objects, intents = object_names(env), intent_names(env)
    n = len(seeds)
    obj_idx, intent_idx = trial_cells(n, len(objects), len(intents))
    out: dict[str, list] = {k: [] for k in RECORD_KEYS + ("episode_return",)}
    batch = env.num_envs
    for start in range(0, n, batch):
        stop = min(n, start + batch)
        pad = batch - (stop - start)
        sel = np.concatenate([np.arange(start, stop), np.full(pad, start, dtype=np.int64)])
        obs = env.reset(np.asarray(seeds)[sel], objects=[objects[i] for i in obj_idx[sel]],
                        intents=[intents[i] for i in intent_idx[sel]])
        policy.reset()
        recorded = np.zeros(batch, dtype=bool)
        record: dict[str, np.ndarray] = {"episode_return": np.zeros(batch)}
        for _ in range(max_steps):
            obs, reward, _, done, info = env.step(policy.act(obs, deterministic=True))
            record["episode_return"] += np.where(recorded, 0.0, np.asarray(reward, dtype=np.float64))
            new = np.asarray(done, dtype=bool) & ~recorded
            for key in RECORD_KEYS:
                value = np.asarray(info[key])
                if key not in record:
                    record[key] = np.zeros_like(value)
                record[key][new] = value[new]
            recorded |= new
            if recorded.all():
                break
            policy.reset(np.asarray(done, dtype=bool))
        else:
            raise RuntimeError(f"episodes did not end within {max_steps} steps")
        for key in RECORD_KEYS + ("episode_return",):
            out[key].append(record[key][: stop - start])
        if progress is not None:
            done_so_far = np.concatenate(out["success"]).astype(bool)
            progress.update(stop, detail=f"success {done_so_far.mean():.3f}")
    records = {k: np.concatenate(v) for k, v in out.items()}
    if not (np.array_equal(records["object_index"], obj_idx) and np.array_equal(records["intent_index"], intent_idx)):
        raise RuntimeError("env reported object/intent indices other than the ones requested at reset")
    return records


def _rate(mask: np.ndarray, among: np.ndarray | None = None) -> tuple[float | None, list[float] | None]:
    mask = mask if among is None else mask[among]
    n = int(mask.size)
    return (float(mask.mean()) if n else None), wilson_interval(int(mask.sum()), n)


def _mean(x: np.ndarray) -> float | None:
    return float(np.mean(x)) if x.size else None


def _group(records: dict[str, np.ndarray], sel: np.ndarray, postures: dict | None,
           intents: tuple[str, ...]) -> dict[str, Any]:
    success = records["success"][sel].astype(bool)
    intent = records["intent_index"][sel]
    dist = records["dist_to_targets"][sel]
    correct = intent_correct(dist, intent)
    rate, ci = _rate(success)
    acc, acc_ci = _rate(correct, success)
    task, task_ci = _rate(success & correct)
    out: dict[str, Any] = {
        "trials": int(sel.sum()),
        "success_rate": rate, "success_rate_ci95": ci,
        "intent_accuracy": acc, "intent_accuracy_ci95": acc_ci,
        "intent_accuracy_all_trials": _rate(correct)[0],
        "task_success_rate": task, "task_success_rate_ci95": task_ci,
        "lifted_rate": _rate(records["lifted"][sel].astype(bool))[0],
        "mean_episode_return": _mean(records["episode_return"][sel]) if "episode_return" in records else None,
        "diverged": int(records["diverged"][sel].astype(bool).sum()),
        "mean_final_distance_m": {name: _mean(dist[:, k]) for k, name in enumerate(intents)},
        "mean_final_distance_successful_m": {name: _mean(dist[success, k]) for k, name in enumerate(intents)},
    }
    out["posture_distance_to_human"] = None
    if postures:
        qpos = records["finger_qpos"][sel][success]
        cells = list(zip(records["object_index"][sel][success], intent[success]))
        rmse = [np.sqrt(np.mean((postures[(int(o), int(i))] - q) ** 2, axis=1)).min()
                for q, (o, i) in zip(qpos, cells) if (int(o), int(i)) in postures]
        out["posture_distance_to_human"] = _mean(np.asarray(rmse))
    return out


def summarize(records: dict[str, np.ndarray], postures: dict | None, objects: tuple[str, ...],
              intents: tuple[str, ...], cells: bool = True) -> dict[str, Any]:
    """The report dict: overall metrics plus a ``cells`` breakdown ("object/intent" -> metrics)."""
    n = len(records["success"])
    report = _group(records, np.ones(n, bool), postures, intents)
    if cells:
        report["cells"] = {}
        for o, obj in enumerate(objects):
            for i, intent in enumerate(intents):
                sel = (records["object_index"] == o) & (records["intent_index"] == i)
                report["cells"][f"{obj}/{intent}"] = _group(records, sel, postures, intents)
    return report


def plot_distances(records: dict[str, np.ndarray], objects: tuple[str, ...], intents: tuple[str, ...],
                   path: Path) -> None:
    """Bar chart like the paper's: mean (+- std) distance to each target, per commanded intent, per object
    (over successful trials; over all trials when none succeeded)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(objects), figsize=(4 * len(objects), 3.5), sharey=True)
    width = 0.8 / len(intents)
    success = records["success"].astype(bool)
    which = "successful trials"
    if not success.any():  # nothing lifted: show where the hand ended in every trial
        success, which = np.ones_like(success), "all trials (none successful)"
    for o, (ax, obj) in enumerate(zip(np.atleast_1d(axes), objects)):
        for k, target in enumerate(intents):
            means, stds = [], []
            for i in range(len(intents)):
                sel = (records["object_index"] == o) & (records["intent_index"] == i) & success
                d = records["dist_to_targets"][sel, k]
                means.append(d.mean() if d.size else np.nan)
                stds.append(d.std() if d.size else 0.0)
            ax.bar(np.arange(len(intents)) + (k - (len(intents) - 1) / 2) * width, means, width, yerr=stds,
                   label=f"to {target} target", capsize=3)
        ax.set_xticks(np.arange(len(intents)), [f"intent {i}" for i in intents])
        ax.set_title(obj)
    np.atleast_1d(axes)[0].set_ylabel(f"final grasp point distance (m)\n{which}")
    np.atleast_1d(axes)[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_training_curves(csv_path: Path, path: Path) -> bool:
    """Episode return and success rate vs env steps from a run's metrics.csv; False if there is none."""
    import csv

    if not csv_path.is_file():
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return False

    def col(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r.get(name) not in (None, "") else np.nan for r in rows])

    steps = col("env_steps") / 1e6
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.5))
    ax1.plot(steps, col("episode_return"))
    ax1.set_xlabel("M env steps")
    ax1.set_ylabel("episode return (training, stochastic)")
    ax2.plot(steps, col("success_rate"), label="training (stochastic)")
    if "val_success_rate" in rows[0] or any("val_success_rate" in r for r in rows):
        val = col("val_success_rate")
        ok = ~np.isnan(val)
        ax2.plot(steps[ok], val[ok], "o-", label="validation (deterministic)")
    ax2.set_xlabel("M env steps")
    ax2.set_ylabel("success rate")
    ax2.set_ylim(0, 1)
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def default_eval_dir(checkpoint: str | Path, seed: int, trials: int) -> Path:
    """``runs/eval/<checkpoint name>-<seed>-<trials>``; a run's ``best`` or ``iter_N`` checkpoint is
    named after its run too (``runs/x/best`` -> ``x-best``)."""
    checkpoint = Path(checkpoint).resolve()
    name = checkpoint.name
    if name == "best":
        name = f"{checkpoint.parent.name}-{name}"
    elif name.startswith("iter_") and checkpoint.parent.name == "checkpoints":
        name = f"{checkpoint.parent.parent.name}-{name}"
    return EVAL_RUNS / f"{name}-{seed}-{trials}"


def check_output_dir(out: str | Path) -> Path:
    """``out``, unless it lies inside an installed package or the ROS workspace (where the shipped
    policy lives): then a ValueError that says what to do instead."""
    out = Path(out)
    resolved = out.resolve()
    workspace = (REPO / "ros2_ws").resolve()
    installed = any(part in ("site-packages", "dist-packages") for part in resolved.parts)
    if installed or resolved.is_relative_to(workspace):
        where = "an installed package" if installed else f"the ROS workspace {workspace} (the shipped policy's home)"
        raise ValueError(f"refusing to write an evaluation into {out}: it is inside {where}. The shipped "
                         f"policy's evaluation is written by `make ship` only; pass --out-dir elsewhere "
                         f"(default: {EVAL_RUNS}/<checkpoint name>-<seed>-<trials>)")
    return out


def evaluate_checkpoint(checkpoint: str | Path, trials: int, seed: int, num_envs: int,
                        out_dir: str | Path | None = None, progress: bool = False) -> dict[str, Any]:
    """Build the env the checkpoint was trained for (nominal start), run the trials, write plots +
    evaluation.json into ``out_dir`` (default ``<checkpoint>/evaluation``, for ``make ship`` and the
    experiments; refused inside an installed package, :func:`check_output_dir`); the report.
    ``progress``: a progress bar with ETA on stderr."""
    import torch

    from tog_policy.checkpoint import read_meta, verify_files
    from tog_policy.policy import Policy
    from training.config import checkpoint_train_config
    from training.envs import (
        env_fingerprint,
        human_postures,
        intent_names,
        make_env,
        nominal_start,
        object_names,
    )
    from training.progress import ProgressBar
    from training.seeds import evaluation_seeds

    torch.set_num_threads(1)
    checkpoint = Path(checkpoint)
    out = check_output_dir(out_dir if out_dir is not None else checkpoint / "evaluation")
    verify_files(checkpoint, read_meta(checkpoint))  # whole, before its configs build anything
    train_cfg = checkpoint_train_config(checkpoint)  # the stage in force when it was saved
    num_envs = min(num_envs, trials)
    env, env_cfg, decoder = make_env(train_cfg.env_kind, nominal_start(train_cfg.env_kind, train_cfg.env), num_envs,
                                     train_cfg.physics_threads, train_cfg.synergy_path)
    fingerprint = env_fingerprint(env, env_cfg, decoder)
    fingerprint["env_kind"] = train_cfg.env_kind
    policy = Policy.load(checkpoint, batch_size=num_envs, expected_fingerprint=fingerprint)
    bar = ProgressBar(trials, "eval", stream=sys.stderr, unit="trials") if progress else None
    t0 = time.perf_counter()
    try:
        records = run_trials(policy, env, evaluation_seeds(seed, trials), progress=bar)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    objects, intents = object_names(env), intent_names(env)
    report = summarize(records, human_postures(train_cfg.env_kind, objects, intents), objects, intents)
    meta = json.loads((checkpoint / "meta.json").read_text())
    report = {"trials": report.pop("trials"), **report, "seed": seed, "checkpoint": str(checkpoint),
              "env_kind": train_cfg.env_kind, "eval_wall_time_s": wall,
              "training": meta.get("training", {})}
    if train_cfg.env_kind == "toy":
        report["note"] = "TEST ENV (training.toy_env), not the grasping simulation"
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "trials.npz", **records)  # per-trial arrays, for later analysis (np.load, no pickle)
    plot_distances(records, objects, intents, out / "distance_to_targets.png")
    for candidate in (checkpoint / "metrics.csv", checkpoint.parent / "metrics.csv",
                      checkpoint.parent.parent / "metrics.csv"):
        if plot_training_curves(candidate, out / "training_curves.png"):
            break
    report = _json_safe(report)
    (out / "evaluation.json").write_text(json.dumps(report, indent=2))
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, help="checkpoint directory")
    parser.add_argument("--trials", type=int, default=6000, help="trials, spread evenly over object x intent")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (seeds disjoint from training)")
    parser.add_argument("--num-envs", type=int, default=200, help="envs stepped in parallel")
    parser.add_argument("--out-dir", default=None,
                        help="plots and evaluation.json (default runs/eval/<checkpoint name>-<seed>-<trials>)")
    args = parser.parse_args(argv)
    out = args.out_dir if args.out_dir is not None else default_eval_dir(args.checkpoint, args.seed, args.trials)
    try:
        check_output_dir(out)
    except ValueError as exc:
        parser.exit(2, f"error: {exc}\n")
    from tog_policy.checkpoint import refuse_bad_checkpoint

    with refuse_bad_checkpoint("evaluate"):
        report = evaluate_checkpoint(args.checkpoint, args.trials, args.seed, args.num_envs, out, progress=True)
    print(f"evaluation written to {out}", file=sys.stderr)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
