"""The policy acts on the latest /objects it has at or before each state: a perception node in front of
it lags the state, and the policy was trained with 0-4 control steps of latency on the object pose.

A real rclpy node in this process stands in for the perception: it takes the sim's /objects and
publishes each one ``DELAY_STEPS`` control steps late, under its own stamp, and the policy reads it
(``--object-source``). Each answered step then acts on objects that lag its state by the delay
(or more, when the delayed message of the step is still on its way); the first steps of
the episode, before any objects of it came, wait for them (the lockstep sim republishes its state
meanwhile) and are answered with hold commands, counted, once they have been missing for longer
than the maximum age in wall time (this node sends a frame only when the sim sends a new one);
objects older than ``--max-objects-age`` are never acted on. With the sim's own /objects the
stamps are equal, as the lockstep parity tests need (test_graph, test_graph_composed).
"""

from __future__ import annotations

import pytest
from rosutil import ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

DELAY_STEPS = 3
PERCEPTION = "tog_test_perception"
EPISODE_STEPS = 125  # EnvConfig defaults: 5 s at 25 Hz


class DelayedObjects:
    """The sim's /objects again, ``delay`` stamps late, published as node ``PERCEPTION`` (each message
    keeps its stamp: the pose of an older camera frame). A message is taken once per stamp and only
    when newer than every stamp taken: the sim's republished states and this node's own
    publications (it listens on the topic it publishes) are not taken again."""

    def __init__(self, delay: int):
        import rclpy
        from tog_msgs.msg import ObjectStates

        from tog_ros.common import RELIABLE
        from tog_ros.executors import SpinThread, make_executor
        from tog_ros.stamps import stamp_to_ns

        self.delay = delay
        self._stamp_ns = stamp_to_ns
        self.node = rclpy.create_node(PERCEPTION)
        self.publisher = self.node.create_publisher(ObjectStates, "/objects", RELIABLE)
        self.subscription = self.node.create_subscription(ObjectStates, "/objects", self.on_objects, RELIABLE)
        self.history: list = []
        self.published = 0
        executor = make_executor("single")
        executor.add_node(self.node)
        self.spinner = SpinThread(executor, "tog_test_perception_spin")

    def on_objects(self, msg) -> None:
        stamp = self._stamp_ns(msg.header.stamp)
        if self.history and stamp <= self._stamp_ns(self.history[-1].header.stamp):
            return
        self.history.append(msg)
        if len(self.history) > self.delay:
            self.publisher.publish(self.history[-1 - self.delay])
            self.published += 1

    def close(self) -> None:
        self.spinner.stop()
        self.node.destroy_node()


@pytest.fixture(scope="module")
def graph():
    """bringup (sim, osc, decoder as processes), a probe and the delaying perception node in this process."""
    from graphutil import bringup_graph
    from tog_msgs.msg import EpisodeStatus

    with bringup_graph(probe_name="tog_test_latency_probe") as graph:
        graph["probe"].subscribe(EpisodeStatus, "/episode_status")
        perception = DelayedObjects(DELAY_STEPS)
        try:
            yield {**graph, "perception": perception}
        finally:
            perception.close()


def _run(graph, *args: str) -> dict:
    """One episode of the shipped policy on the hammer (seed 200), its summary. ``--intention-wait 4``:
    the policy's graph knows the perception node's publisher before the first episode."""
    from graphutil import run_grasp, summary

    result = run_grasp(graph, "--intention", "use", "--object", "hammer", "--seed", "200", "--intention-wait", "4",
                       *args)
    assert "Traceback" not in result.stderr, result.stderr
    return summary(result)


def test_with_a_lagging_perception_each_step_acts_on_the_latest_objects_at_or_before_its_state(graph):
    out = _run(graph, "--object-source", PERCEPTION)
    (episode,) = out["results"]
    assert episode["steps"] > DELAY_STEPS and not episode["interrupted"], episode
    lags = {int(k): n for k, n in out["objects_lag_steps"].items()}
    assert sum(lags.values()) == out["answers"]["computed"] > 0, out
    # never fresher than the perception gives (the sim's own /objects are dropped), the freshest
    # when it has come in time (a delayed message still on its way leaves the one before it), and
    # never older than the maximum age (0.5 s: 12 periods)
    assert min(lags) == DELAY_STEPS and max(lags) <= 12, lags
    # before the first objects of the episode (the reset's, DELAY_STEPS steps late) the policy holds
    assert out["stale_objects_held"] >= DELAY_STEPS, out
    assert out["answers"]["computed"] + out["stale_objects_held"] >= episode["steps"]
    assert out["dropped"]["/objects"]["dropped"] > 0, "the sim's own /objects were not dropped"
    assert graph["perception"].published >= out["answers"]["computed"]


def test_objects_older_than_the_maximum_age_are_never_acted_on(graph):
    """A lag of 3 periods (0.12 s) against a maximum age of 0.1 s: every step holds, counted; the arm
    never moves, so the episode fails. Each step holds only after waiting 0.1 s of wall time for
    objects young enough (0.1-0.2 s, on the sim's 0.1 s republish): 125 such waits took 31 s
    beside a training, too close to the default 60 s --timeout on a loaded machine."""
    out = _run(graph, "--object-source", PERCEPTION, "--max-objects-age", "0.1", "--timeout", "600")
    (episode,) = out["results"]
    assert out["answers"]["computed"] == 0 and out["objects_lag_steps"] == {}, out
    assert out["stale_objects_held"] >= episode["steps"] > 0, out
    assert not episode["success"] and not episode["lifted"], episode


def test_with_the_sims_own_objects_every_step_acts_on_the_objects_of_its_own_stamp(graph):
    out = _run(graph)
    (episode,) = out["results"]
    assert episode["success"], episode
    assert out["objects_lag_steps"] == {"0": out["answers"]["computed"]}, out
    assert out["stale_objects_held"] == 0
