"""/diagnostics: every graph node's health once a second, and what moves a node's level.

In real processes (``bringup --serve use`` and the stand-in perception node, on a domain of their
own): each node publishes one DiagnosticStatus named ``<package>: <node>``; a flood of NaN arm
efforts (stamped with the current state, as a misbehaving controller would send them) turns the
sim's status to WARN naming the reason, and it is OK again once a window passes clean. The
status functions themselves are checked on plain values.
"""

from __future__ import annotations

import time

import pytest
from rosutil import Process, ros_available, wait_until

from tog_policy.health import DROPPED_WARN, policy_health
from tog_ros.diagnostics import ERROR, OK, REJECTED_WARN, WARN, Window, lifecycle_health, rejections_health
from tog_sim.health import MAX_EFFORT_PUBLISHERS, MISSED_WARN_FRACTION, perception_health, sim_health

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

NAMES = {"tog_sim: sim": "sim", "tog_sim: osc": "osc", "tog_synergy: synergy_decoder": "synergy_decoder",
         "tog_policy: grasp_policy": "grasp_policy", "tog_sim: perceive": "perceive"}
"""Status name -> the node (its hardware_id) of every graph node this module starts."""


# ---------------------------------------------------------------- the status functions, on plain values

def test_a_window_counts_what_changed_since_the_previous_one():
    window = Window()
    assert window.delta({"a": 3}) == {"a": 3}
    assert window.delta({"a": 5, "b": 1}) == {"a": 2, "b": 1}
    assert window.delta({"a": 5, "b": 1}) == {"a": 0, "b": 0}
    assert window.delta({"a": 2}) == {"a": 2}  # counters that started again (a new configure)


def test_the_lifecycle_state_alone_decides_an_unconfigured_node():
    assert lifecycle_health("unconfigured", "", "idle").level == OK
    refused = lifecycle_health("unconfigured", "no shipped policy at /x", "idle")
    assert refused.level == ERROR and "no shipped policy at /x" in refused.message
    assert refused.values["configure_error"] == "no shipped policy at /x"
    assert lifecycle_health("finalized", "", "idle").level == OK
    assert lifecycle_health("inactive", "", "idle") is None and lifecycle_health("active", "", "idle") is None


def test_a_command_node_warns_while_its_window_has_rejections_and_clears_after():
    flood = rejections_health("active", "", {"non_finite_twist": 40}, {"non_finite_twist": REJECTED_WARN + 39}, 1.0,
                              "answering no twist")
    assert flood.level == WARN and "40 non_finite_twist" in flood.message, flood
    assert flood.values["rejected.non_finite_twist"] == "40"
    clean = rejections_health("active", "", {"non_finite_twist": 40}, {"non_finite_twist": 0}, 1.0, "answering no twist")
    assert clean.level == OK and clean.message == "active" and clean.values["rejected"] == "40"
    inactive = rejections_health("inactive", "", {}, {}, 1.0, "answering no twist")
    assert inactive.level == OK and inactive.message == "inactive (answering no twist)"


def _sim(**changes):
    args = dict(state="active", transition_error="", mode="lockstep", totals={"steps": 100, "missed_periods": 0},
                window={"steps": 80, "missed_periods": 0}, rejected={}, rejected_window={}, window_s=1.0,
                publishers={"/arm/effort_cmd": 1, "/hand/joint_targets": 2}, diverged=False, sim_time_s=4.0)
    args.update(changes)
    return sim_health(**args)


def test_the_sims_levels():
    ok = _sim()
    assert ok.level == OK and ok.message == "active: lockstep, 80.0 steps/s" and ok.values["step_rate_hz"] == "80.0"
    assert ok.values["publishers /arm/effort_cmd"] == "1"
    diverged = _sim(diverged=True, rejected_window={"effort_over_limit": 3})
    assert diverged.level == ERROR and "diverged" in diverged.message and "rejected" not in diverged.message
    flood = _sim(rejected={"non_finite_effort": 25}, rejected_window={"non_finite_effort": 25})
    assert flood.level == WARN and "25 non_finite_effort" in flood.message
    late = round(80 * MISSED_WARN_FRACTION) + 1
    assert _sim(mode="realtime", window={"steps": 80, "missed_periods": late}).level == WARN
    assert _sim(mode="realtime", window={"steps": 80, "missed_periods": late - 2}).level == OK
    two = _sim(publishers={"/arm/effort_cmd": MAX_EFFORT_PUBLISHERS + 1, "/hand/joint_targets": 2})
    assert two.level == WARN and "publishers on /arm/effort_cmd" in two.message
    inactive = _sim(state="inactive", window={"inactive_steps": 25})
    assert inactive.level == OK and inactive.message.startswith("inactive (physics running, arm held")
    assert "25.0 steps/s" in inactive.message
    refused = _sim(state="unconfigured", transition_error="mode must be lockstep or realtime, got 'x'")
    assert refused.level == ERROR and "mode must be lockstep or realtime" in refused.message


def test_the_policys_levels():
    def status(**changes):
        args = dict(state="active", transition_error="", kind="checkpoint", checkpoint_sha256="ab" * 32, bound=True,
                    episode_running=False, episodes=4, successes=3, dropped={}, dropped_window={}, window_s=1.0,
                    sim="/sim")
        args.update(changes)
        return policy_health(**args)

    ok = status()
    assert ok.level == OK and "3 of 4 episodes succeeded" in ok.message
    assert ok.values["checkpoint_sha256"] == "ab" * 32 and ok.values["episodes"] == "4"
    foreign = status(dropped={"/joint_states": 12}, dropped_window={"/joint_states": DROPPED_WARN + 11})
    assert foreign.level == WARN and "12 on /joint_states" in foreign.message
    assert foreign.values["dropped_foreign /joint_states"] == "12"
    assert status(dropped={"/joint_states": 12}, dropped_window={"/joint_states": 0}).level == OK
    assert status(state="inactive").message.startswith("inactive (rejecting Grasp goals)")
    missing = status(state="unconfigured", transition_error="cannot load the policy: no meta.json")
    assert missing.level == ERROR and "cannot load the policy" in missing.message


def test_the_policy_lists_its_command_topics_publishers_and_warns_while_one_is_shared():
    """The publishers besides the policy on its command topics and those downstream are in the
    values whatever the level; one that races the policy's commands (``contended``, as the node's
    check names it) warns, saying what an episode started now does."""
    def status(**changes):
        args = dict(state="active", transition_error="", kind="scripted", checkpoint_sha256="", bound=True,
                    episode_running=False, episodes=0, successes=0, dropped={}, dropped_window={}, window_s=1.0,
                    sim="/sim", command_publishers={"/arm/twist_cmd": [], "/arm/effort_cmd": ["/osc 0a.01"]})
        args.update(changes)
        return policy_health(**args)

    alone = status()
    assert alone.level == OK, alone
    assert alone.values["other_publishers /arm/twist_cmd"] == "0" and alone.values["contended_by"] == ""
    assert (alone.values["other_publishers /arm/effort_cmd"], alone.values["other_publisher_ids /arm/effort_cmd"]) \
        == ("1", "/osc 0a.01")
    shared = {"/arm/twist_cmd": ["/tog_test_probe 0b.02", "/stray 0c.03"], "/arm/effort_cmd": ["/osc 0a.01"]}
    contended = ["/arm/twist_cmd (/stray 0c.03, /tog_test_probe 0b.02)"]
    refused = status(command_publishers=shared, contended=contended)
    assert refused.level == WARN and contended[0] in refused.message and "refused" in refused.message, refused
    assert refused.values["other_publishers /arm/twist_cmd"] == "2"
    assert refused.values["other_publisher_ids /arm/twist_cmd"] == "/stray 0c.03, /tog_test_probe 0b.02"
    assert refused.values["contended_by"] == contended[0]
    flagged = status(command_publishers=shared, contended=contended, shared_allowed=True)
    assert flagged.level == WARN and "flagged contended" in flagged.message, flagged
    both = status(contended=contended, dropped={"/joint_states": 3}, dropped_window={"/joint_states": 3})
    assert both.level == WARN and "3 on /joint_states" in both.message and contended[0] in both.message, both
    inactive = status(state="inactive", contended=contended)
    assert inactive.level == WARN and inactive.message.startswith("inactive (rejecting Grasp goals)"), inactive


def test_the_perception_node_is_ok_with_its_rate():
    health = perception_health(250, 4, 25, 1.0, "/objects", "/perception/objects")
    assert health.level == OK and "25.0 estimates/s" in health.message and health.values["dropouts"] == "4"


# ---------------------------------------------------------------- the graph's nodes, in processes

@pytest.fixture(scope="module")
def graph():
    """The graph with a serving policy, the perception node beside it, and a probe hearing /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from graphutil import bringup_graph
    from sensor_msgs.msg import JointState

    with bringup_graph("--serve", "use", probe_name="tog_test_diagnostics_probe") as g, \
         Process(["ros2", "run", "tog_sim", "perceive"], env=g["env"]) as perceive:
        g["probe"].subscribe(DiagnosticArray, "/diagnostics")
        g["probe"].subscribe(JointState, "/joint_states")
        g["perceive"] = perceive
        yield g


def statuses(probe, name: str) -> list:
    """Every DiagnosticStatus named ``name`` heard so far, in order (graphutil.diagnostic_statuses)."""
    from graphutil import diagnostic_statuses

    return diagnostic_statuses(probe, name)


def values(status) -> dict[str, str]:
    from graphutil import status_values

    return status_values(status)


def test_every_graph_node_publishes_its_health(graph):
    probe = graph["probe"]

    def heard_active() -> bool:
        for name, node in NAMES.items():
            heard = statuses(probe, name)
            if not heard or (node != "perceive" and values(heard[-1]).get("lifecycle_state") != "active"):
                return False
        return True

    try:
        wait_until(heard_active, 60.0, what=f"an active status from each of {sorted(NAMES)} on /diagnostics")
    except AssertionError as exc:
        heard = {name: [(s.level, s.message, values(s).get("lifecycle_state")) for s in statuses(probe, name)[-2:]]
                 for name in NAMES}
        raise AssertionError(f"{exc}; heard: {heard}") from None
    for name, node in NAMES.items():
        last = statuses(probe, name)[-1]
        assert last.hardware_id == node and last.level == bytes([OK]), (name, last)
    sim = values(statuses(probe, "tog_sim: sim")[-1])
    assert {"step_rate_hz", "missed_periods", "rejected_commands", "publishers /arm/effort_cmd"} <= set(sim), sim
    policy = values(statuses(probe, "tog_policy: grasp_policy")[-1])
    assert len(policy["checkpoint_sha256"]) == 64 and policy["dropped_foreign"] == "0", policy
    # the OSC's /arm/effort_cmd publisher is listed once discovery has got to it (no "done" signal)
    assert policy["other_publishers /arm/twist_cmd"] == "0" and "other_publishers /arm/effort_cmd" in policy, policy
    assert policy["contended_by"] == "", policy


def test_a_flood_of_rejected_commands_warns_and_clears_when_it_stops(graph):
    """NaN arm efforts at 50 Hz for 2.5 s on the current state's stamp: the sim's status goes WARN
    naming non_finite_effort (and the second publisher on /arm/effort_cmd); the publisher gone,
    a clean window brings it back to OK."""
    import math

    from graphutil import start_episode
    from sensor_msgs.msg import JointState

    from tog_ros.common import RELIABLE
    from tog_sim.constants import ARM_JOINT_NAMES

    probe = graph["probe"]
    start_episode(probe)  # the lockstep sim republishes this state while it waits for commands
    publisher = probe.node.create_publisher(JointState, "/arm/effort_cmd", RELIABLE)
    try:
        probe.wait_matched(publisher)
        heard_before = len(statuses(probe, "tog_sim: sim"))
        flood_until = time.monotonic() + 2.5
        while time.monotonic() < flood_until:
            command = JointState(name=list(ARM_JOINT_NAMES), effort=[math.nan] * len(ARM_JOINT_NAMES))
            command.header.stamp = probe.got("/joint_states")[-1].header.stamp
            publisher.publish(command)
            time.sleep(0.02)
        wait_until(lambda: any(s.level == bytes([WARN]) and "non_finite_effort" in s.message
                               for s in statuses(probe, "tog_sim: sim")[heard_before:]), 20.0,
                   what="a WARN status of the sim naming non_finite_effort")
        warned = next(s for s in statuses(probe, "tog_sim: sim")[heard_before:] if s.level == bytes([WARN]))
        assert int(values(warned)["rejected.non_finite_effort"]) > 0, values(warned)
    finally:
        probe.node.destroy_publisher(publisher)
    heard_warn = len(statuses(probe, "tog_sim: sim"))
    wait_until(lambda: any(s.level == bytes([OK]) for s in statuses(probe, "tog_sim: sim")[heard_warn:]), 20.0,
               what="the sim's status back to OK after the flood")
