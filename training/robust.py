"""Robustness evaluation: the evaluation harness over named conditions, each changing one thing.

    python -m training.robust --checkpoint DIR --trials 600 --seed 0        # make eval-robust
    python -m training.robust --scripted --config training/configs/imitation.yaml --trials 120

Every condition starts from the checkpoint's own env with nominal physics and the nominal start
(randomization ``off``, no start-state curriculum), then changes what its row says:

| condition | change |
|---|---|
| nominal | nothing |
| mass_x0.7, mass_x1.3, mass_x1.5 | object mass and inertia x0.7 / x1.3 / x1.5 |
| friction_x0.6, friction_x1.4 | object and hand geom sliding friction x0.6 / x1.4 |
| spawn_paper | the authors' spawn range: target object x/y uniform +-12.5 cm, yaw +-0.2 rad (on top of the env's Gaussian spread) |
| noise_paper | the authors' observation noise (std 0.002) and action noise (std 0.05) |
| perception | the object pose a camera-based estimator reports (``tog_sim.randomization.PERCEPTION``: bias 5 mm / 2 deg, noise 5 mm / 3 deg, 0-160 ms latency, 2% dropouts of 1-5 steps) |
| all_at_once | mass x1.3, friction x0.7, the authors' spawn range and noise, and the perception model |

Trials per condition spread evenly over the object x intent cells on evaluation seeds, as in
``make eval`` (the same seeds in every condition). The JSON report (the LAST stdout line) has,
per condition, success, task success and intent accuracy with 95% intervals, overall and per
cell; ``robustness.json`` and ``robustness.png`` (conditions x cells heat map of success) go to
``--out-dir`` (default ``runs/eval/<checkpoint name>-robust-<seed>-<trials>``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tog_sim.randomization import PERCEPTION  # the camera model, defined once

PAPER_SPAWN = {"spawn_xy_range_m": 0.125, "spawn_yaw_range_rad": 0.2}
PAPER_NOISE = {"observation_noise_std": 0.002, "action_noise_std": 0.05}


def _custom(**fields: Any) -> dict:
    return {"randomization": {"profile": "custom", **fields}}


CONDITIONS: dict[str, dict] = {
    "nominal": {},
    "mass_x0.7": _custom(object_mass_scale=[0.7, 0.7]),
    "mass_x1.3": _custom(object_mass_scale=[1.3, 1.3]),
    "mass_x1.5": _custom(object_mass_scale=[1.5, 1.5]),
    "friction_x0.6": _custom(friction_scale=[0.6, 0.6]),
    "friction_x1.4": _custom(friction_scale=[1.4, 1.4]),
    "spawn_paper": _custom(**PAPER_SPAWN),
    "noise_paper": _custom(**PAPER_NOISE),
    "perception": _custom(**PERCEPTION),
    "all_at_once": _custom(object_mass_scale=[1.3, 1.3], friction_scale=[0.7, 0.7], **PAPER_SPAWN, **PAPER_NOISE,
                           **PERCEPTION),
}
"""Condition name -> env overrides applied over the nominal env (see the module docstring)."""

SINGLE_CHANGE = tuple(c for c in CONDITIONS if c not in ("nominal", "all_at_once"))


def condition_env(train_env: dict, condition: str) -> dict:
    """The env overrides of ``condition``: the training env's, made nominal, then the condition's change."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; valid: {', '.join(CONDITIONS)}")
    env = {k: v for k, v in train_env.items() if k not in ("randomization", "start_curriculum")}
    env.update(CONDITIONS[condition])
    return env


class ScriptedPolicy:
    """The scripted grasp (tog_sim.scripted) behind the evaluation harness's policy interface."""

    def __init__(self, env, part_grasps: dict | None = None):
        from tog_sim.scripted import ScriptedGrasp

        self._script = ScriptedGrasp(env, part_grasps=part_grasps)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """The script has no memory beyond what it reads from the env each step."""

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Scripted actions for every env."""
        return self._script.act(obs)


def evaluate_conditions(train_cfg, trials: int, seed: int, num_envs: int, checkpoint: Path | None,
                        conditions: tuple[str, ...], log=print, progress_stream=None) -> dict[str, Any]:
    """Run ``trials`` per condition; the report {condition: summary} plus run facts. With
    ``progress_stream`` (e.g. stderr), a progress bar with ETA per condition goes there."""
    from training.envs import env_fingerprint, intent_names, make_env, object_names
    from training.evaluate import run_trials, summarize
    from training.progress import ProgressBar
    from training.seeds import evaluation_seeds

    report: dict[str, Any] = {}
    seeds = evaluation_seeds(seed, trials)
    for name in conditions:
        t0 = time.perf_counter()
        env, env_cfg, decoder = make_env(train_cfg.env_kind, condition_env(train_cfg.env, name),
                                         min(num_envs, trials), train_cfg.physics_threads, train_cfg.synergy_path)
        try:
            if checkpoint is not None:
                from tog_policy.policy import Policy

                fingerprint = env_fingerprint(env, env_cfg, decoder)
                fingerprint["env_kind"] = train_cfg.env_kind
                policy = Policy.load(checkpoint, batch_size=env.num_envs, expected_fingerprint=fingerprint)
            else:
                policy = ScriptedPolicy(env, train_cfg.demos.part_grasps())
            bar = None if progress_stream is None else ProgressBar(trials, f"robust {name}", stream=progress_stream,
                                                                    unit="trials")
            if bar is not None:
                bar.start()
            records = run_trials(policy, env, seeds, progress=bar)
            if bar is not None:
                bar.close()
        finally:
            env.close()
        summary = summarize(records, None, object_names(env), intent_names(env))
        summary["wall_time_s"] = round(time.perf_counter() - t0, 1)
        report[name] = summary
        cells = " ".join(f"{c}={v['success_rate']:.2f}" for c, v in summary["cells"].items())
        log(f"{name:14s} success {summary['success_rate']:.3f} task {summary['task_success_rate']:.3f} "
            f"intent {summary['intent_accuracy'] if summary['intent_accuracy'] is not None else float('nan'):.3f} "
            f"| {cells} | {summary['wall_time_s']} s")
    return report


def verdict(report: dict[str, Any]) -> dict[str, Any]:
    """The robustness bar a shipped policy meets: every single-change condition success >= 0.85 and
    intent accuracy >= 0.95 with every cell >= 0.60; all_at_once (perception included) >= 0.80.
    Conditions not run are left out."""
    failures = []
    for name in SINGLE_CHANGE:
        if name not in report:
            continue
        r = report[name]
        if r["success_rate"] < 0.85:
            failures.append(f"{name}: success {r['success_rate']:.3f} < 0.85")
        if (r["intent_accuracy"] or 0.0) < 0.95:
            failures.append(f"{name}: intent accuracy {r['intent_accuracy']} < 0.95")
        for cell, c in r["cells"].items():
            if c["success_rate"] < 0.60:
                failures.append(f"{name} {cell}: success {c['success_rate']:.3f} < 0.60")
    if "all_at_once" in report and report["all_at_once"]["success_rate"] < 0.80:
        failures.append(f"all_at_once: success {report['all_at_once']['success_rate']:.3f} < 0.80")
    return {"meets_bar": not failures, "failures": failures}


def plot_heatmap(report: dict[str, Any], path: Path, title: str) -> None:
    """Conditions x cells heat map of success rate (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = list(report)
    cells = list(next(iter(report.values()))["cells"])
    grid = np.array([[report[c]["cells"][k]["success_rate"] for k in cells] + [report[c]["success_rate"]]
                     for c in conditions])
    fig, ax = plt.subplots(figsize=(1.2 * len(cells) + 3, 0.45 * len(conditions) + 1.6))
    im = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(cells) + 1), [c.replace("/", "\n") for c in cells] + ["all"], fontsize=8)
    ax.set_yticks(range(len(conditions)), conditions, fontsize=8)
    for (r, c), v in np.ndenumerate(grid):
        ax.text(c, r, f"{v:.2f}", ha="center", va="center", fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    from training.config import checkpoint_train_config, load_train_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", help="checkpoint directory (its configs/train.yaml gives the env)")
    who.add_argument("--scripted", action="store_true", help="evaluate the scripted grasp instead (needs --config)")
    parser.add_argument("--config", help="training YAML whose env (and demos.scripted_offsets) the scripted grasp uses")
    parser.add_argument("--trials", type=int, default=600, help="trials per condition (spread over object x intent)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed")
    parser.add_argument("--num-envs", type=int, default=200, help="envs stepped in parallel")
    parser.add_argument("--conditions", nargs="*", default=list(CONDITIONS), help=f"subset of {', '.join(CONDITIONS)}")
    parser.add_argument("--out-dir", default=None, help="robustness.json and robustness.png go here")
    args = parser.parse_args(argv)
    if args.trials < 1 or args.num_envs < 1:
        parser.error("--trials and --num-envs must be >= 1")
    unknown = [c for c in args.conditions if c not in CONDITIONS]
    if unknown:
        parser.error(f"unknown condition(s) {', '.join(unknown)}; valid: {', '.join(CONDITIONS)}")
    if args.scripted and not args.config:
        parser.error("--scripted needs --config (the training YAML whose env it runs in)")
    checkpoint = Path(args.checkpoint) if args.checkpoint else None
    if checkpoint is not None:
        from tog_policy.checkpoint import read_meta, refuse_bad_checkpoint, verify_files

        train_yaml = checkpoint / "configs" / "train.yaml"
        if not train_yaml.is_file():
            parser.error(f"{checkpoint} is not a checkpoint directory (no configs/train.yaml)")
        with refuse_bad_checkpoint("robust"):
            verify_files(checkpoint, read_meta(checkpoint))  # whole, before its configs build anything
            train_cfg = checkpoint_train_config(checkpoint)  # the stage in force when it was saved
        label = checkpoint.name if checkpoint.name not in ("best", "default") else \
            f"{checkpoint.parent.name}-{checkpoint.name}"
    else:
        train_cfg = load_train_config(args.config)
        label = f"scripted-{Path(args.config).stem}"
    out = Path(args.out_dir) if args.out_dir else Path("runs") / "eval" / f"{label}-robust-{args.seed}-{args.trials}"
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    from tog_policy.checkpoint import refuse_bad_checkpoint

    with refuse_bad_checkpoint("robust"):
        report = evaluate_conditions(train_cfg, args.trials, args.seed, args.num_envs, checkpoint,
                                     tuple(args.conditions), log=lambda s: print(s, flush=True),
                                     progress_stream=sys.stderr)
    result = {
        "policy": str(checkpoint) if checkpoint is not None else f"scripted grasp ({args.config})",
        "trials_per_condition": args.trials, "seed": args.seed,
        "conditions": {k: CONDITIONS[k] for k in args.conditions},
        "results": report, "verdict": verdict(report), "wall_time_s": round(time.perf_counter() - t0, 1),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(result, indent=2))
    plot_heatmap(report, out / "robustness.png", f"success per condition and cell: {result['policy']}, "
                 f"{args.trials} trials per condition")
    print(f"wrote {out}/robustness.json and robustness.png", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
