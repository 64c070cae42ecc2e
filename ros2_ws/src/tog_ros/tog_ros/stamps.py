"""Stamps: the graph's lockstep contract, online (``StampJoin``) and offline (``join_by_stamp``). ROS-free.

Every command copies the stamp of the state it answers, so the messages of one control step
share one stamp. A node matches them with ``StampJoin``; the bag tools with ``join_by_stamp``.
"""

from __future__ import annotations


def stamp_to_ns(stamp) -> int:
    """A builtin_interfaces/Time (a message's stamp, ROS or rosbags/mcap decoded) -> nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, stamp) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


class StampJoin:
    """Messages of several streams matched by header stamp: the graph's lockstep contract.

    Every command copies the stamp of the state it answers, so the messages that belong
    together share one stamp. ``add(stream, msg)`` files a message under its stamp (a second
    message of the same stream and stamp replaces the first) and returns the stamp;
    ``complete(stamp)`` is ``{stream: msg}`` once every stream has one there, else None. At
    most ``keep`` stamps are kept (None: all, for reading a bag); the stamp least recently
    filed to goes first. Age is arrival order, not stamp order: a restarted sim starts its
    clock again at zero, and its states must push out the old sim's leftovers, not be dropped
    as "older" than them (that wedged a lockstep graph after a sim respawn: the OSC dropped
    every new state). Not thread-safe: a node calls it under its own lock.
    """

    def __init__(self, streams: tuple[str, ...], keep: int | None = 16):
        if not streams:
            raise ValueError("StampJoin needs at least one stream")
        if keep is not None and keep < 1:
            raise ValueError(f"keep must be >= 1 or None, got {keep}")
        self.streams = tuple(streams)
        self.keep = keep
        self._by_stamp: dict[int, dict[str, object]] = {}
        self._latest: dict[str, object] = {}

    def add(self, stream: str, msg, stamp: int | None = None) -> int:
        """File ``msg`` (its ``header.stamp``, or ``stamp`` ns) under ``stream``; returns the stamp."""
        if stream not in self.streams:
            raise KeyError(f"unknown stream {stream!r}; this join has {', '.join(self.streams)}")
        stamp = stamp_to_ns(msg.header.stamp) if stamp is None else int(stamp)
        entry = self._by_stamp.pop(stamp, {})  # re-filed last: the dict's order is arrival order
        entry[stream] = msg
        self._by_stamp[stamp] = entry
        self._latest[stream] = msg
        if self.keep is not None:
            while len(self._by_stamp) > self.keep:
                del self._by_stamp[next(iter(self._by_stamp))]
        return stamp

    def complete(self, stamp: int) -> dict[str, object] | None:
        """Every stream's message at ``stamp``, or None while one is missing."""
        entry = self._by_stamp.get(stamp)
        return dict(entry) if entry is not None and len(entry) == len(self.streams) else None

    def pop(self, stamp: int) -> dict[str, object] | None:
        """``complete(stamp)``, and forget that stamp (complete or not)."""
        out = self.complete(stamp)
        self._by_stamp.pop(stamp, None)
        return out

    def complete_stamps(self) -> list[int]:
        """The stamps every stream has a message at, oldest first."""
        return sorted(s for s, entry in self._by_stamp.items() if len(entry) == len(self.streams))

    def get(self, stream: str, stamp: int):
        """``stream``'s message at ``stamp``, or None."""
        return self._by_stamp.get(stamp, {}).get(stream)

    def latest(self, stream: str):
        """The message of ``stream`` filed last (by arrival, not stamp), or None since ``clear()``."""
        return self._latest.get(stream)

    def clear(self) -> None:
        self._by_stamp.clear()
        self._latest.clear()

    def __len__(self) -> int:
        return len(self._by_stamp)


def join_by_stamp(streams: dict[str, list]) -> dict[int, dict[str, object]]:
    """Recorded messages of several topics matched by stamp: ``{stamp: {topic: msg}}`` for every
    stamp all of them have, in stamp order (the offline form of ``StampJoin``)."""
    join = StampJoin(tuple(streams), keep=None)
    for stream, messages in streams.items():
        for msg in messages:
            join.add(stream, msg)
    return {stamp: join.complete(stamp) for stamp in join.complete_stamps()}


class LatestAtOrBefore:
    """Messages of one stream by stamp, looked up as the latest at or before a given stamp: a step's
    object poses from a perception node whose stamps lag the state's (the pose of a camera frame
    taken some control steps earlier).

    ``add(msg)`` files a message under its stamp (a second one of the same stamp replaces the
    first); ``at_or_before(stamp, since)`` is the message with the largest stamp in ``[since,
    stamp]``, or None. At most ``keep`` stamps are kept, the least recently filed going first
    (arrival order, as in ``StampJoin``: a restarted sim's low stamps push out the old sim's).
    Not thread-safe: a node calls it under its own lock.
    """

    def __init__(self, keep: int = 16):
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.keep = keep
        self._by_stamp: dict[int, object] = {}

    def add(self, msg, stamp: int | None = None) -> int:
        """File ``msg`` (its ``header.stamp``, or ``stamp`` ns); returns the stamp."""
        stamp = stamp_to_ns(msg.header.stamp) if stamp is None else int(stamp)
        self._by_stamp.pop(stamp, None)
        self._by_stamp[stamp] = msg
        while len(self._by_stamp) > self.keep:
            del self._by_stamp[next(iter(self._by_stamp))]
        return stamp

    def get(self, stamp: int):
        """The message at exactly ``stamp``, or None."""
        return self._by_stamp.get(stamp)

    def at_or_before(self, stamp: int, since: int = 0) -> tuple[int, object] | None:
        """(its stamp, the message) of the latest message stamped in ``[since, stamp]``, or None."""
        best = max((s for s in self._by_stamp if since <= s <= stamp), default=None)
        return None if best is None else (best, self._by_stamp[best])

    def clear(self) -> None:
        self._by_stamp.clear()

    def __len__(self) -> int:
        return len(self._by_stamp)
