"""Endpoint matching (tog_ros.common.unmatched / wait_matched), on real rclpy nodes in this
process: what the recorder waits for before an episode, and what the graph tests' probe waits for."""

from __future__ import annotations

import pytest
from rosutil import ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")


def test_endpoints_are_unmatched_until_their_peers_match(rclpy_context):
    import rclpy
    from std_msgs.msg import String

    from tog_ros.common import unmatched, wait_matched

    ours, theirs = rclpy.create_node("tog_test_matching_ours"), rclpy.create_node("tog_test_matching_theirs")
    try:
        sub = ours.create_subscription(String, "/tog_test_matching_a", lambda m: None, 10)
        pub = ours.create_publisher(String, "/tog_test_matching_b", 10)
        # no peer anywhere: matched for a recorder that takes what comes, not for a probe
        assert unmatched(ours, [sub, pub]) == []
        assert unmatched(ours, [sub, pub], need_peer=True) == ["/tog_test_matching_a", "/tog_test_matching_b"]
        assert wait_matched(ours, [sub, pub], 0.2, need_peer=True) == ["/tog_test_matching_a", "/tog_test_matching_b"]
        theirs.create_publisher(String, "/tog_test_matching_a", 10)
        theirs.create_subscription(String, "/tog_test_matching_b", lambda m: None, 10)
        assert wait_matched(ours, [sub, pub], 20.0, need_peer=True) == []
        assert sub.get_publisher_count() == 1 and pub.get_subscription_count() == 1
        # a second publisher on the topic: unmatched again until the subscription has matched it too
        theirs.create_publisher(String, "/tog_test_matching_a", 10)
        assert wait_matched(ours, [sub], 20.0) == []
        assert sub.get_publisher_count() == 2
    finally:
        ours.destroy_node()
        theirs.destroy_node()
