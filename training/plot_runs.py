"""Learning curves of several runs side by side, from their metrics.csv (a PNG for docs/training.md).

    python -m training.plot_runs --runs runs/experiments/ppo_vae_d2 runs/experiments/ppo1_curriculum \
        --labels "PPO, robust randomization" "PPO, nominal probe" --out docs/training/ppo_from_scratch.png

Panels against env steps: validation success (deterministic, nominal start), the share of training
the grasp reward per step, the training episodes that lifted (stochastic), the mean object-height
reward per step, explained variance and the mean policy std. A column a run lacks is left out.

A run trained in warm-started parts is one curve: ``--runs a+b+c`` joins the parts' metrics in
order, each part's rows kept up to the first env step of the next (a part that ran past the
checkpoint the next one started from loses those rows).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

PANELS = (
    ("val_success_rate", "validation success (nominal start)"),
    ("term_grasp", "grasp reward per step (its weight = grasping every step)"),
    ("lifted_rate", "training episodes lifted (rolling window)"),
    ("term_object_height", "object-height reward per step"),
    ("explained_variance", "explained variance"),
    ("action_std", "mean policy std"),
)
TITLES = dict(PANELS) | {
    "val_task_success_rate": "validation task success (lifted by the intent's part)",
    "val_intent_accuracy": "validation intent accuracy",
    "success_rate": "training episodes successful (rolling window)",
    "grasped_rate": "training episodes grasped (rolling window)",
}
"""Titles of the columns ``--panels`` may name (any other metrics.csv column is titled by its name)."""


def read_metrics(path: Path) -> dict[str, np.ndarray]:
    """Columns of a metrics.csv as float arrays (empty cells -> NaN)."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no rows")
    keys = rows[0].keys()
    return {k: np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows]) for k in keys}


def read_joined(spec: str | Path) -> dict[str, np.ndarray]:
    """``read_metrics`` of one run directory, or of ``a+b+...`` parts joined (see the module docstring)."""
    parts = [read_metrics(Path(p) / "metrics.csv") for p in str(spec).split("+")]
    kept = []
    for k, cols in enumerate(parts):
        if k + 1 < len(parts):
            cut = cols["env_steps"] < parts[k + 1]["env_steps"][0]
            cols = {key: v[cut] for key, v in cols.items()}
        kept.append(cols)
    keys = set().union(*kept)
    return {key: np.concatenate([c.get(key, np.full(len(c["env_steps"]), np.nan)) for c in kept]) for key in keys}


def plot(runs: list[Path | str], labels: list[str], out: Path, max_env_steps: float | None = None,
         panels: list[str] | None = None) -> None:
    """Write the figure (see the module docstring); ``max_env_steps``: cut every curve there (an equal
    budget); ``panels``: the metrics.csv columns to draw, in order (default: PANELS)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = [read_joined(run) for run in runs]
    if panels is not None:
        have = set().union(*data)
        absent = [k for k in panels if k not in have]
        if absent:
            raise ValueError(f"no run has the column(s) {', '.join(absent)}; the runs have: {', '.join(sorted(have))}")
    chosen = PANELS if panels is None else tuple((k, TITLES.get(k, k)) for k in panels)
    ncols = min(3, len(chosen))
    nrows = -(-len(chosen) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(13 * ncols / 3, 3.25 * nrows), squeeze=False)
    for cols, label in zip(data, labels):
        if max_env_steps is not None:
            cols = {k: v[cols["env_steps"] <= max_env_steps] for k, v in cols.items()}
        steps = cols["env_steps"] / 1e6
        for ax, (key, title) in zip(axes.flat, chosen):
            y = cols.get(key)
            if y is None or np.all(np.isnan(y)):
                continue
            ok = ~np.isnan(y)
            ax.plot(steps[ok], y[ok], "o-" if key.startswith("val_") else "-", label=label, ms=3)
            ax.set_title(title, fontsize=9)
    for ax in axes.flat:
        ax.set_xlabel("M env steps", fontsize=8)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", nargs="+", required=True,
                        help="run directories (each with metrics.csv); a+b+c joins a run's warm-started parts")
    parser.add_argument("--labels", nargs="*", default=None, help="one legend label per run (default: names)")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--max-env-steps", type=float, default=None, help="cut every curve at this many env steps")
    parser.add_argument("--panels", nargs="+", default=None,
                        help=f"metrics.csv columns to draw (default: {' '.join(k for k, _ in PANELS)})")
    args = parser.parse_args(argv)
    runs = list(args.runs)
    labels = args.labels or [Path(r.split("+")[0]).name for r in runs]
    if len(labels) != len(runs):
        parser.error(f"{len(labels)} labels for {len(runs)} runs")
    missing = [p for r in runs for p in r.split("+") if not (Path(p) / "metrics.csv").is_file()]
    if missing:
        parser.error(f"no metrics.csv in {', '.join(missing)}")
    try:
        plot(runs, labels, Path(args.out), args.max_env_steps, args.panels)
    except ValueError as exc:  # a --panels column no run has: said before anything is drawn
        parser.error(str(exc))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
