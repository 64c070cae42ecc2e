"""tog_policy.episode with an object source, ROS-free: which steps wait for their objects, which hold.

A lockstep sim waits for each step's commands and republishes its state meanwhile, so a step
whose objects (the latest at or before its state, within the maximum age of sim time) have not
come waits for them, and holds only once they have been missing for longer than the maximum age
in wall time. A realtime sim does not wait: such a step holds at once. Messages are stand-ins
with the fields the episode reads; the wall clock is the test's.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from tog_policy.episode import EpisodeSteps

PERIOD_NS = 40_000_000
START_NS = 1_000_000_000
MAX_AGE_S = 0.5


def _header(stamp_ns: int) -> SimpleNamespace:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec))


def state(k: int) -> SimpleNamespace:
    return SimpleNamespace(header=_header(START_NS + k * PERIOD_NS), k=k)


def status(k: int, episode: int = 1) -> SimpleNamespace:
    return SimpleNamespace(header=_header(START_NS + k * PERIOD_NS), episode_id=episode, step=k, done=False)


def objects(k: int) -> SimpleNamespace:
    return SimpleNamespace(header=_header(START_NS + k * PERIOD_NS), k=k)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Runner:
    can_act_ahead_without_step = False

    def commit(self) -> None:
        pass


class IO:
    """Records what each step was answered with: ("act", state k, objects k) or ("hold", state k)."""

    def __init__(self) -> None:
        self.sent: list[tuple] = []
        self.warnings: list[str] = []

    def act(self, state, objects, step, commit):
        return (state.k, objects.k)

    def answer(self, state, status, commands):
        return (("act", *commands),)

    def hold(self, state):
        return (("hold", state.k),)

    def publish(self, messages) -> None:
        self.sent.extend(messages)

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def error(self, text: str) -> None:
        raise AssertionError(text)


def _episode(sim_waits: bool) -> tuple[EpisodeSteps, IO, Clock]:
    io, clock = IO(), Clock()
    steps = EpisodeSteps(Runner(), io, PERIOD_NS, objects_may_lag=True, max_objects_age_s=MAX_AGE_S,
                         sim_waits=sim_waits, clock=clock)
    steps.reset()
    steps.begin(1, START_NS)
    return steps, io, clock


def _step(steps: EpisodeSteps, k: int) -> None:
    steps.on_state(state(k))
    steps.on_status(status(k))


def test_lockstep_a_step_waits_for_its_objects_and_acts_on_them_when_they_come():
    steps, io, clock = _episode(sim_waits=True)
    _step(steps, 0)
    assert io.sent == []  # no objects of this episode yet: waiting, not holding
    clock.now += 0.3
    steps.on_state(state(0))  # the sim republishes the state it waits on
    assert io.sent == []
    steps.on_objects(objects(0))
    assert io.sent == [("act", 0, 0)] and steps.stale_objects == 0
    _step(steps, 1)  # objects 0 are within the maximum age of state 1: acted on at once
    assert io.sent[-1] == ("act", 1, 0)
    assert dict(steps.objects_lag_steps) == {0: 1, 1: 1}


def test_lockstep_a_step_holds_once_its_objects_are_missing_longer_than_the_maximum_age_in_wall_time():
    steps, io, clock = _episode(sim_waits=True)
    _step(steps, 0)
    clock.now += MAX_AGE_S  # not longer than the maximum age yet
    steps.on_state(state(0))
    assert io.sent == []
    clock.now += 0.01
    steps.on_state(state(0))  # the next republished state finds the wait over
    assert io.sent == [("hold", 0)] and steps.stale_objects == 1
    assert "after waiting 0.5 s" in io.warnings[0]
    steps.on_state(state(0))  # republished again: the same answer again, counted once
    assert io.sent == [("hold", 0), ("hold", 0)] and steps.stale_objects == 1
    _step(steps, 1)  # the next step waits afresh
    assert io.sent[-1] == ("hold", 0)


def test_lockstep_objects_older_than_the_maximum_age_of_sim_time_are_waited_past_not_acted_on():
    steps, io, clock = _episode(sim_waits=True)
    steps.on_objects(objects(0))
    _step(steps, 0)
    old = round(MAX_AGE_S * 1e9 / PERIOD_NS) + 1  # a state this many periods on: objects 0 are too old
    for k in range(1, old + 1):
        _step(steps, k)
    assert io.sent[-1] == ("act", old - 1, 0) and len(io.sent) == old
    clock.now += MAX_AGE_S + 0.01
    steps.on_state(state(old))
    assert io.sent[-1] == ("hold", old) and steps.stale_objects == 1


@pytest.mark.parametrize("sim_waits", [True, False])
def test_with_the_sims_own_objects_a_step_waits_for_the_objects_of_its_stamp(sim_waits):
    io, clock = IO(), Clock()
    steps = EpisodeSteps(Runner(), io, PERIOD_NS, sim_waits=sim_waits, clock=clock)
    steps.reset()
    steps.begin(1, START_NS)
    _step(steps, 0)
    clock.now += 10.0
    steps.on_state(state(0))
    assert io.sent == [] and steps.stale_objects == 0
    steps.on_objects(objects(0))
    assert io.sent == [("act", 0, 0)]


def test_realtime_a_step_without_objects_holds_at_once():
    steps, io, clock = _episode(sim_waits=False)
    _step(steps, 0)
    assert io.sent == [("hold", 0)] and steps.stale_objects == 1
    assert "waiting" not in io.warnings[0]
    steps.on_objects(objects(0))
    _step(steps, 1)
    assert io.sent[-1] == ("act", 1, 0)
