"""``ros2 run tog_sim perceive``: a stand-in perception node, the sim's object poses as a camera
pipeline would report them.

Subscribes ``input_topic`` (default ``/objects``: the sim's true poses) and ``/episode_status``;
publishes ``output_topic`` (default ``/perception/objects``; tog_msgs/ObjectStates, the same
names, no velocities: twists are zero), each estimate stamped with the frame it describes
(``tog_sim.perception.PoseEstimator``: per-episode latency of 0-4 frames and bias, per-frame noise,
dropouts that publish nothing). The camera's figures are parameters, defaulting to the training
randomization's ``PERCEPTION`` (5 mm / 2 deg bias, 5 mm / 3 deg noise, 0-160 ms at 25 Hz, 2%
dropouts of 1-5 frames); ``seed`` makes a run repeatable. Its counts and rate are on
``/diagnostics`` (``tog_sim.health.perception_health``).

To feed a policy, the estimates take the place of the sim's ``/objects``: the sim publishes its
true poses elsewhere and the policy is bound to this node as its object source::

    ros2 run tog_sim sim --ros-args -r /objects:=/sim/objects
    ros2 run tog_sim perceive --ros-args -p input_topic:=/sim/objects -p output_topic:=/objects
    ros2 run tog_policy grasp --intention use --object-source perceive
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import Pose, Twist
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from tog_msgs.msg import EpisodeStatus, ObjectStates

from tog_ros.common import RELIABLE, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz
from tog_ros.diagnostics import DiagnosticsPublisher, Health, Window
from tog_ros.executors import run_node
from tog_sim.health import perception_health
from tog_sim.perception import PoseEstimator
from tog_sim.randomization import PERCEPTION, RandomizationConfig
from tog_sim.topics import EPISODE_STATUS, OBJECTS

PERCEPTION_OBJECTS = "/perception/objects"


class PerceiveNode(Node):
    """Republishes ``/objects`` through the camera model (see the module docstring)."""

    def __init__(self):
        super().__init__("perceive")
        fields = {name: self.declare_parameter(name, value, ParameterDescriptor(description=f"camera model: {name}"))
                  .value for name, value in PERCEPTION.items()}
        seed = self.declare_parameter("seed", 0, ParameterDescriptor(description="random seed of the draws")).value
        self.input = self.declare_parameter("input_topic", OBJECTS).value
        self.output = self.declare_parameter("output_topic", PERCEPTION_OBJECTS).value
        if self.input == self.output:
            raise ValueError(f"input_topic and output_topic are both {self.input}: remap the sim's /objects elsewhere "
                             "(see ros2 run tog_sim perceive's docstring)")
        self.config = RandomizationConfig(profile="custom", **fields)  # ValueError names a bad field
        self._rng = np.random.default_rng(int(seed))
        self._estimator: PoseEstimator | None = None
        self._names: list[str] = []
        self._episode = None
        self.published = self.dropped = 0
        self._window = Window()  # the estimates published since the previous /diagnostics status
        self.diagnostics = DiagnosticsPublisher(self, "tog_sim: perceive", self.health)
        self._pub = self.create_publisher(ObjectStates, self.output, RELIABLE)
        self.create_subscription(ObjectStates, self.input, self._on_objects, RELIABLE)
        self.create_subscription(EpisodeStatus, EPISODE_STATUS, self._on_status, RELIABLE)
        self.get_logger().info(f"{self.input} -> {self.output}: latency 0-{self.config.perception_max_latency_steps} "
                               f"frames, dropout rate {self.config.perception_dropout_rate}")

    def health(self, window_s: float) -> Health:
        """This node's /diagnostics status (``tog_sim.health.perception_health``)."""
        window = self._window.delta({"published": self.published})["published"]
        return perception_health(self.published, self.dropped, window, window_s, self.input, self.output)

    def _on_status(self, msg: EpisodeStatus) -> None:
        if self._episode is not None and msg.episode_id != self._episode and self._estimator is not None:
            self._estimator.new_episode()
        self._episode = msg.episode_id

    def _on_objects(self, msg: ObjectStates) -> None:
        names = list(msg.names)
        if len(msg.poses) != len(names) or not names:
            self.get_logger().warn(f"{self.input}: {len(names)} names and {len(msg.poses)} poses: ignored",
                                   throttle_duration_sec=5.0)
            return
        if names != self._names:
            self._names = names
            self._estimator = PoseEstimator(self.config, len(names), self._rng)
        pos = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses])
        quat = np.array([quat_xyzw_to_wxyz((p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))
                         for p in msg.poses])
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
            self.get_logger().warn(f"{self.input}: a non-finite pose: ignored", throttle_duration_sec=5.0)
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        est = self._estimator.estimate(stamp_ns, pos, quat)
        if est is None:
            self.dropped += 1
            return
        out = ObjectStates()
        out.header.frame_id = msg.header.frame_id
        out.header.stamp.sec, out.header.stamp.nanosec = divmod(est.stamp_ns, 1_000_000_000)
        out.names = names
        for p, q in zip(est.positions, est.quats):
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p)
            x, y, z, w = quat_wxyz_to_xyzw(q)
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
                float(x), float(y), float(z), float(w))
            out.poses.append(pose)
            out.twists.append(Twist())
        self._pub.publish(out)
        self.published += 1


def main() -> None:
    """Entry point of ``ros2 run tog_sim perceive``."""
    sys.exit(run_node(PerceiveNode))


if __name__ == "__main__":
    main()
