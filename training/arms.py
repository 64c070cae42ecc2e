"""The sweep's arms (the paper's three tables by PPO alone) and where each (arm, seed) run lives.

An arm is a committed config, ``training/configs/arms/<arm>.yaml`` (``base: ../paper_policy.yaml``,
the sweep's budget and the arm's hand or observation); its seeds are listed here, in ``ARMS``.
The seed is a parameter of the sweep rather than a file per (arm, seed): the 19 runs share 8
configs that differ from one another only in what each table varies, adding a seed is one number,
and each run's resolved config (its seed included) is written into its run directory and
committed beside its report, so every run's exact config is still in git.

A run, ``RunSpec(arm, seed)``: trained in ``runs/arms/<arm>/s<seed>`` (resumable, never
committed), reported in ``docs/results/arms/<arm>/s<seed>/`` (see ``training.run_bundle``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from training.config import TrainConfig, load_train_config

REPO = Path(__file__).resolve().parents[1]
ARMS_DIR = REPO / "training" / "configs" / "arms"
RUNS_DIR = REPO / "runs" / "arms"
REPORTS_DIR = REPO / "docs" / "results" / "arms"

ARMS: dict[str, tuple[int, ...]] = {
    "joint": (0, 1, 2),
    "pca_d2": (0, 1, 2),
    "vae_d2": (0, 1, 2),
    "vae_d1": (0, 1),
    "vae_d3": (0, 1),
    "vae_d4": (0, 1),
    "vae_d5": (0, 1),
    "vae_d2_no_category": (0, 1),
}
"""Arm name -> its training seeds: 3 seeds for the action-space arms, 2 for the other latent dims and
the category ablation (the paper's count). 19 runs of 12 M env steps each."""


@dataclass(frozen=True, order=True)
class RunSpec:
    """One run of the sweep: an arm trained with one seed."""

    arm: str
    seed: int

    @property
    def key(self) -> str:
        """``<arm>/s<seed>``: the run's name, and its folder under the runs and the reports."""
        return f"{self.arm}/s{self.seed}"

    def run_dir(self, runs: Path = RUNS_DIR) -> Path:
        """Where it trains (checkpoints, metrics; resumable)."""
        return Path(runs) / self.arm / f"s{self.seed}"

    def report_dir(self, reports: Path = REPORTS_DIR) -> Path:
        """Where its report, config, compressed metrics and best weights are committed."""
        return Path(reports) / self.arm / f"s{self.seed}"

    def config(self, arms_dir: Path = ARMS_DIR) -> TrainConfig:
        """The arm's committed config with this run's seed."""
        return dataclasses.replace(load_train_config(arm_config_path(self.arm, arms_dir)), seed=self.seed)


def arm_config_path(arm: str, arms_dir: Path = ARMS_DIR) -> Path:
    """``<arms_dir>/<arm>.yaml``; a FileNotFoundError naming the committed arms when it is missing."""
    path = Path(arms_dir) / f"{arm}.yaml"
    if not path.is_file():
        have = sorted(p.stem for p in Path(arms_dir).glob("*.yaml"))
        raise FileNotFoundError(f"arm {arm!r} has no config {path}; the configs there: {', '.join(have) or 'none'}")
    return path


def grid(arms: Sequence[str] | None = None, seeds: Sequence[int] | None = None,
         registry: Mapping[str, Sequence[int]] = ARMS) -> list[RunSpec]:
    """The (arm, seed) runs of ``registry``, in its order: every arm, or the ``arms`` named; every
    seed of each, or only those in ``seeds``. A ValueError names an unknown arm or an unplanned seed."""
    chosen = list(registry) if arms is None else list(dict.fromkeys(arms))
    unknown = [a for a in chosen if a not in registry]
    if unknown:
        raise ValueError(f"unknown arm(s) {', '.join(unknown)}; the sweep's arms: {', '.join(registry)}")
    specs = [RunSpec(a, s) for a in chosen for s in registry[a] if seeds is None or s in seeds]
    if seeds is not None:
        planned = {s for a in chosen for s in registry[a]}
        missing = sorted(set(seeds) - planned)
        if missing:
            raise ValueError(f"seed(s) {', '.join(map(str, missing))} are not planned for "
                             f"{', '.join(chosen)} (seeds: {', '.join(map(str, sorted(planned)))}); "
                             "add them to training/arms.py ARMS to run them")
    return specs
