"""``docs/results.md``: the paper's three tables by PPO alone, across seeds, from the committed run reports.

``render`` is a pure function of the reports under ``docs/results/arms/<arm>/s<seed>/`` (and the
arms' configs, for the budget): the same reports give the same text, which a test checks against
the committed file. ``write`` also draws the learning curves. A row whose arm has no report says
"not run"; nothing is filled in for it.

Each table row: the paper's success, then ours over the finished seeds (``training.aggregate``:
mean and IQM with stratified-bootstrap 95% intervals, for success and task success), each seed's
own figures with Wilson intervals, and the env steps at which each seed's validation success first
reached 83%. After each table, the paper's claims on it, each with a verdict from the intervals of
the means (agrees / disagrees / cannot tell) and rliable's probability of improvement.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from training.aggregate import (
    BOOTSTRAP_REPS,
    CANNOT_TELL,
    ArmStats,
    Estimate,
    arm_stats,
    probability_of_improvement,
    verdict,
)
from training.arms import ARMS, ARMS_DIR, RunSpec
from training.run_bundle import VALIDATION_LEVEL, read_report, read_run_metrics

DOC = "results.md"
IMITATION_DOC = "results_imitation.md"
DISCUSSION_DOC = "results_discussion.md"
METRIC_NAMES = {"task_success_rate": "task success", "success_rate": "success"}


@dataclass(frozen=True)
class Row:
    """A row of a table: a setting, the arm that runs it, the paper's success for it."""

    label: str
    arm: str
    paper_success: float
    paper_note: str = ""


@dataclass(frozen=True)
class Table:
    """One of the paper's tables."""

    key: str
    title: str
    rows: tuple[Row, ...]


@dataclass(frozen=True)
class Claim:
    """A claim the paper draws from a table: ``better`` beats ``worse`` on each of ``metrics``."""

    table: str
    better: str
    worse: str
    text: str
    metrics: tuple[str, ...] = ("task_success_rate", "success_rate")


TABLES: tuple[Table, ...] = (
    Table("action_space", "Action space (latent dim 2 for the synergies)", (
        Row("joint (16 finger joints)", "joint", 0.66),
        Row("PCA synergy", "pca_d2", 0.71),
        Row("VAE synergy", "vae_d2", 0.83),
    )),
    Table("latent_dims", "VAE latent dimension", (
        Row("1", "vae_d1", 0.59),
        Row("2", "vae_d2", 0.83),
        Row("3", "vae_d3", 0.68),
        Row("4", "vae_d4", 0.84),
        Row("5", "vae_d5", 0.81),
    )),
    Table("object_category", "Object-category observation (VAE, latent dim 2)", (
        Row("with the object category", "vae_d2", 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without it (object z from its own resting height)", "vae_d2_no_category", 0.82,
            "both intents end near the handoff target"),
    )),
)

CLAIMS: tuple[Claim, ...] = (
    Claim("action_space", "vae_d2", "pca_d2", "VAE synergy > PCA synergy (83% vs 71%)"),
    Claim("action_space", "pca_d2", "joint", "PCA synergy > joints (71% vs 66%)"),
    Claim("latent_dims", "vae_d2", "vae_d1", "latent dim 2 > 1 (83% vs 59%)"),
    Claim("latent_dims", "vae_d2", "vae_d3", "latent dim 2 > 3 (83% vs 68%)"),
    Claim("object_category", "vae_d2", "vae_d2_no_category",
          "the category carries the intent: with it > without it by task success (success alike, "
          "83% vs 82%, but without it both intents end near the handoff target)", ("task_success_rate",)),
)


def load_reports(reports: Path, registry: Mapping[str, Sequence[int]] = ARMS) -> dict[str, dict[int, dict]]:
    """Arm -> seed -> committed report, for the seeds ``registry`` plans (arms without any: absent)."""
    out: dict[str, dict[int, dict]] = {}
    for arm, seeds in registry.items():
        found = {s: r for s in seeds if (r := read_report(RunSpec(arm, s), reports)) is not None}
        if found:
            out[arm] = found
    return out


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def _est(e: Estimate) -> str:
    return f"{100 * e.point:.1f}% [{100 * e.low:.1f}, {100 * e.high:.1f}]"


def _millions(steps: int | None) -> str:
    return "n/a" if steps is None else f"{steps / 1e6:.2f} M"


def _run_command(arm: str, seeds: Sequence[int] | None = None) -> str:
    return f"`make experiments ARMS={arm}" + (f" SEEDS=\"{' '.join(map(str, seeds))}\"" if seeds else "") + "`"


def _row(row: Row, stats: ArmStats | None, planned: Sequence[int]) -> str:
    paper = f"{100 * row.paper_success:.0f}%" + (f" ({row.paper_note})" if row.paper_note else "")
    if stats is None:
        return f"| {row.label} | {paper} | 0 of {len(planned)} | not run: {_run_command(row.arm)} |  |  |  |  |  |"
    have = [s.seed for s in stats.seeds]
    missing = [s for s in planned if s not in have]
    runs = f"{len(have)} of {len(planned)}" + (f" (not run: {', '.join(f's{s}' for s in missing)})" if missing else "")
    seeds = "<br>".join(
        f"s{s.seed}: {_pct(s.success_rate)} [{100 * s.success_rate_ci95[0]:.1f}, {100 * s.success_rate_ci95[1]:.1f}]"
        f" / {_pct(s.task_success_rate)} [{100 * s.task_success_rate_ci95[0]:.1f}, {100 * s.task_success_rate_ci95[1]:.1f}]"
        for s in stats.seeds)
    steps = "<br>".join(f"s{s.seed}: " + (_millions(s.env_steps_to_level) if s.env_steps_to_level is not None
                                          else f"not reached in {_millions(s.run_env_steps)}") for s in stats.seeds)
    cells = [_est(stats.mean["success_rate"]), _est(stats.iqm["success_rate"]),
             _est(stats.mean["task_success_rate"]), _est(stats.iqm["task_success_rate"]), seeds, steps]
    return f"| {row.label} | {paper} | {runs} | " + " | ".join(cells) + " |"


def _claim_cells(claim: Claim, metric: str, stats: Mapping[str, ArmStats],
                 reports: Mapping[str, Mapping[int, dict]]) -> list[str]:
    if metric not in claim.metrics:
        return ["(no claim)", "", ""]
    a, b = stats.get(claim.better), stats.get(claim.worse)
    if a is None or b is None:
        absent = [arm for arm, s in ((claim.better, a), (claim.worse, b)) if s is None]
        return [f"not run: {', '.join(f'`{x}`' for x in absent)}", CANNOT_TELL, ""]
    ours = f"{_est(a.mean[metric])} vs {_est(b.mean[metric])}"
    few = [arm for arm, s in ((claim.better, a), (claim.worse, b)) if len(s.seeds) < 2]
    if few:
        told = f"{CANNOT_TELL} (fewer than 2 seeds: {', '.join(f'`{x}`' for x in few)})"
    else:
        told = verdict(a.mean[metric], b.mean[metric])
        told += " (intervals overlap)" if told == CANNOT_TELL else ""
    poi = probability_of_improvement(list(reports[claim.better].values()), list(reports[claim.worse].values()), metric)
    return [ours, f"**{told}**", f"{poi.point:.2f} [{poi.low:.2f}, {poi.high:.2f}]"]


def _budget_text(registry: Mapping[str, Sequence[int]], arms_dir: Path) -> str:
    from training.arms import arm_config_path
    from training.config import load_train_config

    budgets = {arm: load_train_config(arm_config_path(arm, arms_dir)).total_env_steps for arm in registry}
    if len(set(budgets.values())) == 1:
        return f"{next(iter(budgets.values())):,} env steps for every run"
    return "per arm: " + ", ".join(f"`{a}` {b:,}" for a, b in budgets.items())


def figure_name(table: Table) -> str:
    """The learning-curve figure of ``table``, relative to docs/."""
    return f"results/figures/sweep_{table.key}.png"


def render(docs: Path, registry: Mapping[str, Sequence[int]] = ARMS, arms_dir: Path = ARMS_DIR,
           figures: Sequence[str] = ()) -> str:
    """The text of docs/results.md from the reports under ``docs/results/arms`` (``figures``: the
    learning-curve figures that exist, by ``figure_name``)."""
    reports = load_reports(docs / "results" / "arms", registry)
    stats = {arm: arm_stats(arm, runs) for arm, runs in reports.items()}
    runs_total = sum(len(s) for s in registry.values())
    reported = sum(len(r) for r in reports.values())
    lines = [
        "# Results: the paper's three tables by PPO alone, across seeds",
        "",
        "Generated by `make experiments` (`python -m training.experiments`) from the committed run reports in",
        "`docs/results/arms/<arm>/s<seed>/`; do not edit by hand. "
        f"{reported} of {runs_total} planned runs are reported; a row without any says \"not run\".",
        "",
        "**The human-grasp data behind the synergies and the grasp targets is synthetic**: our seeded",
        "generator writing the ContactPose layout (`docs/synergy/README.md`). No number here is a ContactPose",
        "result.",
        "",
        "**Method.** Every arm is PPO without demonstrations on the paper's policy recipe",
        "(`training/configs/paper_policy.yaml`: the paper's observation without the grasp point, objects at",
        "rest, robust randomization with a camera-grade object pose), one committed config per arm in",
        "`training/configs/arms/`, each seed its own run (seeds in `training/arms.py`). Budget: "
        f"{_budget_text(registry, arms_dir)}",
        "(the recipe's stage schedule scaled to it). Each run's checkpoint is its best on validation seeds",
        "during training, evaluated on evaluation seeds (6000 trials, 1000 per object x intent, deterministic",
        "actions). Per seed: success (lifted) and task success (lifted, and closer to the commanded intent's",
        "target: what the paper counts as a success) with 95% Wilson intervals. Across seeds, with rliable:",
        "the mean and the interquartile mean (IQM) over the seeds x the 6 object-intent cells, each with a 95%",
        f"stratified-bootstrap interval ({BOOTSTRAP_REPS} resamples of the runs within each cell). With 2 or",
        "3 seeds these intervals measure the seeds we have, no more. A claim's verdict compares the intervals",
        "of the two means: **agrees** when the paper's better arm lies wholly above, **disagrees** when wholly",
        "below, **cannot tell** when they overlap. P(improvement): rliable's probability that a run of the",
        "first arm beats a run of the second on a cell, with its 95% bootstrap interval. The paper evaluated",
        "5000 trials of its best policy per method after about a billion GPU env steps.",
        "",
        f"The imitation recipe's tables (and the earlier one-seed PPO arms that observe the grasp point) are in "
        f"[{IMITATION_DOC}]({IMITATION_DOC}); the discussion of where ours and the paper's differ is in "
        f"[{DISCUSSION_DOC}]({DISCUSSION_DOC}).",
        "",
    ]
    header = ("| setting | paper success | seeds | success: mean [95% CI] | success: IQM [95% CI] | "
              "task success: mean [95% CI] | task success: IQM [95% CI] | per seed: success / task success "
              "[95% Wilson] | validation success first >= "
              f"{100 * VALIDATION_LEVEL:.0f}%, per seed |")
    for table in TABLES:
        lines += [f"## {table.title}", "", header, "|" + "---|" * 9]
        lines += [_row(row, stats.get(row.arm), registry.get(row.arm, ())) for row in table.rows]
        lines += ["", "The paper's claims on this table:", "",
                  "| the paper's claim | by task success, ours (means) | verdict | P(improvement) | "
                  "by success, ours (means) | verdict | P(improvement) |", "|" + "---|" * 7]
        for claim in (c for c in CLAIMS if c.table == table.key):
            cells = (_claim_cells(claim, "task_success_rate", stats, reports)
                     + _claim_cells(claim, "success_rate", stats, reports))
            lines.append(f"| {claim.text} | " + " | ".join(cells) + " |")
        lines.append("")
        if figure_name(table) in figures:
            lines += [f"![learning curves: {table.title}]({figure_name(table)})", "",
                      "Validation success and task success against env steps: one thin line per seed, the band "
                      "from the lowest to the highest seed, the thick line their mean; dashed: "
                      f"{100 * VALIDATION_LEVEL:.0f}%.", ""]
    lines += _runs_section(registry, reports)
    return "\n".join(lines)


def _runs_section(registry: Mapping[str, Sequence[int]], reports: Mapping[str, Mapping[int, dict]]) -> list[str]:
    lines = ["## The runs", "",
             "| run | report | env steps | training wall time | demonstrations | code (commit per start or resume) |",
             "|" + "---|" * 6]
    wall = 0.0
    for arm, seeds in registry.items():
        for seed in seeds:
            r = reports.get(arm, {}).get(seed)
            if r is None:
                lines.append(f"| `{arm}/s{seed}` | not run: {_run_command(arm, [seed])} |  |  |  |  |")
                continue
            wall += r.get("run_wall_time_s") or 0.0
            commits = ", ".join(dict.fromkeys(f"{s.get('commit', 'unknown')[:10]}{' (dirty)' if s.get('dirty') else ''}"
                                              for s in r.get("training_segments", [])))
            lines.append(f"| `{arm}/s{seed}` | [report](results/arms/{arm}/s{seed}/report.json) | "
                         f"{r.get('run_env_steps', 0):,} | {(r.get('run_wall_time_s') or 0) / 3600:.2f} h | "
                         f"{r.get('demonstrations', 'n/a')} | {commits or 'n/a'} |")
    lines += ["", f"Training compute of the reported runs: {wall / 3600:.2f} h of training wall time.", ""]
    return lines


def write(docs: Path, registry: Mapping[str, Sequence[int]] = ARMS, arms_dir: Path = ARMS_DIR) -> Path:
    """Draw the learning curves and write ``docs/results.md``; returns its path."""
    from training.learning_curves import plot_curves

    arms = docs / "results" / "arms"
    figures = []
    for table in TABLES:
        rows = {row.label: {s: m for s in registry.get(row.arm, ())
                            if (m := read_run_metrics(RunSpec(row.arm, s), arms))}
                for row in table.rows}
        if plot_curves({k: v for k, v in rows.items() if v}, docs / figure_name(table), table.title, VALIDATION_LEVEL):
            figures.append(figure_name(table))
    path = docs / DOC
    path.write_text(render(docs, registry, arms_dir, figures))
    return path


def existing_figures(docs: Path) -> list[str]:
    """The learning-curve figures present under ``docs`` (for ``render`` without redrawing them)."""
    return [figure_name(t) for t in TABLES if (docs / figure_name(t)).is_file()]

