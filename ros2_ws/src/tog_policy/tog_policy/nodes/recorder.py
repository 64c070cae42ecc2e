"""Episode recording inside a node: raw subscriptions to every graph topic -> one MCAP bag per episode.

Raw subscriptions hand over the CDR bytes as received (``rclpy.serialize_message`` would add
trailing bytes that rosbags rejects). Each message is stamped in sim time: the latest
``/clock`` this recorder received (the sim publishes ``/clock`` before the state of each step,
so a step's messages carry that step's time). Reliable QoS, deep queues: in lockstep mode
nothing is lost, and recorded counts equal the publishers' own counts.
"""

from __future__ import annotations

import importlib
import threading
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message

from tog_sim import bags
from tog_sim.nodes.common import stamp_to_ns
from tog_sim.topics import CAMERA_IMAGE, CLOCK, INTENTION, RECORDED_TOPICS, TF_STATIC, TOPIC_TYPES

_LATCHED_TOPICS = (INTENTION, TF_STATIC)


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class (there is no rosidl_runtime_py here)."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class EpisodeRecorder:
    """Subscribes the graph's topics raw and writes each episode between ``start`` and ``close``."""

    def __init__(self, node: Node, with_camera: bool = False):
        self.node = node
        self.store = bags.tog_typestore()
        self.topics = {t: TOPIC_TYPES[t] for t in RECORDED_TOPICS}
        if with_camera:
            self.topics[CAMERA_IMAGE] = TOPIC_TYPES[CAMERA_IMAGE]
        self.lock = threading.Lock()
        self.writer: bags.EpisodeBagWriter | None = None
        self.clock_ns = 0
        self.outside = dict.fromkeys(self.topics, 0)  # received while no bag was open
        self.error = ""
        self._clock_cls = message_class(TOPIC_TYPES[CLOCK])
        for topic, type_name in self.topics.items():
            qos = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=(QoSDurabilityPolicy.TRANSIENT_LOCAL if topic in _LATCHED_TOPICS
                                         else QoSDurabilityPolicy.VOLATILE))
            node.create_subscription(message_class(type_name), topic,
                                     lambda data, t=topic: self._on_raw(t, data), qos, raw=True)

    def _on_raw(self, topic: str, data: bytes) -> None:
        with self.lock:
            if topic == CLOCK:
                self.clock_ns = stamp_to_ns(deserialize_message(data, self._clock_cls).clock)
            if self.writer is None:
                self.outside[topic] += 1
                return
            try:
                self.writer.write(topic, self.clock_ns, data)
            except OSError as exc:  # disk full mid-episode: end the bag cleanly, the grasp goes on
                self._fail(f"recording stopped: {exc.strerror}")

    def start(self, path: Path) -> None:
        """Open the episode's bag (raises BagError before the episode if it cannot be written)."""
        bags.check_writable(Path(path).parent)
        with self.lock:
            self.writer = bags.EpisodeBagWriter(path, self.topics, self.store, transient_local=_LATCHED_TOPICS)
            self.error = ""

    def wait_quiet(self, expect_done_status: bool = True, quiet_s: float = 0.3, timeout_s: float = 5.0) -> None:
        """Wait until nothing new arrived for ``quiet_s`` (the episode's last messages are in)."""
        import time

        deadline = time.monotonic() + timeout_s
        last = None
        stable_since = time.monotonic()
        while time.monotonic() < deadline:
            now = self.counts()
            if now != last:
                last, stable_since = now, time.monotonic()
            elif time.monotonic() - stable_since >= quiet_s:
                return
            time.sleep(0.02)

    def counts(self) -> dict[str, int]:
        with self.lock:
            return dict(self.writer.counts) if self.writer is not None else {}

    def close(self, custom: dict[str, str]) -> Path | None:
        """Close the episode's bag with its metadata; returns the .mcap path (None if none open)."""
        with self.lock:
            writer, self.writer = self.writer, None
        if writer is None:
            return None
        try:
            return writer.close(custom if not self.error else {**custom, "recording_error": self.error})
        except OSError as exc:
            self.error = f"closing the bag failed: {exc.strerror}"
            return None

    def close_current(self, reason: str) -> None:
        """Close whatever is open (shutdown, cancel, signal), marking why."""
        self.close({"closed_by": reason})

    def _fail(self, message: str) -> None:
        self.error = message
        writer, self.writer = self.writer, None
        self.node.get_logger().error(message)
        if writer is not None:
            try:
                writer.close({"recording_error": message})
            except OSError:
                writer.abort()
