"""tog_policy.nodes.bound: a subscription that tells who published each message.

Each check runs in a child process of its own (a fresh ROS domain, localhost discovery): a
regression here is a segfault, which must fail the test, not end the suite.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from rosutil import fresh_domain_id, ros_available, ros_env

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

CHILD = r'''
import json, sys, time
import rclpy
from std_msgs.msg import String
from tog_policy.nodes.bound import BoundSubscription, publisher_gid
from tog_ros.common import RELIABLE
from tog_ros.executors import make_executor

executor_name, raising = sys.argv[1], sys.argv[2] == "raise"
rclpy.init()
node = rclpy.create_node("tog_test_bound")  # the only node on its executor
got = []

def callback(msg, gid):
    got.append((msg.data, gid))
    if raising:
        raise RuntimeError(f"callback failed on {msg.data}")

sub = BoundSubscription(node, String, "/tog_test_bound", callback, RELIABLE)
pub = node.create_publisher(String, "/tog_test_bound", RELIABLE)
executor = make_executor(executor_name)
executor.add_node(node)
deadline = time.monotonic() + 30.0
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    executor.spin_once(timeout_sec=0.05)
pub.publish(String(data="one"))
raised = ""
deadline = time.monotonic() + 30.0
while not got and time.monotonic() < deadline:
    try:
        executor.spin_once(timeout_sec=0.05)
    except RuntimeError as exc:
        raised = str(exc)
        break
while not raised and raising and time.monotonic() < deadline:  # a task-run callback raises on a later turn
    try:
        executor.spin_once(timeout_sec=0.05)
    except RuntimeError as exc:
        raised = str(exc)
executor.shutdown()
sub.destroy()
try:  # an executor thread may still take from it after destroy(): nothing to take, no exception
    after_destroy = repr(sub.take_data())
except Exception as exc:  # noqa: BLE001 - reported to the test
    after_destroy = f"{type(exc).__name__}: {exc}"
print(json.dumps({"got": [m for m, _ in got], "gid_is_the_publishers": bool(got) and got[0][1] == publisher_gid(pub),
                  "raised": raised, "take_after_destroy": after_destroy}))
node.destroy_node()
rclpy.try_shutdown()
'''


def _child(executor: str, mode: str) -> dict:
    """What the child saw (its JSON line); AssertionError with its stderr if it did not exit 0."""
    result = subprocess.run([sys.executable, "-X", "faulthandler", "-c", CHILD, executor, mode], capture_output=True,
                            text=True, timeout=120, env=ros_env(fresh_domain_id()))
    assert result.returncode == 0, f"exit {result.returncode}: {result.stderr[-3000:]}"
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("executor", ["events", "single"])
def test_a_message_reaches_the_callback_with_its_publishers_gid(executor):
    assert _child(executor, "plain") == {"got": ["one"], "gid_is_the_publishers": True, "raised": "",
                                         "take_after_destroy": "None"}


@pytest.mark.parametrize("executor", ["events", "single"])
def test_a_callbacks_exception_leaves_spin_once_as_a_plain_subscriptions_does(executor):
    """On the events executor with one node, an exception raised inside a Waitable's coroutine
    went through rclpy's task handler, which segfaulted (exit -11) looking the node up; the
    callback now runs in the take and its exception leaves ``spin_once``."""
    assert _child(executor, "raise") == {"got": ["one"], "gid_is_the_publishers": True,
                                         "raised": "callback failed on one", "take_after_destroy": "None"}
