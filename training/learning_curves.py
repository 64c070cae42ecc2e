"""Learning curves of the sweep's arms: one line per seed and the across-seed band.

Each run's validation success (deterministic actions on validation seeds, every
``validation_every`` iterations) against env steps, from its committed ``metrics.csv.gz``. Per
arm, the seeds are interpolated onto the env steps all of them cover; the band spans the lowest to
the highest seed there, the thick line is their mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from training.run_records import float_or_none

PANELS = (("val_success_rate", "validation success"), ("val_task_success_rate", "validation task success"))


@dataclass(frozen=True)
class SeedBand:
    """Seeds interpolated onto a common env-step grid: per-seed values, their mean, low and high."""

    env_steps: np.ndarray
    per_seed: np.ndarray
    """seeds x grid points."""
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


def curve(rows: list[dict], column: str) -> tuple[np.ndarray, np.ndarray]:
    """(env steps, values) of the metrics rows where ``column`` has a value."""
    pairs = [(float(r["env_steps"]), float_or_none(r.get(column))) for r in rows]
    pairs = [(x, y) for x, y in pairs if y is not None]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def seed_band(curves: list[tuple[np.ndarray, np.ndarray]], points: int = 200) -> SeedBand | None:
    """The band of ``curves`` over the env steps every one covers; None when none has two points."""
    curves = [c for c in curves if len(c[0]) >= 2]
    if not curves:
        return None
    start, stop = max(c[0][0] for c in curves), min(c[0][-1] for c in curves)
    grid = np.linspace(start, stop, points) if stop > start else np.array([start])
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    return SeedBand(grid, ys, ys.mean(0), ys.min(0), ys.max(0))


def plot_curves(rows_by_label: dict[str, dict[int, list[dict]]], path: Path, title: str, level: float) -> bool:
    """Draw each label's seeds (thin lines), band and mean into ``path`` (PNG); False when no label
    has a curve (nothing is written)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PANELS), figsize=(11, 3.8))
    drawn = False
    for k, (label, seeds) in enumerate(rows_by_label.items()):
        color = f"C{k}"
        for ax, (column, _) in zip(axes, PANELS):
            curves = [curve(rows, column) for rows in seeds.values()]
            for x, y in curves:
                if len(x):
                    ax.plot(x / 1e6, y, color=color, lw=0.7, alpha=0.6)
            band = seed_band(curves)
            if band is None:
                continue
            ax.fill_between(band.env_steps / 1e6, band.low, band.high, color=color, alpha=0.18, lw=0)
            ax.plot(band.env_steps / 1e6, band.mean, color=color, lw=2.0,
                    label=f"{label} ({len(seeds)} seed{'s' * (len(seeds) != 1)})")
            drawn = True
    if not drawn:
        plt.close(fig)
        return False
    for ax, (_, name) in zip(axes, PANELS):
        ax.axhline(level, color="0.4", lw=0.8, ls="--")
        ax.set_xlabel("M env steps")
        ax.set_ylabel(name)
        ax.set_ylim(0, 1.02)
    axes[-1].legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
