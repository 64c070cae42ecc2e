"""The grasp policy node's health, from plain counters: what its ``/diagnostics`` status says (ROS-free).

``policy_health`` returns a ``tog_ros.diagnostics.Health``:

- ERROR while unconfigured after a refused configure (no checkpoint, a damaged one, a missing
  synergy artifact: the reason is in the message): the node cannot grasp;
- WARN while at least ``DROPPED_WARN`` messages from publishers other than the bound sim (or the
  named object source) were dropped in the last window: another sim, a replay or a stray node
  publishes on the graph's state topics;
- OK otherwise, inactive included (goals are rejected: said in the message).
"""

from __future__ import annotations

from collections.abc import Mapping

from tog_ros.diagnostics import OK, WARN, Health, lifecycle_health, prefixed

DROPPED_WARN = 1
"""Foreign messages dropped within one window from which the policy warns."""
INACTIVE_MEANS = "rejecting Grasp goals"


def policy_health(state: str, transition_error: str, kind: str, checkpoint_sha256: str, bound: bool,
                  episode_running: bool, episodes: int, successes: int, dropped: Mapping[str, int],
                  dropped_window: Mapping[str, int], window_s: float, sim: str) -> Health:
    """The policy's status. ``kind``: checkpoint or scripted; ``bound``: bound to the graph's sim
    (``sim`` describes it); ``episodes`` / ``successes``: run since the node started;
    ``dropped`` / ``dropped_window``: foreign messages dropped per topic, in all and in the last
    ``window_s`` seconds."""
    early = lifecycle_health(state, transition_error, INACTIVE_MEANS)
    if early is not None:
        return early
    values = {"lifecycle_state": state, "policy": kind, "checkpoint_sha256": checkpoint_sha256,
              "bound_sim": sim, "episode_running": str(episode_running).lower(), "episodes": str(episodes),
              "successes": str(successes), "dropped_foreign": str(sum(dropped.values())),
              "dropped_foreign_last_window": str(sum(dropped_window.values()))}
    values.update({f"dropped_foreign {topic}": str(n) for topic, n in sorted(dropped.items())})
    recent = {topic: n for topic, n in dropped_window.items() if n}
    if sum(recent.values()) >= DROPPED_WARN:
        topics = ", ".join(f"{n} on {topic}" for topic, n in sorted(recent.items()))
        return Health(WARN, prefixed(state, INACTIVE_MEANS, f"{sum(recent.values())} messages from publishers other "
                                     f"than the bound sim dropped in the last {window_s:.1f} s ({topics}): another "
                                     "sim or a stray node publishes on the graph"), values)
    doing = ("running an episode" if episode_running else "bound to the sim" if bound else "not bound to a sim yet")
    return Health(OK, prefixed(state, INACTIVE_MEANS, f"{doing}; {successes} of {episodes} episodes succeeded"),
                  values)
