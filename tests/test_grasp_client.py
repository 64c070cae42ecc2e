"""GraspClient against a Grasp action server in this process: a response that comes in before the
client has recorded its request still completes the call (rclpy 7.1's ActionClient drops it;
``tog_policy.client`` records each request under a lock)."""

from __future__ import annotations

import threading
import time

import pytest
from rosutil import ros_available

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
