"""The shared executor helper (tog_ros.executors) and the graph on each executor.

In-process: what the events executor does in the installed rclpy when driven as the helper
drives it (spin_once loop): steady timers fire, messages published from another thread arrive,
a SpinThread stops and joins. Real processes: the lockstep graph on the single-threaded executor
(events, the default, runs every other graph test; one process per node, and composed) runs the
scripted grasp step for step like the trainer's env, reports no MuJoCo warning in /sim/stats; the
grasp CLI on events stops on Ctrl-C with exit code 130, no traceback.
"""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest
from rosutil import Process, fresh_domain_id, ros_available, ros_env, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")


@pytest.mark.parametrize("name", ["events", "single", "multi"])
def test_spin_thread_runs_timers_and_cross_thread_publishes_then_stops(rclpy_context, name):
    import rclpy
    from std_msgs.msg import String

    from tog_ros.common import steady_timer
    from tog_ros.executors import SpinThread, make_executor

    node = rclpy.create_node(f"tog_test_executor_{name}")
    ticks, got = [], []
    steady_timer(node, 0.01, lambda: ticks.append(time.monotonic()))
    node.create_subscription(String, "/tog_test_executor", lambda m: got.append(m.data), 100)
    publisher = node.create_publisher(String, "/tog_test_executor", 100)
    spinner = SpinThread(make_executor(name), f"tog_test_{name}")
    spinner.executor.add_node(node)
    try:
        wait_until(lambda: len(ticks) >= 5, 10.0, what="5 steady-timer ticks")
        for k in range(20):  # from this thread, not the executor's
            publisher.publish(String(data=str(k)))
        wait_until(lambda: len(got) >= 20, 10.0, what="20 messages published from another thread")
        assert got[:20] == [str(k) for k in range(20)]
    finally:
        assert spinner.stop(timeout_s=5.0), f"the {name} executor's thread did not stop"
        node.destroy_node()


@pytest.mark.parametrize("name", ["single", "multi", "events"])
def test_a_spin_thread_stops_without_an_exception_in_its_thread(rclpy_context, monkeypatch, name):
    """Stopped while it waits, over and over: no exception escapes the spinning thread. rclpy's
    ``Executor.shutdown()`` from another thread destroys the guard conditions the spinning thread
    waits on (AttributeError in ``_wait_for_ready_callbacks``: seen once in four runs of
    ``grasp --executor single``; on that code this test failed 4 of 4 runs, by ``multi``'s
    InvalidHandle). Now the spin_once loop ends first, then the executor is shut down."""
    import threading

    import rclpy

    from tog_ros.common import steady_timer
    from tog_ros.executors import SpinThread, make_executor

    escaped = []
    monkeypatch.setattr(threading, "excepthook", lambda args: escaped.append(repr(args.exc_value)))
    node = rclpy.create_node(f"tog_test_spin_stop_{name}")
    steady_timer(node, 0.005, lambda: None)
    try:
        for k in range(120):
            spinner = SpinThread(make_executor(name), f"tog_test_stop_{k}")
            spinner.executor.add_node(node)
            time.sleep(0.002 * (k % 5))  # not a wait: stop the thread at various points of its wait and dispatch
            assert spinner.stop(timeout_s=5.0), f"the {name} executor's thread did not stop (cycle {k})"
    finally:
        node.destroy_node()
    assert escaped == []


def test_unknown_executor_name_is_refused_with_the_valid_ones():
    from tog_ros.executors import make_executor

    with pytest.raises(ValueError, match="events, single, multi"):
        make_executor("eventz")


def test_node_refuses_an_unknown_executor_parameter():
    import subprocess

    run = subprocess.run(["ros2", "run", "tog_sim", "osc", "--ros-args", "-p", "executor:=eventz"],
                         capture_output=True, text=True, timeout=60, env=ros_env(fresh_domain_id()))
    assert run.returncode == 1, run.stdout + run.stderr
    assert "executor must be one of events, single, multi, got 'eventz'" in run.stderr
    assert "Traceback" not in run.stderr


def test_the_default_executor_comes_from_tog_executor_and_a_bad_one_is_refused():
    """events is the graph nodes' default and the grasp CLI's, unless TOG_EXECUTOR names
    another; that name is validated like the ``executor`` parameter (exit 1, one line, no traceback)."""
    import os
    import subprocess

    from tog_ros.executors import DEFAULT_EXECUTOR, EXECUTOR_ENV, GRASP_DEFAULT_EXECUTOR

    assert DEFAULT_EXECUTOR == os.environ.get(EXECUTOR_ENV, "events")
    assert GRASP_DEFAULT_EXECUTOR == os.environ.get(EXECUTOR_ENV, "events")
    env = ros_env(fresh_domain_id(), TOG_EXECUTOR="eventz")
    run = subprocess.run(["ros2", "run", "tog_sim", "osc"], capture_output=True, text=True, timeout=60, env=env)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "executor must be one of events, single, multi, got 'eventz'" in run.stderr
    assert "Traceback" not in run.stderr


@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
def test_lockstep_graph_on_the_single_threaded_executor_matches_the_env_and_warns_nothing(monkeypatch, composed):
    """The graph's default executor (events) runs every graph test; this one keeps the opt-in
    ``single`` step for step equal to the env too."""
    from graphutil import Probe, start_episode
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from test_graph import EPISODE_STEPS, env_joint_states, episode_joint_states
    from tog_msgs.msg import EpisodeStatus

    domain = fresh_domain_id()
    env = ros_env(domain)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = ["ros2", "run", "tog_bringup", "bringup", "--executor", "single"] + (["--composed"] if composed else [])
    with Process(argv, env=env) as bringup:
        probe = Probe()
        try:
            probe.subscribe(JointState, "/joint_states")
            probe.subscribe(EpisodeStatus, "/episode_status")
            start_episode(probe)
            probe.clear()
            import subprocess

            run = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--intention", "handoff", "--object",
                                  "flashlight", "--scripted", "--seed", "9", "--intention-wait", "0",
                                  "--executor", "single"], capture_output=True, text=True, timeout=240, env=env)
            assert run.returncode in (0, 1) and "Traceback" not in run.stderr, run.stderr
            out = json.loads(run.stdout.strip().splitlines()[-1])
            ep = out["results"][0]
            wait_until(lambda: EPISODE_STEPS in episode_joint_states(probe, ep["episode_id"]), 10.0,
                       what="the episode's last state at the probe")
            graph_states = episode_joint_states(probe, ep["episode_id"])
            env_states, env_success = env_joint_states("flashlight", "handoff", ep["seed"])
            assert sorted(graph_states) == list(range(EPISODE_STEPS + 1)), "lost or extra steps"
            worst = max(float(np.max(np.abs(graph_states[k] - q))) for k, q in env_states.items())
            assert worst <= 1e-9, f"largest joint deviation graph vs env: {worst:.3e} rad"
            assert ep["success"] == env_success
            stats = json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)
            assert stats["steps"] >= EPISODE_STEPS
            assert stats["mujoco_warnings"] == 0, stats
        finally:
            probe.close()
        code = bringup.stop(signal.SIGINT, timeout_s=20)
    assert code == 0, bringup.output
    assert "Traceback" not in bringup.output, bringup.output


def test_grasp_on_the_events_executor_stops_on_ctrl_c_mid_episode(monkeypatch):
    """The policy's events executor spins in a thread (spin_once loop): Ctrl-C mid-run exits 130, no traceback."""
    domain = fresh_domain_id()
    env = ros_env(domain)
    with Process(["ros2", "run", "tog_bringup", "bringup", "--executor", "events", "--composed"], env=env) as bringup:
        grasp = Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--scripted", "--episodes",
                         "50", "--intention-wait", "0", "--executor", "events"], env=env)
        with grasp:
            grasp.wait_for_line("SUCCESS", timeout_s=180)  # one episode ended: the run is in its second
            code = grasp.stop(signal.SIGINT, timeout_s=20)
        assert code == 130, grasp.output
        assert "Traceback" not in grasp.output, grasp.output
        assert bringup.stop(signal.SIGINT, timeout_s=20) == 0, bringup.output
    assert "Traceback" not in bringup.output, bringup.output
