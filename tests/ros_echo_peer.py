"""A second process for the interface round-trip tests: echoes every tog_msgs message,
serves ResetEpisode and the Grasp action with answers derived from the request.

Topics: /echo/in/<Type> -> /echo/out/<Type> for each message type.
Service /echo/reset: success = (seed is even); message = "object:intention:seed";
initial_object_pose.position.x = seed / 1000.
Action /echo/grasp: feedback step 0..2 (phase "approach", "grasp", "lift", lift_height_m = step / 10),
sent once the goal's client is matched on the feedback topic (the client's feedback subscription and
its goal request are announced apart, so the goal can come first; a feedback message sent before
the server's writer has matched the client's reader is lost, as the topic is volatile);
result success = (object_name == "hammer"), lift_height_m = timeout_s * 2,
bag_path = "/bags/<object>" when record, message = "done".
Prints READY once everything is created; exits 0 on SIGINT.
"""

import time

import rclpy
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from tog_msgs.action import Grasp
from tog_msgs.msg import EpisodeStatus, GraspIntention, ObjectStates, SynergyCommand
from tog_msgs.srv import ResetEpisode

MESSAGE_TYPES = (GraspIntention, SynergyCommand, ObjectStates, EpisodeStatus)


class EchoPeer(Node):
    def __init__(self) -> None:
        super().__init__("tog_echo_peer")
        qos = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        self._pubs = {}
        for msg_type in MESSAGE_TYPES:
            name = msg_type.__name__
            self._pubs[name] = self.create_publisher(msg_type, f"/echo/out/{name}", qos)
            self.create_subscription(msg_type, f"/echo/in/{name}", self._pubs[name].publish, qos)
        self.create_service(ResetEpisode, "/echo/reset", self._reset)
        self._action = ActionServer(self, Grasp, "/echo/grasp", self._grasp)
        # rclpy does not expose the action server's feedback writer: a writer of our own on the same
        # topic, matched in the same discovery pass, tells when the client's reader is matched.
        self._feedback_probe = self.create_publisher(Grasp.Impl.FeedbackMessage, "/echo/grasp/_action/feedback", 10)

    def _reset(self, request, response):
        response.success = request.seed % 2 == 0
        response.message = f"{request.object_name}:{request.intention}:{request.seed}"
        response.initial_object_pose.position.x = request.seed / 1000.0
        return response

    def _grasp(self, goal_handle):
        goal = goal_handle.request
        start = time.monotonic()
        while self._feedback_probe.get_subscription_count() < 1 and time.monotonic() < start + 60.0:
            time.sleep(0.01)
        matched = self._feedback_probe.get_subscription_count() >= 1
        print(f"feedback writer {'matched' if matched else 'NOT matched'} after {time.monotonic() - start:.2f} s",
              flush=True)
        for step, phase in enumerate(("approach", "grasp", "lift")):
            feedback = Grasp.Feedback(step=step, phase=phase, lift_height_m=step / 10.0)
            goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        return Grasp.Result(success=goal.object_name == "hammer", lift_height_m=goal.timeout_s * 2,
                            bag_path=f"/bags/{goal.object_name}" if goal.record else "", message="done")


def main() -> None:
    rclpy.init()
    node = EchoPeer()
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    print("READY", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
