"""What every tog node shares: QoS, stamps, counts, refusals, endpoint matching, announcements.

Executors and spin threads are in ``tog_ros.executors``, the intra-process bus in
``tog_ros.intra``, the stamp join in ``tog_ros.stamps``; the names the nodes take from here
(``run_node``, ``SpinThread``, ``subscribe``, ``stamp_to_ns``, ``ns_to_stamp``) are re-exported.
This package imports no tog package: the topic names and configs come from the callers.
"""

from __future__ import annotations

import json
import time
import weakref
from collections import Counter

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from std_srvs.srv import Trigger

from tog_ros import intra
from tog_ros.executors import SpinThread, run_node  # noqa: F401 (re-exported for the nodes)
from tog_ros.intra import subscribe  # noqa: F401 (re-exported for the nodes)
from tog_ros.stamps import ns_to_stamp, stamp_to_ns  # noqa: F401 (re-exported for the nodes)

RELIABLE = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)
"""Graph topics: reliable, deep enough that nothing overflows at the graph's rates."""
LATCHED = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
"""Intent in force, graph configuration, static frames: late joiners get the last values."""


def quat_wxyz_to_xyzw(q) -> tuple[float, float, float, float]:
    """MuJoCo (w, x, y, z) -> ROS (x, y, z, w)."""
    return float(q[1]), float(q[2]), float(q[3]), float(q[0])


def quat_xyzw_to_wxyz(q) -> tuple[float, float, float, float]:
    """ROS (x, y, z, w) -> MuJoCo (w, x, y, z)."""
    return float(q[3]), float(q[0]), float(q[1]), float(q[2])


class NameIndex:
    """Where each of ``names`` sits in a message's name list, cached per list: a graph's commands
    and states carry the same names every step, so the dict is built once, not per message."""

    KEEP = 8
    """Name lists remembered (a sender with names in another order is one more)."""

    def __init__(self, names):
        self.names = tuple(names)
        self._cache: dict[tuple, tuple] = {}

    def lookup(self, msg_names) -> tuple[np.ndarray | None, list[str]]:
        """(positions in ``msg_names`` of ``names`` in order, []) or (None, the names missing)."""
        key = tuple(msg_names)
        hit = self._cache.get(key)
        if hit is None:
            index = {n: k for k, n in enumerate(key)}
            missing = [n for n in self.names if n not in index]
            hit = (None if missing else np.array([index[n] for n in self.names], dtype=np.intp), missing)
            if len(self._cache) >= self.KEEP:
                self._cache.clear()
            self._cache[key] = hit
        return hit


class PublishCounts:
    """Publishes for a node and counts what it publishes per topic, served as JSON by
    ``~/publish_counts`` (Trigger). On a context with an intra-process bus (``tog_ros.intra``)
    a message only bus subscribers listen to is handed to them without DDS."""

    def __init__(self, node: Node):
        self.counts: Counter[str] = Counter()
        self._topics: dict = {}  # publisher -> its topic name (a C call each time it is asked)
        self._bus = intra.bus_of(node)
        node.create_service(Trigger, "~/publish_counts", self._serve)

    def publish(self, publisher, msg) -> None:
        intra.publish(publisher, msg, self._bus)
        topic = self._topics.get(publisher)
        if topic is None:
            topic = self._topics[publisher] = publisher.topic_name
        self.counts[topic] += 1

    def _serve(self, _request, response):
        response.success = True
        response.message = json.dumps(dict(self.counts))
        return response


class Rejections:
    """Commands a node refused, counted by reason and logged (throttled) with what to fix.

    ``reject(reason, message)`` counts ``reason`` (a short key: ``non_finite_effort``,
    ``latent_outside_box``, ...) and logs ``message``, which names the field and the limit.
    The counts are served as JSON by ``~/rejections`` (std_srvs/Trigger).
    """

    LOG_PERIOD_S = 1.0
    """Each reason is logged at most this often (a flood of one kind hides no other kind)."""

    def __init__(self, node: Node):
        self._node = node
        self.counts: Counter[str] = Counter()
        self._logged_at: dict[str, float] = {}
        node.create_service(Trigger, "~/rejections", self._serve)

    def reject(self, reason: str, message: str) -> None:
        self.counts[reason] += 1
        now = time.monotonic()
        if now - self._logged_at.get(reason, -self.LOG_PERIOD_S) >= self.LOG_PERIOD_S:
            self._logged_at[reason] = now
            self._node.get_logger().error(f"{message} ({self.counts[reason]} rejected for {reason} so far)")

    def _serve(self, _request, response):
        response.success = True
        response.message = json.dumps(dict(self.counts))
        return response


class DeferredFallbacks:
    """Stamps whose command was rejected, waiting ``after_s`` for a valid command of the same stamp.

    A rejected command must not take the stamp's slot: another publisher's valid command for
    that stamp (the policy's) still wins. Only when none has come ``after_s`` after the
    rejection does the node fall back (the OSC holds the arm, the decoder repeats its last good
    target), so the lockstep sim is never left waiting. Entries older than ``expire_s`` (at least
    ``after_s`` plus that) go.
    """

    def __init__(self, after_s: float, expire_s: float = 10.0, keep: int = 64):
        self.keep, self._expire_margin_s = keep, expire_s
        self._since: dict[int, float] = {}
        self.set_wait(after_s)

    def set_wait(self, after_s: float) -> None:
        """Wait ``after_s`` from now on, the stamps waiting now included."""
        self.after_s = after_s
        self.expire_s = after_s + self._expire_margin_s

    def defer(self, stamp: int, now: float) -> None:
        self._since.setdefault(stamp, now)
        while len(self._since) > self.keep:  # the first deferred goes (a restarted sim's stamps are lower)
            del self._since[next(iter(self._since))]

    def settle(self, stamp: int) -> None:
        """A valid command answered ``stamp``: no fallback for it."""
        self._since.pop(stamp, None)

    def due(self, now: float) -> list[int]:
        """Stamps whose fallback is due (oldest first); expired ones are dropped."""
        for stamp in [s for s, t in self._since.items() if now - t > self.expire_s]:
            del self._since[stamp]
        return sorted(s for s, t in self._since.items() if now - t >= self.after_s)


def warn_on_extra_publishers(node: Node, topics: tuple[str, ...], period_s: float = 1.0):
    """Warn once when a command topic has more than one publisher (and again after it had one).

    Commands of two sources for the same stamp race each other; the warning names them."""
    warned: dict[str, bool] = dict.fromkeys(topics, False)

    def check() -> None:
        for topic in topics:
            infos = node.get_publishers_info_by_topic(topic)
            if len(infos) > 1 and not warned[topic]:
                names = ", ".join(sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos))
                node.get_logger().warning(f"{len(infos)} publishers on {topic} ({names}): their commands race "
                                          "for the same stamps; stop all but one")
                warned[topic] = True
            elif len(infos) <= 1:
                warned[topic] = False

    return steady_timer(node, period_s, check)


def unmatched(node: Node, endpoints, need_peer: bool = False) -> list[str]:
    """Topics of ``endpoints`` (publishers and subscriptions of ``node``) not yet matched with every
    peer the graph knows on them: a publisher with every subscription, a subscription with every
    publisher. DDS matching lags discovery, and a message sent before the match is not received.
    ``need_peer``: a topic with no peer known yet counts as unmatched too (a probe waiting for the
    graph); without it, as matched (a recorder that takes what comes)."""
    missing = []
    for endpoint in endpoints:
        if hasattr(endpoint, "get_subscription_count"):  # a publisher
            known, have = node.count_subscribers(endpoint.topic_name), endpoint.get_subscription_count()
        else:
            known, have = node.count_publishers(endpoint.topic_name), endpoint.get_publisher_count()
        if have < known or (need_peer and known < 1):
            missing.append(endpoint.topic_name)
    return missing


def wait_matched(node: Node, endpoints, timeout_s: float, need_peer: bool = False) -> list[str]:
    """Wait until ``unmatched(node, endpoints, need_peer)`` is empty, at most ``timeout_s``; returns
    what is still unmatched. Matching runs in the middleware's threads: no spinning is needed."""
    deadline = time.monotonic() + timeout_s
    while (missing := unmatched(node, endpoints, need_peer)) and time.monotonic() < deadline:
        time.sleep(0.02)
    return missing


def steady_timer(node: Node, period_s: float, callback):
    """A timer on the steady clock: with use_sim_time the ROS clock stands still while the sim
    waits, so watchdogs and republishing must not run on it."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def publish_graph_config(node: Node, topic: str, fields: dict) -> None:
    """Publish what this node runs with (hashes, rates, gains) on the latched ``topic`` (the
    graph's /tog/graph_config, ``tog_sim.topics.GRAPH_CONFIG``).

    The message is std_msgs/String holding JSON ``{"node": name, "fields": {...}}``; the policy
    node compares these fields with its checkpoint's fingerprint and refuses a mismatch.
    """
    from std_msgs.msg import String

    publisher = _GRAPH_CONFIG_PUBLISHERS.get(node)
    if publisher is None:
        publisher = node.create_publisher(String, topic, LATCHED)
        _GRAPH_CONFIG_PUBLISHERS[node] = publisher
    publisher.publish(String(data=json.dumps({"node": node.get_name(), "fields": fields}, sort_keys=True)))


_GRAPH_CONFIG_PUBLISHERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""node -> its /tog/graph_config publisher (kept here, not as an attribute the node never declared)."""
