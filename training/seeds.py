"""Disjoint seed ranges: training, validation (checkpoint selection) and evaluation never share a seed.

A seed is what ``env.reset(seeds)`` gets for one env; the env draws later episodes of that
env from the stream the seed starts. The ranges are far apart so no run can reach the next:

- training    [0, 2**30):         run seed s, env i -> s * 100_000 + i
                                  demonstrations (training.demos): s * 100_000 + 50_000 + k
- validation  [2**30, 2**31):     seed s, trial i   -> 2**30 + s * 1_000_000 + i
- evaluation  [2**31, 2**32):     seed s, trial i   -> 2**31 + s * 1_000_000 + i
"""

from __future__ import annotations

import numpy as np

REPORTING_SEED = 1000
"""The evaluation run seed of every published report (``make eval``, ``make eval-robust``, a shipped
policy's ``evaluation/``, the README): no design or diagnosis step reads its trials. Development
uses evaluation run seeds below 1000 (``docs/evaluation.md``)."""

VALIDATION_BASE = 2**30
EVALUATION_BASE = 2**31
_MAX_TRIALS = 1_000_000
_MAX_ENVS = 100_000


def _check(seed: int, count: int, limit: int, what: str) -> None:
    if seed < 0:
        raise ValueError(f"{what} seed must be non-negative, got {seed}")
    if count > limit:
        raise ValueError(f"at most {limit} {what} seeds per run seed, asked for {count}")


def training_seeds(seed: int, num_envs: int) -> np.ndarray:
    """Reset seeds of the training envs for run seed ``seed``."""
    _check(seed, num_envs, _MAX_ENVS // 2, "training")  # the second half holds the demonstrations
    out = seed * _MAX_ENVS + np.arange(num_envs, dtype=np.int64)
    if out[-1] >= VALIDATION_BASE:
        raise ValueError(f"training seed {seed} too large (range must stay below {VALIDATION_BASE})")
    return out


def demonstration_seeds(seed: int, num_episodes: int) -> np.ndarray:
    """Seeds of the scripted demonstration episodes of run seed ``seed`` (training range, second half)."""
    _check(seed, num_episodes, _MAX_ENVS // 2, "demonstration")
    return training_seeds(seed, 1)[0] + _MAX_ENVS // 2 + np.arange(num_episodes, dtype=np.int64)


def validation_seeds(seed: int, num_trials: int) -> np.ndarray:
    """Seeds of validation trials (checkpoint selection)."""
    _check(seed, num_trials, _MAX_TRIALS, "validation")
    out = VALIDATION_BASE + seed * _MAX_TRIALS + np.arange(num_trials, dtype=np.int64)
    if out[-1] >= EVALUATION_BASE:
        raise ValueError(f"validation seed {seed} too large")
    return out


def evaluation_seeds(seed: int, num_trials: int) -> np.ndarray:
    """Seeds of evaluation trials (``training.evaluate``)."""
    _check(seed, num_trials, _MAX_TRIALS, "evaluation")
    out = EVALUATION_BASE + seed * _MAX_TRIALS + np.arange(num_trials, dtype=np.int64)
    if out[-1] >= 2**32:
        raise ValueError(f"evaluation seed {seed} too large")
    return out
