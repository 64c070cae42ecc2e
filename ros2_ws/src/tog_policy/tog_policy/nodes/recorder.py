"""Episode recording inside a node: raw subscriptions to every graph topic -> one MCAP bag per episode.

A bag is opened before the reset and records from the episode's first stamp (the reset's
answer carries it) on: anything stamped earlier (the previous episode's republished state)
stays out. Raw subscriptions hand over the CDR bytes as received (``rclpy.serialize_message`` would add
trailing bytes that rosbags rejects). Each message is stamped in sim time: its own header stamp (every
graph message copies the stamp of the state it answers), or the latest ``/clock`` for the
few without one. Reliable QoS, deep queues: in lockstep mode
nothing is lost, and recorded counts equal the publishers' own counts.
"""

from __future__ import annotations

import importlib
import struct
import threading
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message

from tog_ros.common import stamp_to_ns, steady_timer, unmatched, wait_matched
from tog_sim import bags
from tog_sim.topics import (
    CAMERA_IMAGE,
    CLOCK,
    EPISODE_STATUS,
    INTENTION,
    JOINT_STATES,
    RECORDED_TOPICS,
    TF,
    TF_STATIC,
    TOPIC_TYPES,
)

_LATCHED_TOPICS = (INTENTION, TF_STATIC)


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class (there is no rosidl_runtime_py here)."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


_UNSTAMPED = (INTENTION, TF_STATIC)


def sim_stamp_ns(topic: str, data: bytes) -> int | None:
    """The sim-time stamp a raw message carries, read straight from its CDR bytes.

    Every graph message but /intention starts with a stamp right after the 4-byte CDR
    encapsulation header (a std_msgs/Header, or /clock's Time); /tf starts with the transform
    count, then the first transform's header. None where there is no sim stamp to read.
    """
    if topic in _UNSTAMPED or len(data) < 12 or data[1] != 1:  # 1 = little-endian CDR
        return None
    offset = 4
    if topic == TF:
        if int.from_bytes(data[4:8], "little") == 0 or len(data) < 16:
            return None
        offset = 8
    sec, nanosec = struct.unpack_from("<iI", data, offset)
    return sec * 1_000_000_000 + nanosec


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
        self._episode_start: int | None = None
        self._pending: list = []
        self._static: bytes | None = None
        self.outside = dict.fromkeys(self.topics, 0)  # received while no bag was open
        self.error = ""
        self._clock_cls = message_class(TOPIC_TYPES[CLOCK])
        self._status_cls = message_class(TOPIC_TYPES[EPISODE_STATUS])
        self.done_stamp: int | None = None  # the open bag's done /episode_status, once written
        self.last_state_stamp: int | None = None  # the open bag's latest /joint_states
        self.subscriptions = {}
        for topic, type_name in self.topics.items():
            qos = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=(QoSDurabilityPolicy.TRANSIENT_LOCAL if topic in _LATCHED_TOPICS
                                         else QoSDurabilityPolicy.VOLATILE))
            self.subscriptions[topic] = node.create_subscription(
                message_class(type_name), topic, lambda data, t=topic: self._on_raw(t, data), qos, raw=True)
        steady_timer(node, bags.FLUSH_PERIOD_S / 10, self._flush_due)

    def unmatched_topics(self) -> list[str]:
        """Recorded topics whose subscription has not yet matched every publisher the graph knows
        for it (``tog_ros.common.unmatched``)."""
        return unmatched(self.node, list(self.subscriptions.values()))

    def wait_matched(self, timeout_s: float = 10.0) -> list[str]:
        """Wait until ``unmatched_topics()`` is empty (at most ``timeout_s``); returns what is still unmatched."""
        return wait_matched(self.node, list(self.subscriptions.values()), timeout_s)

    def _on_raw(self, topic: str, data: bytes) -> None:
        with self.lock:
            if topic == CLOCK:
                self.clock_ns = stamp_to_ns(deserialize_message(data, self._clock_cls).clock)
            if topic == TF_STATIC:
                self._static = data  # latched once by the sim; every bag starts with it
            stamp = sim_stamp_ns(topic, data)
            if self.writer is None:
                self.outside[topic] += 1  # between episodes
                return
            if self._episode_start is None:  # the reset's answer (the episode's first stamp) is pending
                self._pending.append((topic, stamp, data))
                return
            self._write(topic, stamp, data)

    def _flush_due(self) -> None:
        """Steady timer: an open bag reaches the disk at least once a second, also while no message comes."""
        with self.lock:
            if self.writer is None:
                return
            try:
                self.writer.flush_if_due()
            except OSError as exc:
                self._fail(f"recording stopped: {exc.strerror or exc}")

    def _write(self, topic: str, stamp: int | None, data: bytes) -> None:
        """Write one message of the episode; anything stamped before its first state stays out."""
        if stamp is not None and stamp < self._episode_start:
            self.outside[topic] += 1  # the previous episode's state (e.g. republished while idle)
            return
        try:
            self.writer.write(topic, stamp if stamp is not None else self.clock_ns, data)
        except OSError as exc:  # disk full mid-episode: end the bag cleanly, the grasp goes on
            self._fail(f"recording stopped: {exc.strerror or exc}")
            return
        if topic == JOINT_STATES:
            self.last_state_stamp = stamp
        elif topic == EPISODE_STATUS and deserialize_message(data, self._status_cls).done:
            self.done_stamp = stamp

    def begin_episode(self, start_stamp_ns: int) -> None:
        """The episode's first stamp (from the reset's answer): flush what arrived before it."""
        with self.lock:
            self._episode_start = int(start_stamp_ns)
            pending, self._pending = self._pending, []
            for topic, stamp, data in pending:
                if self.writer is not None:
                    self._write(topic, stamp, data)

    def start(self, path: Path, start_custom: dict[str, str] | None = None) -> None:
        """Open the episode's bag (raises BagError before the episode if it cannot be written);
        ``start_custom``: what is known already (object, intent, seed), kept for ``bag_reindex``."""
        bags.check_writable(Path(path).parent)
        missing = self.wait_matched()
        if missing:  # go on: the episode matters more than its bag's first messages
            self.node.get_logger().warning(
                f"recording: {', '.join(missing)} not yet matched with every publisher after 10 s; "
                "the bag may miss their first messages")
        with self.lock:
            self.writer = bags.EpisodeBagWriter(path, self.topics, self.store, transient_local=_LATCHED_TOPICS,
                                                start_custom=start_custom)
            self._episode_start = None
            self._pending = []
            self.error = ""
            self.done_stamp = self.last_state_stamp = None
            if self._static is not None:
                self.writer.write(TF_STATIC, max(self.clock_ns, 0), self._static)

    def final_state_written(self) -> bool:
        """The bag holds the episode's done /episode_status and the /joint_states of the same stamp."""
        with self.lock:
            return (self.writer is None or self.error != "" or
                    (self.done_stamp is not None and self.last_state_stamp is not None
                     and self.last_state_stamp >= self.done_stamp))

    def wait_quiet(self, expect_done_status: bool = True, quiet_s: float = 0.3, timeout_s: float = 5.0) -> None:
        """Wait until the episode's last messages are in: with ``expect_done_status`` (an episode
        that ran to its end) until its final state is written (``final_state_written``: a condition,
        not a pause, so a starved process does not close the bag early), then in any case until
        nothing new arrived for ``quiet_s`` (the commands answering the last state). At most
        ``timeout_s`` in all."""
        deadline = time.monotonic() + timeout_s
        while expect_done_status and not self.final_state_written() and time.monotonic() < deadline:
            time.sleep(0.01)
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
