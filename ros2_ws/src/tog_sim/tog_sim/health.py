"""The sim node's health, from plain counters: what its ``/diagnostics`` status says (ROS-free).

``sim_health`` takes the node's counters (all of them, and what changed in the last window) and
returns a ``tog_ros.diagnostics.Health``:

- ERROR while the current episode ended because the physics diverged (NaN or an explosion: the
  env flags it, MuJoCo resets the data): the sim cannot go on until ``/sim/reset``;
- WARN while at least ``REJECTED_WARN`` commands were rejected in the last window (a flood of
  bad commands: the reasons are named), while more than ``MISSED_WARN_FRACTION`` of the last
  window's control periods went without both commands in realtime mode, or while more than
  ``MAX_EFFORT_PUBLISHERS`` nodes publish ``/arm/effort_cmd`` (their commands race for the same
  stamps);
- OK otherwise, inactive included (the arm held, commands ignored: said in the message).
"""

from __future__ import annotations

from collections.abc import Mapping

from tog_ros.diagnostics import ERROR, OK, REJECTED_WARN, WARN, Health, lifecycle_health, prefixed

MISSED_WARN_FRACTION = 0.1
"""Realtime: WARN when more than this fraction of a window's control periods were missed."""
MAX_EFFORT_PUBLISHERS = 1
"""WARN when more nodes than this publish /arm/effort_cmd (the OSC is the one)."""
INACTIVE_MEANS = "physics running, arm held by gravity compensation, commands ignored"


def sim_health(state: str, transition_error: str, mode: str, totals: Mapping[str, int],
               window: Mapping[str, int], rejected: Mapping[str, int], rejected_window: Mapping[str, int],
               window_s: float, publishers: Mapping[str, int], diverged: bool, sim_time_s: float) -> Health:
    """The sim's status. ``totals`` / ``window``: its counters (``steps``, ``missed_periods``,
    ``inactive_steps``, ``ignored_inactive``, ``diverged_episodes``, ...) in all and in the last
    ``window_s`` seconds; ``rejected`` / ``rejected_window``: rejected commands by reason;
    ``publishers``: publisher count per command topic; ``diverged``: the current episode ended so."""
    early = lifecycle_health(state, transition_error, INACTIVE_MEANS)
    if early is not None:
        return early
    steps = window.get("steps", 0) + window.get("inactive_steps", 0)
    rate_hz = steps / window_s if window_s > 0 else 0.0
    values = {"lifecycle_state": state, "mode": mode, "step_rate_hz": f"{rate_hz:.1f}",
              "sim_time_s": f"{sim_time_s:.3f}"}
    values.update({key: str(n) for key, n in totals.items()})
    values.update({f"{key}_last_window": str(window.get(key, 0)) for key in ("missed_periods", "rejected_commands")})
    values.update({f"rejected.{reason}": str(n) for reason, n in sorted(rejected.items())})
    values.update({f"publishers {topic}": str(n) for topic, n in sorted(publishers.items())})
    problems: list[tuple[int, str]] = []
    if diverged:
        problems.append((ERROR, "the physics diverged and ended the episode: reset it (/sim/reset)"))
    recent = {reason: n for reason, n in rejected_window.items() if n}
    if sum(recent.values()) >= REJECTED_WARN:
        reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(recent.items()))
        problems.append((WARN, f"{sum(recent.values())} commands rejected in the last {window_s:.1f} s ({reasons}): "
                               "fix or stop their publisher"))
    periods = window.get("steps", 0)
    missed = window.get("missed_periods", 0)
    if mode == "realtime" and periods and missed / periods > MISSED_WARN_FRACTION:
        problems.append((WARN, f"{missed} of {periods} control periods missed in the last {window_s:.1f} s: "
                               "commands arrive late (a loaded machine, or no policy answering)"))
    for topic, n in sorted(publishers.items()):
        if topic.endswith("effort_cmd") and n > MAX_EFFORT_PUBLISHERS:
            problems.append((WARN, f"{n} publishers on {topic}: their commands race for the same stamps; "
                                   "stop all but one"))
    if problems:
        level = max(level for level, _ in problems)
        return Health(level, prefixed(state, INACTIVE_MEANS, "; ".join(m for lv, m in problems if lv == level)),
                      values)
    return Health(OK, prefixed(state, INACTIVE_MEANS, f"{mode}, {rate_hz:.1f} steps/s"), values)


def perception_health(published: int, dropouts: int, published_window: int, window_s: float, input_topic: str,
                      output_topic: str) -> Health:
    """The stand-in perception node's status: always OK (a dropout is the camera model's, by design,
    and no input while the sim is idle is no fault); its rate and counts are the values."""
    rate_hz = published_window / window_s if window_s > 0 else 0.0
    return Health(OK, f"{input_topic} -> {output_topic}, {rate_hz:.1f} estimates/s",
                  {"estimates_published": str(published), "dropouts": str(dropouts), "estimate_rate_hz": f"{rate_hz:.1f}",
                   "input_topic": input_topic, "output_topic": output_topic})
