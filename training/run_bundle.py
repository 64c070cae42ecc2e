"""What git keeps of one sweep run: its report, its config, its metrics (gzip) and its best weights.

A run's folder under ``docs/results/arms/<arm>/s<seed>/``:

- ``report.json``: the evaluation of the run's ``best/`` (``training.evaluate``: success and task
  success with 95% Wilson intervals, per object x intent cell, intent accuracy, posture distance),
  plus the arm, the seed, ``demonstrations`` (0), the budget and what the run used (env steps,
  training wall time), the code that trained it (``training_segments``: commit per start or
  resume), its validations, the env steps at which validation success first reached
  ``VALIDATION_LEVEL``, and the sha256 of the weights;
- ``config.yaml``: the resolved config the run trained from (its ``train.yaml``, seed included);
- ``metrics.csv.gz``: its ``metrics.csv``, every iteration (gzip, no timestamp in the header, so
  the same metrics give the same bytes);
- ``best/``: the policy-only export of its validation-chosen checkpoint (``training.export``:
  weights, normalizer, resolved configs, sealed meta.json; no optimizer, RNG or env state).

The bundle is made where the run trained (a Ray worker, maybe on another machine) and written where
the sweep was launched, as bytes: the reports need no file system shared with the workers.
"""

from __future__ import annotations

import gzip
import json
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from training.arms import REPO, RunSpec

VALIDATION_LEVEL = 0.83
"""The validation success whose first crossing each report records (the paper's VAE figure, 83%)."""
REPORT = "report.json"
CONFIG = "config.yaml"
METRICS = "metrics.csv.gz"
CHECKPOINT = "best"


@dataclass(frozen=True)
class RunBundle:
    """One run's committed files, as bytes by path relative to its report folder."""

    spec: RunSpec
    files: dict[str, bytes] = field(default_factory=dict)

    @property
    def report(self) -> dict[str, Any]:
        return json.loads(self.files[REPORT])


def _repo_relative(path: Path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def make_bundle(spec: RunSpec, run_dir: Path, evaluation: dict[str, Any], arm_config: Path) -> RunBundle:
    """The bundle of a trained and evaluated run: ``evaluation`` (its evaluation.json) completed into
    the report, the run's train.yaml, its metrics gzipped, and its ``best/`` exported policy-only."""
    from tog_synergy.models import file_sha256
    from training.config import load_train_config
    from training.export import export_policy
    from training.run_records import first_reaching, read_metrics, run_budget, validation_summary

    run_dir = Path(run_dir)
    cfg = load_train_config(run_dir / "train.yaml")
    rows = read_metrics(run_dir / "metrics.csv")
    report = {k: v for k, v in evaluation.items() if k != "checkpoint"}
    report.update({
        "arm": spec.arm,
        "seed": spec.seed,
        "config": _repo_relative(arm_config),
        "files": {"config": CONFIG, "metrics": METRICS, "checkpoint": CHECKPOINT},
        "budget_env_steps": cfg.total_env_steps,
        **run_budget(run_dir),
        "validation": validation_summary(rows, evaluation.get("training", {}).get("iteration")),
        "validation_first_reaching": {"level": VALIDATION_LEVEL,
                                      **(first_reaching(rows, VALIDATION_LEVEL) or {"env_steps": None})},
        "weights_sha256": file_sha256(run_dir / "best" / "model.safetensors"),
    })
    files = {REPORT: (json.dumps(report, indent=2) + "\n").encode(),
             CONFIG: (run_dir / "train.yaml").read_bytes(),
             METRICS: gzip.compress((run_dir / "metrics.csv").read_bytes(), mtime=0)}
    with tempfile.TemporaryDirectory(prefix="tog-bundle-") as tmp:
        out = export_policy(run_dir / "best", Path(tmp) / CHECKPOINT)
        for path in sorted(out.rglob("*")):
            if path.is_file():
                files[f"{CHECKPOINT}/{path.relative_to(out)}"] = path.read_bytes()
    return RunBundle(spec, files)


def write_bundle(bundle: RunBundle, reports: Path) -> Path:
    """Write ``bundle`` into its report folder under ``reports``, replacing what was there whole."""
    out = bundle.spec.report_dir(reports)
    tmp = out.with_name(f".tmp-{out.name}")
    if tmp.exists():
        shutil.rmtree(tmp)
    for rel, data in bundle.files.items():
        path = tmp / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out


def read_report(spec: RunSpec, reports: Path) -> dict[str, Any] | None:
    """The committed report of ``spec``, or None when it has none."""
    path = spec.report_dir(reports) / REPORT
    return json.loads(path.read_text()) if path.is_file() else None


def read_run_metrics(spec: RunSpec, reports: Path) -> list[dict[str, str]]:
    """The committed metrics rows of ``spec`` ([] without them)."""
    from training.run_records import read_metrics

    return read_metrics(spec.report_dir(reports) / METRICS)
