"""Which publishers a node takes each topic from: the peers it is bound to, by DDS identity (ROS-free).

A publisher is known by its GID (16 bytes, ``tog_policy.nodes.bound``). With Fast DDS, the RMW
here and Jazzy's default, the first 12 bytes are the GUID prefix of the DDS participant that owns
the endpoint: one participant per process (rclpy context), shared by every node in it, so the
prefix says which process published, and the graph (``get_publishers_info_by_topic``) says which
node of it owns an endpoint. A :class:`Peer` is a node in one process (``participant``), or a node
known by name only (``participant`` None: an object source such as a perception node, bound by the
name it is configured with).

:class:`PeerFilter` answers, per message, whether its publisher is the topic's bound peer; what
it drops it counts per topic and remembers the publishers' names, for the summary.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

PARTICIPANT_BYTES = 12
"""Bytes of a GID that name its DDS participant (Fast DDS: the GUID prefix)."""
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
"""What the rmw graph lists as the node of an endpoint whose node it has not learnt yet."""

Endpoints = Callable[[str], list[tuple[str, bytes]]]
"""topic -> [(fully qualified node name, endpoint GID)] of its publishers, as the graph lists them."""


def participant(gid: bytes) -> bytes:
    """The DDS participant (process) part of an endpoint GID."""
    return bytes(gid[:PARTICIPANT_BYTES])


def short_gid(gid: bytes | None) -> str:
    """A GID as the hex digits a person compares: participant.entity."""
    if gid is None:
        return "in-process"
    return f"{bytes(gid[:PARTICIPANT_BYTES]).hex()}.{bytes(gid[PARTICIPANT_BYTES:]).hex()}"


@dataclass(frozen=True)
class Peer:
    """A publisher a node is bound to: node ``node`` (fully qualified, ``/sim``) in DDS participant
    ``participant`` (12 bytes), or in any participant where that is None (bound by name)."""

    node: str
    participant: bytes | None = None
    instance: str = ""
    """What the peer says it is (the sim's ``sim_instance``: its pid and start time)."""

    def describe(self) -> str:
        where = f" (participant {self.participant.hex()})" if self.participant is not None else ""
        return f"{self.node}{f' instance {self.instance}' if self.instance else ''}{where}"


class PeerFilter:
    """Per topic, the peer whose messages are taken; all others are dropped and counted.

    ``endpoints(topic)`` lists the topic's publishers as the graph knows them; ``own_participant``
    is this process's participant, whose in-process deliveries (``gid`` None: the intra-process
    bus) are taken when the bound peer lives in this process too. A GID of another participant
    than a participant-bound peer's is dropped at once; one of the peer's participant is taken if
    the graph lists it under the peer's node (or does not list it yet: discovery lags the data,
    and no other process can publish from that participant), and dropped if it lists it under
    another node of that process. A name-bound peer's GIDs must be listed under its name.
    """

    def __init__(self, endpoints: Endpoints, own_participant: bytes | None):
        self._endpoints = endpoints
        self.own_participant = own_participant
        self.peers: dict[str, Peer] = {}
        self._decided: dict[tuple[str, bytes], bool] = {}
        self.dropped: Counter[str] = Counter()
        """Messages dropped, by topic."""
        self.dropped_from: dict[str, dict[bytes | None, str]] = {}
        """topic -> {GID: name} of the publishers dropped (a name discovery had not learnt yet is looked up again)."""

    def bind(self, topic: str, peer: Peer) -> None:
        """Take ``topic`` from ``peer`` from now on (decisions about other GIDs start again)."""
        self.peers[topic] = peer
        for key in [k for k in self._decided if k[0] == topic]:
            del self._decided[key]

    def bound(self, topic: str) -> Peer | None:
        return self.peers.get(topic)

    def accepts(self, topic: str, gid: bytes | None) -> bool:
        """Whether a message of ``topic`` published by ``gid`` comes from the bound peer; a drop is
        counted. Before the topic is bound nothing is taken (and nothing counted)."""
        peer = self.peers.get(topic)
        if peer is None:
            return False
        if gid is None:
            ok = peer.participant is not None and peer.participant == self.own_participant
        else:
            key = (topic, bytes(gid))
            ok = self._decided.get(key)
            if ok is None:
                ok, final = self._decide(topic, bytes(gid), peer)
                if final:
                    self._decided[key] = ok
        if not ok:
            self.dropped[topic] += 1
            names = self.dropped_from.setdefault(topic, {})
            key = None if gid is None else bytes(gid)
            if (key in names and names[key].startswith("? ")) or (key not in names and len(names) < 16):
                names[key] = self.name_of(topic, key)
        return ok

    def _decide(self, topic: str, gid: bytes, peer: Peer) -> tuple[bool, bool]:
        """(take it, for good) for a GID not decided yet."""
        if peer.participant is not None and participant(gid) != peer.participant:
            return False, True
        owner = next((node for node, g in self._endpoints(topic) if bytes(g) == gid), None)
        if owner is None or owner.endswith(UNKNOWN_NODE):
            # not discovered yet, or listed before its node's name is: the peer's process
            # (participant-bound) or unknown (name-bound); decided again on the next message
            return peer.participant is not None, False
        return owner == peer.node, True

    def name_of(self, topic: str, gid: bytes | None) -> str:
        """``node (gid)`` of a publisher of ``topic`` as the graph lists it, ``? (gid)`` if it does not."""
        if gid is None:
            return "in-process"
        owner = next((node for node, g in self._endpoints(topic) if bytes(g) == bytes(gid)), "?")
        if owner.endswith(UNKNOWN_NODE):
            owner = "?"
        return f"{owner} ({short_gid(gid)})"

    def summary(self) -> dict[str, dict]:
        """``{topic: {"dropped": n, "from": [publishers]}}`` for every topic with drops."""
        for topic, names in self.dropped_from.items():  # discovery may have named them since
            for gid in [g for g, name in names.items() if name.startswith("? ")]:
                names[gid] = self.name_of(topic, gid)
        return {topic: {"dropped": n, "from": sorted(self.dropped_from.get(topic, {}).values())}
                for topic, n in sorted(self.dropped.items()) if n}
