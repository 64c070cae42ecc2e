"""A managed node that answers the commands of one topic: the OSC (twists) and the synergy decoder
(latents) share this skeleton.

What it holds for its subclass:

- a rejected command is counted by reason and logged (``rejections``, served by ``~/rejections``)
  and takes no stamp slot: another publisher's valid command of the same stamp still wins. Only
  when none has come ``reject_hold_after_s`` after the rejection does the node fall back for that
  stamp (``fall_back``: the OSC holds the arm, the decoder repeats its last good target), so a
  lockstep sim is never left waiting;
- more than one publisher on the command topic is warned about once;
- what it publishes is counted (``counts``, ``~/publish_counts``);
- its health is on ``/diagnostics`` (``tog_ros.diagnostics.rejections_health``).

``reject_hold_after_s`` is read at configure and may be changed at run time (``ros2 param set``):
the new wait applies to the stamps waiting now and later ones, checked every ``FALLBACK_TICK_S``
at most (a graph test raises it so that a saboteur's rejected commands never make the node fall
back before the policy's valid ones arrive).

A subclass passes its names to ``__init__``, calls ``start_fallbacks()`` in ``configure`` and
``stop_fallbacks()`` in ``cleanup``, and implements ``fall_back(stamp)``.
"""

from __future__ import annotations

import math
import time

from rcl_interfaces.msg import ParameterDescriptor

from tog_ros.common import (
    DeferredFallbacks,
    PublishCounts,
    Rejections,
    steady_timer,
    warn_on_extra_publishers,
)
from tog_ros.diagnostics import DiagnosticsPublisher, Health, Window, rejections_health
from tog_ros.lifecycle import ManagedNode

REJECT_HOLD_AFTER_S = "reject_hold_after_s"
"""The parameter: how long after a rejected command the node waits for a valid one of its stamp."""
FALLBACK_TICK_S = 0.125
"""Longest period of the fallback timer (s); shorter for a wait under four times it."""


class CommandNode(ManagedNode):
    """The shared skeleton of a command-answering managed node (see the module docstring)."""

    INACTIVE_MEANS = "answering nothing"
    """What the node does while inactive, in its /diagnostics message."""

    def __init__(self, node_name: str, command_topic: str, diagnostics_name: str, fallback_means: str,
                 **node_kwargs) -> None:
        """``fallback_means``: what the fallback does, for the parameter's description ("holding the arm")."""
        super().__init__(node_name, **node_kwargs)
        self.declare_parameter(REJECT_HOLD_AFTER_S, 0.5, ParameterDescriptor(
            description=f"after a rejected command, wait this long (s) for a valid one of the same stamp before "
                        f"{fallback_means}"))
        self.fallbacks = DeferredFallbacks(0.5)
        self.counts = PublishCounts(self)
        self.rejections = Rejections(self)
        self._window = Window()
        self._fallback_timer = None
        warn_on_extra_publishers(self, (command_topic,))
        self.diagnostics = DiagnosticsPublisher(self, diagnostics_name, self.health)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def start_fallbacks(self) -> float:
        """In ``configure``: read ``reject_hold_after_s`` (ValueError for a negative or non-finite one),
        start its fallback timer (steady clock); returns the value."""
        hold_after_s = float(self.get_parameter(REJECT_HOLD_AFTER_S).value)
        problem = _hold_problem(hold_after_s)
        if problem:
            raise ValueError(problem)
        self.stop_fallbacks()
        self.fallbacks = DeferredFallbacks(hold_after_s)
        self._fallback_timer = steady_timer(self, min(FALLBACK_TICK_S, max(0.01, hold_after_s / 4)),
                                            self._on_fallback_timer)
        return hold_after_s

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for param in params:
            if param.name == REJECT_HOLD_AFTER_S:
                problem = _hold_problem(param.value)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
                self.fallbacks.set_wait(float(param.value))
        return SetParametersResult(successful=True)

    def stop_fallbacks(self) -> None:
        """In ``cleanup``: stop the fallback timer (tolerates one never started)."""
        if self._fallback_timer is not None:
            self.destroy_timer(self._fallback_timer)
            self._fallback_timer = None

    def _on_fallback_timer(self) -> None:
        if not self.active:
            return
        for stamp in self.fallbacks.due(time.monotonic()):
            self.fall_back(stamp)

    def fall_back(self, stamp: int) -> None:
        """Answer ``stamp`` (ns) whose command was rejected and no valid one followed; settle it in
        ``fallbacks`` once answered (or leave it to be retried at the next tick)."""
        raise NotImplementedError

    def health_values(self) -> dict[str, str]:
        """Extra key/values of this node's /diagnostics status."""
        return {}

    def health(self, window_s: float) -> Health:
        """This node's /diagnostics status (``tog_ros.diagnostics.rejections_health``)."""
        return rejections_health(self.lifecycle_state, str(self.transition_error or ""), self.rejections.counts,
                                 self._window.delta(self.rejections.counts), window_s, self.INACTIVE_MEANS,
                                 self.health_values())


def _hold_problem(value) -> str:
    """Why ``value`` is not a valid ``reject_hold_after_s`` ('' if it is)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0.0):
        return f"{REJECT_HOLD_AFTER_S} must be a finite number of seconds >= 0, got {value!r}"
    return ""
