"""Intra-process delivery (tog_ros.intra) with real rclpy nodes over Fast DDS in this process.

A message that only bus subscriptions listen to reaches them as the very object published, in
order, and nothing of it goes to DDS; once anyone else listens (a node of another context, a
subscription made outside the bus) it goes to DDS and the bus subscriptions still get each
message once; a publish from a thread other than the spinning one goes to DDS; a chain of
deliveries that never ends starves no service; latched topics stay on DDS; a use_sim_time node's
clock follows a /clock delivered on the bus. The lockstep graph composed in one process on the
bus (``grasp --composed``) is tested against the trainer's env in test_graph_composed.py.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest
from rosutil import ros_available, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

TOPIC = "/tog_test_intra"


class Talker:
    """A node that publishes an increasing Int64 through PublishCounts, from its executor's thread
    (a steady timer) or from the caller's."""

    def __init__(self, name: str, period_s: float | None = 0.005, qos=None):
        import rclpy
        from std_msgs.msg import Int64

        from tog_ros.common import RELIABLE, PublishCounts, steady_timer

        self.node = rclpy.create_node(name)
        self.counts = PublishCounts(self.node)
        self.publisher = self.node.create_publisher(Int64, TOPIC, qos or RELIABLE)
        self.sent: list = []
        self._type = Int64
        self.running = True
        self.ticks = 0
        if period_s is not None:
            steady_timer(self.node, period_s, self.tick)

    def tick(self) -> None:
        if self.running:
            msg = self._type(data=len(self.sent))
            self.sent.append(msg)
            self.counts.publish(self.publisher, msg)
        self.ticks += 1

    def stop_publishing(self) -> None:
        """Stop, and wait until two ticks have passed since: one in flight when ``running`` went
        False has then published its message (so ``sent`` is final)."""
        self.running = False
        then = self.ticks
        wait_until(lambda: self.ticks >= then + 2, 10.0, what="the talker's timer passing twice")


def delivered(*listeners_and_counts) -> Callable[[], bool]:
    """True once each (listener, count) pair's listener has ``count`` messages."""
    return lambda: all(len(listener.got) >= count for listener, count in listeners_and_counts)


class Listener:
    def __init__(self, name: str, on_bus: bool = True, qos=None, context=None):
        import rclpy
        from std_msgs.msg import Int64

        from tog_ros import intra
        from tog_ros.common import RELIABLE

        self.node = rclpy.create_node(name, context=context)
        self.got: list = []
        make = intra.subscribe if on_bus else (lambda node, *a: node.create_subscription(*a))
        make(self.node, Int64, TOPIC, self.got.append, qos or RELIABLE)

    def values(self) -> list[int]:
        return [m.data for m in self.got]


def _spin(*nodes, bus=None):
    from tog_ros.executors import SpinThread, make_executor

    executor = make_executor("events")
    for node in nodes:
        executor.add_node(node)
    return SpinThread(executor, "tog_test_intra_spin", bus)


def _consecutive(values: list[int]) -> bool:
    return values == list(range(values[0], values[0] + len(values))) if values else True


def test_only_bus_subscribers_get_the_published_objects_in_order_and_nothing_goes_to_dds(rclpy_context):
    from tog_ros import intra

    bus = intra.enable()
    talker, listener = Talker("tog_test_intra_talker"), Listener("tog_test_intra_listener")
    spinner = _spin(talker.node, listener.node, bus=bus)
    try:
        wait_until(lambda: len(listener.got) >= 50, 10.0, what="50 messages on the bus")
        talker.stop_publishing()
        wait_until(delivered((listener, len(talker.sent))), 10.0, what="every message sent on the bus")
    finally:
        assert spinner.stop()
    assert listener.values() == list(range(len(talker.sent))), "lost, extra or reordered messages"
    assert all(a is b for a, b in zip(listener.got, talker.sent)), "bus messages are handed over as published"
    assert bus.local[TOPIC] == len(talker.sent) and bus.to_dds[TOPIC] == 0
    for each in (talker, listener):
        each.node.destroy_node()


def test_another_listener_sends_the_topic_through_dds_and_the_bus_subscriber_gets_each_message_once(rclpy_context):
    import rclpy

    from tog_ros import intra

    bus = intra.enable()
    talker, listener = Talker("tog_test_intra_talker2"), Listener("tog_test_intra_listener2")
    spinner = _spin(talker.node, listener.node, bus=bus)
    other = rclpy.Context()
    rclpy.init(context=other)  # another participant: a process of its own, as far as DDS can tell
    outsider = Listener("tog_test_intra_outsider", on_bus=False, context=other)
    outside_spin = _spin_in(other, outsider.node)
    try:
        wait_until(lambda: talker.publisher.get_subscription_count() >= 2, 15.0, what="the outsider matched")
        wait_until(lambda: len(outsider.got) >= 50, 15.0, what="50 messages through DDS to the other participant")
        talker.stop_publishing()
        wait_until(lambda: len(listener.got) >= len(talker.sent)
                   and outsider.values()[-1:] == [len(talker.sent) - 1], 15.0, what="the last message at both listeners")
    finally:
        assert spinner.stop() and outside_spin.stop()
    values = listener.values()
    assert values == list(range(len(talker.sent))), "the bus subscriber lost or got twice a message"
    assert bus.to_dds[TOPIC] >= 50, bus.counts()
    outside = outsider.values()
    assert _consecutive(outside) and outside[-1] == len(talker.sent) - 1
    assert all(a is not b for a, b in zip(listener.got[-20:], talker.sent[-20:])), "DDS delivers copies"
    for each in (talker, listener):
        each.node.destroy_node()
    outsider.node.destroy_node()
    rclpy.try_shutdown(context=other)


def _spin_in(context, node):
    from tog_ros.executors import SpinThread, make_executor

    executor = make_executor("events", context=context)
    executor.add_node(node)
    return SpinThread(executor, "tog_test_intra_other")


def test_a_subscription_outside_the_bus_counts_as_a_listener_too(rclpy_context):
    """A recorder's raw subscription, a time source: same process, not on the bus, so DDS."""
    from tog_ros import intra

    bus = intra.enable()
    talker, listener = Talker("tog_test_intra_talker3"), Listener("tog_test_intra_listener3")
    plain = Listener("tog_test_intra_plain", on_bus=False)
    spinner = _spin(talker.node, listener.node, plain.node, bus=bus)
    try:
        wait_until(lambda: len(plain.got) >= 30, 10.0, what="30 messages to the plain subscription")
        talker.stop_publishing()
        wait_until(delivered((listener, len(talker.sent)), (plain, len(talker.sent))), 10.0,
                   what="every message sent at both subscriptions")
    finally:
        assert spinner.stop()
    assert listener.values() == list(range(len(talker.sent)))
    assert bus.local[TOPIC] == 0 and bus.to_dds[TOPIC] == len(talker.sent)
    for each in (talker, listener, plain):
        each.node.destroy_node()


def test_a_publish_from_another_thread_goes_through_dds(rclpy_context):
    from tog_ros import intra

    bus = intra.enable()
    talker = Talker("tog_test_intra_talker4", period_s=None)
    listener = Listener("tog_test_intra_listener4")
    spinner = _spin(talker.node, listener.node, bus=bus)
    try:
        wait_until(lambda: talker.publisher.get_subscription_count() >= 1, 10.0, what="the listener matched")
        for _ in range(20):  # this thread is not the spinning one
            talker.tick()
        wait_until(lambda: len(listener.got) >= 20, 10.0, what="20 messages published from this thread")
    finally:
        assert spinner.stop()
    assert listener.values() == list(range(20))
    assert bus.local[TOPIC] == 0 and bus.to_dds[TOPIC] == 20
    for each in (talker, listener):
        each.node.destroy_node()


def test_a_chain_that_never_ends_starves_no_service(rclpy_context):
    """Two nodes answering each other on the bus forever (a lockstep episode that never ends): a
    service of the same executor still answers, and a timer still ticks."""
    import rclpy
    from std_msgs.msg import Int64
    from std_srvs.srv import Trigger

    from tog_ros import intra
    from tog_ros.common import RELIABLE, PublishCounts, steady_timer

    bus = intra.enable()
    ping, pong = rclpy.create_node("tog_test_intra_ping"), rclpy.create_node("tog_test_intra_pong")
    counts = {n: PublishCounts(n) for n in (ping, pong)}
    to_pong = ping.create_publisher(Int64, "/tog_test_intra_a", RELIABLE)
    to_ping = pong.create_publisher(Int64, "/tog_test_intra_b", RELIABLE)
    rounds = [0]

    def on_ping(msg):
        rounds[0] += 1
        counts[ping].publish(to_pong, Int64(data=msg.data + 1))

    intra.subscribe(ping, Int64, "/tog_test_intra_b", on_ping, RELIABLE)
    intra.subscribe(pong, Int64, "/tog_test_intra_a", lambda m: counts[pong].publish(to_ping, Int64(data=m.data + 1)),
                    RELIABLE)
    ticks: list[float] = []
    steady_timer(pong, 0.01, lambda: ticks.append(time.monotonic()))
    started = threading.Event()

    def serve(_request, response):
        if not started.is_set():  # the first call starts the chain from the spinning thread
            started.set()
            counts[ping].publish(to_pong, Int64(data=0))
        response.success = True
        response.message = str(rounds[0])
        return response

    pong.create_service(Trigger, "/tog_test_intra_trigger", serve)
    spinner = _spin(ping, pong, bus=bus)
    caller = rclpy.create_node("tog_test_intra_caller")
    client = caller.create_client(Trigger, "/tog_test_intra_trigger")
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        answers = []
        for _ in range(5):
            future = client.call_async(Trigger.Request())
            rclpy.spin_until_future_complete(caller, future, timeout_sec=5.0)
            assert future.done(), "the service starved behind the chain"
            answers.append(int(future.result().message))
            wait_until(lambda: rounds[0] > answers[-1], 5.0, what="the chain running on past the answer")
        ticks_then = len(ticks)
        wait_until(lambda: len(ticks) > ticks_then, 5.0, what="the timer ticking behind the chain (it starved)")
    finally:
        assert spinner.stop()
    assert answers[-1] > answers[1] > 0, f"the chain did not run on: {answers}"
    assert bus.to_dds["/tog_test_intra_a"] == 0 and bus.local["/tog_test_intra_a"] >= answers[-1]
    for node in (ping, pong, caller):
        node.destroy_node()


def test_latched_topics_stay_on_dds(rclpy_context):
    from tog_ros import intra
    from tog_ros.common import LATCHED

    bus = intra.enable()
    talker = Talker("tog_test_intra_talker5", qos=LATCHED)
    listener = Listener("tog_test_intra_listener5", qos=LATCHED)
    spinner = _spin(talker.node, listener.node, bus=bus)
    try:
        wait_until(lambda: len(listener.got) >= 10, 10.0, what="10 latched messages")
    finally:
        assert spinner.stop()
    assert bus.local[TOPIC] == 0 and bus.to_dds[TOPIC] == 0, "latched: not a bus topic at all"
    for each in (talker, listener):
        each.node.destroy_node()


def test_a_sim_time_node_follows_a_clock_delivered_on_the_bus(rclpy_context):
    import rclpy
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from tog_ros import intra
    from tog_ros.common import RELIABLE, PublishCounts, steady_timer

    bus = intra.enable()
    follower = rclpy.create_node("tog_test_intra_follower", parameter_overrides=[Parameter("use_sim_time", value=True)])
    assert intra.attach_time_source(follower)
    source = rclpy.create_node("tog_test_intra_clock")
    counts = PublishCounts(source)
    publisher = source.create_publisher(Clock, "/clock", RELIABLE)
    sent = [0]

    def tick():
        sent[0] += 1
        msg = Clock()
        msg.clock.sec = 1000 + sent[0]
        counts.publish(publisher, msg)

    steady_timer(source, 0.01, tick)
    spinner = _spin(follower, source, bus=bus)
    try:
        wait_until(lambda: follower.get_clock().now().nanoseconds >= 1_005_000_000_000, 10.0,
                   what="the follower's sim time past 1005 s")
    finally:
        assert spinner.stop()
    assert bus.local["/clock"] >= 5 and bus.to_dds["/clock"] == 0
    for node in (follower, source):
        node.destroy_node()


def test_the_bus_ends_with_its_context(rclpy_context):
    import rclpy

    from tog_ros import intra

    context = rclpy.Context()
    rclpy.init(context=context)
    bus = intra.enable(context)
    assert intra.bus_of(context) is bus and intra.enable(context) is bus
    rclpy.shutdown(context=context)
    assert intra.bus_of(context) is None
    assert intra.bus_of(rclpy.get_default_context()) is None, "no bus unless enabled"
