"""The grasp node's episodes, ROS-free: the intent in force, which steps are answered with what, the result.

:class:`EpisodeSteps` keeps the running episode's books. The node hands it every
``/joint_states``, ``/objects`` and ``/episode_status`` message it takes from the peers it is
bound to, and it answers each control step once: the step's state and status share a stamp
(the sim publishes them for one step), and its objects are

- the sim's own, at that very stamp (the default: the sim publishes them with the state, so the
  step waits for them, as it does for the status), or
- with an object source (a perception node, ``--object-source``), the latest ``/objects`` at or
  before the state's stamp and within the episode: a camera's estimate lags the state by its
  processing (the camera model, ``tog_sim.randomization.PerceptionModel``, lags 0-4 control
  steps; the paper's policy recipe trains with it). Objects more than ``max_objects_age_ns``
  (sim time) older than the state, or none yet this episode, are not acted on. A sim that waits
  for the commands (lockstep, ``sim_waits``) republishes the state while it waits, so the step
  waits for its objects: it is answered as soon as they come, and with hold commands (the arm
  holds its pose, the fingers keep theirs) only once they have been missing for longer than the
  maximum age in wall time, so a perception node that died cannot stall the sim for good. A sim
  that steps on the wall clock (realtime) does not wait: the step is answered with hold
  commands at once. Each held step is counted (``stale_objects``).

It acts on a step's state and objects as soon as both are in, without committing (the sim
publishes the status after concluding the step's verdicts, which this overlaps); the step's
status then commits the act and sends its commands, or, when the step is not to be answered,
the act is dropped and the policy is as it was. The node's side of a step (the policy on
messages, the messages that answer, publishing, logging) comes in through :class:`StepIO`.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Protocol

from tog_ros.stamps import LatestAtOrBefore, StampJoin, stamp_to_ns
from tog_sim.constants import INTENTS

STATE, STATUS = "state", "status"
"""The streams of a step's stamp join (the objects are looked up beside it)."""
MAX_OBJECTS_AGE_S = 0.5
"""Default bound (s of sim time) on how much older than the state the objects a step acts on may
be, with an object source: 12.5 control periods at 25 Hz, three times the latency the shipped
policy was trained with (0-4 steps, 0.16 s)."""
CLOCK_BACK_NS = 1_000_000_000
"""A state this much older than the newest of the episode means the sim's clock started again."""


@dataclass
class EpisodeResult:
    """One episode's outcome, as printed."""

    episode_id: int
    object: str
    intent: str
    seed: int
    success: bool
    lifted: bool
    lift_height_m: float
    distance_to_intent_target_m: float
    distance_to_other_target_m: float
    steps: int
    message: str = ""
    bag_path: str = ""
    canceled: bool = False
    interrupted: bool = False
    sim_node: str = ""
    """The sim the episode ran on: its node and ``sim_instance`` (pid and start time)."""
    sim_instance: str = ""
    contended: bool = False
    """Another publisher was on the command topics during the episode (``contended_by`` names them)."""
    contended_by: list[str] = field(default_factory=list)

    @property
    def intent_correct(self) -> bool:
        return self.distance_to_intent_target_m < self.distance_to_other_target_m

    def line(self) -> str:
        return (f"episode {self.episode_id}: {self.object} {self.intent} seed {self.seed}: "
                f"{'SUCCESS' if self.success else 'FAILED'} lifted={self.lifted} lift={self.lift_height_m:.3f} m "
                f"d_intent={self.distance_to_intent_target_m:.3f} m d_other={self.distance_to_other_target_m:.3f} m"
                + (f" bag {self.bag_path}" if self.bag_path else "")
                + (f" ({self.message})" if self.message else "")
                + (f" [contended: {'; '.join(self.contended_by)}]" if self.contended else ""))

    def as_dict(self) -> dict:
        return asdict(self)


def feedback_phase(status) -> str:
    """The Grasp action's phase of one step's episode status: approach, grasp, lift or hold."""
    if status.lifted:
        return "hold"
    if status.lift_height_m > 0.02:
        return "lift"
    if status.distance_to_target_m < 0.05:
        return "grasp"
    return "approach"


class Intents:
    """The intent in force: a Grasp goal's, then the latest ``/intention``, then the default (``--intention``)."""

    def __init__(self, default: str):
        self.default = default
        self.topic: str | None = None
        self.goal: str | None = None

    def in_force(self) -> str:
        return self.goal or self.topic or self.default

    def heard(self, value: int) -> str | None:
        """An ``/intention`` value: the topic's intent from now on, or None when out of range (ignored)."""
        if not 0 <= value < len(INTENTS):
            return None
        self.topic = INTENTS[value]
        return self.topic


class StepIO(Protocol):
    """The node's side of a step: the policy on messages, the messages that answer, the way out."""

    def act(self, state, objects, step: int | None, commit: bool):
        """The policy's ``runner.Commands`` for a step's state and objects messages."""

    def answer(self, state, status, commands) -> tuple:
        """The (publisher, message) pairs that send ``commands`` for the step of ``state``."""

    def hold(self, state) -> tuple:
        """The (publisher, message) pairs that hold the arm and hand at the step of ``state``."""

    def publish(self, messages: tuple) -> None: ...

    def warn(self, text: str) -> None: ...

    def error(self, text: str) -> None: ...


@dataclass
class _Ahead:
    """The commands of a step acted on, uncommitted, from its state and objects before its status came."""

    stamp: int
    state: object
    objects: object
    commands: object
    step: int | None


class EpisodeSteps:
    """The running episode's books (see the module docstring). Thread-safe: the node's callbacks
    call ``on_*`` on its executor's thread, the episode's thread the rest."""

    def __init__(self, runner, io: StepIO, period_ns: int, objects_may_lag: bool = False,
                 max_objects_age_s: float = MAX_OBJECTS_AGE_S, sim_waits: bool = False,
                 clock: Callable[[], float] = time.monotonic):
        self.runner, self.io, self.period_ns = runner, io, period_ns
        self.objects_may_lag = objects_may_lag
        self.max_objects_age_ns = round(max_objects_age_s * 1e9)
        self.sim_waits = sim_waits
        """The sim waits for each step's commands and republishes its state meanwhile (lockstep):
        with an object source, a step waits for its objects (see the module docstring). The node
        sets it for each episode from what the bound sim announces; False holds at once."""
        self._clock = clock  # wall time (s) of the wait for objects
        self._objects_wait: tuple[int, float] | None = None  # (stamp, wall time) of the step waiting for objects
        self.lock = threading.Lock()
        self.done = threading.Event()  # the sim's done status of the episode arrived, or it was interrupted
        self._join = StampJoin((STATE, STATUS), keep=16)
        self._objects = LatestAtOrBefore(keep=16)
        self.episode: int | None = None  # the sim episode id commanded
        self.episode_start = 0  # stamp of the episode's first state (ns): step k is k periods on
        self.newest_stamp = 0  # newest state stamp of the episode (ns)
        self.final = None  # the episode's done status
        self.interrupted = ""  # why the sim left the episode (external reset, restart)
        self.holding = 0  # hold steps sent since a cancel (0: not canceled)
        self.paused = False  # the watchdog stopped commanding
        self.feedback: Callable | None = None  # gets every status of the episode
        self.last_status = None  # the latest status handed to ``feedback``
        self._answered: tuple[int, tuple] | None = None  # (stamp, messages sent) for republishing
        self._ahead: _Ahead | None = None
        self.answers = {"computed": 0, "acted_ahead": 0}  # steps answered by the policy; of them, acted on ahead
        self.objects_lag_steps: Counter[int] = Counter()  # control periods the acted-on objects lagged the state
        self.stale_objects = 0  # steps held for want of objects within the maximum age
        self._stale_logged = False

    # ---------------------------------------------------------------- the episode's frame

    def reset(self, on_feedback: Callable | None = None) -> None:
        """Forget the last episode before a new one's reset."""
        with self.lock:
            self.episode = self._answered = self._ahead = self.final = self.last_status = None
            self.done.clear()
            self._join.clear()
            self._objects.clear()
            self.interrupted = ""
            self.newest_stamp = self.episode_start = 0
            self.holding = 0
            self._stale_logged = False
            self._objects_wait = None
            self.feedback = on_feedback

    def begin(self, episode_id: int, start_stamp: int) -> None:
        """The sim reset into ``episode_id`` at ``start_stamp``: answer its steps from now on, the ones
        already in first (the reset's state may arrive before its episode id is known)."""
        with self.lock:
            self.episode = episode_id
            self.newest_stamp = self.episode_start = start_stamp
            for stamp in self._join.complete_stamps():
                self._try_answer(stamp)

    def end(self):
        """Stop answering; the episode's done status (None if it never came)."""
        with self.lock:
            final, self.episode = self.final, None
            self.feedback = None
        return final

    def interrupt(self, why: str) -> None:
        """End the running episode now: the sim is no longer in it."""
        with self.lock:
            self._interrupt(why)

    def _interrupt(self, why: str) -> None:
        if self.episode is not None and not self.interrupted:
            self.interrupted = why
            self.done.set()

    def latest_state(self):
        with self.lock:
            return self._join.latest(STATE)

    def latest_status(self):
        with self.lock:
            return self._join.latest(STATUS)

    # ---------------------------------------------------------------- messages in

    def on_state(self, msg) -> None:
        with self.lock:
            stamp = stamp_to_ns(msg.header.stamp)
            if self.episode is not None and self.newest_stamp and stamp < self.newest_stamp - CLOCK_BACK_NS:
                self._interrupt("the sim's clock went back: the sim restarted")
            self.newest_stamp = max(self.newest_stamp, stamp)
            self._join.add(STATE, msg, stamp)
            self._try_answer(stamp, republish=True)

    def on_objects(self, msg) -> None:
        with self.lock:
            stamp = self._objects.add(msg)
            self._try_answer(self.newest_stamp if self.objects_may_lag else stamp)

    def on_status(self, msg) -> None:
        episode = self.episode
        if (episode is not None and msg.episode_id > episode
                and stamp_to_ns(msg.header.stamp) >= self.newest_stamp):
            self.interrupt(f"the sim started episode {msg.episode_id}: another client reset it (/sim/reset)")
        feedback = self.feedback
        if feedback is not None and episode is not None and msg.episode_id == episode:
            self.last_status = msg
            feedback(msg)
        with self.lock:
            if msg.done:
                if self.episode is not None and msg.episode_id == self.episode:
                    self.final = msg
                    self.done.set()
                return
            self._try_answer(self._join.add(STATUS, msg))

    # ---------------------------------------------------------------- answers (the lock held)

    def _objects_for(self, stamp: int) -> tuple[int, object] | None:
        """(stamp, message) of the objects the step at ``stamp`` acts on, or None (see the module docstring)."""
        if not self.objects_may_lag:
            msg = self._objects.get(stamp)
            return None if msg is None else (stamp, msg)
        found = self._objects.at_or_before(stamp, since=self.episode_start)
        return found if found is not None and stamp - found[0] <= self.max_objects_age_ns else None

    def _try_answer(self, stamp: int, republish: bool = False) -> None:
        """Answer the step at ``stamp`` once its state, status and objects are in. A state the sim
        republishes (it waits for a command) gets the same answer again, once per state."""
        if self.episode is None or self.paused:
            return
        if self._answered is not None and self._answered[0] == stamp:
            if republish:
                self.io.publish(self._answered[1])
            return
        if self._answered is not None and stamp < self._answered[0]:
            return  # older than what we answered (stamped before the reset or reordered)
        step = self._join.complete(stamp)
        if step is None:
            self._act_ahead(stamp)
            return
        state, status = step[STATE], step[STATUS]
        if status.episode_id != self.episode:
            return
        objects = self._objects_for(stamp)
        if objects is None and (not self.objects_may_lag or self._wait_for_objects(stamp)):
            return  # the step's objects are still on their way
        try:
            messages = self._compute(stamp, state, objects, status)
        except (ValueError, IndexError, KeyError) as exc:
            self.io.error(f"cannot build the observation from the messages: {exc}")
            return
        self._answered = (stamp, messages)
        self.io.publish(messages)

    def _wait_for_objects(self, stamp: int) -> bool:
        """With an object source and none for the step at ``stamp``: whether it waits for them (a sim
        that waits for it, for at most the maximum age in wall time since the step could first be
        answered) rather than hold now. Looked at again on each message (the waiting sim
        republishes the state)."""
        if not self.sim_waits or self.holding:
            return False
        now = self._clock()
        if self._objects_wait is None or self._objects_wait[0] != stamp:
            self._objects_wait = (stamp, now)
        return now - self._objects_wait[1] <= self.max_objects_age_ns / 1e9

    def _act_ahead(self, stamp: int) -> None:
        """A step's state and objects are in but not its status: act on them without committing.
        The step's number, which the scripted grasp reads and the status brings, is taken as the
        stamp's periods since the episode's first state (the sim's clock advances one period a
        step); the status confirms it, or the step is computed again."""
        if self.holding or stamp < self.newest_stamp:
            return
        state, found = self._join.get(STATE, stamp), self._objects_for(stamp)
        if state is None or found is None:
            return
        if self._ahead is not None and self._ahead.stamp == stamp and self._ahead.objects is found[1]:
            return
        periods, rest = divmod(stamp - self.episode_start, self.period_ns)
        step = periods if rest == 0 and periods >= 0 else None
        if step is None and not self.runner.can_act_ahead_without_step:
            return
        try:
            commands = self.io.act(state, found[1], step, commit=False)
        except (ValueError, IndexError, KeyError):
            return  # not logged here: the answer, if one is due, computes again and says why
        self._ahead = _Ahead(stamp, state, found[1], commands, step)

    def _compute(self, stamp: int, state, objects: tuple[int, object] | None, status) -> tuple:
        ahead, self._ahead = self._ahead, None
        if self.holding:  # after a cancel
            self.holding += 1
            return self.io.hold(state)
        if objects is None:
            self.stale_objects += 1
            if not self._stale_logged:
                self._stale_logged = True
                age = self.max_objects_age_ns / 1e9
                waited = f" after waiting {age:g} s for them" if self.sim_waits else ""
                self.io.warn(f"no /objects within {age:g} s at or before the state of step {status.step}{waited}: "
                             "holding until they come (later steps held are counted)")
            return self.io.hold(state)
        if (ahead is not None and ahead.state is state and ahead.objects is objects[1]  # acted on these messages
                and ahead.step in (None, status.step)):  # at this step (a checkpoint does not read it)
            self.runner.commit()
            commands = ahead.commands
            self.answers["acted_ahead"] += 1
        else:
            commands = self.io.act(state, objects[1], status.step, commit=True)
        self.answers["computed"] += 1
        self.objects_lag_steps[round((stamp - objects[0]) / self.period_ns)] += 1
        return self.io.answer(state, status, commands)

    # ---------------------------------------------------------------- the result

    def result(self, episode_id: int, object_name: str, intent: str, seed: int, final, *, canceled: bool,
               finished: bool, unfinished: str) -> EpisodeResult:
        """The episode's outcome once it has ended (``end()``): canceled, interrupted, unfinished
        (``unfinished`` says why: shutdown, the watchdog, the timeout) or the sim's verdict."""
        nan = float("nan")
        if canceled:
            s = self.last_status
            result = EpisodeResult(episode_id, object_name, intent, seed, False, False,
                                   s.lift_height_m if s else nan, s.distance_to_target_m if s else nan,
                                   s.distance_to_other_target_m if s else nan, s.step if s else 0,
                                   "canceled: the arm holds, episode stopped")
            result.canceled = True
            return result
        if self.interrupted:
            status = self.latest_status()
            steps = int(status.step) if status is not None and status.episode_id == episode_id else 0
            return EpisodeResult(episode_id, object_name, intent, seed, False, False, nan, nan, nan, steps,
                                 f"interrupted: {self.interrupted}", interrupted=True)
        if not finished or final is None:
            return EpisodeResult(episode_id, object_name, intent, seed, False, False, nan, nan, nan, 0, unfinished)
        return EpisodeResult(episode_id, object_name, intent, seed, bool(final.success), bool(final.lifted),
                             final.lift_height_m, final.distance_to_target_m, final.distance_to_other_target_m,
                             int(final.step))
