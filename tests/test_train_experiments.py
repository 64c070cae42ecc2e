"""The imitation recipe's experiments (training.experiments_imitation) end to end on TEST ENV arms: trains,
resumes, evaluates, writes docs/results_imitation.md."""

import json
import subprocess
from pathlib import Path

import torch
import yaml

from training import experiments_imitation as experiments

torch.set_num_threads(1)

TOY_ARM = {
    "env_kind": "toy",
    "env": {"episode_steps": 10},
    "num_envs": 12,
    "total_env_steps": 12 * 8 * 4,
    "checkpoint_every": 2,
    "validation_every": 2,
    "validation_trials": 6,
    "validation_envs": 6,
    "log_every": 100,
    "ppo": {"horizon": 8, "num_minibatches": 2},
    "network": {"rnn_hidden": 8, "input_mlp": [8], "mlp": [8]},
}


def test_experiments_train_evaluate_and_report(tmp_path, capsys):
    arms = tmp_path / "arms"
    arms.mkdir()
    (arms / "base.yml").write_text(yaml.safe_dump(TOY_ARM))  # not an arm (.yml), a base
    (arms / "vae_d2_s0.yaml").write_text("base: base.yml\nseed: 0\n")
    (arms / "vae_d2_no_category.yaml").write_text("base: base.yml\nseed: 1\n")
    docs, runs = tmp_path / "docs", tmp_path / "runs"
    argv = ["--arms-dir", str(arms), "--runs", str(runs), "--docs", str(docs), "--trials", "12", "--num-envs", "6"]
    experiments.main(argv)
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["arms_reported"] == ["vae_d2_no_category", "vae_d2_s0"]
    report = json.loads((docs / "results" / "arms" / "vae_d2_s0.json").read_text())
    assert report["trials"] == 12 and report["config"].endswith("vae_d2_s0.yaml")
    assert report["training"]["env_steps"] <= TOY_ARM["total_env_steps"]
    expected_demos = 0 if TOY_ARM.get("demos", {}).get("source", "none") == "none" else TOY_ARM["demos"]["episodes"]
    assert report["demonstrations"] == expected_demos
    assert report["run_env_steps"] >= report["training"]["env_steps"] and report["run_wall_time_s"] > 0
    head = subprocess.run(["git", "-C", str(Path(experiments.__file__).parent), "rev-parse", "HEAD"],
                          capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    [segment] = report["training_segments"]  # one start, no resume: the code that trained it
    assert segment["commit"] == head and segment["started_at_env_steps"] == 0, segment
    text = (docs / "results_imitation.md").read_text()
    assert "synthetic" in text and "| VAE synergy | 83% |" in text
    assert "not run: `python -m training.experiments_imitation --arms joint_s0 joint_s1`" in text
    assert "[results.md](results.md)" in text  # the sweep's PPO tables
    assert len(report["weights_sha256"]) == 64
    v = report["validation"]
    assert v["best_success_rate"] >= v["first_success_rate"] and v["last_iteration"] >= v["first_iteration"]
    assert v["best_task_success_rate"] >= max(v["first_task_success_rate"], v["last_task_success_rate"])
    assert "## Success per object and intent" in text and "| vae_d2_s0 |" in text
    task_table = text.split("## Task success per object and intent")[1].split("\n## ")[0]
    assert f"| vae_d2_s0 | {100 * report['task_success_rate']:.1f}% |" in task_table
    assert "[results_discussion.md](results_discussion.md)" in text
    assert "Order by success, ours: with the object category" in text or "Order by success, ours: without" in text
    assert "Order by task success (lifted and at the commanded intent's target), ours: " in text
    assert (docs / "results" / "figures" / "distance_vae_d2_s0.png").is_file()
    assert (docs / "results" / "figures" / "curves_object_category.png").is_file()
    # rerun: the arms are at their budget and their evaluations are newer than best/: nothing retrains
    stamp = (runs / "vae_d2_s0" / "evaluation" / "evaluation.json").stat().st_mtime
    experiments.main(argv)
    assert (runs / "vae_d2_s0" / "evaluation" / "evaluation.json").stat().st_mtime == stamp
    capsys.readouterr()
    # the arm's config changes (another seed): its run is refused, not resumed or reused, and kept
    (arms / "vae_d2_s0.yaml").write_text("base: base.yml\nseed: 5\n")
    import pytest

    with pytest.raises(SystemExit, match="1 arm"):
        experiments.main(argv)
    printed = capsys.readouterr().out
    assert "vae_d2_s0: skipped:" in printed and "seed: 0 -> 5" in printed and "move or delete" in printed
    assert json.loads(printed.strip().splitlines()[-1])["refused"] == ["vae_d2_s0"]
    assert (runs / "vae_d2_s0" / "evaluation" / "evaluation.json").stat().st_mtime == stamp
    assert yaml.safe_load((runs / "vae_d2_s0" / "train.yaml").read_text())["seed"] == 0


def test_unknown_arm_is_refused_with_the_list(tmp_path):
    import pytest

    with pytest.raises(SystemExit, match="committed arms: .*vae_d2_s0"):
        experiments.main(["--arms", "vae_d7", "--docs", str(tmp_path)])


def _report(rate, lo, hi):
    return {"success_rate": rate, "success_rate_ci95": [lo, hi]}


def test_ordering_marks_overlapping_intervals_and_compares_with_the_paper():
    rows = experiments.TABLES["action_space"][1]
    reports = {"joint_s0": _report(0.50, 0.48, 0.52), "pca_d2_s0": _report(0.70, 0.68, 0.72),
               "pca_d2_s1": _report(0.60, 0.58, 0.62), "vae_d2_s0": _report(0.71, 0.69, 0.73)}
    text = experiments.ordering(rows, reports)
    # best seed per row; PCA's CI overlaps VAE's, joint's does not overlap PCA's
    assert text.startswith("Order by success, ours (best seed per row): VAE synergy ≈ PCA synergy > joint (16 finger joints).")
    assert text.endswith("Same order.")
    reports["joint_s1"] = _report(0.90, 0.88, 0.92)
    text = experiments.ordering(rows, reports)
    assert text.startswith("Order by success, ours (best seed per row): joint (16 finger joints) > VAE synergy ≈ PCA synergy.")
    assert "The order differs (why: [results_discussion.md](results_discussion.md))." in text
    assert experiments.ordering(rows, {"joint_s0": _report(0.5, 0.4, 0.6)}) is None
    # joint ≈ PCA with joint on top does not contradict the paper's PCA > joint
    text = experiments.ordering(rows, {"joint_s0": _report(0.71, 0.69, 0.73), "pca_d2_s0": _report(0.70, 0.68, 0.72)})
    assert text.endswith("Consistent with it within the 95% intervals (rows joined by ≈ are not told apart).")
    assert text.startswith("Order by success, ours: joint")  # one seed per row: no "best seed" qualifier
    # by task success: the same rule on task_success_rate (absent there: the row is left out)
    reports = {"joint_s0": {**_report(0.9, 0.88, 0.92), "task_success_rate": 0.5, "task_success_rate_ci95": [0.48, 0.52]},
               "vae_d2_s0": {**_report(0.8, 0.78, 0.82), "task_success_rate": 0.8, "task_success_rate_ci95": [0.78, 0.82]},
               "pca_d2_s0": _report(0.85, 0.83, 0.87)}
    text = experiments.ordering(rows, reports, "task_success_rate")
    assert text.startswith("Order by task success (lifted and at the commanded intent's target), ours: "
                           "VAE synergy > joint (16 finger joints).") and "Same order." in text


def test_demonstrator_check_runs_the_arms_scripted_grasp_and_is_reused(tmp_path):
    arm = experiments.ARMS_DIR / "joint_s0.yaml"
    data = experiments.demonstrator_check(arm, tmp_path, per_cell=1)
    assert data["seeds_per_cell"] == 1 and len(data["cells"]) == 6
    assert all(v in (0.0, 1.0) for v in data["cells"].values())
    assert abs(data["task_success"] - sum(data["cells"].values()) / 6) < 1e-9
    saved = tmp_path / "evaluation" / "demonstrator_check.json"
    stamp = saved.stat().st_mtime
    assert experiments.demonstrator_check(arm, tmp_path, per_cell=1) == data
    assert saved.stat().st_mtime == stamp
    toy = tmp_path / "toy.yaml"
    toy.write_text(yaml.safe_dump(TOY_ARM))
    assert experiments.demonstrator_check(toy, tmp_path / "toy") is None


def test_reproduction_check_compares_the_vae_d2_s0_arm_with_the_imitation_policy_cell_by_cell_and_by_hash():
    shipped = json.loads((experiments.IMITATION_POLICY / "evaluation" / "evaluation.json").read_text())
    committed = json.loads((experiments.DOCS_DIR / "results" / "arms" / "vae_d2_s0.json").read_text())
    text = experiments._reproduction({"vae_d2_s0": committed}, shipped, experiments.IMITATION_POLICY)
    assert text.startswith("The `vae_d2_s0` arm reproduces the imitation policy: the same success in every cell")
    assert "byte-identical" in text
    # one cell off by one trial, and other weights: both are reported
    cells = {k: dict(v) for k, v in committed["cells"].items()}
    cells["hammer/use"]["success_rate"] -= 0.001
    changed = {**committed, "cells": cells, "weights_sha256": "0" * 64}
    text = experiments._reproduction({"vae_d2_s0": changed}, shipped, experiments.IMITATION_POLICY)
    assert text.startswith("The `vae_d2_s0` arm does not reproduce the imitation policy exactly")
    assert "weights differ from the imitation policy's" in text
    assert "has not run yet" in experiments._reproduction({}, shipped, experiments.IMITATION_POLICY)


def _stage(path: Path, iterations: range, wall_per_it: float = 2.0) -> Path:
    path.mkdir(parents=True)
    (path / "train.yaml").write_text(yaml.safe_dump(TOY_ARM))
    lines = ["iteration,env_steps,wall_time_s,episode_return,success_rate,val_success_rate,val_task_success_rate"]
    for it in iterations:
        val = f"{it / 100:.2f},{it / 200:.3f}" if it % 5 == 0 else ","
        lines.append(f"{it},{it * 100},{it * wall_per_it},{it},0.5,{val}")
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")
    return path


def test_a_staged_arm_reports_its_shipped_policy_until_its_one_run_config_is_evaluated(tmp_path):
    # stage 1 ran past the checkpoint stage 2 started from (iterations 11-12): those rows are cut
    stages = (_stage(tmp_path / "s1", range(1, 13)), _stage(tmp_path / "s2", range(11, 31)))
    policy = tmp_path / "policy"
    (policy / "evaluation").mkdir(parents=True)
    evaluation = {"trials": 60, "seed": 0, "success_rate": 0.9, "success_rate_ci95": [0.8, 0.95],
                  "intent_accuracy": 0.97, "task_success_rate": 0.88, "cells": {},
                  "training": {"iteration": 25, "env_steps": 2500, "wall_time_s": 50.0}}
    (policy / "evaluation" / "evaluation.json").write_text(json.dumps(evaluation))
    (policy / "model.safetensors").write_bytes(b"weights")
    staged = experiments.StagedArm(policy, stages)
    rows = staged.metrics_rows()
    assert [int(r["iteration"]) for r in rows] == list(range(1, 31))  # 1-10 from s1, then s2 from 11
    docs = tmp_path / "docs"
    assert experiments.publish_staged_arm("ppo_vae_d2", staged, docs)
    report = json.loads((docs / "results" / "arms" / "ppo_vae_d2.json").read_text())
    assert report["success_rate"] == 0.9 and report["demonstrations"] == 0
    assert report["run_env_steps"] == 3000 and report["run_wall_time_s"] == 60.0
    assert "2 warm-started runs" in report["trained_as"] and str(stages[0]) in report["trained_as"]
    assert report["validation"]["first_iteration"] == 5 and report["validation"]["last_iteration"] == 30
    assert report["validation"]["chosen_success_rate"] == 0.25 and report["validation"]["best_success_rate"] == 0.30
    assert len(report["weights_sha256"]) == 64
    with (docs / "results" / "curves" / "ppo_vae_d2.csv").open() as f:
        assert len(f.read().strip().splitlines()) == 1 + 30
    text = experiments.write_results(docs, {"ppo_vae_d2": Path("ppo_vae_d2.yaml")}).read_text()
    assert "| VAE synergy | 83% | 90.0% [80.0, 95.0] (ppo_vae_d2) |" in text
    assert "`ppo_vae_d2` is its recipe trained as 2 warm-started runs" in text
    assert experiments._imitation_table({"ppo_vae_d2": report}) == []  # PPO alone: no imitation row
    # once the one-run arm has its own report, the staged one never replaces it
    (docs / "results" / "arms" / "ppo_vae_d2.json").write_text(json.dumps({**evaluation, "success_rate": 0.5}))
    assert not experiments.publish_staged_arm("ppo_vae_d2", staged, docs)
    assert json.loads((docs / "results" / "arms" / "ppo_vae_d2.json").read_text())["success_rate"] == 0.5


def test_the_committed_vae_arm_report_is_its_one_run_and_the_staged_runs_are_whole():
    """The arm's one run (saved in training/runs_saved/ppo_vae_d2_one_run) has
    taken the staged arm's place in docs/results: the committed report is of its best/ weights;
    the shipped policy's four stage runs still chain without a gap (their curves, its evaluation)."""
    from tog_synergy.models import file_sha256

    staged = experiments.STAGED_ARMS["ppo_vae_d2"]
    shipped = json.loads((staged.policy / "evaluation" / "evaluation.json").read_text())
    committed = json.loads((experiments.DOCS_DIR / "results" / "arms" / "ppo_vae_d2.json").read_text())
    one_run = experiments.RUNS_SAVED / "ppo_vae_d2_one_run" / "best"
    assert "trained_as" not in committed and committed["trials"] == 6000  # its own report, not the staged one
    assert committed["weights_sha256"] == file_sha256(one_run / "model.safetensors")
    assert committed["training"]["iteration"] == json.loads((one_run / "meta.json").read_text())["training"]["iteration"]
    assert committed["weights_sha256"] != file_sha256(staged.policy / "model.safetensors")
    rows = staged.metrics_rows()
    assert int(rows[-1]["iteration"]) >= shipped["training"]["iteration"]
    assert [int(r["iteration"]) for r in rows] == list(range(1, len(rows) + 1))  # no gap, no overlap
