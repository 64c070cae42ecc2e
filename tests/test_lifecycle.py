"""The graph's managed nodes driven as a lifecycle manager drives them, in real processes.

``bringup --no-autostart --serve use`` leaves the sim, the osc, the synergy decoder and the serving
policy unconfigured; this test's probe then takes each through configure, activate, deactivate,
activate, deactivate and cleanup with lifecycle_msgs ChangeState / GetState calls. After the
second activate a Grasp goal is an episode of the shipped policy that succeeds; while the sim is
inactive its physics runs on with the arm held (the palm frame on /tf moves less than 1 mm in
2 s of sim time, before the grasp and after it, the hammer in hand), and commands are ignored. A
bad parameter fails configure with the reason, the node alive and still unconfigured; the
parameter fixed, configure succeeds. The held step itself is checked without ROS too.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from rosutil import Process, fresh_domain_id, ros_available, ros_env, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

MANAGED = ("sim", "osc", "synergy_decoder", "grasp_policy")
"""The managed nodes of ``bringup --serve``, in the order a manager brings them up."""
PALM_HOLD_M = 1e-3
"""An inactive sim holds the palm within this of where it was (m) ..."""
HOLD_S = 2.0
"""... over this much sim time (s)."""


TRANSITIONS = {"configure": 1, "cleanup": 2, "activate": 3, "deactivate": 4}
"""lifecycle_msgs/Transition ids by label."""
SOURCE = {"configure": "unconfigured", "cleanup": "inactive", "activate": "inactive", "deactivate": "active"}
"""The state each transition starts from ..."""
GOING = {"configure": "configuring", "cleanup": "cleaningup", "activate": "activating", "deactivate": "deactivating"}
"""... and the one it passes through."""
ANSWER_S = 15.0
"""How long one service call waits for its answer before the manager looks at the state again."""


class Manager:
    """A lifecycle manager on the probe's node: one GetState and one ChangeState client per node,
    kept for the test (a client made per call can lose its answer to discovery: a server that has
    not matched the client's reader yet drops the reply, seen under load here). A call that gets
    no answer within ``ANSWER_S`` is looked at again: GetState is asked again (it changes
    nothing), a transition is taken as done once GetState shows its goal, and sent again while
    the node is still where it started."""

    def __init__(self, probe):
        self.probe = probe
        self._clients: dict[tuple[str, str], object] = {}

    def _call(self, srv_type, name: str, request):
        key = (name, srv_type.__name__)
        if key not in self._clients:
            self._clients[key] = self.probe.node.create_client(srv_type, name)
        client = self._clients[key]
        wait_until(client.service_is_ready, 120.0, what=f"service {name}")
        future = client.call_async(request)
        deadline = time.monotonic() + ANSWER_S
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done():
            client.remove_pending_request(future)
            return None
        return future.result()

    def state(self, node: str, timeout_s: float = 120.0) -> str:
        """The node's lifecycle state label (GetState)."""
        from lifecycle_msgs.srv import GetState

        deadline = time.monotonic() + timeout_s
        while (answer := self._call(GetState, f"/{node}/get_state", GetState.Request())) is None:
            assert time.monotonic() < deadline, f"no answer from /{node}/get_state in {timeout_s} s"
        return answer.current_state.label

    def change(self, node: str, transition: str, expect: str, timeout_s: float = 120.0) -> bool:
        """ChangeState; True once the node is in ``expect``, False when the transition was refused."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        request = ChangeState.Request(transition=Transition(id=TRANSITIONS[transition]))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            answer = self._call(ChangeState, f"/{node}/change_state", request)
            if answer is not None:
                return answer.success and self.state(node) == expect
            now = self.state(node)
            if now == expect:
                return True
            assert now in (SOURCE[transition], GOING[transition]), f"{node} went from {SOURCE[transition]} to {now}"
        raise AssertionError(f"{transition} of {node}: no answer in {timeout_s} s")

    def drive(self, nodes, transition: str, expect: str) -> None:
        """``transition`` on each of ``nodes`` in turn; each must succeed and land in ``expect``."""
        for node in nodes:
            assert self.change(node, transition, expect), f"{transition} of {node} did not reach {expect}"

    def close(self) -> None:
        for client in self._clients.values():
            self.probe.node.destroy_client(client)


def palm_track(probe, since_ns: int) -> list[tuple[int, np.ndarray]]:
    """(stamp ns, palm position) of every /tf message stamped at or after ``since_ns``."""
    out = []
    for msg in probe.got("/tf"):
        for t in msg.transforms:
            stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            if t.child_frame_id == "palm" and stamp >= since_ns:
                v = t.transform.translation
                out.append((stamp, np.array([v.x, v.y, v.z])))
    return out


def assert_palm_held(probe) -> None:
    """The sim inactive: from its time now (``/sim/stats``; the probe may still be receiving the
    active steps before it), its state keeps coming (the physics runs) and over ``HOLD_S`` of sim
    time the palm moves less than ``PALM_HOLD_M``."""
    from std_srvs.srv import Trigger

    stats = json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)
    assert stats["lifecycle_state"] == "inactive", stats
    start, span = round(stats["sim_time_s"] * 1e9), round(HOLD_S * 1e9)
    wait_until(lambda: (track := palm_track(probe, start)) and track[-1][0] - track[0][0] >= span, 30.0,
               what=f"{HOLD_S} s of sim time on /tf from the inactive sim")
    track = palm_track(probe, start)
    moved = max(float(np.linalg.norm(pos - track[0][1])) for stamp, pos in track if stamp - track[0][0] <= span)
    assert moved < PALM_HOLD_M, f"the palm moved {moved * 1e3:.3f} mm in {HOLD_S} s while the sim was inactive"


def test_a_lifecycle_manager_drives_the_graph_and_the_policy_grasps_after_a_second_activate():
    from graphutil import bringup_graph
    from tf2_msgs.msg import TFMessage

    from tog_policy.client import GraspClient, GraspRejected

    with bringup_graph("--no-autostart", "--serve", "use") as graph:
        probe, bringup = graph["probe"], graph["bringup"]
        probe.subscribe(TFMessage, "/tf")
        manager = Manager(probe)
        try:
            for node in MANAGED:  # the policy's process imports torch: its services come last
                assert manager.state(node) == "unconfigured", node
            manager.drive(MANAGED, "configure", "inactive")
            assert_palm_held(probe)  # configured, never active: the sim runs, holding the arm
            manager.drive(MANAGED, "activate", "active")
            bringup.wait_for_line("serving the Grasp action on /grasp", timeout_s=60.0)
            manager.drive(reversed(MANAGED), "deactivate", "inactive")
            assert_palm_held(probe)
            # on the probe's node (its close leaves rclpy up), kept to the end: destroying an action
            # client while the probe spins broke the probe's later service calls
            with GraspClient(probe.node, server_timeout_s=30.0) as robot:
                with pytest.raises(GraspRejected):  # inactive: goals are rejected, the reason logged
                    robot.grasp("hammer", "use")
                bringup.wait_for_line("rejected a Grasp goal: the policy is inactive", timeout_s=20.0)
                manager.drive(MANAGED, "activate", "active")
                result = robot.grasp("hammer", "use")
                assert result.success and result.message == "lifted and held", result
                assert result.distance_to_intent_target_m < result.distance_to_other_target_m, result
                manager.drive(reversed(MANAGED), "deactivate", "inactive")
                assert_palm_held(probe)  # lifted, the hammer in hand
                manager.drive(reversed(MANAGED), "cleanup", "unconfigured")
        finally:
            manager.close()


def test_a_bad_parameter_fails_configure_and_the_node_stays_unconfigured_and_alive():
    """A sim with an unknown mode and a policy with a missing checkpoint: configure fails with the
    reason logged, GetState still answers unconfigured, the process runs on; the sim's mode set
    right (SetParameters), its configure succeeds."""
    from graphutil import Probe
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    env = ros_env(fresh_domain_id())
    with pytest.MonkeyPatch.context() as environ:
        environ.setenv("ROS_DOMAIN_ID", env["ROS_DOMAIN_ID"])
        environ.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        with Process(["ros2", "run", "tog_sim", "sim", "--ros-args", "-p", "autostart:=false", "-p",
                      "mode:=sideways"], env=env) as sim, \
             Process(["ros2", "run", "tog_policy", "grasp", "--serve", "--no-autostart", "--intention", "use",
                      "--checkpoint", "/nonexistent/checkpoint"], env=env) as policy:
            probe = Probe("tog_test_lifecycle_probe")
            manager = Manager(probe)
            try:
                for node, process, reason in (("sim", sim, "mode must be lockstep or realtime, got 'sideways'"),
                                              ("grasp_policy", policy, "cannot load the policy")):
                    assert manager.state(node) == "unconfigured"
                    assert not manager.change(node, "configure", "inactive")
                    process.wait_for_line(f"configure refused: {reason}")
                    assert manager.state(node) == "unconfigured"
                    assert process.proc.poll() is None, process.output
                    assert not manager.change(node, "activate", "active")  # not a transition of unconfigured
                    assert manager.state(node) == "unconfigured" and process.proc.poll() is None, process.output
                value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="lockstep")
                answer = probe.call(SetParameters, "/sim/set_parameters",
                                    SetParameters.Request(parameters=[Parameter(name="mode", value=value)]))
                assert answer.results[0].successful, answer
                assert manager.change("sim", "configure", "inactive")
            finally:
                manager.close()
                probe.close()


def test_an_inactive_sims_held_step_keeps_the_palm_still():
    """ROS-free: an episode under way (ten steps, which the wrist servo's gravity sag after a reset
    takes to settle, as in every episode), then ``GraphSimulation.hold_period`` for 2 s of sim
    time, as a deactivated sim runs: the palm moves less than 1 mm, no episode step is taken, time
    runs on."""
    from tog_sim.config import load_config
    from tog_sim.env_config import EnvConfig
    from tog_sim.graph import GraphSimulation

    sim = GraphSimulation(load_config(EnvConfig, "package://tog_sim/config/env.yaml"))
    sim.reset("hammer", "use", 0)
    for _ in range(10):
        sim.step(sim.hold_torques(), sim.finger_targets)
    sim.release_hold()  # what deactivation does: the hold anchors where the arm is now
    start, step, t0 = sim.palm_position(), sim.status().step, sim.time_ns
    periods = round(HOLD_S * 1e9 / sim.control_period_ns)
    moved = 0.0
    for _ in range(periods):
        sim.hold_period()
        moved = max(moved, float(np.linalg.norm(sim.palm_position() - start)))
    assert moved < PALM_HOLD_M, f"{moved * 1e3:.3f} mm"
    assert sim.status().step == step and sim.time_ns == t0 + periods * sim.control_period_ns
