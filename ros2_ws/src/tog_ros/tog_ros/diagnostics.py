"""Each graph node's health on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), once a second.

The status itself is ROS-free: a node gathers its counters into plain values and a pure
function turns them into a ``Health`` (level, message, key-values); ``DiagnosticsPublisher``
publishes it as one ``DiagnosticStatus`` (name ``<package>: <node>``, hardware_id the node's
name) on a steady timer, so it runs paused and on sim time alike, in every lifecycle state from
the node's construction on. ``Window`` turns cumulative counters into what changed since the
previous status, which is what WARN looks at: a flood of rejected commands warns, and the next
clean window is OK again.

This module's functions import nothing of ROS: they are unit-tested on plain values.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

OK, WARN, ERROR = 0, 1, 2
"""diagnostic_msgs/DiagnosticStatus levels."""
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}
DIAGNOSTICS_TOPIC = "/diagnostics"
PERIOD_S = 1.0
"""Wall-clock seconds between two statuses of a node (and the length of a WARN window)."""
REJECTED_WARN = 1
"""Commands rejected within one window from which a command node (sim, osc, decoder) warns."""


@dataclass(frozen=True)
class Health:
    """One node's status: ``level`` (OK, WARN, ERROR), a one-line ``message`` saying what to do,
    and ``values`` (key -> text) to act on."""

    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


class Window:
    """What cumulative counters did since the previous call: ``delta(counts)`` returns, per key, the
    increase since the last ``delta`` (all of it on the first call); a counter that went down (a
    reset) counts from zero."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}

    def delta(self, counts: Mapping[str, int]) -> dict[str, int]:
        out = {}
        for key, value in counts.items():
            before = self._last.get(key, 0)
            out[key] = value - before if value >= before else value
        self._last = dict(counts)
        return out


def lifecycle_health(state: str, transition_error: str, inactive_means: str) -> Health | None:
    """The status a node's lifecycle state alone decides, or None for a configured node (inactive
    or active: its own conditions decide). Unconfigured is OK while waiting for configure and
    ERROR after a refused one (the reason in the message): the node cannot do its job."""
    if state == "unconfigured":
        if transition_error:
            return Health(ERROR, f"unconfigured: configure refused: {transition_error}",
                          {"lifecycle_state": state, "configure_error": transition_error})
        return Health(OK, "unconfigured: waiting for configure", {"lifecycle_state": state})
    if state in ("inactive", "active"):
        return None
    return Health(OK, f"{state}{f': {inactive_means}' if state == 'inactive' else ''}", {"lifecycle_state": state})


def prefixed(state: str, inactive_means: str, message: str) -> str:
    """``message`` led by the lifecycle state (and, inactive, by what that means for the node)."""
    lead = f"inactive ({inactive_means})" if state == "inactive" else state
    return f"{lead}: {message}" if message else lead


def rejections_health(state: str, transition_error: str, rejected: Mapping[str, int],
                      rejected_window: Mapping[str, int], window_s: float, inactive_means: str,
                      extra: Mapping[str, str] | None = None) -> Health:
    """A command node's status (the OSC, the synergy decoder): WARN while at least ``REJECTED_WARN``
    commands were rejected in the last window (a flood: fix or stop that publisher), naming the
    reasons; OK otherwise. ``rejected`` / ``rejected_window``: counts by reason, in all and in the
    window of ``window_s`` seconds."""
    early = lifecycle_health(state, transition_error, inactive_means)
    if early is not None:
        return early
    values = {"lifecycle_state": state, "rejected": str(sum(rejected.values())),
              "rejected_last_window": str(sum(rejected_window.values()))}
    values.update({f"rejected.{reason}": str(n) for reason, n in sorted(rejected.items())})
    values.update(extra or {})
    recent = {reason: n for reason, n in rejected_window.items() if n}
    if sum(recent.values()) >= REJECTED_WARN:
        reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(recent.items()))
        return Health(WARN, prefixed(state, inactive_means, f"{sum(recent.values())} commands rejected in the "
                                     f"last {window_s:.1f} s ({reasons}): fix or stop their publisher"), values)
    return Health(OK, prefixed(state, inactive_means, ""), values)


class DiagnosticsPublisher:
    """``health(window_s)`` published on ``/diagnostics`` every ``period_s`` of wall time (a steady
    timer) as one DiagnosticStatus named ``name``; ``window_s`` is the wall time since the previous
    status. Created with the node, it publishes in every lifecycle state."""

    def __init__(self, node, name: str, health: Callable[[float], Health], period_s: float = PERIOD_S):
        import time

        from diagnostic_msgs.msg import DiagnosticArray

        from tog_ros.common import steady_timer

        self._node, self._name, self._health = node, name, health
        self._clock = time.monotonic
        self._last = self._clock()
        self.publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.timer = steady_timer(node, period_s, self.publish)

    def publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        now = self._clock()
        window_s, self._last = now - self._last, now
        health = self._health(window_s)
        status = DiagnosticStatus(level=bytes([health.level]), name=self._name, message=health.message,
                                  hardware_id=self._node.get_name(),
                                  values=[KeyValue(key=k, value=str(v)) for k, v in health.values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self.publisher.publish(msg)
