"""The grasp node's peers: the one sim it is bound to, its object source, and command topics it has to itself.

- **One sim.** Every sim announces itself on the latched ``/tog/graph_config`` (its fingerprint and
  ``sim_instance``: pid and start time). The node binds to the sim whose announcement it checked:
  that publisher's DDS participant and node (``tog_policy.binding``). From then on ``/joint_states``
  and ``/episode_status`` are taken only from that node of that process, and ``/objects`` from it
  too unless an object source is named (a perception node, bound by its name); every other
  publisher's messages are dropped, counted per topic and named in the summary. A second sim on
  the graph is a refusal naming both. A new sim's announcement while the bound one is gone is a
  restart: the node binds to the new one. DDS lists a SIGKILLed process's endpoints until its
  lease runs out (Fast DDS: 20 s), so when two sims are listed the one whose pid is no longer
  running on this host is taken for gone.
- **Commands to itself.** The node's command topics (``/arm/twist_cmd``, and ``/hand/synergy_cmd``
  or ``/hand/joint_targets``) must have no publisher but its own, and the ones downstream
  (``/arm/effort_cmd`` from the OSC, ``/hand/joint_targets`` from the synergy decoder) no more
  than one besides it: another publisher's commands race ours for the same stamps (one in range
  at the current stamp made an episode fail). ``check`` refuses that before each episode, or with
  ``allow_shared_commands`` returns it to be flagged; ``poll_contention`` looks again while an
  episode runs.

``/clock`` is not read here: the grasp node runs on the stamps of the states it answers.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from tog_policy.binding import UNKNOWN_NODE, Peer, PeerFilter, participant, short_gid
from tog_policy.nodes.bound import BoundSubscription, publisher_gid
from tog_policy.nodes.refusal import SetupError
from tog_sim.topics import EPISODE_STATUS, GRAPH_CONFIG, JOINT_STATES, OBJECTS

SIM_NODE_NAME = "sim"
"""The sim's node name (its ``/tog/graph_config`` announcements carry it)."""


@dataclass
class SimAnnouncement:
    """One sim's latest ``/tog/graph_config`` message."""

    fields: dict
    instance: str

    @property
    def pid(self) -> int | None:
        """The sim's process id, from its ``sim_instance`` (``<pid>-<start ns>``)."""
        head = self.instance.split("-", 1)[0]
        return int(head) if head.isdigit() else None


def _fqn(info) -> str:
    namespace = info.node_namespace.rstrip("/")
    return f"{namespace}/{info.node_name}"


def _pid_running(pid: int | None) -> bool:
    if pid is None or pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class GraphPeers:
    """Bindings and checks of a grasp node (see the module docstring)."""

    def __init__(self, node, own_publishers, command_topics: tuple[str, ...], downstream_topics: tuple[str, ...],
                 object_source: str = "", allow_shared_commands: bool = False):
        self.node = node
        self.own_gids = {publisher_gid(p) for p in own_publishers}
        self.filter = PeerFilter(self.publishers_of, participant(next(iter(self.own_gids))))
        self.command_topics = command_topics
        self.downstream_topics = downstream_topics
        self.object_source = ("/" + object_source.lstrip("/")) if object_source else ""
        self.allow_shared_commands = allow_shared_commands
        self.lock = threading.Lock()
        self.sims: dict[bytes, SimAnnouncement] = {}
        self.sim: Peer | None = None
        self.sim_gid: bytes | None = None
        self._warned: set[str] = set()
        self._subscriptions: list[BoundSubscription] = []

    # ---------------------------------------------------------------- graph

    def publishers_of(self, topic: str) -> list[tuple[str, bytes]]:
        """(node, GID) of ``topic``'s publishers, as the graph lists them now (none once the context is shut down)."""
        from rclpy.impl.implementation_singleton import rclpy_implementation

        try:
            return [(_fqn(i), bytes(i.endpoint_gid)) for i in self.node.get_publishers_info_by_topic(topic)]
        except rclpy_implementation.RCLError:
            if self.node.context.ok():
                raise
            return []

    def subscribe(self, msg_type, topic: str, handler: Callable, qos, callback_group=None) -> BoundSubscription:
        """``handler(msg)`` for the messages of ``topic`` that its bound peer published; the others
        are dropped and counted (the first drop per topic is logged, naming the publisher)."""
        def deliver(msg, gid) -> None:
            if self.filter.accepts(topic, gid):
                handler(msg)
            elif topic not in self._warned and self.filter.bound(topic) is not None:
                self._warned.add(topic)
                self.node.get_logger().warning(
                    f"dropped a {topic} message from {self.filter.name_of(topic, gid)}: not "
                    f"{self.filter.bound(topic).describe()}, which this node is bound to (later drops are counted "
                    "in the summary)")

        subscription = BoundSubscription(self.node, msg_type, topic, deliver, qos, callback_group)
        self._subscriptions.append(subscription)
        return subscription

    def subscribe_announcements(self, qos, on_config: Callable[[str, dict, bytes | None], None]) -> None:
        """Every ``/tog/graph_config`` message with its publisher: ``on_config(node name, fields, gid)``."""
        import json

        from std_msgs.msg import String

        def deliver(msg, gid) -> None:
            try:
                data = json.loads(msg.data)
                name, fields = str(data["node"]), dict(data["fields"])
            except (ValueError, KeyError, TypeError):
                self.node.get_logger().warning("ignored a malformed /tog/graph_config message", throttle_duration_sec=5.0)
                return
            on_config(name, fields, gid)

        self._subscriptions.append(BoundSubscription(self.node, String, GRAPH_CONFIG, deliver, qos))

    # ---------------------------------------------------------------- the sim

    def announced(self, fields: dict, gid: bytes | None) -> str:
        """A sim's announcement; returns why the running episode must end ('' if it need not): the
        bound sim was replaced (a restart: the node binds to the new one) or joined by a second."""
        if gid is None:
            return ""
        with self.lock:
            self.sims[gid] = SimAnnouncement(fields, str(fields.get("sim_instance", "")))
            if self.sim_gid is None or gid == self.sim_gid:
                return ""
            if self._alive(self.sim_gid, self._listed()):
                return (f"a second sim joined the graph ({self._describe(gid)}, besides the bound "
                        f"{self.sim.describe()}): stop one of them")
            self._bind(gid)
            return "the sim restarted (a new sim instance announced itself)"

    def bind_sim(self, deadline: float, check_running: Callable[[], None], timeout_s: float) -> dict:
        """Wait until every sim the graph lists has announced itself, refuse two, bind to the one; its
        announced fields. ``SetupError`` naming what is missing or both sims."""
        while True:
            check_running()
            with self.lock:
                listed = self._listed()
                heard = [g for g in self.sims if g in listed]
                if heard and set(listed) <= set(self.sims):
                    break
            if time.monotonic() > deadline:
                break
            time.sleep(0.05)
        with self.lock:
            listed = self._listed()
            live = self._live(listed)
            if not live:
                raise SetupError(f"no /tog/graph_config from sim within {timeout_s} s: is the graph up? "
                                 "(ros2 run tog_bringup bringup)")
            if len(live) > 1:
                raise SetupError(self._two_sims(live))
            self._bind(live[0])
            return dict(self.sims[live[0]].fields)

    def _listed(self) -> list[bytes]:
        """GIDs of the /tog/graph_config publishers the graph lists under the sim's node name."""
        return [g for node, g in self.publishers_of(GRAPH_CONFIG) if node.rsplit("/", 1)[-1] == SIM_NODE_NAME]

    def _alive(self, gid: bytes, listed: list[bytes]) -> bool:
        return gid in listed and (gid not in self.sims or _pid_running(self.sims[gid].pid))

    def _live(self, listed: list[bytes]) -> list[bytes]:
        """The listed sims, less those whose pid is not running here while another is (a killed sim
        stays listed for its lease; one on another host has a pid this host does not run)."""
        running = [g for g in listed if self._alive(g, listed)]
        return running or listed

    def _describe(self, gid: bytes) -> str:
        owner = next((node for node, g in self.publishers_of(GRAPH_CONFIG) if g == gid), "/" + SIM_NODE_NAME)
        announcement = self.sims.get(gid)
        instance = f" instance {announcement.instance}" if announcement and announcement.instance else " (not heard)"
        return f"{owner}{instance} (participant {participant(gid).hex()})"

    def _two_sims(self, gids: list[bytes]) -> str:
        return (f"{len(gids)} sims on this graph: {' and '.join(self._describe(g) for g in gids)}; a policy "
                "runs against one (both would answer one /sim/reset): stop all but one, or give each its own "
                "ROS_DOMAIN_ID")

    def _bind(self, gid: bytes) -> None:
        # a publisher the graph lists before it has learnt its node's name is the sim by its announcement
        owner = next((node for node, g in self.publishers_of(GRAPH_CONFIG) if g == gid and not node.endswith(UNKNOWN_NODE)),
                     "/" + SIM_NODE_NAME)
        self.sim_gid = gid
        self.sim = Peer(node=owner, participant=participant(gid), instance=self.sims[gid].instance)
        for topic in (JOINT_STATES, EPISODE_STATUS):
            self.filter.bind(topic, self.sim)
        self.filter.bind(OBJECTS, Peer(node=self.object_source) if self.object_source else self.sim)

    @property
    def sim_fields(self) -> dict:
        with self.lock:
            return dict(self.sims[self.sim_gid].fields) if self.sim_gid is not None else {}

    @property
    def sim_waits_for_commands(self) -> bool:
        """Whether the bound sim steps only when a step's commands come (lockstep, republishing its
        state meanwhile), as its announced ``mode`` says; a sim that does not say runs its default,
        lockstep."""
        return self.sim_fields.get("mode", "lockstep") != "realtime"

    # ---------------------------------------------------------------- before each episode

    def check_sims(self) -> None:
        """Refuse (SetupError) a graph that lists more than one live sim, naming them."""
        with self.lock:
            live = self._live(self._listed())
            if len(live) > 1:
                raise SetupError(self._two_sims(live))

    def check(self) -> list[str]:
        """Before an episode: refuse (SetupError) a second sim, two object sources of the configured
        name, or, unless ``allow_shared_commands``, another publisher on the command topics; returns
        the contended command topics (each with its other publishers) that were allowed."""
        self.check_sims()
        if self.object_source:
            sources = {participant(g) for node, g in self.publishers_of(OBJECTS) if node == self.object_source}
            if len(sources) > 1:
                raise SetupError(f"{len(sources)} nodes named {self.object_source} publish /objects (participants "
                                 f"{', '.join(sorted(s.hex() for s in sources))}): the object source is ambiguous; "
                                 "stop all but one")
        contended = self.contended()
        if contended and not self.allow_shared_commands:
            raise SetupError(f"another publisher on the command topics: {'; '.join(contended)}: its commands race "
                             "this policy's for the same stamps; stop it, or pass --allow-shared-commands to run "
                             "with each such episode flagged contended")
        return contended

    def contended(self) -> list[str]:
        """The command topics with a publisher besides this node (its own topics) or besides one graph
        node (downstream), each as ``topic (publishers)``."""
        out = []
        for topic in (*self.command_topics, *self.downstream_topics):
            others = [(node, g) for node, g in self.publishers_of(topic) if g not in self.own_gids]
            if len(others) > (0 if topic in self.command_topics else 1):
                out.append(f"{topic} ({', '.join(f'{node} {short_gid(g)}' for node, g in sorted(others))})")
        return out

    # ---------------------------------------------------------------- report

    def summary(self) -> dict:
        """The bound sim and what was dropped, for the run's summary."""
        with self.lock:
            sim = self.sim
        return {"sim": {"node": sim.node, "instance": sim.instance, "participant": sim.participant.hex()}
                if sim is not None else {},
                **({"object_source": self.object_source} if self.object_source else {}),
                "dropped": self.filter.summary()}

    def destroy(self) -> None:
        for subscription in self._subscriptions:
            subscription.destroy()
        self._subscriptions.clear()
