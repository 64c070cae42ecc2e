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
        self._client = ActionClient(node, Grasp, "/grasp")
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


def _wait(future, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} within {timeout_s} s")
        time.sleep(0.01)
    return future.result()
