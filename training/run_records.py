"""What a run directory records, read back for reports: its metrics rows, its validations, the env
steps at which validation first reached a level, and its budget (env steps, wall time, the code
that trained it). Plain functions of the files ``training.ppo.Trainer`` writes."""

from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path
from typing import Any

import numpy as np


def float_or_none(x: Any) -> float | None:
    """``x`` as a float; None for an empty cell, a non-number or NaN."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return None if np.isnan(v) else v


def read_metrics(path: Path) -> list[dict[str, str]]:
    """The rows of a ``metrics.csv`` or of its gzip copy ``metrics.csv.gz``; [] when it is absent."""
    path = Path(path)
    if not path.is_file():
        return []
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    return list(csv.DictReader(io.StringIO(text)))


def validation_summary(rows: list[dict], chosen_iteration: int | None) -> dict[str, Any] | None:
    """First, best, chosen and last validation of a run's metrics rows; None without any."""
    val = [(int(r["iteration"]), float_or_none(r.get("val_success_rate")), float_or_none(r.get("val_task_success_rate")))
           for r in rows if "iteration" in r and float_or_none(r.get("val_success_rate")) is not None]
    if not val:
        return None
    chosen = [v for it, v, _ in val if it == chosen_iteration]
    tasks = [t for _, _, t in val if t is not None]
    return {"first_iteration": val[0][0], "first_success_rate": val[0][1],
            "best_success_rate": max(v for _, v, _ in val),
            "chosen_success_rate": chosen[0] if chosen else None,
            "last_iteration": val[-1][0], "last_success_rate": val[-1][1],
            "first_task_success_rate": val[0][2], "last_task_success_rate": val[-1][2],
            "best_task_success_rate": max(tasks) if tasks else None}


def first_reaching(rows: list[dict], threshold: float, column: str = "val_success_rate") -> dict[str, Any] | None:
    """The first row whose ``column`` is at least ``threshold``: ``{"iteration", "env_steps",
    "wall_time_s"}``, or None when no row reaches it."""
    for r in rows:
        v = float_or_none(r.get(column))
        if v is not None and v >= threshold:
            return {"iteration": int(r["iteration"]), "env_steps": int(float(r["env_steps"])),
                    "wall_time_s": round(float(r["wall_time_s"]), 1)}
    return None


def run_budget(run_dir: Path) -> dict[str, Any]:
    """What a run used: ``demonstrations`` (scripted demonstration episodes before DAgger; 0 for PPO
    alone), the env steps and training wall time of the whole run (the last ``metrics.csv`` row),
    and the code that trained it (``training_segments``: commit per start or resume)."""
    from training.config import load_train_config
    from training.run_dir import read_segments

    out: dict[str, Any] = {}
    if (run_dir / "train.yaml").is_file():
        cfg = load_train_config(run_dir / "train.yaml")
        out["demonstrations"] = 0 if cfg.demos.source == "none" else cfg.demos.episodes
    rows = read_metrics(run_dir / "metrics.csv")
    if rows:
        out["run_env_steps"] = int(float(rows[-1]["env_steps"]))
        out["run_wall_time_s"] = round(float(rows[-1]["wall_time_s"]), 1)
    segments = read_segments(run_dir)
    if segments:
        out["training_segments"] = segments
    return out
