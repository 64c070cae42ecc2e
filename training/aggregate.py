"""Across-seed statistics of the sweep's arms, with rliable (Agarwal et al. 2021).

An arm's score matrix is runs x tasks: one row per seed, one column per object x intent cell of
its evaluation (each cell 1000 trials of the 6000, so the mean over cells is the run's rate).
Per arm and metric (success, task success):
- the mean and the interquartile mean (IQM: the mean of the middle 50% of the run x cell scores)
  over seeds, each with a 95% stratified-bootstrap interval (runs resampled within each cell);
- per seed, its own figures with their 95% Wilson intervals (from its evaluation), and the env
  steps at which its validation success first reached the report's level.
Between two arms, the probability of improvement P(X > Y): the chance that a run of X beats a run
of Y on a cell, averaged over cells, with its 95% bootstrap interval (each arm's runs resampled
independently).

rliable's bootstrap draws from numpy's global generator; it is seeded here (``BOOTSTRAP_SEED``)
and restored after, so the same reports give the same intervals.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

METRICS = ("success_rate", "task_success_rate")
"""success: lifted; task success: lifted and at the commanded intent's target (the paper's success)."""
BOOTSTRAP_REPS = 5000
"""Bootstrap resamples per interval."""
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its 95% interval."""

    point: float
    low: float
    high: float

    def above(self, other: Estimate) -> bool:
        """Whether this interval lies wholly above ``other``'s."""
        return self.low > other.high


@dataclass(frozen=True)
class SeedFigures:
    """One run's own figures (from its report)."""

    seed: int
    trials: int
    success_rate: float
    success_rate_ci95: tuple[float, float]
    """95% Wilson interval over the run's evaluation trials."""
    task_success_rate: float
    task_success_rate_ci95: tuple[float, float]
    intent_accuracy: float | None
    env_steps_to_level: int | None
    """Env steps at which its validation success first reached the level (None: never)."""
    run_env_steps: int | None


@dataclass(frozen=True)
class ArmStats:
    """An arm's runs and its across-seed estimates per metric."""

    arm: str
    seeds: tuple[SeedFigures, ...]
    mean: dict[str, Estimate]
    iqm: dict[str, Estimate]


@contextmanager
def _seeded_numpy(seed: int) -> Iterator[None]:
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def tasks_of(reports: list[dict[str, Any]]) -> list[str]:
    """The cells every report has (sorted); [] when some report has none."""
    cells = [set(r.get("cells") or {}) for r in reports]
    return sorted(set.intersection(*cells)) if cells and all(cells) else []


def score_matrix(reports: list[dict[str, Any]], metric: str, tasks: list[str] | None = None) -> np.ndarray:
    """Runs x tasks of ``metric``: per cell when ``tasks`` (default: the cells all reports share),
    else one column of the runs' overall rates."""
    tasks = tasks_of(reports) if tasks is None else tasks
    if not tasks:
        return np.array([[float(r[metric])] for r in reports])
    return np.array([[float(r["cells"][t][metric]) for t in tasks] for r in reports])


def _interval(scores: np.ndarray | tuple[np.ndarray, np.ndarray], func) -> tuple[np.ndarray, np.ndarray]:
    from rliable import library

    with _seeded_numpy(BOOTSTRAP_SEED):
        points, intervals = library.get_interval_estimates(
            {"x": scores}, func, reps=BOOTSTRAP_REPS, confidence_interval_size=CONFIDENCE)
    return np.atleast_1d(points["x"]), np.atleast_2d(intervals["x"].reshape(2, -1))


def seed_figures(seed: int, report: dict[str, Any]) -> SeedFigures:
    """A run's figures from its report (``training.run_bundle``)."""
    reach = report.get("validation_first_reaching") or {}
    return SeedFigures(
        seed=seed, trials=int(report["trials"]),
        success_rate=float(report["success_rate"]), success_rate_ci95=tuple(report["success_rate_ci95"]),
        task_success_rate=float(report["task_success_rate"]),
        task_success_rate_ci95=tuple(report["task_success_rate_ci95"]),
        intent_accuracy=report.get("intent_accuracy"), env_steps_to_level=reach.get("env_steps"),
        run_env_steps=report.get("run_env_steps"))


def arm_stats(arm: str, reports: Mapping[int, dict[str, Any]]) -> ArmStats | None:
    """Across-seed mean and IQM of each metric with stratified-bootstrap intervals; None without runs."""
    from rliable import metrics

    if not reports:
        return None
    seeds = sorted(reports)
    runs = [reports[s] for s in seeds]
    # runs x cells x metrics: one bootstrap for all (each metric's runs resampled within each cell)
    scores = np.stack([score_matrix(runs, metric) for metric in METRICS], axis=-1)
    points, intervals = _interval(scores, lambda x: np.array(
        [f(x[..., k]) for k in range(len(METRICS)) for f in (metrics.aggregate_mean, metrics.aggregate_iqm)]))
    est = [Estimate(float(points[j]), float(intervals[0, j]), float(intervals[1, j])) for j in range(len(points))]
    mean = {metric: est[2 * k] for k, metric in enumerate(METRICS)}
    iqm = {metric: est[2 * k + 1] for k, metric in enumerate(METRICS)}
    return ArmStats(arm, tuple(seed_figures(s, reports[s]) for s in seeds), mean, iqm)


def improvement_probability(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """rliable's ``metrics.probability_of_improvement`` (per task the Mann-Whitney U over its run pairs,
    a tie counting one half, divided by the pairs; averaged over tasks), without scipy's per-call
    overhead, which made the bootstrap 9 s a claim here: the same figure (tests/test_sweep_aggregate.py)."""
    diff = scores_x[:, None, :] - scores_y[None, :, :]
    return float(np.mean((diff > 0) + 0.5 * (diff == 0)))


def probability_of_improvement(x: list[dict[str, Any]], y: list[dict[str, Any]], metric: str) -> Estimate:
    """P(X > Y) on ``metric`` over the cells both arms share, with its 95% interval from rliable's
    stratified bootstrap (each arm's runs resampled independently within each cell)."""
    tasks = tasks_of(list(x) + list(y))
    points, intervals = _interval((score_matrix(x, metric, tasks), score_matrix(y, metric, tasks)),
                                  lambda a, b: np.array([improvement_probability(a, b)]))
    return Estimate(float(points[0]), float(intervals[0, 0]), float(intervals[1, 0]))


AGREES, DISAGREES, CANNOT_TELL = "agrees", "disagrees", "cannot tell"


def verdict(better: Estimate | None, worse: Estimate | None) -> str:
    """A claim "``better`` > ``worse``" against our intervals: agrees when ``better``'s lies wholly
    above ``worse``'s, disagrees when wholly below, cannot tell when they overlap (or one is missing)."""
    if better is None or worse is None:
        return CANNOT_TELL
    if better.above(worse):
        return AGREES
    if worse.above(better):
        return DISAGREES
    return CANNOT_TELL
