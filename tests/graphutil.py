"""A probe node for graph tests: collects messages per topic and calls services, spinning in a thread."""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections import defaultdict
from collections.abc import Iterator

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rosutil import Process, fresh_domain_id, ros_env, wait_until

from tog_sim.nodes.common import wait_matched


class _ProbeSpin:
    """The probe's executor in a thread of its own, spun by ``spin_once`` in a loop that outlives
    rclpy's destroy race: a publisher or subscription a test destroys while the executor builds
    its wait set raises ``InvalidHandle`` in the spin thread (rclpy 7.1.6), which ends
    ``SpinThread``'s spin, and the probe heard nothing more for the rest of the module (seen in
    test_graph's full run). Here the next wait set simply leaves the destroyed entity out;
    ``races`` counts how often that happened."""

    def __init__(self, executor, name: str):
        self.executor = executor
        self.races = 0
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        from rclpy.executors import ExternalShutdownException
        from rclpy.impl.implementation_singleton import rclpy_implementation

        while not self._stop.is_set() and self.executor.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except rclpy_implementation.InvalidHandle:
                self.races += 1
            except ExternalShutdownException:
                return

    def stop(self, timeout_s: float = 5.0) -> None:
        """End the loop and join the thread, then shut the executor down (before the node goes)."""
        self._stop.set()
        self.thread.join(timeout_s)
        self.executor.shutdown(timeout_sec=timeout_s)


class Probe:
    """rclpy in the test process (one per test module), on the domain set in os.environ."""

    def __init__(self, name: str = "tog_test_probe"):
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.messages: dict[str, list] = defaultdict(list)
        self._subscriptions: dict[str, object] = {}
        self.lock = threading.Lock()
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(self.node)
        self.spinner = _ProbeSpin(executor, "tog_test_probe_spin")

    def subscribe(self, msg_type, topic: str, qos=None):
        """Collect ``topic``'s messages (once: a second call for a topic keeps the first subscription)."""
        from tog_sim.nodes.common import RELIABLE

        if topic in self._subscriptions:
            return self._subscriptions[topic]

        def keep(msg, topic=topic):
            with self.lock:
                self.messages[topic].append(msg)

        self._subscriptions[topic] = self.node.create_subscription(msg_type, topic, keep, qos or RELIABLE)
        return self._subscriptions[topic]

    def got(self, topic: str) -> list:
        with self.lock:
            return list(self.messages[topic])

    def clear(self, topic: str | None = None) -> None:
        with self.lock:
            if topic is None:
                self.messages.clear()
            else:
                self.messages[topic] = []

    def wait_for(self, topic: str, count: int = 1, timeout_s: float = 20.0) -> list:
        wait_until(lambda: len(self.got(topic)) >= count, timeout_s, what=f"{count} messages on {topic}")
        return self.got(topic)

    def wait_matched(self, *endpoints, timeout_s: float = 30.0) -> None:
        """Wait until each of this probe's publishers has matched every subscription the graph
        knows on its topic, and each subscription every publisher, at least one each (endpoint
        discovery, which takes over a second under load): what a fixed "sleep for discovery" only
        hoped for."""
        missing = wait_matched(self.node, endpoints, timeout_s, need_peer=True)
        if missing:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {', '.join(missing)} matched by the graph")

    def call(self, srv_type, name: str, request, timeout_s: float = 20.0):
        client = self.node.create_client(srv_type, name)
        try:
            wait_until(client.service_is_ready, timeout_s, lambda: time.sleep(0.05), f"service {name}")
            future = client.call_async(request)
            wait_until(future.done, timeout_s, lambda: time.sleep(0.01), f"answer of {name}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown()


def start_episode(probe, object_name: str = "hammer", intention: int = 0, seed: int = 0,
                  timeout_s: float = 40.0):
    """Reset the sim (waiting for the graph to come up) and wait for the episode's first state."""
    from tog_msgs.srv import ResetEpisode

    probe.clear("/joint_states")
    response = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(
        object_name=object_name, intention=intention, seed=seed), timeout_s=timeout_s)
    assert response.success, response.message
    probe.wait_for("/joint_states", timeout_s=timeout_s)
    return response


@contextlib.contextmanager
def bringup_graph(*bringup_args: str, probe_name: str = "tog_test_probe") -> Iterator[dict]:
    """``ros2 run tog_bringup bringup *bringup_args`` on a fresh domain, and a Probe in this process
    on the same domain (os.environ's ROS_DOMAIN_ID and discovery range set for the block, restored
    after). Yields ``{"env", "probe", "bringup"}``. On the way out the probe closes and bringup gets
    SIGINT: it must exit 0 with no traceback (the assertion names its output)."""
    import pytest

    domain = fresh_domain_id()
    env = ros_env(domain)
    environ = pytest.MonkeyPatch()  # restored on the way out
    environ.setenv("ROS_DOMAIN_ID", str(domain))
    environ.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bringup = Process(["ros2", "run", "tog_bringup", "bringup", *bringup_args], env=env)
    probe = None
    try:
        probe = Probe(probe_name)
        yield {"env": env, "probe": probe, "bringup": bringup}
    finally:
        environ.undo()
        if probe is not None:
            probe.close()
        code = bringup.stop(signal.SIGINT, timeout_s=15)
        assert code == 0, bringup.output
        assert "Traceback" not in bringup.output, bringup.output
