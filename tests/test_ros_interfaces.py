"""tog_msgs round trips between two separate processes over Fast DDS on localhost."""

from __future__ import annotations

import pytest
from rosutil import REPO, fresh_domain_id, python_process, ros_available, ros_env, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")


@pytest.fixture(scope="module")
def ros():
    """rclpy in this process and the echo peer in another, on a fresh domain."""
    import rclpy

    domain = fresh_domain_id()
    env = ros_env(domain)
    with pytest.MonkeyPatch.context() as patch, python_process(REPO / "tests" / "ros_echo_peer.py", env=env) as peer:
        patch.setenv("ROS_DOMAIN_ID", str(domain))
        patch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        peer.wait_for_line("READY")
        rclpy.init()
        node = rclpy.create_node("tog_interface_test")
        try:
            yield node
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        assert peer.stop() == 0, peer.output


def spin(node):
    import rclpy

    rclpy.spin_once(node, timeout_sec=0.05)


def sample_messages():
    from geometry_msgs.msg import Pose, Twist
    from tog_msgs.msg import EpisodeStatus, GraspIntention, ObjectStates, SynergyCommand

    intention = GraspIntention(intention=GraspIntention.HANDOFF, object_name="light_bulb")
    intention.header.frame_id = "base_link"
    intention.header.stamp.sec = 12
    synergy = SynergyCommand(latent=[0.25, -1.5], condition=[1.0, 0.0, 0.0], step=123456789012)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = 0.5, -0.1, 0.205
    pose.orientation.w, pose.orientation.z = 0.8, 0.6
    twist = Twist()
    twist.angular.z = 0.3
    objects = ObjectStates(names=["hammer", "flashlight"], poses=[pose, Pose()], twists=[twist, Twist()])
    status = EpisodeStatus(episode_id=7, step=299, object_name="hammer", intention=GraspIntention.USE,
                           lift_height_m=0.26, distance_to_target_m=0.031, lifted=True, done=True, success=True)
    return [intention, synergy, objects, status]


def test_constants_match_intent_order():
    from tog_msgs.msg import GraspIntention

    from tog_sim.constants import INTENTS

    assert (GraspIntention.USE, GraspIntention.HANDOFF) == (INTENTS.index("use"), INTENTS.index("handoff"))


@pytest.mark.parametrize("index", range(4))
def test_message_round_trip(ros, index):
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    sent = sample_messages()[index]
    name = type(sent).__name__
    qos = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    received = []
    sub = ros.create_subscription(type(sent), f"/echo/out/{name}", received.append, qos)
    pub = ros.create_publisher(type(sent), f"/echo/in/{name}", qos)
    wait_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 10.0,
               lambda: spin(ros), f"discovery of the echo peer for {name}")
    pub.publish(sent)
    wait_until(lambda: bool(received), 10.0, lambda: spin(ros), f"{name} echoed back")
    assert received[0] == sent
    ros.destroy_publisher(pub)
    ros.destroy_subscription(sub)


def test_reset_service_round_trip(ros):
    from tog_msgs.msg import GraspIntention
    from tog_msgs.srv import ResetEpisode

    client = ros.create_client(ResetEpisode, "/echo/reset")
    wait_until(client.service_is_ready, 10.0, lambda: spin(ros), "the reset service")
    for seed, ok in ((42, True), (7, False)):
        future = client.call_async(ResetEpisode.Request(object_name="flashlight",
                                                        intention=GraspIntention.HANDOFF, seed=seed))
        wait_until(future.done, 10.0, lambda: spin(ros), "the reset response")
        response = future.result()
        assert response.success is ok
        assert response.message == f"flashlight:1:{seed}"
        assert response.initial_object_pose.position.x == pytest.approx(seed / 1000.0)


def test_grasp_action_round_trip(ros):
    from rclpy.action import ActionClient
    from tog_msgs.action import Grasp

    client = ActionClient(ros, Grasp, "/echo/grasp")
    wait_until(client.server_is_ready, 10.0, lambda: spin(ros), "the Grasp action server")
    feedback = []
    goal = Grasp.Goal(object_name="hammer", intention=1, timeout_s=2.5, record=True)
    send = client.send_goal_async(goal, feedback_callback=lambda fb: feedback.append(fb.feedback))
    wait_until(send.done, 10.0, lambda: spin(ros), "goal acceptance")
    handle = send.result()
    assert handle.accepted
    result_future = handle.get_result_async()
    # the result follows the feedback, which waits for the feedback topic's match (slow under load)
    wait_until(result_future.done, 70.0, lambda: spin(ros), "the Grasp result")
    result = result_future.result().result
    assert result.success and result.lift_height_m == pytest.approx(5.0)
    assert result.bag_path == "/bags/hammer" and result.message == "done"
    # The feedback travels on a topic of its own and may land after the result: every phase, in order.
    wait_until(lambda: len(feedback) >= 3, 10.0, lambda: spin(ros), "the goal's three feedback messages")
    assert [(f.step, f.phase, f.lift_height_m) for f in feedback] == [(0, "approach", 0.0), (1, "grasp", 0.1),
                                                                      (2, "lift", 0.2)]
    client.destroy()
