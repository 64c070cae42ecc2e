"""Evaluation harness on a fixed scripted policy in the TEST ENV, where every number is known."""

import numpy as np
import pytest

from training.evaluate import run_trials, summarize, trial_cells, wilson_interval
from training.seeds import evaluation_seeds, training_seeds, validation_seeds
from training.toy_env import (
    FINGER_LOWER,
    FINGER_UPPER,
    ScriptedToyPolicy,
    ToyEnvConfig,
    ToyGraspEnv,
    toy_human_postures,
)

OBJECTS, INTENTS = ("hammer", "flashlight", "light_bulb"), ("use", "handoff")


def test_wilson_interval_hand_computed():
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4901625, abs=1e-6) and high == pytest.approx(0.9433178, abs=1e-6)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert wilson_interval(0, 0) is None


def test_seed_ranges_are_disjoint():
    train = training_seeds(999, 50_000)
    val, ev = validation_seeds(999, 1_000_000), evaluation_seeds(999, 1_000_000)
    assert train.max() < validation_seeds(0, 1).min() and val.max() < evaluation_seeds(0, 1).min()
    assert len(np.intersect1d(ev, val)) == 0
    with pytest.raises(ValueError, match="at most 50000 training seeds"):
        training_seeds(0, 50_001)  # the second half of each run's block holds its demonstrations


def test_trial_cells_are_balanced():
    obj, intent = trial_cells(6000, 3, 2)
    counts = np.zeros((3, 2), int)
    np.add.at(counts, (obj, intent), 1)
    assert (counts == 1000).all()


def test_scripted_policy_gives_known_numbers():
    env = ToyGraspEnv(ToyEnvConfig(), num_envs=12)
    # Hammer: the commanded intent's target; flashlight: always the use target; bulb: never grasped.
    policy = ScriptedToyPolicy(env, {0: "intent", 1: "use", 2: "skip"})
    records = run_trials(policy, env, evaluation_seeds(0, 60))  # 5 batches, 10 trials per cell
    postures = {(o, i): toy_human_postures(o, i) for o in range(3) for i in range(2)}
    report = summarize(records, postures, OBJECTS, INTENTS)
    assert report["trials"] == 60
    assert report["success_rate"] == pytest.approx(40 / 60)
    assert report["intent_accuracy"] == pytest.approx(30 / 40)
    assert report["task_success_rate"] == pytest.approx(30 / 60)
    assert report["success_rate_ci95"] == pytest.approx(wilson_interval(40, 60))
    cells = report["cells"]
    assert {k: v["trials"] for k, v in cells.items()} == {f"{o}/{i}": 10 for o in OBJECTS for i in INTENTS}
    expected = {"hammer/use": (1, 1, 1), "hammer/handoff": (1, 1, 1), "flashlight/use": (1, 1, 1),
                "flashlight/handoff": (1, 0, 0), "light_bulb/use": (0, None, 0), "light_bulb/handoff": (0, None, 0)}
    for cell, (success, accuracy, task) in expected.items():
        assert cells[cell]["success_rate"] == success, cell
        assert cells[cell]["intent_accuracy"] == accuracy, cell
        assert cells[cell]["task_success_rate"] == task, cell
    assert cells["hammer/handoff"]["intent_accuracy_all_trials"] == 1.0
    assert cells["flashlight/handoff"]["intent_accuracy_all_trials"] == 0.0
    # Final grasp points: exactly on the chosen target, so the distances are the segment lengths.
    assert cells["hammer/use"]["mean_final_distance_m"]["use"] == pytest.approx(0.0, abs=1e-6)
    assert cells["hammer/use"]["mean_final_distance_m"]["handoff"] == pytest.approx(0.18, abs=1e-6)
    assert cells["flashlight/handoff"]["mean_final_distance_m"]["use"] == pytest.approx(0.0, abs=1e-6)
    # Posture: the script closes fully (upper limits); the nearest human posture has closure base + 0.05.
    rms = np.sqrt(np.mean((FINGER_UPPER - FINGER_LOWER) ** 2))
    assert cells["hammer/use"]["posture_distance_to_human"] == pytest.approx(0.35 * rms)
    assert cells["flashlight/handoff"]["posture_distance_to_human"] == pytest.approx(0.20 * rms)
    assert report["posture_distance_to_human"] == pytest.approx((0.35 + 0.30 + 0.25 + 0.20) / 4 * rms)
    assert cells["light_bulb/use"]["posture_distance_to_human"] is None


def test_default_eval_dir_names_the_checkpoint_seed_and_trials(tmp_path):
    from training.evaluate import EVAL_RUNS, default_eval_dir

    assert default_eval_dir(tmp_path / "policies" / "default", 0, 6000) == EVAL_RUNS / "default-0-6000"
    assert default_eval_dir(tmp_path / "runs" / "x" / "best", 3, 60) == EVAL_RUNS / "x-best-3-60"
    assert default_eval_dir(tmp_path / "x" / "checkpoints" / "iter_000040", 0, 12) == EVAL_RUNS / "x-iter_000040-0-12"


def test_eval_refuses_to_write_into_the_shipped_policy_or_an_installed_package(tmp_path, capsys):
    from tog_policy.shipped import SHIPPED_POLICY_DIR
    from training.evaluate import check_output_dir, main

    shipped = SHIPPED_POLICY_DIR / "evaluation"
    before = sorted(p.name for p in shipped.iterdir()) if shipped.is_dir() else []
    with pytest.raises(SystemExit) as exit_:
        main(["--checkpoint", str(SHIPPED_POLICY_DIR), "--trials", "6", "--out-dir", str(shipped)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "refusing to write an evaluation into" in err and "make ship" in err and "--out-dir" in err
    assert (sorted(p.name for p in shipped.iterdir()) if shipped.is_dir() else []) == before
    with pytest.raises(ValueError, match="installed package"):
        check_output_dir(tmp_path / "lib" / "python3.11" / "site-packages" / "tog_policy" / "x")
    assert check_output_dir(tmp_path / "eval") == tmp_path / "eval"
