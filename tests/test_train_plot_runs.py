"""training.plot_runs: a run trained in warm-started parts is joined into one curve, and drawn."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from training import plot_runs


def _write(run, rows):
    run.mkdir(parents=True)
    with (run / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_parts_are_joined_up_to_the_next_parts_first_step_and_drawn(tmp_path):
    # part a ran to 40 but b warm-started from a's checkpoint at 20 (its first row is 30): a's 30, 40 go
    _write(tmp_path / "a", [{"env_steps": s, "val_success_rate": ""} for s in (10, 20, 30, 40)])
    _write(tmp_path / "b", [{"env_steps": s, "val_success_rate": 0.5, "term_grasp": 1.0} for s in (30, 40, 50)])
    _write(tmp_path / "c", [{"env_steps": s, "val_success_rate": 0.9} for s in (60, 70)])
    cols = plot_runs.read_joined(f"{tmp_path / 'a'}+{tmp_path / 'b'}+{tmp_path / 'c'}")
    assert cols["env_steps"].tolist() == [10, 20, 30, 40, 50, 60, 70]
    assert np.isnan(cols["val_success_rate"][:2]).all() and cols["val_success_rate"][-1] == 0.9
    assert np.isnan(cols["term_grasp"][[0, 1, 5, 6]]).all() and cols["term_grasp"][2] == 1.0  # a column b alone has
    out = tmp_path / "fig.png"
    plot_runs.main(["--runs", f"{tmp_path / 'a'}+{tmp_path / 'b'}", str(tmp_path / "c"), "--out", str(out)])
    assert out.stat().st_size > 10_000
    plot_runs.main(["--runs", str(tmp_path / "c"), "--out", str(tmp_path / "cut.png"), "--max-env-steps", "60"])
    assert (tmp_path / "cut.png").is_file()


def test_a_missing_part_is_named(tmp_path, capsys):
    _write(tmp_path / "a", [{"env_steps": 1, "val_success_rate": 0.1}])
    with pytest.raises(SystemExit):
        plot_runs.main(["--runs", f"{tmp_path / 'a'}+{tmp_path / 'nope'}", "--out", str(tmp_path / "f.png")])
    err = capsys.readouterr().err
    assert "no metrics.csv in" in err and "nope" in err


def test_chosen_panels_are_drawn_and_an_absent_column_is_named(tmp_path, capsys):
    _write(tmp_path / "a", [{"env_steps": s, "val_success_rate": 0.1 * s, "val_task_success_rate": 0.05 * s}
                            for s in (1, 2, 3)])
    out = tmp_path / "two.png"
    plot_runs.main(["--runs", str(tmp_path / "a"), "--out", str(out), "--panels", "val_success_rate",
                    "val_task_success_rate"])
    assert out.stat().st_size > 5_000
    with pytest.raises(SystemExit):
        plot_runs.main(["--runs", str(tmp_path / "a"), "--out", str(tmp_path / "x.png"), "--panels", "val_nope"])
    err = capsys.readouterr().err
    assert "no run has the column(s) val_nope" in err and "val_task_success_rate" in err
    assert not (tmp_path / "x.png").exists()
