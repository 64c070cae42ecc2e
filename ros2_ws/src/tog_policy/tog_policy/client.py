"""A small client of the Grasp action, for a larger human-robot-interaction stack.

    from tog_policy.client import GraspClient

    with GraspClient() as robot:                       # its own rclpy node, spun in a thread
        result = robot.grasp("hammer", "use")          # blocks until the episode ends
        print(result.success, result.distance_to_intent_target_m)

``grasp`` raises ``GraspRejected`` when the server refuses the goal (an episode is running, or the
policy is not active and bound to the graph's sim: its log names the reason) and ``ValueError``
for an unknown object or intent or a timeout out of range (checked here as the server checks
them: it aborts such a goal, never resetting the sim, with a message naming the field). A name
with a NUL is refused here even on ``send``: a ROS string ends at its first NUL on the wire, so
the server would see only what comes before it. Needs a graph (``ros2 run tog_bringup bringup``)
and a serving policy (``ros2 run tog_policy grasp --serve --intention use``).

A client sends its first goal only once the server has answered one of its requests
(``GraspClient`` waits for that). ``wait_for_server`` returns as soon as this client has matched
the server's endpoints; the server matches the client's new endpoints by itself, later, and until
its response writer has matched the client's response reader, the middleware (rmw_fastrtps) does
not send it a response: a goal sent in that window can reach the server while its acceptance never
reaches the client. A client's endpoints are announced in the order they are made, the goal
service's before the cancel service's, and the server's discovery takes them in that order, so a
server that has answered a cancel request of this client has its goal service matched both ways.
The request is a cancel of a goal id no server holds (nothing is canceled; any action server
answers it at once), sent again every ``ANSWER_RETRY_S`` while unanswered.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from tog_policy.goals import object_problem, shown, timeout_problem
from tog_sim.constants import INTENTS

ANSWER_RETRY_S = 1.0
"""How long the client waits for the server's answer to its first request before it sends another."""
ACCEPTANCE_TIMEOUT_S = 30.0
"""How long ``send`` waits for the server to accept or reject a goal."""


class GraspRejected(RuntimeError):
    """The action server did not accept the goal (an episode is running, or the policy is not active)."""


class GraspClient:
    """Blocking calls to ``/grasp``; usable as a context manager.

    ``node``: a node of the caller's, spun by the caller's executor (the client's requests and
    answers go through it; ``close`` leaves the node and its executor running); None: a node of
    the client's own, spun in a thread of its own. ``server_timeout_s``: how long to wait for the
    server to be discovered and to answer this client (``TimeoutError`` after it)."""

    def __init__(self, node=None, server_timeout_s: float = 20.0):
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.executors import MultiThreadedExecutor
        from tog_msgs.action import Grasp

        from tog_ros.common import SpinThread

        self._own = node is None
        self._spinner: SpinThread | None = None
        if self._own:
            if not rclpy.ok():
                rclpy.init()
            node = rclpy.create_node("tog_grasp_client")
            executor = MultiThreadedExecutor(num_threads=2)
            executor.add_node(node)
            self._spinner = SpinThread(executor, "tog_grasp_client_spin")
        self.node = node
        self._goal_type = Grasp.Goal
        self._client = _registering_client(ActionClient)(node, Grasp, "/grasp")
        self._handle = None
        try:
            self._wait_for_server(server_timeout_s)
        except BaseException:
            self.close()
            raise

    def _wait_for_server(self, timeout_s: float) -> None:
        """Return once the server is discovered and has answered this client (see the module docstring)."""
        deadline = time.monotonic() + timeout_s
        if not self._client.wait_for_server(timeout_sec=timeout_s):
            raise TimeoutError("no Grasp action server on /grasp: start `ros2 run tog_policy grasp --serve ...`")
        if _first_answered(self._client.cancel_unknown_goal_async, ANSWER_RETRY_S,
                           max(0.0, deadline - time.monotonic())) is None:
            raise TimeoutError(f"the Grasp action server on /grasp is discovered but answered none of this "
                               f"client's requests within {timeout_s} s: is its process stopped or stuck? "
                               f"(its log; a restart of `ros2 run tog_policy grasp --serve ...`)")

    def grasp(self, object_name: str, intent: str, timeout_s: float = 0.0, record: bool = False,
              feedback: Callable | None = None, deadline_s: float = 300.0):
        """Run one grasp episode; returns the action's result (success, distances, bag path, message).
        ``timeout_s`` 0: the server's ``--timeout``."""
        problem = object_problem(object_name) or timeout_problem(float(timeout_s))
        if problem:
            raise ValueError(problem)
        if intent not in INTENTS:
            raise ValueError(f"unknown intent {shown(intent)}; valid intents: {', '.join(INTENTS)}")
        goal = self._goal_type(object_name=object_name, intention=INTENTS.index(intent),
                               timeout_s=float(timeout_s), record=record)
        return self.send(goal, feedback, deadline_s)

    def send(self, goal, feedback: Callable | None = None, deadline_s: float = 300.0):
        """Send a raw Grasp goal (no local validation but for a NUL, which the wire would cut); returns the result."""
        if "\0" in goal.object_name:
            raise ValueError(f"object_name {shown(goal.object_name)} holds a NUL: a ROS string ends there, so the "
                             f"server would receive {goal.object_name.split(chr(0))[0]!r}")
        fb = (lambda msg: feedback(msg.feedback)) if feedback else None
        answer = self._client.send_goal_async(goal, feedback_callback=fb)
        try:
            handle = _wait(answer, ACCEPTANCE_TIMEOUT_S, "goal acceptance")
        except TimeoutError:
            raise TimeoutError(f"no goal acceptance within {ACCEPTANCE_TIMEOUT_S} s from the Grasp server on "
                               f"/grasp, which has answered this client before: the goal or its answer was lost, "
                               f"or the server is stuck. Its log says whether the goal arrived ('Failed to send "
                               f"goal response' if the answer was lost); send the goal again once no episode "
                               f"runs there") from None
        if not handle.accepted:
            raise GraspRejected("the Grasp server rejected the goal: an episode is running, or the policy is not "
                                "active and bound to the graph's sim (the server's log names the reason)")
        self._handle = handle
        try:
            return _wait(handle.get_result_async(), deadline_s, "the Grasp result").result
        finally:
            self._handle = None

    def cancel(self) -> None:
        """Cancel the goal in progress (from another thread), if any."""
        if self._handle is not None:
            _wait(self._handle.cancel_goal_async(), 10.0, "cancel acknowledgement")

    def close(self) -> None:
        """Stop and join the spin thread (before destroying what it waits on), then the client and
        the client's own node; a caller's node and its executor go on."""
        if self._spinner is not None:
            self._spinner.stop()
        self._client.destroy()
        if self._own:
            import rclpy

            self.node.destroy_node()
            rclpy.try_shutdown()

    def __enter__(self) -> GraspClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _registering_client(action_client_class):
    """rclpy 7.1's ActionClient with each request registered before its response can be matched,
    and a ``destroy`` that leaves the executor spinning its node unharmed.

    Its ``send_goal_async`` (and the result and cancel requests) sends the request, then records
    the future its response completes; a response that the spin thread takes in between is dropped
    ("Ignoring unexpected goal response") and the future never completes, so on a loaded host a
    Grasp server that answers within that window leaves ``grasp`` timing out on the goal's
    acceptance (an rclpy defect that later releases mend with a lock). The subclass holds one lock
    over sending and recording, and over the matching of responses.

    Its ``destroy`` invalidates the handle, then leaves the node; an executor that listed the
    client for its next wait set in between (a caller's executor spinning the node in another
    thread) fails to enter the handle, which it ignores, then adds the client to the wait set,
    which raises ``RCLError`` ("action client pointer is invalid") out of its spin: the node's
    spin thread ends, and every later request on the node goes unanswered. The subclass leaves
    the node first, is added to no wait set once closed, and takes nothing once destroyed."""
    from rclpy.action.client import ClientGoalHandle
    from rclpy.impl.implementation_singleton import rclpy_implementation

    class RegisteringActionClient(action_client_class):
        def __init__(self, node, action_type, action_name: str):
            self._registration = threading.RLock()
            self._closed = False
            super().__init__(node, action_type, action_name)

        def cancel_unknown_goal_async(self):
            """A cancel request for a goal id no server holds (a random one, the stamp zero: that
            goal only): a server answers it at once, with nothing canceled."""
            response = self._action_type.Impl.SendGoalService.Response(accepted=False)
            return self._cancel_goal_async(ClientGoalHandle(self, self._generate_random_uuid(), response))

        def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
            with self._registration:
                return super().send_goal_async(goal, feedback_callback, goal_uuid)

        def _get_result_async(self, goal_handle):
            with self._registration:
                return super()._get_result_async(goal_handle)

        def _cancel_goal_async(self, goal_handle):
            with self._registration:
                return super()._cancel_goal_async(goal_handle)

        async def execute(self, taken_data):
            responses = {k: v for k, v in taken_data.items() if k in ("goal", "cancel", "result")}
            if responses:  # matched under the lock; this part of execute awaits nothing
                with self._registration:
                    await super().execute(responses)
            rest = {k: v for k, v in taken_data.items() if k not in responses}
            if rest:  # feedback (the user's callback runs outside the lock) and status
                await super().execute(rest)

        def add_to_wait_set(self, wait_set):
            if not self._closed:  # closed after the executor listed it: its handle may be gone
                super().add_to_wait_set(wait_set)

        def take_data(self):
            try:
                with self._client_handle:  # in use: a concurrent destroy waits for the take
                    return super().take_data()
            except rclpy_implementation.InvalidHandle:
                return {}  # destroyed after the wait set reported it ready

        def destroy(self):
            if self._closed:
                return
            if self in self._node.waitables:
                self._node.remove_waitable(self)
            self._closed = True
            self._client_handle.destroy_when_not_in_use()

    return RegisteringActionClient


def _first_answered(send: Callable[[], object], retry_s: float, timeout_s: float):
    """Send a request (``send()`` returns its future), and another every ``retry_s`` while none is
    answered; the first answered future, or None after ``timeout_s``. The unanswered ones are
    cancelled (a late answer to one is ignored)."""
    deadline = time.monotonic() + timeout_s
    sent: list = []
    last_sent = 0.0
    try:
        while True:
            now = time.monotonic()
            if not sent or now - last_sent >= retry_s:
                sent.append(send())
                last_sent = now
            answered = next((f for f in sent if f.done() and not f.cancelled()), None)
            if answered is not None:
                return answered
            if now > deadline:
                return None
            time.sleep(0.01)
    finally:
        for future in sent:
            if not future.done():
                future.cancel()


def _wait(future, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} within {timeout_s} s")
        time.sleep(0.01)
    return future.result()
