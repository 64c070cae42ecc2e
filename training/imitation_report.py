"""The imitation experiments' report: the arms' tables beside the paper's, written to
docs/results_imitation.md from the reports on disk (``training.experiments_imitation`` trains and
evaluates the arms; this module only reads their reports and writes the document).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ARMS_DIR = REPO / "training" / "configs" / "experiments"
RUNS_DIR = REPO / "runs" / "experiments"
DOCS_DIR = REPO / "docs"
RUN_COMMAND = "python -m training.experiments_imitation"
DOC = "results_imitation.md"
DISCUSSION = DOCS_DIR / "results_discussion.md"  # hand-written: where our order agrees with the paper's, and why
SHIPPED_CONFIG = REPO / "training" / "configs" / "imitation.yaml"
IMITATION_POLICY = REPO / "ros2_ws" / "src" / "tog_policy" / "tog_policy" / "policies" / "imitation"
"""The policy of the imitation recipe (``training/configs/imitation.yaml``: BC, DAgger, PPO fine-tuning),
the shipped policy before the PPO-only ``ppo_vae_d2`` (docs/training.md). The
``vae_d2_s0`` arm is its config and seed: the reproduction check compares the two."""


@dataclass(frozen=True)
class Row:
    """One row of a results table: a method, the arms (seeds) behind it, the paper's success."""

    label: str
    arms: tuple[str, ...]
    paper_success: float
    paper_note: str = ""


TABLES: dict[str, tuple[str, tuple[Row, ...]]] = {
    "action_space": ("Action space (latent dim 2 for the synergies)", (
        Row("joint (16 finger joints)", ("joint_s0", "joint_s1"), 0.66),
        Row("PCA synergy", ("pca_d2_s0", "pca_d2_s1"), 0.71),
        Row("VAE synergy", ("vae_d2_s0", "vae_d2_s1"), 0.83),
    )),
    "action_space_rl": ("Action space, PPO without demonstrations, one seed, the grasp point observed (the "
                        "sweep's tables in results.md supersede it)", (
        Row("joint (16 finger joints)", ("ppo_joint",), 0.66),
        Row("PCA synergy", ("ppo_pca_d2",), 0.71),
        Row("VAE synergy", ("ppo_vae_d2",), 0.83),
    )),
    "object_category_rl": ("Object-category observation, PPO without demonstrations, one seed, the grasp point "
                           "observed (VAE, latent dim 2; without it, the object z is observed from its own "
                           "resting height)", (
        Row("with the object category", ("ppo_vae_d2",), 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without the object category", ("ppo_vae_d2_no_category",), 0.82,
            "both intents end near the handoff target"),
    )),
    "latent_dims": ("VAE latent dimension", (
        Row("1", ("vae_d1",), 0.59),
        Row("2", ("vae_d2_s0", "vae_d2_s1"), 0.83),
        Row("3", ("vae_d3", "vae_d3_s1"), 0.68),
        Row("4", ("vae_d4", "vae_d4_s1"), 0.84),
        Row("5", ("vae_d5",), 0.81),
    )),
    "object_category": ("Object-category observation (VAE, latent dim 2)", (
        Row("with the object category", ("vae_d2_s0", "vae_d2_s1"), 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without the object category", ("vae_d2_no_category",), 0.82,
            "both intents end near the handoff target"),
    )),
    "intent_target": ("Without the target point in the observation, as the paper observes (VAE, latent dim 2)", (
        Row("with the object category", ("vae_d2_no_target",), 0.83,
            "every successful trial ends closer to the commanded intent's target"),
        Row("without the object category", ("vae_d2_no_category_no_target",), 0.82,
            "both intents end near the handoff target"),
    )),
}


def arm_configs(arms_dir: Path = ARMS_DIR) -> dict[str, Path]:
    """Arm name -> config path, every committed arm."""
    return {p.stem: p for p in sorted(arms_dir.glob("*.yaml"))}




# ---------------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------------
def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def _ci(ci: list[float] | None) -> str:
    return "" if not ci else f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def _num(x: float | None, fmt: str = "{:.3f}") -> str:
    return "n/a" if x is None else fmt.format(x)


def _load_reports(docs: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((docs / "results" / "arms").glob("*.json"))}


def _row_cells(row: Row, reports: dict[str, dict]) -> list[str]:
    have = [a for a in row.arms if a in reports]
    if not have:
        return [f"not run: `{RUN_COMMAND} --arms {' '.join(row.arms)}`", "", "", "", "", ""]
    seeds = []
    for a in have:
        r = reports[a]
        seeds.append(f"{a}: {_pct(r['success_rate'])}{_ci(r.get('success_rate_ci95'))}")
    mean = float(np.mean([reports[a]["success_rate"] for a in have]))
    best = max(have, key=lambda a: reports[a]["success_rate"])
    rb = reports[best]
    steps = ", ".join(f"{reports[a]['training'].get('env_steps', 0) / 1e6:.1f} M" for a in have)
    return [
        f"{_pct(rb['success_rate'])}{_ci(rb.get('success_rate_ci95'))} ({best})" + (f"; mean over seeds {_pct(mean)}" if len(have) > 1 else ""),
        "<br>".join(seeds) if len(have) > 1 else "",
        f"{_num(rb.get('intent_accuracy'))}",
        f"{_pct(rb.get('task_success_rate'))}",
        _num(rb.get("posture_distance_to_human")),
        steps,
    ]


ARM_ORDER = ("joint_s0", "joint_s1", "joint_s0_vae_offsets", "pca_d2_s0", "pca_d2_s1", "vae_d1", "vae_d2_s0", "vae_d2_s1",
             "vae_d3", "vae_d3_s1", "vae_d4", "vae_d4_s1", "vae_d5", "vae_d2_no_category", "vae_d2_no_target",
             "vae_d2_no_category_no_target")


def _ordered(reports: dict[str, dict]) -> list[str]:
    known = [a for a in ARM_ORDER if a in reports]
    return known + sorted(a for a in reports if a not in ARM_ORDER)


def ordering(rows: tuple[Row, ...], reports: dict[str, dict], key: str = "success_rate") -> str | None:
    """Our order of a table's rows (best seed's ``key``, success or task success; ">" where the 95%
    intervals are disjoint, "≈" where they overlap) next to the paper's order of the same rows (the
    paper reports success only)."""
    ours = []
    for row in rows:
        have = [a for a in row.arms if a in reports and reports[a].get(key) is not None]
        if have:
            best = max(have, key=lambda a: reports[a][key])
            r = reports[best]
            ci = r.get(f"{key}_ci95") or [r[key], r[key]]
            ours.append((r[key], ci, row))
    if len(ours) < 2:
        return None
    ours.sort(key=lambda t: -t[0])
    text = ours[0][2].label
    group = [0]  # rows joined by "≈" share a group: our data does not order them
    for (_, ci_above, _), (_, ci_below, row) in zip(ours, ours[1:]):
        apart = ci_below[1] < ci_above[0]
        text += (" > " if apart else " ≈ ") + row.label
        group.append(group[-1] + apart)
    paper = sorted((t[2] for t in ours), key=lambda row: -row.paper_success)
    same = [t[2].label for t in ours] == [row.label for row in paper]
    conflict = any(group[i] < group[j] and ours[i][2].paper_success < ours[j][2].paper_success
                   for i in range(len(ours)) for j in range(len(ours)))
    what = "task success (lifted and at the commanded intent's target)" if key == "task_success_rate" else "success"
    seeds = " (best seed per row)" if any(sum(a in reports for a in t[2].arms) > 1 for t in ours) else ""
    return (f"Order by {what}, ours{seeds}: {text}. The paper's (success), same rows: "
            + " > ".join(f"{row.label} ({100 * row.paper_success:.0f}%)" for row in paper)
            + (". Same order." if same else
               ". Consistent with it within the 95% intervals (rows joined by ≈ are not told apart)." if not conflict
               else f". The order differs (why: [{DISCUSSION.name}]({DISCUSSION.name}))."))


def _cells_table(reports: dict[str, dict]) -> list[str]:
    """Success per object x intent, then task success (lifted by the commanded intent's part) per cell."""
    arms = _ordered(reports)
    if not arms:
        return []
    cells = list(next(iter(reports.values())).get("cells", {}))
    lines = []
    for key, title in (("success_rate", "Success per object and intent"),
                       ("task_success_rate", "Task success per object and intent (lifted, and closer to the "
                                             "commanded intent's target)")):
        lines += [f"## {title}", "", "| arm | all | " + " | ".join(cells) + " |", "|" + "---|" * (len(cells) + 2)]
        for a in arms:
            c = reports[a].get("cells", {})
            lines.append(f"| {a} | {_pct(reports[a].get(key))} | "
                         + " | ".join(_pct(c.get(k, {}).get(key)) for k in cells) + " |")
        lines.append("")
    return lines


def _imitation_table(reports: dict[str, dict]) -> list[str]:
    from training.config import load_train_config

    arms = [a for a in _ordered(reports) if "imitation" in reports[a]
            or ("validation" in reports[a] and reports[a].get("demonstrations") != 0)]  # PPO-only arms: no imitation
    if not arms:
        return []
    shipped = load_train_config(SHIPPED_CONFIG)  # the settings every arm inherits
    every, trials, warmup = shipped.validation_every, shipped.validation_trials, shipped.demos.critic_warmup_iterations
    lines = ["## Where each arm's success comes from: imitation, then PPO fine-tuning", "",
             "The scripted demonstrator acts in the arm's own action space, so its success roughly bounds "
             f"what cloning it gives. Validation: deterministic actions on {trials} validation-seed trials "
             f"(`validation_trials`) every {every} iterations (`validation_every`). With the shipped "
             f"settings the first check (iteration {every}) falls inside the critic warm-up ({warmup} "
             "iterations, actor frozen), so it measures the cloned policy before PPO; the chosen checkpoint "
             "is the best check (task success first). The task-success column shows what PPO did to the "
             "policy over the whole budget: the first check (before PPO), the best, and the last check (the "
             f"end of training); each check is {trials} trials, so differences under about "
             f"{1.96 * (0.5 / trials) ** 0.5:.2f} (the 95% margin of a difference of two such rates near 50%) "
             "can be noise.", "",
             "| arm | demonstrator: success while collecting | demonstrator: task success, fresh seeds | "
             "cloned policy: success in the last DAgger round (cells drawn by failure rate) | "
             "first validation: success | best validation: success | "
             "validation task success: first → best → last | "
             "evaluation of the chosen checkpoint: success | chosen at iteration |",
             "|" + "---|" * 9]
    for a in arms:
        r = reports[a]
        im, va = r.get("imitation", {}), r.get("validation", {})
        lines.append(f"| {a} | {_pct(im.get('demonstrator_success_rate'))} | "
                     f"{_pct(r.get('demonstrator_check', {}).get('task_success'))} | "
                     f"{_pct(im.get('last_dagger_learner_success'))} | "
                     f"{_pct(va.get('first_success_rate'))} (it {va.get('first_iteration', 'n/a')}) | "
                     f"{_pct(va.get('best_success_rate'))} | "
                     f"{_pct(va.get('first_task_success_rate'))} → {_pct(va.get('best_task_success_rate'))} → "
                     f"{_pct(va.get('last_task_success_rate'))} (it {va.get('last_iteration', 'n/a')}) | "
                     f"{_pct(r['success_rate'])} | "
                     f"{r.get('training', {}).get('iteration', 'n/a')} |")
    checked = [a for a in arms if "demonstrator_check" in reports[a]]
    if checked:
        cells = list(reports[checked[0]]["demonstrator_check"]["cells"])
        n = reports[checked[0]]["demonstrator_check"]["seeds_per_cell"]
        lines += ["", f"The scripted demonstrator per cell (task success: lifted, and closer to the commanded "
                  f"intent's target; {n} fresh seeds per cell, `python -m training.sweep_scripted --config "
                  "<arm config> --check N`):", "",
                  "| arm | all | " + " | ".join(cells) + " |", "|" + "---|" * (len(cells) + 2)]
        for a in checked:
            d = reports[a]["demonstrator_check"]
            lines.append(f"| {a} | {_pct(d['task_success'])} | " + " | ".join(_pct(d["cells"].get(c)) for c in cells) + " |")
    return lines + [""]


def _reproduction(reports: dict[str, dict], shipped: dict, shipped_dir: Path) -> str:
    """Does the ``vae_d2_s0`` arm (the imitation config, same seed) reproduce the imitation policy?"""
    arm = reports.get("vae_d2_s0")
    if arm is None:
        return (f"The `vae_d2_s0` arm has not run yet (`{RUN_COMMAND} --arms vae_d2_s0`), so whether "
                "training reproduces the imitation policy is not checked.")
    same_eval = arm.get("trials") == shipped.get("trials") and arm.get("seed") == shipped.get("seed")
    cells = {k: v.get("success_rate") for k, v in arm.get("cells", {}).items()}
    shipped_cells = {k: v.get("success_rate") for k, v in shipped.get("cells", {}).items()}
    weights = shipped_dir / "model.safetensors"
    sha = arm.get("weights_sha256")
    if sha and weights.is_file():
        from tog_synergy.models import file_sha256

        same_weights = sha == file_sha256(weights)
        weights_text = ("its chosen checkpoint's weights are byte-identical to the imitation policy's (sha256)"
                        if same_weights else "its chosen checkpoint's weights differ from the imitation policy's")
    else:
        weights_text = "its weights were not hashed"
    if same_eval and cells == shipped_cells:
        verdict = ("The `vae_d2_s0` arm reproduces the imitation policy: the same success in every cell of the "
                   f"same {arm.get('trials')} trials")
    else:
        verdict = (f"The `vae_d2_s0` arm does not reproduce the imitation policy exactly: success "
                   f"{_pct(arm['success_rate'])} against {_pct(shipped['success_rate'])}")
    return f"{verdict}, and {weights_text}."


def plot_curves(docs: Path, table: str) -> str | None:
    """Training return and success per row of ``table``: mean over seeds, shaded min..max."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.5))
    drawn = False
    for row in TABLES[table][1]:
        curves = []
        for arm in row.arms:
            path = docs / "results" / "curves" / f"{arm}.csv"
            if not path.is_file():
                continue
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if r["episode_return"] not in ("", "nan")]
            if rows:
                curves.append(np.array([[float(r["env_steps"]), float(r["episode_return"]),
                                         float(r["success_rate"]) if r["success_rate"] not in ("", "nan") else 0.0]
                                        for r in rows]))
        if not curves:
            continue
        grid = np.linspace(max(c[0, 0] for c in curves), min(c[-1, 0] for c in curves), 200)
        for ax, col in ((ax1, 1), (ax2, 2)):
            ys = np.stack([np.interp(grid, c[:, 0], c[:, col]) for c in curves])
            line = ax.plot(grid / 1e6, ys.mean(0), label=f"{row.label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
            if len(curves) > 1:
                ax.fill_between(grid / 1e6, ys.min(0), ys.max(0), color=line[0].get_color(), alpha=0.2)
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax1.set_xlabel("M env steps")
    ax1.set_ylabel("episode return (training)")
    ax2.set_xlabel("M env steps")
    ax2.set_ylabel("success rate (training, stochastic)")
    ax2.set_ylim(0, 1)
    ax2.legend(fontsize=7)
    fig.suptitle(TABLES[table][0])
    fig.tight_layout()
    name = f"figures/curves_{table}.png"
    fig.savefig(docs / "results" / name, dpi=100)
    plt.close(fig)
    return name


def write_results(docs: Path = DOCS_DIR, arms: dict[str, Path] | None = None) -> Path:
    """Regenerate ``docs/results_imitation.md`` from the reports under ``docs/results/``; returns its path."""
    arms = arm_configs() if arms is None else arms
    reports = _load_reports(docs)
    (docs / "results" / "figures").mkdir(parents=True, exist_ok=True)
    lines = _intro_lines() + _table_lines(docs, reports) + _closing_lines(docs, reports, arms)
    path = docs / DOC
    path.write_text("\n".join(lines))
    return path


def _intro_lines() -> list[str]:
    """The document's head: what generated it, the synthetic data, the method."""
    return [
        "# Results of the imitation recipe: the paper's experiments with demonstrations, and the earlier one-seed PPO arms",
        "",
        f"Generated by `make experiments` (from the committed reports) and by `{RUN_COMMAND}` (which also",
        "trains and evaluates these arms); do not edit by hand. The paper's tables by PPO alone, its method,",
        "with seeds and across-seed intervals, are in [results.md](results.md).",
        "",
        "**The human-grasp data behind the synergies and the grasp targets is synthetic**: our seeded",
        "generator writing the ContactPose layout (`docs/synergy/README.md`), because ContactPose cannot",
        "be downloaded on the machines this was built on. No number here is a ContactPose result. To",
        "rerun everything on the real data: download ContactPose, set `data_source: contactpose` and",
        "`contactpose_root:` in `ros2_ws/src/tog_synergy/tog_synergy/config/pipeline.yaml`, run",
        "`make synergy` (new synergy artifacts and targets), then `make train` and `make experiments`",
        "(the checkpoints' fingerprints include the synergy sha256, so old ones are refused).",
        "",
        "Method: every arm is a committed config in `training/configs/experiments/`, a delta of the",
        "imitation recipe's `training/configs/imitation.yaml`, trained for the same budget (its",
        "`total_env_steps`) on 2 CPU cores. Its evaluated checkpoint is the arm's best on validation",
        "seeds during training (never the evaluation seeds), evaluated with `make eval` semantics:",
        "6000 trials (1000 per object x intent), deterministic actions, evaluation seeds. Success",
        "rates carry 95% Wilson intervals. Intent accuracy: among successful trials, the fraction",
        "whose final grasp point is closer to the commanded intent's target. Posture distance: RMSE",
        "(rad) between the final finger posture and the nearest retargeted human grasp of that",
        "object and intent (the paper's \"human-like grasps\", as a number). The paper evaluated",
        "5000 trials of its best policy per method after about a billion GPU env steps.",
        "",
        "**Not the paper's training method, except in the PPO-only tables.** The other arms inherit the",
        "imitation recipe (`training/configs/imitation.yaml`, `docs/training.md`): scripted demonstrations",
        "in the arm's own action space, behaviour cloning and DAgger, then PPO fine-tuning, with the",
        "checkpoint chosen on validation seeds. So those tables compare how well each action space and",
        "latent dimension carries that recipe, not PPO from scratch as in the paper. PPO alone now learns",
        "the task here (the shipped policy, 17.4 M env steps, `docs/training.md`, which is the VAE row of",
        "the PPO-only tables until its one-run config is trained); the other arms (`ppo_*`, 17.5",
        "M env steps each, about 3 h here) fill the PPO-only table as they are run. Arms without a",
        "learned synergy (joint) clone the scripted grasp's hand-tuned joint postures directly; the",
        "synergy arms close the hand at the latent whose decoded posture is nearest to them.",
        "",
        "**Each arm's demonstrator is tuned in its own action space.** The scripted grasp's per-part",
        "offsets are swept for each action space by the same procedure that tuned the shipped config's",
        "(`python -m training.sweep_scripted --config <arm> --refine-below 0.75`: a 5 x 5 x 3 grid, 4 seeds",
        "per point, and a wide 7 x 7 x 4 grid for cells below 0.75), and written into the arm's config.",
        "Because cloning cannot do much better than its demonstrator, an arm's result is partly its",
        "demonstrator's: the table \"Where each arm's success comes from\" below separates the two, and",
        "`joint_s0_vae_offsets` (the joint arm with the VAE's offsets) measures how much tuning alone moves it.",
        "",
        f"**Where our order agrees with the paper's, where it does not, and why**: [{DISCUSSION.name}]"
        f"({DISCUSSION.name}) (written by hand from these tables).",
        "",
    ]


def _table_lines(docs: Path, reports: dict[str, dict]) -> list[str]:
    """The paper's tables beside ours, each with its orderings and training curves."""
    lines: list[str] = []
    header = ("| {} | paper success | our success, best seed [95% CI] | per seed | intent accuracy | "
              "task success | posture distance (rad) | env steps of the chosen checkpoint |")
    for key, (title, rows) in TABLES.items():
        lines += [f"## {title}", "", header.format("setting"), "|" + "---|" * 8]
        for row in rows:
            cells = _row_cells(row, reports)
            paper = f"{100 * row.paper_success:.0f}%" + (f" ({row.paper_note})" if row.paper_note else "")
            lines.append(f"| {row.label} | {paper} | " + " | ".join(cells) + " |")
        lines.append("")
        for arm in dict.fromkeys(a for row in rows for a in row.arms if "trained_as" in reports.get(a, {})):
            r = reports[arm]
            t = r.get("training", {})
            lines += [f"`{arm}` is its recipe trained as {r['trained_as']} (chosen at "
                      f"{t.get('env_steps', 0) / 1e6:.2f} M env steps, {t.get('wall_time_s', 0) / 3600:.2f} h of "
                      f"training wall time; {r.get('demonstrations')} demonstrations). Its one-run config has not "
                      f"been trained yet: `{RUN_COMMAND} --arms {arm}`, whose report then takes this row.", ""]
        for metric in ("success_rate", "task_success_rate"):
            order = ordering(rows, reports, metric)
            if order:
                lines += [order, ""]
        curve = plot_curves(docs, key)
        if curve:
            lines += [f"![training curves: {title}](results/{curve})", "",
                      "Training curves from the first PPO iteration (the env steps before it went to the "
                      "demonstrations and DAgger rounds): return and success of the stochastic training "
                      "episodes, mean over seeds, shaded from the lowest to the highest seed.", ""]
    return lines


def _closing_lines(docs: Path, reports: dict[str, dict], arms: dict[str, Path]) -> list[str]:
    """Distance figures, the per-cell and imitation tables, the imitation policy, the arms not run."""
    lines: list[str] = []
    lines += ["## Distance to each target, with and without the object category (and the target point)", ""]
    for arm in [row.arms[0] for table in ("object_category", "intent_target") for row in TABLES[table][1]]:
        fig = docs / "results" / "figures" / f"distance_{arm}.png"
        lines.append(f"![{arm}](results/figures/distance_{arm}.png)" if fig.is_file() else f"- {arm}: not run yet.")
    lines.append("")
    lines += _cells_table(reports)
    lines += _imitation_table(reports)
    shipped = IMITATION_POLICY / "evaluation" / "evaluation.json"
    if shipped.is_file():
        s = json.loads(shipped.read_text())
        t = s.get("training", {})
        lines += ["## The imitation policy (`policies/imitation`, the retired imitation recipe's)", "",
                  f"`training/configs/imitation.yaml`, chosen at {t.get('env_steps', 0) / 1e6:.1f} M env steps, "
                  f"{t.get('wall_time_s', 0) / 3600:.2f} h: success {_pct(s['success_rate'])}"
                  f"{_ci(s.get('success_rate_ci95'))}, intent accuracy {_num(s.get('intent_accuracy'))}, "
                  f"posture distance {_num(s.get('posture_distance_to_human'))} rad "
                  f"({s['trials']} trials); the checkpoint chosen on validation in a run of the full "
                  "2 M env-step budget. The `vae_d2_s0` arm is the same config and seed at the same budget: if "
                  "training is deterministic, that arm's run reproduces the imitation policy. "
                  + _reproduction(reports, s, IMITATION_POLICY), ""]
    missing = [a for a in arms if a not in reports]
    lines += ["## Arms", "", f"{len(arms) - len(missing)} of {len(arms)} arms have an evaluation report "
              "(`docs/results/arms/<arm>.json`)."]
    if missing:
        lines.append("Not run yet: " + ", ".join(f"`{a}`" for a in missing) + f". Run them with `{RUN_COMMAND} --arms ...`.")
    lines.append("")
    return lines
