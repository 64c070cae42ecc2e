"""A small client of the Grasp action, for a larger human-robot-interaction stack.

    from tog_policy.client import GraspClient

    with GraspClient() as robot:                       # its own rclpy node, spun in a thread
        result = robot.grasp("hammer", "use")          # blocks until the episode ends
        print(result.success, result.distance_to_intent_target_m)

``grasp`` raises ``GraspRejected`` when the server refuses the goal (it is busy) and
``ValueError`` for an unknown object or intent or a timeout out of range (checked here as the
server checks them: it aborts such a goal, never resetting the sim, with a message naming the
field). A name with a NUL is refused here even on ``send``: a ROS string ends at its first NUL
on the wire, so the server would see only what comes before it. Needs a graph
(``ros2 run tog_bringup bringup``) and a serving policy (``ros2 run tog_policy grasp --serve
--intention use``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from tog_policy.goals import object_problem, shown, timeout_problem
from tog_sim.constants import INTENTS


class GraspRejected(RuntimeError):
    """The action server did not accept the goal (e.g. an episode is running)."""


class GraspClient:
    """Blocking calls to ``/grasp``; usable as a context manager."""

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
        if not self._client.wait_for_server(timeout_sec=server_timeout_s):
            raise TimeoutError("no Grasp action server on /grasp: start `ros2 run tog_policy grasp --serve ...`")
        self._handle = None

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
        handle = _wait(self._client.send_goal_async(goal, feedback_callback=fb), 30.0, "goal acceptance")
        if not handle.accepted:
            raise GraspRejected("the Grasp server rejected the goal (an episode is running?)")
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
        """Stop and join the spin thread (before destroying what it waits on), then the client and node."""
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
    """rclpy 7.1's ActionClient with each request registered before its response can be matched.

    Its ``send_goal_async`` (and the result and cancel requests) sends the request, then records
    the future its response completes; a response that the spin thread takes in between is dropped
    ("Ignoring unexpected goal response") and the future never completes, so on a loaded host a
    Grasp server that answers within that window leaves ``grasp`` timing out on the goal's
    acceptance (an rclpy defect that later releases mend with a lock). The subclass holds one lock
    over sending and recording, and over the matching of responses."""

    class RegisteringActionClient(action_client_class):
        def __init__(self, node, action_type, action_name: str):
            super().__init__(node, action_type, action_name)
            self._registration = threading.RLock()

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

    return RegisteringActionClient


def _wait(future, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} within {timeout_s} s")
        time.sleep(0.01)
    return future.result()
