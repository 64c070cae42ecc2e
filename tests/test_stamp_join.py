"""The lockstep stamp bookkeeping across a sim restart: a respawned sim starts its clock at zero.

The case: `test_a_sim_restart_ends_the_running_episode_and_the_next_succeeds` SIGKILLs the sim
while the OSC's StampJoin holds unanswered states of the old sim (each episode's final state gets
no twist). With 8 of them and eviction by smallest stamp, every state of the new sim (stamps from
zero) would be dropped on arrival, the OSC would never answer, and the lockstep sim would wait
forever. These tests fail with stamp-order eviction.
"""

from __future__ import annotations

from types import SimpleNamespace

from tog_ros.stamps import StampJoin


def _msg(stamp_ns: int, tag: str = "") -> SimpleNamespace:
    return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=stamp_ns // 10**9,
                                                                        nanosec=stamp_ns % 10**9)), tag=tag)


def test_a_restarted_sims_low_stamps_push_out_the_old_sims_leftovers():
    join = StampJoin(("state", "twist"), keep=8)
    old = [3_000_000_000 + i * 40_000_000 for i in range(8)]
    for stamp in old:  # the old sim's final states, never answered
        join.add("state", _msg(stamp))
    assert len(join) == 8
    new = 40_000_000  # the new sim's first state
    assert join.add("state", _msg(new, "new")) == new
    assert join.get("state", new).tag == "new", "the new sim's state was dropped as the oldest stamp"
    join.add("twist", _msg(new))
    assert join.complete(new) is not None
    assert len(join) == 8 and join.get("state", old[0]) is None  # the first leftover went instead


def test_eviction_is_by_arrival_and_a_refiled_stamp_counts_as_new():
    join = StampJoin(("a", "b"), keep=3)
    for stamp in (10, 20, 30):
        join.add("a", _msg(stamp))
    join.add("b", _msg(10))  # stamp 10 filed to again: now the most recent
    join.add("a", _msg(5))  # evicts 20, the least recently filed
    assert join.complete(10) is not None
    assert join.get("a", 20) is None and join.get("a", 30) is not None and join.get("a", 5) is not None


def test_latest_is_the_last_arrival_not_the_largest_stamp():
    join = StampJoin(("state", "objects"), keep=16)
    join.add("state", _msg(9_000_000_000, "old sim"))
    join.add("state", _msg(40_000_000, "new sim"))
    join.add("objects", _msg(9_000_000_000))  # a late message of another stream at the old stamp
    assert join.latest("state").tag == "new sim"
    join.clear()
    assert join.latest("state") is None and len(join) == 0


def test_stamps_filed_without_keep_are_all_kept_and_complete_stamps_sorts_them():
    join = StampJoin(("a",), keep=None)
    for stamp in (30, 10, 20):
        join.add("a", _msg(stamp))
    assert join.complete_stamps() == [10, 20, 30]


def test_deferred_fallbacks_keep_a_restarted_sims_stamp():
    from tog_ros.common import DeferredFallbacks

    fallbacks = DeferredFallbacks(after_s=0.5, keep=4)
    for i in range(4):
        fallbacks.defer(5_000_000_000 + i, now=100.0)
    fallbacks.defer(40_000_000, now=100.0)  # the new sim's first rejected stamp
    assert 40_000_000 in fallbacks.due(now=100.6)
    assert 5_000_000_000 not in fallbacks.due(now=100.6)  # the first deferred went


def test_deferred_fallbacks_take_a_new_wait_for_the_stamps_waiting_now():
    from tog_ros.common import DeferredFallbacks

    fallbacks = DeferredFallbacks(after_s=0.5, expire_s=10.0)
    fallbacks.defer(7, now=100.0)
    fallbacks.set_wait(30.0)  # a test raises the wait while a saboteur's commands are rejected
    assert fallbacks.due(now=100.6) == [] and fallbacks.due(now=115.0) == []  # not yet due, not expired
    assert fallbacks.due(now=130.0) == [7]
    assert fallbacks.due(now=140.5) == []  # expired: 30 s wait + 10 s
