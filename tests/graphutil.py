"""A probe node for graph tests: collects messages per topic and calls services, spinning in a thread."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import threading
import time
from collections import defaultdict
from collections.abc import Iterator

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rosutil import STALL_S, Process, fresh_domain_id, ros_env, run_to_end, wait_until

from tog_ros.common import wait_matched


class _ProbeSpin:
    """The probe's executor in a thread of its own, spun by ``spin_once`` in a loop that outlives
    rclpy's destroy race: a publisher or subscription a test destroys while the executor builds
    its wait set raises ``InvalidHandle`` in the spin thread (rclpy 7.1.6), which ends
    ``SpinThread``'s spin, and the probe heard nothing more for the rest of the module (seen in
    test_graph's full run). Here the next wait set simply leaves the destroyed entity out;
    ``races`` counts how often that happened. Any other exception out of ``spin_once`` (a callback's)
    is printed and kept in ``errors``, and the loop goes on: a probe that stops hearing would make
    every later wait of the module fail for a reason its output does not show."""

    def __init__(self, executor, name: str):
        self.executor = executor
        self.races = 0
        self.errors: list[BaseException] = []  # other exceptions out of spin_once, kept and printed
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
            except Exception as exc:  # any other: said on stderr (in the test's output), and the probe spins on
                import traceback

                self.errors.append(exc)
                traceback.print_exc()
                time.sleep(0.05)

    def stop(self, timeout_s: float = 5.0) -> None:
        """End the loop and join the thread, then shut the executor down (before the node goes)."""
        self._stop.set()
        self.thread.join(timeout_s)
        self.executor.shutdown(timeout_sec=timeout_s)


class Probe:
    """rclpy in the test process (one per test module), on the domain set in os.environ.

    ``progress()`` counts the episode steps heard on ``/episode_status`` (a republished status
    of the same step does not count): the graph's progress signal for ``wait_progressing``."""

    def __init__(self, name: str = "tog_test_probe"):
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.messages: dict[str, list] = defaultdict(list)
        self._subscriptions: dict[str, object] = {}
        self.lock = threading.Lock()
        self._steps_heard = 0
        self._last_step: tuple[int, int] | None = None
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(self.node)
        self.spinner = _ProbeSpin(executor, "tog_test_probe_spin")

    def subscribe(self, msg_type, topic: str, qos=None):
        """Collect ``topic``'s messages (once: a second call for a topic keeps the first subscription)."""
        from tog_ros.common import RELIABLE

        if topic in self._subscriptions:
            return self._subscriptions[topic]

        def keep(msg, topic=topic):
            with self.lock:
                self.messages[topic].append(msg)
                if topic == "/episode_status" and (msg.episode_id, msg.step) != self._last_step:
                    self._last_step = (msg.episode_id, msg.step)
                    self._steps_heard += 1

        self._subscriptions[topic] = self.node.create_subscription(msg_type, topic, keep, qos or RELIABLE)
        return self._subscriptions[topic]

    def progress(self) -> int:
        """Episode steps heard on /episode_status so far (subscribe it first); never reset by ``clear``."""
        with self.lock:
            return self._steps_heard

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


def sim_episode_id(probe) -> int:
    """The sim's current episode id, from ``/sim/stats``. Unlike the newest ``/episode_status`` the
    probe has heard (none after a ``clear``; one from an earlier test while the probe's callbacks lag),
    it is the sim's own: an episode id above it is a reset made after this call, and a reset that a
    finished process asked for has been served before this answer."""
    import json

    from std_srvs.srv import Trigger

    stats = probe.call(Trigger, "/sim/stats", Trigger.Request())
    assert stats.success, stats.message
    return int(json.loads(stats.message)["episode_id"])


def run_grasp(graph, *args: str, stall_s: float = STALL_S) -> subprocess.CompletedProcess:
    """``ros2 run tog_policy grasp *args`` on the graph's domain, to its end, with
    ``--intention-wait 0`` unless ``args`` set it: it fails only when neither its output nor the
    episode steps the probe hears move for ``stall_s`` (no budget for the run as a whole)."""
    probe = graph["probe"]
    if "--intention-wait" not in args:
        args = (*args, "--intention-wait", "0")
    return run_to_end(["ros2", "run", "tog_policy", "grasp", *args], graph["env"], probe.progress, stall_s)


def diagnostic_statuses(probe, name: str) -> list:
    """Every DiagnosticStatus named ``name`` the probe has heard on /diagnostics, in order."""
    return [s for msg in probe.got("/diagnostics") for s in msg.status if s.name == name]


def status_values(status) -> dict[str, str]:
    """A DiagnosticStatus's key-values."""
    return {kv.key: kv.value for kv in status.values}


def wait_status(probe, process: Process, name: str, predicate, what: str, stall_s: float = STALL_S) -> dict[str, str]:
    """Wait until a status named ``name`` heard on /diagnostics from now on (the node ``process``
    runs publishes one a second) has key-values for which ``predicate(values)`` holds; returns them.
    It waits as long as such statuses keep coming or the process's output moves, and fails once
    neither has for ``stall_s``, or when the process exits first, naming the last values heard."""
    from diagnostic_msgs.msg import DiagnosticArray

    probe.subscribe(DiagnosticArray, "/diagnostics")
    read = [len(probe.got("/diagnostics"))]  # messages before now: an earlier process's, under the same name
    heard: list[dict[str, str]] = []
    found: list[dict[str, str]] = []

    def holds() -> bool:
        messages = probe.got("/diagnostics")
        for status in (s for msg in messages[read[0]:] for s in msg.status if s.name == name):
            heard.append(status_values(status))
            if not found and predicate(heard[-1]):
                found.append(heard[-1])
        read[0] = len(messages)
        return bool(found)
    try:
        process.wait_progressing(holds, what, lambda: len(heard), stall_s)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\nlast {name} status: {heard[-1] if heard else 'none heard'}") from None
    return found[0]


def summary(result: subprocess.CompletedProcess) -> dict:
    """The JSON summary a grasp run printed last on stdout."""
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no JSON summary on stdout (exit {result.returncode}):\n{result.stderr[-3000:]}"
    return json.loads(lines[-1])


def wait_episodes_heard(probe, episode_ids, steps: int, timeout_s: float = 20.0) -> None:
    """Wait until the probe has each episode's states joined with its status at every step 0..steps
    (the run that produced them has ended: this waits for delivery, not for the episodes)."""
    from tog_ros.stamps import join_by_stamp

    def heard() -> bool:
        joined = join_by_stamp({"/joint_states": probe.got("/joint_states"),
                                "/episode_status": probe.got("/episode_status")})
        have: dict[int, set] = defaultdict(set)
        for m in joined.values():
            have[m["/episode_status"].episode_id].add(m["/episode_status"].step)
        return all(set(range(steps + 1)) <= have[e] for e in episode_ids)
    wait_until(heard, timeout_s, what=f"every state of episodes {list(episode_ids)} at the probe")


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
    probe = None
    bringup = Process(["ros2", "run", "tog_bringup", "bringup", *bringup_args], env=env)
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


def set_double_parameter(probe, node: str, name: str, value: float):
    """Set a double parameter of a running node through its SetParameters service; the result
    (``successful``, ``reason``)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    param = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    return probe.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(parameters=[param])).results[0]
