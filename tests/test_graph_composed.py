"""``grasp --composed``: the graph's sim, osc and decoder in the policy's process, on the
intra-process bus (tog_ros.intra), in a real process over Fast DDS on localhost.

Step for step the trainer's env (a probe in this process listens to the states, so those go
through DDS while the commands stay on the bus); with no one else listening every step's every
message is on the bus, and the results equal those of the same process delivering everything
through DDS (``--no-intra-process``) to the last bit; episodes recorded from it are complete;
bad arguments are refused with what to do; Ctrl-C exits 130 without a traceback.

The bus counts are checked for what does not depend on timing. A lockstep sim that waits longer
than ``republish_period_s`` for a step's answer (a loaded machine) publishes the state again, and
the policy sends its answer again: so a step's messages count at least once, the sim's four
together, and the commands downstream at least once per step and at most once per answer the
policy sent (its ``published``; an answer sent again for a state already answered downstream
finds that state gone). And an answer goes to DDS only when the episode's thread sends it: each
episode's first, when its state and status came with the reset before the episode began; when
the status comes after, the spin thread answers it on the bus.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np
import pytest
from rosutil import Process, fresh_domain_id, ros_available, ros_env, run_to_end

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

EPISODE_STEPS = 125
RESULT_FIELDS = ("success", "lifted", "lift_height_m", "distance_to_intent_target_m", "distance_to_other_target_m",
                 "steps")
SIM_TOPICS = ("/clock", "/joint_states", "/objects", "/episode_status")
"""What the sim publishes for each state (the reset's, each step's, a republished one), all together."""
DOWNSTREAM = {"/arm/effort_cmd": "/arm/twist_cmd", "/hand/joint_targets": "/hand/synergy_cmd"}
"""Each command the osc and the decoder send, by the policy's command it answers."""


def check_first_answers_only_on_dds(bus: dict, episodes: int) -> None:
    """At most each episode's first answer went to DDS (sent by the episode's thread), its twist and
    latent together; no command downstream did."""
    dds = bus["dds"]
    assert not set(DOWNSTREAM) & set(dds), bus
    assert dds.get("/arm/twist_cmd", 0) == dds.get("/hand/synergy_cmd", 0) <= episodes, bus


def composed(env: dict, *args: str) -> subprocess.CompletedProcess:
    """A composed grasp run to its end, for as long as it prints (one line per episode)."""
    return run_to_end(["ros2", "run", "tog_policy", "grasp", "--composed", "--intention-wait", "0", *args], env)


def summary(result: subprocess.CompletedProcess) -> dict:
    """The JSON summary a grasp run printed last on stdout."""
    from graphutil import summary

    return summary(result)


def probed_run(probe, subscriptions, env: dict, *args: str) -> subprocess.CompletedProcess:
    """A composed grasp run whose first episode starts only once ``probe``'s ``subscriptions`` are
    matched both ways with its publishers: the run waits for a latched /intention
    (``--intention-wait``), which the probe publishes then. Without it the run's first episodes
    could end before discovery has found the probe (they take about a second).

    The probe sees its own side of a match (``wait_matched``); the run's side lands when the run's
    participant has read the probe's subscription announcements, which come in the order the
    subscriptions were made (one reliable, ordered discovery stream). ``subscriptions`` ends with
    the latched /tog/graph_config: once the run's sim has sent the probe its announcement there,
    it has read the announcements before it too, and its publishers matched them."""
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED
    from tog_sim.constants import INTENTS

    assert subscriptions[-1].topic_name == "/tog/graph_config", "the latched subscription goes last"
    probe.clear("/tog/graph_config")
    publisher = None
    with Process(["ros2", "run", "tog_policy", "grasp", "--composed", "--intention-wait", "60", *args], env=env,
                 split_stderr=True) as proc:
        try:
            probe.wait_matched(*subscriptions, timeout_s=60.0)
            proc.wait_progressing(lambda: any(json.loads(m.data)["node"] == "sim" for m in probe.got("/tog/graph_config")),
                                  "the run's sim announcing itself to the probe")
            publisher = probe.node.create_publisher(GraspIntention, "/intention", LATCHED)
            publisher.publish(GraspIntention(intention=INTENTS.index(args[args.index("--intention") + 1])))
            proc.wait_exit(probe.progress)
        finally:
            if publisher is not None:
                probe.node.destroy_publisher(publisher)  # the next run must not get this latched one
    return subprocess.CompletedProcess(proc.argv, proc.proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture()
def domain(monkeypatch):
    """A fresh ROS domain for this test's process(es) and for a probe in this process."""
    domain = fresh_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return ros_env(domain)


def test_the_composed_graph_runs_the_trainer_envs_episodes_step_for_step(domain, tmp_path):
    """Scripted grasp, two cells x 2 seeds, and one recorded episode of the shipped policy: every
    step's joint state equals the env's; the commands went on the bus, the probed states through
    DDS; the bag holds every step."""
    from graphutil import Probe, wait_episodes_heard
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from test_graph import env_joint_states, episode_joint_states
    from tog_msgs.msg import EpisodeStatus

    from tog_policy.shipped import default_checkpoint_dir
    from tog_ros.common import LATCHED
    from tog_sim import bags

    probe = Probe("tog_test_composed_probe")
    try:
        subscriptions = (probe.subscribe(JointState, "/joint_states"), probe.subscribe(EpisodeStatus, "/episode_status"),
                         probe.subscribe(String, "/tog/graph_config", LATCHED))
        worst = 0.0
        runs = [("hammer", "use", ("--scripted", "--episodes", "2", "--seed", "100")),
                ("light_bulb", "handoff", ("--scripted", "--episodes", "2", "--seed", "100")),
                ("flashlight", "handoff", ("--seed", "7", "--record", str(tmp_path)))]
        for object_name, intent, args in runs:
            probe.clear()
            result = probed_run(probe, subscriptions, domain, "--intention", intent, "--object", object_name, *args)
            out = summary(result)
            assert out["episodes"] == int(args[args.index("--episodes") + 1] if "--episodes" in args else 1), result.stderr
            if "--scripted" not in args:  # the shipped policy: this cell and seed succeed (as in the env)
                assert out["successes"] == out["episodes"] and result.returncode == 0, out["results"]
            bus = out["intra_process"]
            episodes = out["episodes"]
            twists = out["published"]["/arm/twist_cmd"]  # the policy's answers, any it sent again included
            assert twists >= episodes * EPISODE_STEPS, out["published"]
            if "--record" in args:  # the recorder listens to every topic: nothing goes on the bus
                assert bus["local"] == {} and episodes * EPISODE_STEPS <= bus["dds"]["/arm/effort_cmd"] <= twists, bus
            else:  # commands: on the bus but for each episode's first answer (sent by the episode thread)
                assert episodes * EPISODE_STEPS <= bus["local"].get("/arm/effort_cmd", 0) <= twists, \
                    (bus, out["published"], result.stderr[-3000:])
                check_first_answers_only_on_dds(bus, episodes)
                assert bus["dds"]["/joint_states"] >= episodes * (EPISODE_STEPS + 1), "the probe listens: DDS"
            wait_episodes_heard(probe, [r["episode_id"] for r in out["results"]], EPISODE_STEPS)
            checkpoint = None if "--scripted" in args else default_checkpoint_dir()
            for ep in out["results"]:
                graph_states = episode_joint_states(probe, ep["episode_id"])
                env_states, env_success = env_joint_states(object_name, intent, ep["seed"], checkpoint)
                assert sorted(graph_states) == list(range(EPISODE_STEPS + 1)), "lost or extra steps"
                for step, q in env_states.items():
                    worst = max(worst, float(np.max(np.abs(graph_states[step] - q))))
                assert ep["success"] == env_success
            if "--record" in args:
                path = out["results"][0]["bag_path"]
                mc, rb = bags.read_mcap(path), bags.read_rosbags(path)
                assert mc.complete and mc.counts == rb.counts
                assert mc.counts["/joint_states"] >= EPISODE_STEPS + 1
                assert mc.counts["/arm/effort_cmd"] == bus["dds"]["/arm/effort_cmd"]  # every one the osc sent
        assert worst <= 1e-9, f"largest joint deviation composed graph vs env: {worst:.3e} rad"
    finally:
        probe.close()


def test_with_no_other_listener_every_step_is_on_the_bus_and_equals_dds_delivery(domain):
    """The shipped policy, 3 episodes, nothing else on the domain: each step's 8 messages went on
    the bus (see the module docstring for what the counts can and cannot say); the same run with
    every message through DDS gives the same results to the last bit."""
    args = ("--intention", "handoff", "--object", "hammer", "--episodes", "3", "--seed", "40")  # seeds it lifts in the env
    on_bus = summary(composed(domain, *args))
    through_dds = summary(composed(domain, *args, "--no-intra-process"))
    assert "intra_process" not in through_dds
    bus = on_bus["intra_process"]
    states = {topic: bus["local"].get(topic, 0) for topic in SIM_TOPICS}  # the reset's state and each step's
    assert len(set(states.values())) == 1 and states["/joint_states"] >= 3 * (EPISODE_STEPS + 1), bus
    for topic, answers in DOWNSTREAM.items():
        assert 3 * EPISODE_STEPS <= bus["local"][topic] <= on_bus["published"][answers], (topic, bus, on_bus["published"])
    # no one else listens: nothing else went to DDS but the state the sim publishes when it is
    # configured, by the thread that builds the graph (not the spin thread): at most one per topic
    assert set(bus["dds"]) <= {*SIM_TOPICS, "/arm/twist_cmd", "/hand/synergy_cmd"}, bus
    assert all(n <= 1 for topic, n in bus["dds"].items() if topic in SIM_TOPICS), bus
    check_first_answers_only_on_dds(bus, 3)
    # every answer but each episode's first (its state comes with the reset) was acted on ahead of
    # its status, and committed: the results below equal those through DDS
    assert on_bus["answers"] == {"computed": 3 * EPISODE_STEPS, "acted_ahead": 3 * (EPISODE_STEPS - 1)}, on_bus
    assert through_dds["answers"]["computed"] == 3 * EPISODE_STEPS and through_dds["answers"]["acted_ahead"] > 0
    for a, b in zip(on_bus["results"], through_dds["results"], strict=True):
        assert {f: a[f] for f in RESULT_FIELDS} == {f: b[f] for f in RESULT_FIELDS}
    assert on_bus["successes"] == 3 and through_dds["successes"] == 3, on_bus["results"]


def test_composed_arguments_are_checked(domain, tmp_path):
    for args, message in ((("--params-file", str(tmp_path / "graph.yaml")), "are for --composed"),
                          (("--no-intra-process",), "are for --composed"),
                          (("--composed", "--executor", "multi"), "single-threaded executor")):
        bad = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--intention", "use", *args],
                             capture_output=True, text=True, timeout=60, env=domain)
        assert bad.returncode == 2 and message in bad.stderr, bad.stderr
    missing = composed(domain, "--intention", "use", "--params-file", str(tmp_path / "none.yaml"))
    assert missing.returncode == 1 and "does not exist" in missing.stderr and "Traceback" not in missing.stderr
    broken = tmp_path / "graph.yaml"
    broken.write_text("sim:\n  ros__parameters:\n    mode: sideways\n")
    refused = composed(domain, "--intention", "use", "--params-file", str(broken))
    assert refused.returncode == 1 and "mode must be lockstep or realtime" in refused.stderr, refused.stderr
    assert "Traceback" not in refused.stderr


def test_ctrl_c_ends_a_composed_run_with_130_and_no_traceback(domain):
    with Process(["ros2", "run", "tog_policy", "grasp", "--composed", "--intention", "use", "--episodes", "1000",
                  "--intention-wait", "0"], env=domain) as proc:
        proc.wait_progressing(lambda: any(line.startswith('{"episode_id"') for line in proc.lines),
                              "the first episode's result")
        time.sleep(0.3)  # not a wait: the Ctrl-C lands inside a later episode, not at its first line
        code = proc.stop(signal.SIGINT, timeout_s=20)
    assert code == 130, proc.output
    assert "Traceback" not in proc.output and "terminate called" not in proc.output, proc.output
    assert json.loads(next(ln for ln in reversed(proc.lines) if ln.startswith("{")))["interrupted"] is True


def test_a_composed_graph_serves_the_grasp_action(domain):
    """One process, the whole graph: `grasp --composed --serve` answers Grasp goals from this
    process (the HRI stack's client), each goal an episode of the shipped policy, and both grasps
    of the hammer succeed (seeds 0 and 1, which succeed in the env too); Ctrl-C exits 0."""
    from tog_policy.client import GraspClient

    server = Process(["ros2", "run", "tog_policy", "grasp", "--composed", "--serve", "--intention", "use",
                      "--intention-wait", "0"], env=domain)
    try:
        server.wait_for_line("serving the Grasp action", timeout_s=120.0)
        with GraspClient(server_timeout_s=60.0) as robot:
            results = [robot.grasp("hammer", intent) for intent in ("use", "handoff")]
    finally:
        code = server.stop(signal.SIGINT, timeout_s=20)
    for result in results:
        assert result.success and result.message == "lifted and held", result
        assert result.distance_to_intent_target_m < result.distance_to_other_target_m, result
    assert code == 0 and "Traceback" not in server.output, server.output
