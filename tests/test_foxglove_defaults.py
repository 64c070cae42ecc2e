"""``ros2 run tog_sim foxglove`` as the README gives it, no parameters: it serves on
``ws://127.0.0.1:8765``, advertises every graph topic the README lists (``/intention`` among
them) and ``/tog/scene``, and a client that connects after a latched ``/intention`` was published
still gets it, decoded from the channel's own schema (the Foxglove client and decoder of
tests/test_foxglove.py). The node runs alone: nothing here needs the sim."""

from __future__ import annotations

import fcntl
import os
import re

import pytest
from rosutil import DOMAIN_LOCK_DIR, Process, ros_available, ros_env, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

README_TOPICS = {  # README "Watch it": what the server serves, with the types the channels advertise
    "/joint_states": "sensor_msgs/msg/JointState", "/objects": "tog_msgs/msg/ObjectStates",
    "/episode_status": "tog_msgs/msg/EpisodeStatus", "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage", "/robot_description": "std_msgs/msg/String",
    "/tog/graph_config": "std_msgs/msg/String", "/intention": "tog_msgs/msg/GraspIntention",
    "/clock": "rosgraph_msgs/msg/Clock", "/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
}


@pytest.fixture()
def default_port():
    """The default port 8765 for this test alone: a lock file, so that concurrent runs of the suite
    take turns (anything else on the port fails the test, naming it)."""
    DOMAIN_LOCK_DIR.mkdir(mode=0o777, exist_ok=True)
    fd = os.open(DOMAIN_LOCK_DIR / "foxglove_8765.lock", os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield 8765
    finally:
        os.close(fd)


def test_the_default_server_binds_loopback_8765_and_serves_a_latched_intention_to_a_late_client(
        rclpy_context, default_port):
    import rclpy
    from test_foxglove import FoxgloveClient, ros2msg_decoder
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED

    node = rclpy.create_node("tog_test_intention_publisher")
    publisher = node.create_publisher(GraspIntention, "/intention", LATCHED)
    sent = GraspIntention(intention=GraspIntention.HANDOFF, object_name="light_bulb")
    sent.header.frame_id = "hri_stack"
    publisher.publish(sent)
    client = None
    try:
        with Process(["ros2", "run", "tog_sim", "foxglove"], env=ros_env(int(os.environ["ROS_DOMAIN_ID"]))) as server:
            line = server.wait_for_line("Foxglove WebSocket server on ws://", timeout_s=60)
            url = re.search(r"ws://[^:]+:\d+", line).group(0)
            assert url == f"ws://127.0.0.1:{default_port}", line
            client = FoxgloveClient(url)
            wait_until(lambda: client.pump(0.2) or {*README_TOPICS, "/tog/scene"} <= {c["topic"] for c in
                                                                                  client.channels.values()},
                       30.0, what="the server advertising the README's channels")
            channels = {c["topic"]: c for c in client.channels.values()}
            assert {t: channels[t]["schemaName"] for t in README_TOPICS} == README_TOPICS
            assert channels["/intention"]["encoding"] == "cdr"
            client.subscribe_all()
            wait_until(lambda: client.pump(0.2) or client.got("/intention"), 30.0,
                       what="the latched /intention at the late client")
            got = ros2msg_decoder(channels["/intention"])(client.got("/intention")[-1][1])
            assert (got.intention, got.object_name, got.header.frame_id) == (GraspIntention.HANDOFF, "light_bulb",
                                                                              "hri_stack")
    finally:
        if client is not None:
            client.close()
        node.destroy_node()
    assert server.proc.returncode == 0 and "Traceback" not in server.output, server.output
