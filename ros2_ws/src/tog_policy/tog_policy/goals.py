"""What a grasp request may ask for, checked the same way for the CLI and the Grasp action (ROS-free).

Each check returns '' for a good value, else a message naming the field, the value (cut to
``ECHO_CHARS``, control characters escaped) and the valid ones.
"""

from __future__ import annotations

import math

from tog_sim.constants import INTENTS
from tog_sim.objects import OBJECT_NAMES

MAX_TIMEOUT_S = 3600.0
"""Longest wall-clock limit of one episode (s): a bound, so a mistyped value fails fast."""
ECHO_CHARS = 200
"""At most this many characters of a refused value are echoed back."""


def shown(value) -> str:
    """``value`` as echoed in a refusal: repr (control characters escaped), at most ``ECHO_CHARS``
    characters of it, and how many more there were."""
    text = value if isinstance(value, str) else repr(value)
    if len(text) <= ECHO_CHARS:
        return repr(text) if isinstance(value, str) else text
    cut = repr(text[:ECHO_CHARS]) if isinstance(value, str) else text[:ECHO_CHARS]
    return f"{cut}... (+{len(text) - ECHO_CHARS} characters)"


def object_problem(name: str, field: str = "object_name") -> str:
    """Why ``name`` is not an object to grasp ('' if it is one, exactly)."""
    if name in OBJECT_NAMES:
        return ""
    control = next((k for k, ch in enumerate(name) if ord(ch) < 32 or ord(ch) == 127), None)
    why = f" (a control character at index {control})" if control is not None else ""
    return f"{field} {shown(name)} is no object{why}; valid objects: {', '.join(OBJECT_NAMES)}"


def intention_problem(index: int, field: str = "intention") -> str:
    """Why ``index`` is not an intent index ('' if it is one)."""
    if 0 <= index < len(INTENTS):
        return ""
    return f"{field} {index} is no intent; valid: " + ", ".join(f"{k} ({name})" for k, name in enumerate(INTENTS))


def timeout_problem(seconds: float, field: str = "timeout_s", zero_means_default: bool = True) -> str:
    """Why ``seconds`` is not an episode's wall-clock limit ('' if it is one). The action's 0 means
    the server's own ``--timeout``; the CLI has no such 0."""
    if zero_means_default and seconds == 0.0:
        return ""
    if math.isfinite(seconds) and 0.0 < seconds <= MAX_TIMEOUT_S:
        return ""
    default = "0 (the server's --timeout) or " if zero_means_default else ""
    return f"{field} {seconds!r} is no time limit: it must be {default}a number of seconds in (0, {MAX_TIMEOUT_S:g}]"


def goal_problem(object_name: str, intention: int, timeout_s: float) -> str:
    """The first problem of a Grasp goal's fields ('' when all are valid)."""
    return object_problem(object_name) or intention_problem(intention) or timeout_problem(timeout_s)
