"""Intra-process delivery between nodes composed in one process: rclcpp's intra-process comms, for rclpy.

Between two nodes of one process, a message still goes the whole way through the middleware:
serialized, handed to Fast DDS, picked up by its listener thread, queued as an executor event,
taken and deserialized. rclcpp skips that for composed nodes (``use_intra_process_comms``); rclpy
has no such path. In a lockstep step every hop is such a round, and the step is their chain.
What the rounds themselves cost, with no work behind them (``make bench-floor``, the graph's
topics and messages): 0.13-0.24 ms a step on this bus, 0.7-1.0 ms composed (the policy in
another process), 1.2-1.7 ms with one process per node; the real graph's 2.2 / 2.7 / 3.3 ms
steps (unprobed ``make bench-lockstep``, the same hour) are mostly the nodes' own Python work.
What it buys a user: ``grasp --composed`` (the whole graph in the policy's process) runs lockstep
episodes 1.45x faster on the bus than through DDS (``make bench-lockstep``, alternated A/B).

An ``IntraProcess`` bus, enabled on an rclpy context before its nodes are built (``enable``),
hands a message from one of our nodes to another's callback directly:

- a node subscribes with ``subscribe(node, ...)``: a DDS subscription as always (what other
  processes publish still arrives), registered on the bus of the node's context, if it has one;
- a node publishes with ``publish(publisher, msg)`` (``PublishCounts.publish`` calls it, and every
  tog node publishes through that): when every subscription the publisher is matched with is a
  bus subscription, the message is queued for them and nothing goes to DDS; when anyone else
  listens (another process, a recorder, a probe, a ``ros2 topic echo``, any subscription made
  outside the bus), it is published to DDS as before and the bus subscriptions get it from there
  too, so never twice;
- only a publish made in the thread that spins the bus (the spin loop of ``tog_ros.executors``)
  is queued; one from any other thread (the sim's realtime loop, the grasp CLI's episode thread)
  goes to DDS;
- the spin loop delivers what is queued after each callback the executor ran, in publish order,
  each callback to its end before the next: a single-threaded executor's semantics, and no
  recursion however long a lockstep chain runs (sim -> policy -> osc -> sim -> ...); every
  ``DRAIN_BUDGET_S`` of deliveries it lets the executor run what is ready (a service call, a
  timer, a message from another process), so a chain that runs a whole episode starves nothing.

The contract is rclcpp's for const messages: a publisher does not change a message after
publishing it, and a subscriber does not change one it receives (both hold for tog's nodes: they
build a new message per publish; the sim's reused /tf message has no bus subscriber).
Transient-local (latched) topics stay on DDS: ``subscribe`` registers volatile ones only.
``attach_time_source`` puts a use_sim_time node's own /clock subscriptions on the bus too.
"""

from __future__ import annotations

import threading
import time
import weakref
from collections import Counter, deque
from collections.abc import Callable

from rclpy.qos import QoSDurabilityPolicy

DRAIN_BUDGET_S = 0.005
"""The spin loop delivers bus messages for about this long (s) before the executor's next turn: a
service or another process's message waits at most this much longer behind a lockstep chain,
and the executor's turn (a ``spin_once``) is taken about once a control step instead of once a
hop (about 6% of a one-process lockstep step, py-spy)."""

_BUSES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""rclpy Context -> its IntraProcess bus (only contexts that enabled one)."""


class IntraProcess:
    """Queue-and-deliver between the bus subscriptions of one process (see the module docstring)."""

    def __init__(self) -> None:
        self._callbacks: dict[str, list[Callable]] = {}
        self._subscriptions: weakref.WeakSet = weakref.WeakSet()  # added by add_subscription
        self._queue: deque = deque()
        self._thread: int | None = None
        self._topics: dict = {}  # publisher -> its topic name (a C call each time it is asked)
        self._context = None  # weakref to the context it serves (enable)
        self.local: Counter[str] = Counter()
        """Messages delivered on the bus, by topic (each counted once, whatever its subscribers)."""
        self.to_dds: Counter[str] = Counter()
        """Messages of topics with bus subscribers that went to DDS instead (someone else listened,
        or the publish came from another thread), by topic."""

    def _end(self) -> None:
        """Its context shut down: no node of it publishes on this bus again."""
        context = self._context() if self._context is not None else None
        if context is not None and _BUSES.get(context) is self:
            del _BUSES[context]

    def add(self, topic: str, callback: Callable) -> None:
        """Deliver this fully qualified topic's bus messages to ``callback(msg)`` too."""
        self._callbacks.setdefault(topic, []).append(callback)

    def add_subscription(self, subscription) -> None:
        """Deliver the bus messages of an rclpy subscription's topic to its own callback too, once
        however often it is added (one made outside ``subscribe``: a time source's /clock)."""
        if subscription in self._subscriptions:
            return
        self._subscriptions.add(subscription)
        self.add(subscription.topic_name, subscription.callback)

    def bind(self) -> None:
        """The calling thread spins this bus: its publishes are queued, and it delivers them."""
        self._thread = threading.get_ident()

    def unbind(self) -> None:
        if self._thread == threading.get_ident():
            self._thread = None

    def publish(self, publisher, msg) -> bool:
        """Queue ``msg`` for the bus subscriptions of its topic if they are all that listen to it;
        False when it must go to DDS (the caller publishes it there)."""
        topic = self._topics.get(publisher)
        if topic is None:
            topic = self._topics[publisher] = publisher.topic_name
        callbacks = self._callbacks.get(topic)
        if not callbacks:
            return False
        # exactly the bus's subscribers: more is someone else listening; fewer, a bus subscription not
        # matched yet or already destroyed with its node (DDS then decides who gets it, as without a bus)
        if threading.get_ident() != self._thread or publisher.get_subscription_count() != len(callbacks):
            self.to_dds[topic] += 1
            return False
        self._queue.extend((callback, msg) for callback in callbacks)
        self.local[topic] += 1
        return True

    @property
    def pending(self) -> int:
        return len(self._queue)

    def drain(self, budget_s: float = 0.0) -> int:
        """Run the queued deliveries, round after round (a round: those queued when it began),
        until none is left or ``budget_s`` has passed at the end of a round; returns how many
        ran. Only the spinning thread calls it (the spin loop of ``tog_ros.executors``), and goes
        back to its executor in between, so a lockstep chain that never ends (a whole episode runs on the
        bus) leaves services, timers and other processes' messages their turn."""
        queue = self._queue
        ran = 0
        deadline = time.monotonic() + budget_s
        while queue:
            round_size = len(queue)
            for _ in range(round_size):
                callback, msg = queue.popleft()
                callback(msg)
            ran += round_size
            if time.monotonic() >= deadline:
                break
        return ran

    def counts(self) -> dict[str, dict[str, int]]:
        return {"local": dict(self.local), "dds": dict(self.to_dds)}


def enable(context=None) -> IntraProcess:
    """The bus of ``context`` (default: rclpy's default context), created on the first call.
    Enable it before the nodes are built: only nodes built after it subscribe on it."""
    import rclpy

    context = context if context is not None else rclpy.get_default_context()
    bus = _BUSES.get(context)
    if bus is None:
        bus = _BUSES[context] = IntraProcess()
        bus._context = weakref.ref(context)
        # rclpy reuses its default context across init/shutdown: the bus ends with this init
        # (rclpy keeps a weak reference to a bound method: the bus lives in _BUSES until then)
        context.on_shutdown(bus._end)
    return bus


def bus_of(node_or_context) -> IntraProcess | None:
    """The bus of a node's (or a context's) context, or None when it has none."""
    context = getattr(node_or_context, "context", node_or_context)
    try:
        return _BUSES.get(context)
    except TypeError:  # not weak-referenceable: no context of ours
        return None


def subscribe(node, msg_type, topic: str, callback: Callable, qos, **kwargs):
    """``node.create_subscription(...)``, and on the node's bus too for a volatile topic."""
    subscription = node.create_subscription(msg_type, topic, callback, qos, **kwargs)
    bus = bus_of(node)
    if bus is not None and getattr(qos, "durability", None) != QoSDurabilityPolicy.TRANSIENT_LOCAL:
        bus.add_subscription(subscription)
    return subscription


def attach_time_source(node) -> bool:
    """Deliver ``/clock`` on the bus to a ``use_sim_time`` node's ROS time source too.

    rclpy's time source subscribes ``/clock`` by itself, outside ``subscribe``; without this the
    sim's /clock goes through DDS to every composed node each step (an executor event and a
    callback each). The node's /clock subscriptions are found through rclpy's public API
    (``Node.subscriptions``, each one's ``topic_name`` and ``callback``: the time source's
    ``clock_callback``), and each that is not on the bus yet is added. False when the node has
    none (use_sim_time off) or its context has no bus: /clock then keeps going through DDS. For
    the time source as built: a later ``use_sim_time`` change is not followed."""
    bus = bus_of(node)
    if bus is None:
        return False
    clock_topic = node.resolve_topic_name("/clock")
    found = False
    for subscription in node.subscriptions:
        if subscription.topic_name == clock_topic:
            found = True
            bus.add_subscription(subscription)
    return found


def publish(publisher, msg, bus: IntraProcess | None) -> None:
    """Publish on ``bus`` where it may take the message, else to DDS."""
    if bus is None or not bus.publish(publisher, msg):
        publisher.publish(msg)
