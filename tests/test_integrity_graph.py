"""Results no one else can forge, commands no one else can steal, on the real graph (bringup: sim,
osc and decoder as processes; the policy as ``ros2 run tog_policy grasp``; the forger is this test
process's probe node).

- A forged ``/episode_status`` (done, success, lift 9.99 m) and a forged ``/joint_states`` (a
  far-future stamp) change no result: dropped, counted per topic and named in the summary.
- A second publisher on the command topics is refused before the first episode, flagged with
  ``--allow-shared-commands``, and flags the episode it appears in (the next one is then refused).
- A second sim on the graph is refused with both named; results name the sim they ran on.
- The sim refuses an effort command that names its joints twice, and a reset name with a control
  character; the Grasp action aborts a goal with a NaN or negative ``timeout_s`` without a reset.
- A value echoed in an error is cut to 200 characters; a ``--results`` file that cannot be written
  is reported in the summary and last on stderr.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import time

import pytest
from rosutil import Process, ros_available, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

EPISODE_STEPS = 125  # EnvConfig defaults: 5 s at 25 Hz
PROBE = "/tog_test_probe"


@pytest.fixture(scope="module")
def graph():
    from graphutil import bringup_graph, start_episode
    from sensor_msgs.msg import JointState
    from tog_msgs.msg import EpisodeStatus

    with bringup_graph() as graph:
        probe = graph["probe"]
        probe.subscribe(JointState, "/joint_states")
        probe.subscribe(EpisodeStatus, "/episode_status")
        start_episode(probe)
        yield graph


def _summary(run) -> dict:
    from graphutil import summary

    return summary(run)


def _grasp(graph, *args: str) -> subprocess.CompletedProcess:
    from graphutil import run_grasp

    return run_grasp(graph, *args)


def _last_episode(probe) -> int:
    return max((m.episode_id for m in probe.got("/episode_status")), default=-1)


def _pause(probe, paused: bool) -> None:
    from std_srvs.srv import SetBool

    assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=paused)).success


def _run_holding_the_first_episode(graph, args: tuple[str, ...], while_held) -> subprocess.CompletedProcess:
    """A grasp run whose first episode is held at its reset (the sim paused before the run starts)
    while ``while_held(run, episode_id)`` acts; the sim then runs on and the run goes to its end."""
    probe = graph["probe"]
    before = _last_episode(probe)
    _pause(probe, True)
    try:
        argv = ["ros2", "run", "tog_policy", "grasp", *args]
        if "--intention-wait" not in args:
            argv += ["--intention-wait", "0"]
        with Process(argv, env=graph["env"], split_stderr=True) as run:
            run.wait_progressing(lambda: _last_episode(probe) > before, "the run's first reset", probe.progress)
            while_held(run, _last_episode(probe))
            _pause(probe, False)
            run.wait_exit(probe.progress)
    finally:
        _pause(probe, False)
    return subprocess.CompletedProcess(argv, run.proc.returncode, run.stdout, run.stderr)


@pytest.fixture(scope="module")
def clean(graph) -> dict:
    """The episode the forgery tests run, without forgery: scripted, hammer, use, seed 11."""
    out = _summary(_grasp(graph, "--intention", "use", "--object", "hammer", "--scripted", "--seed", "11"))
    assert out["results"][0]["steps"] == EPISODE_STEPS and out["dropped"] == {}, out
    return out["results"][0]


def _forgery(topic: str, episode_id: int, probe):
    """The forged message: a done, successful, 9.99 m status of the running episode, or the sim's
    latest state stamped 10^6 s ahead (what ended the episode as "the sim restarted")."""
    if topic == "/episode_status":
        status = copy.deepcopy([m for m in probe.got("/episode_status") if m.episode_id == episode_id][-1])
        status.done = status.success = status.lifted = True
        status.lift_height_m = 9.99
        return status
    state = copy.deepcopy(probe.got("/joint_states")[-1])
    state.header.stamp.sec += 1_000_000
    return state


def sim_episode_id(probe) -> int:
    from graphutil import sim_episode_id as episode_id

    return episode_id(probe)


@pytest.mark.parametrize("topic", ["/episode_status", "/joint_states"])
def test_a_forged_state_message_from_another_process_changes_no_result(graph, clean, topic):
    from sensor_msgs.msg import JointState
    from tog_msgs.msg import EpisodeStatus

    from tog_ros.common import RELIABLE

    probe = graph["probe"]
    forger = probe.node.create_publisher(EpisodeStatus if topic == "/episode_status" else JointState, topic, RELIABLE)

    def forge(run, episode_id) -> None:
        wait_until(lambda: any(m.episode_id == episode_id for m in probe.got("/episode_status")), 20.0,
                   what="the held episode's first status")
        wait_until(lambda: any(i.node_name == "grasp_policy" for i in probe.node.get_subscriptions_info_by_topic(topic)),
                   20.0, what=f"the run's {topic} subscription discovered")
        probe.wait_matched(forger)  # the run's subscription among them
        forged = _forgery(topic, episode_id, probe)
        # sent until the run says it dropped one (each is dropped; the first can beat the match on a loaded machine)
        wait_until(lambda: any(f"dropped a {topic} message from " in ln for ln in run.lines), 20.0,
                   lambda: (forger.publish(forged), time.sleep(0.5)), "the run dropping the forged message")
    try:
        run = _run_holding_the_first_episode(graph, ("--intention", "use", "--object", "hammer", "--scripted",
                                                     "--seed", "11"), forge)
    finally:
        probe.node.destroy_publisher(forger)
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    out = _summary(run)
    (result,) = out["results"]
    assert not result["interrupted"] and result["message"] == "", result
    for key in ("steps", "success", "lifted", "lift_height_m", "distance_to_intent_target_m"):
        assert result[key] == clean[key], (key, result, clean)
    assert result["lift_height_m"] != 9.99
    assert out["dropped"][topic]["dropped"] >= 1
    assert any(name.startswith(PROBE + " (") for name in out["dropped"][topic]["from"]), out["dropped"]
    assert out["sim"]["node"] == "/sim" and result["sim_node"] == "/sim"
    assert result["sim_instance"] == out["sim"]["instance"] != ""


def test_a_second_command_publisher_is_refused_before_the_first_episode(graph):
    """Another node's publisher on /arm/effort_cmd (the OSC's topic, downstream of the policy's
    twist): ``grasp`` refuses before any reset, naming the topic and the publisher; with
    ``--allow-shared-commands`` it runs and flags the episode."""
    from sensor_msgs.msg import JointState

    from tog_ros.common import RELIABLE

    probe = graph["probe"]
    second = probe.node.create_publisher(JointState, "/arm/effort_cmd", RELIABLE)
    try:
        before = sim_episode_id(probe)
        # the graph check waits until the node is DISCOVERY_S old (DDS discovery has listed everyone)
        refused = _grasp(graph, "--intention", "use", "--scripted", "--intention-wait", "0")
        assert refused.returncode == 1 and "Traceback" not in refused.stderr, refused.stderr
        errors = [ln for ln in refused.stderr.splitlines() if ln.startswith("grasp: error:")]
        assert len(errors) == 1 and "another publisher on the command topics: /arm/effort_cmd (" in errors[0], \
            refused.stderr
        assert f"{PROBE} " in errors[0] and "--allow-shared-commands" in errors[0]
        assert sim_episode_id(probe) == before, "the refused run reset the sim"
        allowed = _grasp(graph, "--intention", "use", "--scripted", "--intention-wait", "0", "--allow-shared-commands")
    finally:
        probe.node.destroy_publisher(second)
    out = _summary(allowed)
    (result,) = out["results"]
    (contended,) = result["contended_by"]
    assert result["contended"] and contended.startswith("/arm/effort_cmd (/osc ") and f", {PROBE} " in contended
    assert out["contended_episodes"] == 1 and result["steps"] == EPISODE_STEPS


def test_a_command_publisher_that_appears_mid_run_flags_the_episode_and_stops_the_run(graph):
    from geometry_msgs.msg import TwistStamped

    from tog_ros.common import RELIABLE

    probe = graph["probe"]
    made = []

    def appear(run, _episode_id) -> None:
        made.append(probe.node.create_publisher(TwistStamped, "/arm/twist_cmd", RELIABLE))
        run.wait_until(lambda: any("another publisher on the command topics mid-episode" in ln for ln in run.lines),
                       20.0, what="the run noticing the second twist publisher")
    try:
        run = _run_holding_the_first_episode(graph, ("--intention", "use", "--scripted", "--episodes", "2"), appear)
    finally:
        for pub in made:
            probe.node.destroy_publisher(pub)
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr
    out = _summary(run)
    (first,) = out["results"]
    assert first["contended"] and first["contended_by"][0].startswith(f"/arm/twist_cmd ({PROBE} ")
    assert first["steps"] == EPISODE_STEPS and out["contended_episodes"] == 1
    assert out["stopped"].startswith("another publisher on the command topics: /arm/twist_cmd")
    assert run.stderr.strip().splitlines()[-1].startswith("grasp: error: another publisher on the command topics")


def test_a_second_sim_is_refused_naming_both(graph):
    probe = graph["probe"]
    with Process(["ros2", "run", "tog_sim", "sim"], env=graph["env"]) as second:
        second.wait_progressing(lambda: any("lockstep at " in ln for ln in second.lines), "the second sim up")
        before = _last_episode(probe)
        run = _grasp(graph, "--intention", "use", "--scripted", "--intention-wait", "4")
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr
    errors = [ln for ln in run.stderr.splitlines() if ln.startswith("grasp: error:")]
    assert len(errors) == 1 and "2 sims on this graph: /sim instance " in errors[0], run.stderr
    assert errors[0].count("/sim instance ") == 2 and "stop all but one" in errors[0]
    assert _last_episode(probe) == before


def test_the_sim_refuses_an_effort_command_naming_its_joints_twice(graph):
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from tog_ros.common import RELIABLE
    from tog_sim.constants import ARM_JOINT_NAMES

    probe = graph["probe"]
    state = probe.wait_for("/joint_states")[-1]
    pub = probe.node.create_publisher(JointState, "/arm/effort_cmd", RELIABLE)
    twice = JointState(name=list(ARM_JOINT_NAMES) * 2, effort=[0.5] * 14)  # 14 names, every effort in range
    twice.header = state.header

    def rejected() -> int:
        return json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)["rejected"].get(
            "duplicate_joints", 0)
    try:
        probe.wait_matched(pub)
        wait_until(lambda: rejected() >= 1, 20.0, lambda: (pub.publish(twice), time.sleep(0.2)),
                   "the sim refusing the twice-named effort")
    finally:
        probe.node.destroy_publisher(pub)
    wait_until(lambda: "joint gen3_joint_1 named 2 times" in graph["bringup"].output, 10.0,
               what="the sim's refusal in its log")


def test_the_sim_refuses_a_reset_name_with_a_control_character(graph):
    from tog_msgs.srv import ResetEpisode

    probe = graph["probe"]
    for name, where in (("hammer\x01", 6), ("hammer\n", 6), ("\x1bhammer", 0)):
        response = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name=name, intention=0, seed=0))
        assert not response.success
        assert f"(a control character at index {where})" in response.message, response.message


def test_the_grasp_action_aborts_a_goal_with_a_bad_timeout_naming_the_field(graph, tmp_path):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from tog_msgs.action import Grasp

    probe = graph["probe"]
    with Process(["ros2", "run", "tog_policy", "grasp", "--serve", "--intention", "use", "--scripted",
                  "--intention-wait", "0", "--record-dir", str(tmp_path)], env=graph["env"]) as server:
        server.wait_progressing(lambda: any("serving the Grasp action" in ln for ln in server.lines),
                                "the server ready", probe.progress)
        client = ActionClient(probe.node, Grasp, "/grasp")
        try:
            wait_until(client.server_is_ready, 30.0, lambda: time.sleep(0.05), "the Grasp action server")
            before = sim_episode_id(probe)
            for goal, field in ((Grasp.Goal(object_name="hammer", intention=0, timeout_s=math.nan), "timeout_s nan"),
                                (Grasp.Goal(object_name="hammer", intention=0, timeout_s=-5.0), "timeout_s -5.0"),
                                (Grasp.Goal(object_name="hammer\x01", intention=0), "object_name 'hammer\\x01'"),
                                (Grasp.Goal(object_name="hammer", intention=7), "intention 7")):
                sent = client.send_goal_async(goal)
                wait_until(sent.done, 30.0, what="the goal's acceptance")
                handle = sent.result()
                assert handle.accepted
                done = handle.get_result_async()
                wait_until(done.done, 30.0, what="the goal's end")
                assert done.result().status == GoalStatus.STATUS_ABORTED, (field, done.result())
                message = done.result().result.message
                assert message.startswith(f"invalid goal: {field} ") and not done.result().result.success, message
            assert sim_episode_id(probe) == before, "an invalid goal reset the sim"
        finally:
            client.destroy()


def test_an_echoed_argument_is_cut_to_200_characters(graph):
    run = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "x" * 100_000],
                         env=graph["env"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and len(run.stderr) < 2000, len(run.stderr)
    # argparse quotes the value: its first 200 characters are the quote and 199 of the x's
    assert "'" + "x" * 199 + "... (+99802 characters)" in run.stderr and "x" * 200 not in run.stderr


def test_a_results_file_that_cannot_be_written_is_reported_in_the_summary(graph):
    """``--results /dev/full``: every write fails (ENOSPC); the run goes on, says so when it happens,
    in the summary (``results_file_error``, ``results_file_missing``) and last on stderr."""
    run = _grasp(graph, "--intention", "use", "--scripted", "--results", "/dev/full")
    assert run.returncode == 0, run.stderr
    out = _summary(run)
    assert out["results_file_error"].startswith("--results /dev/full: No space left on device")
    assert out["results_file_missing"] == 1  # the episode's line (the summary's own is counted after it)
    last = run.stderr.strip().splitlines()[-1]
    assert last == ("grasp: error: --results /dev/full: No space left on device; no longer written: 2 line(s) of "
                    "this run are not in it"), run.stderr
