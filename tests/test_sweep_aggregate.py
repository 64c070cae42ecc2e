"""Across-seed statistics on hand-made per-seed reports, checked against values worked out by hand
and by numpy directly (never by rliable itself)."""

import numpy as np
import pytest

from training.aggregate import (
    AGREES,
    CANNOT_TELL,
    DISAGREES,
    Estimate,
    arm_stats,
    improvement_probability,
    probability_of_improvement,
    score_matrix,
    verdict,
)
from training.run_records import first_reaching

CELLS = ("hammer/use", "hammer/handoff")


def _report(success, task, wilson=(0.1, 0.9), reach=None):
    """A run's report: per-cell success and task success (the cells have equal trials)."""
    return {"trials": 2000, "success_rate": float(np.mean(success)), "success_rate_ci95": list(wilson),
            "task_success_rate": float(np.mean(task)), "task_success_rate_ci95": [0.2, 0.8],
            "intent_accuracy": 0.9, "run_env_steps": 1000,
            "validation_first_reaching": {"level": 0.83, "env_steps": reach},
            "cells": {c: {"success_rate": s, "task_success_rate": t} for c, s, t in zip(CELLS, success, task)}}


X = {0: _report([0.9, 0.7], [0.8, 0.6], wilson=(0.78, 0.82), reach=400),
     1: _report([0.5, 0.3], [0.5, 0.1]),
     2: _report([1.0, 0.8], [0.9, 0.8], reach=900)}


def _numpy_stratified_bootstrap_mean(scores, reps=20000, seed=1):
    """Percentile 95% interval of the mean of a runs x cells matrix, runs resampled within each cell."""
    rng = np.random.default_rng(seed)
    runs, cells = scores.shape
    idx = rng.integers(0, runs, size=(reps, runs, cells))
    means = np.take_along_axis(np.broadcast_to(scores, (reps, runs, cells)), idx, axis=1).mean(axis=(1, 2))
    return np.percentile(means, [2.5, 97.5])


def test_mean_and_iqm_over_seeds_and_cells_with_their_stratified_bootstrap_intervals():
    before = np.random.get_state()[1].copy()
    stats = arm_stats("x", X)
    assert np.array_equal(np.random.get_state()[1], before)  # numpy's global generator left as it was
    success = np.array([[0.9, 0.7], [0.5, 0.3], [1.0, 0.8]])
    np.testing.assert_array_equal(score_matrix(list(X.values()), "success_rate", list(CELLS)), success)
    assert np.array_equal(score_matrix(list(X.values()), "success_rate"), success[:, ::-1])  # cells sorted by name
    assert stats.mean["success_rate"].point == pytest.approx(4.2 / 6)
    # IQM of the 6 run x cell scores: the middle 50% (one trimmed at each end): 0.5, 0.7, 0.8, 0.9
    assert stats.iqm["success_rate"].point == pytest.approx((0.5 + 0.7 + 0.8 + 0.9) / 4)
    assert stats.mean["task_success_rate"].point == pytest.approx((0.8 + 0.6 + 0.5 + 0.1 + 0.9 + 0.8) / 6)
    assert stats.iqm["task_success_rate"].point == pytest.approx((0.5 + 0.6 + 0.8 + 0.8) / 4)
    m = stats.mean["success_rate"]
    # each cell's resampled mean lies between its lowest and highest run: so does the interval
    assert (0.5 + 0.3) / 2 <= m.low < m.point < m.high <= (1.0 + 0.8) / 2
    low, high = _numpy_stratified_bootstrap_mean(success)
    assert m.low == pytest.approx(low, abs=0.02) and m.high == pytest.approx(high, abs=0.02)
    assert arm_stats("x", X) == stats  # seeded: the same reports give the same intervals


def test_per_seed_figures_keep_their_wilson_intervals_and_env_steps_to_the_level():
    stats = arm_stats("x", X)
    assert [s.seed for s in stats.seeds] == [0, 1, 2]
    first = stats.seeds[0]
    assert first.success_rate == pytest.approx(0.8) and first.success_rate_ci95 == (0.78, 0.82)
    assert [s.env_steps_to_level for s in stats.seeds] == [400, None, 900]
    rows = [{"iteration": i, "env_steps": 100 * i, "wall_time_s": 2.0 * i, "val_success_rate": v}
            for i, v in enumerate(["", "0.5", "", "0.83", "0.9"], start=1)]
    assert first_reaching(rows, 0.83) == {"iteration": 4, "env_steps": 400, "wall_time_s": 8.0}
    assert first_reaching(rows, 0.95) is None


def test_seeds_that_agree_give_an_interval_of_zero_width():
    same = {s: _report([0.6, 0.4], [0.5, 0.3]) for s in (0, 1)}
    m = arm_stats("same", same).mean["success_rate"]
    assert m.point == m.low == m.high == pytest.approx(0.5)
    assert arm_stats("none", {}) is None


def test_probability_of_improvement_is_the_share_of_run_pairs_won_per_cell_averaged():
    y = [_report([0.6, 0.7], [0.6, 0.7]), _report([0.9, 0.2], [0.9, 0.2])]
    x = list(X.values())
    # by hand, per cell: wins + half the ties over the 3 x 2 run pairs
    cell_a = sum((a > b) + 0.5 * (a == b) for a in (0.9, 0.5, 1.0) for b in (0.6, 0.9)) / 6  # 3.5 / 6
    cell_b = sum((a > b) + 0.5 * (a == b) for a in (0.7, 0.3, 0.8) for b in (0.7, 0.2)) / 6  # 4.5 / 6
    poi = probability_of_improvement(x, y, "success_rate")
    assert poi.point == pytest.approx((cell_a + cell_b) / 2)
    assert 0.0 <= poi.low <= poi.point <= poi.high <= 1.0
    reverse = probability_of_improvement(y, x, "success_rate")
    assert reverse.point == pytest.approx(1 - poi.point)  # no ties across arms here


def test_verdict_agrees_disagrees_or_cannot_tell_from_the_intervals():
    high, low, mid = Estimate(0.8, 0.75, 0.85), Estimate(0.6, 0.55, 0.65), Estimate(0.7, 0.62, 0.78)
    assert verdict(high, low) == AGREES
    assert verdict(low, high) == DISAGREES
    assert verdict(high, mid) == CANNOT_TELL and verdict(mid, low) == CANNOT_TELL
    assert verdict(None, low) == CANNOT_TELL


def test_the_fast_improvement_probability_is_rliables_metric_ties_included():
    from rliable import metrics

    rng = np.random.default_rng(0)
    for _ in range(100):
        x = rng.integers(0, 4, (rng.integers(1, 4), 6)) / 4  # coarse scores: many ties
        y = rng.integers(0, 4, (rng.integers(1, 4), 6)) / 4
        assert improvement_probability(x, y) == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
