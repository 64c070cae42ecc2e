"""docs/results.md and docs/results_imitation.md are what their generators make of the committed
reports; a table row without a report says "not run"; each claim's verdict follows the intervals."""

import json
import shutil
from pathlib import Path

from training import experiments_imitation, results_doc
from training.arms import ARMS, RunSpec

DOCS = Path(__file__).resolve().parents[1] / "docs"
CELLS = ("hammer/use", "hammer/handoff", "light_bulb/use")


def test_the_committed_results_md_is_generated_from_the_committed_run_reports():
    expected = results_doc.render(DOCS, figures=results_doc.existing_figures(DOCS))
    committed = (DOCS / results_doc.DOC).read_text()
    assert committed == expected, ("docs/results.md differs from the committed reports: regenerate it with "
                                   "`python -m training.experiments --report-only`")
    reported = sum(1 for arm, seeds in ARMS.items() for s in seeds
                   if (RunSpec(arm, s).report_dir(DOCS / "results" / "arms") / "report.json").is_file())
    assert f"{reported} of 19 planned runs are reported" in committed
    for arm in ARMS:
        if not any((RunSpec(arm, s).report_dir(DOCS / "results" / "arms") / "report.json").is_file() for s in ARMS[arm]):
            assert f"not run: `make experiments ARMS={arm}`" in committed, arm


def test_the_committed_results_imitation_md_is_generated_from_the_committed_imitation_reports(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(DOCS / "results", docs / "results",
                    ignore=lambda d, names: [n for n in names if (Path(d) / n).is_dir() and Path(d).name == "arms"])
    experiments_imitation.write_results(docs)
    assert (docs / results_doc.IMITATION_DOC).read_text() == (DOCS / results_doc.IMITATION_DOC).read_text()


def _report(seed, success, task, reach):
    """A hand-made run report: per-cell success and task success of 1000 trials each."""
    return {"arm": "?", "seed": seed, "trials": 1000 * len(CELLS),
            "success_rate": sum(success) / len(CELLS), "success_rate_ci95": [0.01 * seed, 0.5 + 0.01 * seed],
            "task_success_rate": sum(task) / len(CELLS), "task_success_rate_ci95": [0.2, 0.3],
            "intent_accuracy": 0.9, "run_env_steps": 12_001_280, "run_wall_time_s": 3600.0 * (1 + seed),
            "demonstrations": 0, "validation_first_reaching": {"level": 0.83, "env_steps": reach},
            "training_segments": [{"commit": "0123456789abcdef", "dirty": False}],
            "cells": {c: {"success_rate": s, "task_success_rate": t} for c, s, t in zip(CELLS, success, task)}}


def _write(docs: Path, arm: str, report: dict) -> None:
    folder = RunSpec(arm, report["seed"]).report_dir(docs / "results" / "arms")
    folder.mkdir(parents=True)
    (folder / "report.json").write_text(json.dumps({**report, "arm": arm}))


def test_rows_verdicts_and_not_run_follow_the_reports(tmp_path):
    docs = tmp_path / "docs"
    for seed in (0, 1, 2):  # PCA well above joint on every cell and seed; VAE one seed only
        _write(docs, "joint", _report(seed, [0.30, 0.31, 0.32], [0.20, 0.21, 0.22], None))
        _write(docs, "pca_d2", _report(seed, [0.90, 0.91 - 0.01 * seed, 0.92], [0.80, 0.81, 0.82], 4_000_000 + seed))
    _write(docs, "vae_d2", _report(0, [0.5, 0.5, 0.5], [0.5, 0.5, 0.5], 6_500_000))
    _write(docs, "vae_d1", _report(5, [0.5, 0.5, 0.5], [0.5, 0.5, 0.5], None))  # seed 5 is not planned: ignored
    text = results_doc.render(docs)
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "| 66% | 3 of 3 | 31.0% [" in rows["joint (16 finger joints)"]
    assert "s0: 31.0% [0.0, 50.0] / 21.0% [20.0, 30.0]" in rows["joint (16 finger joints)"]
    assert "s2: not reached in 12.00 M" in rows["joint (16 finger joints)"]
    assert "s1: 4.00 M" in rows["PCA synergy"]
    assert "| 83% | 1 of 3 (not run: s1, s2) | 50.0% [50.0, 50.0] |" in rows["VAE synergy"]
    assert rows["1"].startswith("| 1 | 59% | 0 of 2 | not run: `make experiments ARMS=vae_d1` |")
    claims = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if " > " in line.split(" | ")[0]}
    pca_joint = claims["PCA synergy > joints (71% vs 66%)"]
    assert pca_joint.count("**agrees**") == 2 and "| 1.00 [1.00, 1.00] |" in pca_joint
    assert claims["VAE synergy > PCA synergy (83% vs 71%)"].count("cannot tell (fewer than 2 seeds: `vae_d2`)") == 2
    assert "not run: `vae_d1`" in claims["latent dim 2 > 1 (83% vs 59%)"]
    assert "| `pca_d2/s1` | [report](results/arms/pca_d2/s1/report.json) | 12,001,280 | 2.00 h | 0 | 0123456789 |" in text
    assert "| `vae_d1/s0` | not run: `make experiments ARMS=vae_d1 SEEDS=\"0\"` |" in text
    assert "Training compute of the reported runs: 13.00 h" in text  # joint and PCA 1 + 2 + 3 h each, VAE 1 h
    assert "7 of 19 planned runs are reported" in text
    # the paper's better arm wholly below ours: disagrees
    for seed in (1, 2):
        _write(docs, "vae_d2", _report(seed, [0.5, 0.5, 0.5], [0.5, 0.5, 0.5], None))
    text = results_doc.render(docs)
    vae_pca = next(line for line in text.splitlines() if line.startswith("| VAE synergy > PCA synergy"))
    assert vae_pca.count("**disagrees**") == 2 and "| 0.00 [0.00, 0.00] |" in vae_pca
