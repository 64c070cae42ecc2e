"""GraspClient against a Grasp action server in this process: a response that comes in before the
client has recorded its request still completes the call (rclpy 7.1's ActionClient drops it;
``tog_policy.client`` records each request under a lock); a client sends its first goal only once
the server answers it (a server that has not matched a new client yet takes its requests and
cannot answer them); closing a client on a node that another thread spins leaves that node's
executor spinning."""

from __future__ import annotations

import threading
import time

import pytest
from rosutil import ros_available, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

RECORD_DELAY_S = 0.3
"""How long after a request is sent the client may record it: far longer than the server's answer takes."""


class SlowToRecord:
    """An rcl action client handle whose goal and result requests return ``RECORD_DELAY_S`` after
    they are sent, so that the server's response is in before the client records the request;
    ``taken_while_sending`` counts the responses the spin thread took in that window."""

    def __init__(self, handle):
        self._handle = handle
        self._sending = threading.Event()
        self.taken_while_sending = 0

    def __getattr__(self, name: str):
        return getattr(self._handle, name)

    def __enter__(self):
        return self._handle.__enter__()

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)

    def _sent(self, send, request) -> int:
        self._sending.set()
        try:
            sequence_number = send(request)
            time.sleep(RECORD_DELAY_S)  # not a wait: the window between sending and recording
            return sequence_number
        finally:
            self._sending.clear()

    def _taken(self, take, response_type):
        taken = take(response_type)
        if self._sending.is_set() and all(taken):
            self.taken_while_sending += 1
        return taken

    def send_goal_request(self, request) -> int:
        return self._sent(self._handle.send_goal_request, request)

    def send_result_request(self, request) -> int:
        return self._sent(self._handle.send_result_request, request)

    def take_goal_response(self, response_type):
        return self._taken(self._handle.take_goal_response, response_type)

    def take_result_response(self, response_type):
        return self._taken(self._handle.take_result_response, response_type)


def test_a_response_before_the_request_is_recorded_completes_the_call(rclpy_context):
    import rclpy
    from rclpy.action import ActionServer
    from tog_msgs.action import Grasp

    from tog_policy.client import GraspClient
    from tog_ros.executors import SpinThread, make_executor

    def execute(goal_handle):
        goal_handle.succeed()
        return Grasp.Result(success=True, message=f"grasped the {goal_handle.request.object_name}")

    server_node, client_node = rclpy.create_node("tog_test_grasp_server"), rclpy.create_node("tog_test_grasp_client")
    server = ActionServer(server_node, Grasp, "/grasp", execute_callback=execute)
    spinners = []
    client = None
    try:
        for node in (server_node, client_node):
            spinners.append(SpinThread(make_executor("multi"), f"spin_{node.get_name()}"))
            spinners[-1].executor.add_node(node)
        client = GraspClient(node=client_node)
        handle = client._client._client_handle = SlowToRecord(client._client._client_handle)
        for object_name in ("hammer", "flashlight"):
            result = client.grasp(object_name, "use")
            assert result.success and result.message == f"grasped the {object_name}", result
        assert handle.taken_while_sending >= 2  # the goals' acceptances at least came in the window
    finally:
        for spinner in spinners:
            spinner.stop()
        if client is not None:
            client.close()
        server.destroy()
        server_node.destroy_node()
        client_node.destroy_node()


def _served(rclpy_context, server_class=None):
    """A Grasp server node (``server_class``: an ActionServer subclass) and a client node in this
    process, each spun by a ``tog_ros`` SpinThread (which ends on any exception out of its spin)."""
    import rclpy
    from rclpy.action import ActionServer
    from tog_msgs.action import Grasp

    from tog_ros.executors import SpinThread, make_executor

    def execute(goal_handle):
        goal_handle.succeed()
        return Grasp.Result(success=True, message=f"grasped the {goal_handle.request.object_name}")

    server_node, client_node = rclpy.create_node("tog_test_grasp_server"), rclpy.create_node("tog_test_grasp_client")
    server = (server_class or ActionServer)(server_node, Grasp, "/grasp", execute_callback=execute)
    spinners = []
    for node in (server_node, client_node):
        spinners.append(SpinThread(make_executor("multi"), f"spin_{node.get_name()}"))
        spinners[-1].executor.add_node(node)
    return server, server_node, client_node, spinners


def _unserve(server, server_node, client_node, spinners) -> None:
    for spinner in spinners:
        spinner.stop()
    server.destroy()
    server_node.destroy_node()
    client_node.destroy_node()


DEAF_S = 1.5
"""How long the server below answers nothing after a client is made: longer than the client's retry."""


def test_the_first_goal_waits_for_the_servers_first_answer(rclpy_context):
    """A server that takes a new client's requests but cannot answer them yet (its response writer
    has not matched the client's reader: the middleware sends nothing) for ``DEAF_S``: the client
    sends its probe again until one is answered, and only then its goal, which succeeds (a goal
    sent at once would have waited for an acceptance that never comes)."""
    from rclpy.action import ActionServer

    from tog_policy.client import ANSWER_RETRY_S, GraspClient

    class DeafAtFirst(ActionServer):
        deaf_until = float("inf")
        unanswered: list[str] = []
        goals_heard: list[float] = []

        async def _execute_cancel_request(self, request_header_and_message):
            if time.monotonic() < self.deaf_until:
                self.unanswered.append("cancel")
                return
            await super()._execute_cancel_request(request_header_and_message)

        async def _execute_goal_request(self, request_header_and_message):
            self.goals_heard.append(time.monotonic())
            if time.monotonic() < self.deaf_until:
                self.unanswered.append("goal")
                return
            await super()._execute_goal_request(request_header_and_message)

    served = _served(rclpy_context, DeafAtFirst)
    server, _, client_node, spinners = served
    try:
        server.deaf_until = time.monotonic() + DEAF_S
        client = GraspClient(node=client_node)
        assert time.monotonic() >= server.deaf_until
        result = client.grasp("hammer", "use")
        assert result.success and result.message == "grasped the hammer", result
        assert server.unanswered == ["cancel"] * len(server.unanswered), server.unanswered
        assert len(server.unanswered) >= int(DEAF_S / ANSWER_RETRY_S), server.unanswered
        assert server.goals_heard and min(server.goals_heard) >= server.deaf_until
        assert all(spinner.thread.is_alive() for spinner in spinners)
        client.close()
    finally:
        _unserve(*served)


def test_closing_a_client_on_a_spinning_node_leaves_the_node_served(rclpy_context):
    """The client is closed after the node's executor has listed it for its next wait set and before
    it enters its handle (the window of a close from another thread): the executor leaves the
    client out and spins on, and the next client on the node is answered. rclpy's own destroy
    raises RCLError ("action client pointer is invalid") out of the executor's spin there."""
    from tog_policy.client import GraspClient

    served = _served(rclpy_context)
    _, _, client_node, spinners = served
    try:
        first = GraspClient(node=client_node)
        handle_entry = type(first._client).__enter__
        closed = threading.Event()

        def close_then_enter(action_client):
            if not closed.is_set():
                closed.set()
                first.close()
            return handle_entry(action_client)

        type(first._client).__enter__ = close_then_enter  # the executor enters it at its next wait set
        wait_until(closed.is_set, 10.0, what="the executor at the closed client")
        second = GraspClient(node=client_node)
        result = second.grasp("flashlight", "use")
        assert result.success and result.message == "grasped the flashlight", result
        assert all(spinner.thread.is_alive() for spinner in spinners)
        second.close()
    finally:
        _unserve(*served)
