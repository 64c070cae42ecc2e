"""The robustness bar (training.robust.verdict) on hand-made reports: the figures a shipped policy
must meet, written here as the bar states them, not read from the code."""

from __future__ import annotations

from training.robust import SINGLE_CHANGE, verdict

CELLS = ("hammer/use", "hammer/handoff", "flashlight/use", "flashlight/handoff", "light_bulb/use",
         "light_bulb/handoff")


def _condition(success: float, intent: float = 1.0, weakest: float | None = None) -> dict:
    cells = {c: {"success_rate": success} for c in CELLS}
    if weakest is not None:
        cells["light_bulb/handoff"] = {"success_rate": weakest}
    return {"success_rate": success, "intent_accuracy": intent, "cells": cells}


def _report(**changes: dict) -> dict:
    report = {name: _condition(0.95) for name in ("nominal", *SINGLE_CHANGE, "all_at_once")}
    report.update(changes)
    return report


def test_the_bar_passes_a_report_at_its_edges():
    assert "perception" in SINGLE_CHANGE
    edge = _report(perception=_condition(0.85, intent=0.95, weakest=0.60), all_at_once=_condition(0.80))
    assert verdict(edge) == {"meets_bar": True, "failures": []}


def test_each_bar_fails_just_below_it_and_names_the_condition():
    cases = {
        "perception: success 0.849 < 0.85": _report(perception=_condition(0.849)),
        "mass_x1.5: intent accuracy 0.94 < 0.95": _report(**{"mass_x1.5": _condition(0.95, intent=0.94)}),
        "friction_x0.6 light_bulb/handoff: success 0.590 < 0.60": _report(**{"friction_x0.6": _condition(0.95, weakest=0.59)}),
        "all_at_once: success 0.790 < 0.80": _report(all_at_once=_condition(0.79)),
    }
    for failure, report in cases.items():
        result = verdict(report)
        assert result["meets_bar"] is False and result["failures"] == [failure], (failure, result)
