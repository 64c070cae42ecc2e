"""The grasp policy node's health, from plain counters: what its ``/diagnostics`` status says (ROS-free).

``policy_health`` returns a ``tog_ros.diagnostics.Health``:

- ERROR while unconfigured after a refused configure (no checkpoint, a damaged one, a missing
  synergy artifact: the reason is in the message): the node cannot grasp;
- WARN while at least ``DROPPED_WARN`` messages from publishers other than the bound sim (or the
  named object source) were dropped in the last window: another sim, a replay or a stray node
  publishes on the graph's state topics;
- WARN while another publisher shares the policy's command topics (``/arm/twist_cmd`` and the hand
  topic it commands) or a second one those downstream of it (``/arm/effort_cmd`` besides the OSC,
  ``/hand/joint_targets`` besides the synergy decoder): its commands race the policy's for the same
  stamps, so an episode started now is refused, or with ``--allow-shared-commands`` flagged
  contended;
- OK otherwise, inactive included (goals are rejected: said in the message).

Whatever the level, the values list, per command and downstream topic, the publishers the policy
sees there besides itself (their count, and each as ``node participant.entity``), and
``contended_by`` what an episode started now would be flagged with: a foreign publisher on the
policy's topics is visible before any episode runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from tog_ros.diagnostics import OK, WARN, Health, lifecycle_health, prefixed

DROPPED_WARN = 1
"""Foreign messages dropped within one window from which the policy warns."""
INACTIVE_MEANS = "rejecting Grasp goals"


def policy_health(state: str, transition_error: str, kind: str, checkpoint_sha256: str, bound: bool,
                  episode_running: bool, episodes: int, successes: int, dropped: Mapping[str, int],
                  dropped_window: Mapping[str, int], window_s: float, sim: str,
                  command_publishers: Mapping[str, Sequence[str]] | None = None, contended: Sequence[str] = (),
                  shared_allowed: bool = False) -> Health:
    """The policy's status. ``kind``: checkpoint or scripted; ``bound``: bound to the graph's sim
    (``sim`` describes it); ``episodes`` / ``successes``: run since the node started;
    ``dropped`` / ``dropped_window``: foreign messages dropped per topic, in all and in the last
    ``window_s`` seconds; ``command_publishers``: per command and downstream topic, the publishers
    besides this node (``node participant.entity`` each); ``contended``: the topics among them whose
    publishers race the policy's (each as ``topic (publishers)``, as an episode's ``contended_by``
    says them); ``shared_allowed``: ``--allow-shared-commands`` (such episodes run, flagged)."""
    early = lifecycle_health(state, transition_error, INACTIVE_MEANS)
    if early is not None:
        return early
    values = {"lifecycle_state": state, "policy": kind, "checkpoint_sha256": checkpoint_sha256,
              "bound_sim": sim, "episode_running": str(episode_running).lower(), "episodes": str(episodes),
              "successes": str(successes), "dropped_foreign": str(sum(dropped.values())),
              "dropped_foreign_last_window": str(sum(dropped_window.values()))}
    values.update({f"dropped_foreign {topic}": str(n) for topic, n in sorted(dropped.items())})
    for topic, others in sorted((command_publishers or {}).items()):
        values[f"other_publishers {topic}"] = str(len(others))
        values[f"other_publisher_ids {topic}"] = ", ".join(sorted(others))
    values["contended_by"] = "; ".join(contended)
    problems = []
    recent = {topic: n for topic, n in dropped_window.items() if n}
    if sum(recent.values()) >= DROPPED_WARN:
        topics = ", ".join(f"{n} on {topic}" for topic, n in sorted(recent.items()))
        problems.append(f"{sum(recent.values())} messages from publishers other than the bound sim dropped in the "
                        f"last {window_s:.1f} s ({topics}): another sim or a stray node publishes on the graph")
    if contended:
        then = ("each episode runs flagged contended (--allow-shared-commands)" if shared_allowed
                else "episodes are refused, or with --allow-shared-commands run flagged contended")
        problems.append(f"another publisher on the command topics: {'; '.join(contended)}: its commands race this "
                        f"policy's for the same stamps; stop it; until then {then}")
    if problems:
        return Health(WARN, prefixed(state, INACTIVE_MEANS, "; ".join(problems)), values)
    doing = ("running an episode" if episode_running else "bound to the sim" if bound else "not bound to a sim yet")
    return Health(OK, prefixed(state, INACTIVE_MEANS, f"{doing}; {successes} of {episodes} episodes succeeded"),
                  values)
