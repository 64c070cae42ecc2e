"""The ROS 2 node graph in real processes over Fast DDS on localhost: sim, osc, decoder, grasp.

One bringup per module (lockstep mode), on a fresh ROS_DOMAIN_ID; the grasp CLI runs as its
own process through ``ros2 run``, to its end for as long as the graph's episodes move
(graphutil.run_grasp), with ``--intention-wait 0`` unless a test is about that wait. The shipped
policy must grasp in every cell (object x intent); the scripted grasp (``--scripted``), which
lifts objects often enough for parity to be checked on successes too, drives the tests of the
graph's mechanics.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import time
from collections.abc import Iterator

import numpy as np
import pytest
from rosutil import STALL_S, Process, ros_available, wait_progressing, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

EPISODE_STEPS = 125  # EnvConfig defaults: 5 s at 25 Hz
NOTICE_BOUND_S = 10.0
"""How soon an interruption (an external reset, a restarted sim) must end the policy's episode: far
below the --timeout (120 s) it would wait without noticing. Noticing is one message (a status of
another episode, the new sim's latched /tog/graph_config) delivered to two processes: 0.2-1 s on
a quiet machine, 2.3 s seen at load average 6 (a fresh-clone CI beside a training run), so the
bound is not a latency figure (those are bench_graph's)."""
GRAPH_ENV = "package://tog_sim/config/env.yaml"  # the graph's env (graph.yaml), the shipped policy's
CELLS = [(o, i) for o in ("hammer", "flashlight", "light_bulb") for i in ("use", "handoff")]


@pytest.fixture(scope="module")
def graph():
    """bringup (sim, osc, decoder as processes) + a probe node in this process."""
    from graphutil import bringup_graph, start_episode
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from tog_msgs.msg import EpisodeStatus, ObjectStates

    from tog_ros.common import LATCHED

    with bringup_graph() as graph:
        probe = graph["probe"]
        probe.subscribe(JointState, "/joint_states")
        probe.subscribe(EpisodeStatus, "/episode_status")
        probe.subscribe(ObjectStates, "/objects")
        probe.subscribe(String, "/tog/graph_config", LATCHED)
        start_episode(probe)
        yield graph


def grasp(graph, *args: str) -> subprocess.CompletedProcess:
    """``ros2 run tog_policy grasp *args`` to its end (graphutil.run_grasp)."""
    from graphutil import run_grasp

    return run_grasp(graph, *args)


def summary(result: subprocess.CompletedProcess) -> dict:
    """The JSON summary a grasp run printed last on stdout."""
    from graphutil import summary

    return summary(result)


def heard(probe, results: list[dict]) -> None:
    """Wait until the probe has every state of these episodes (the run has ended: delivery only)."""
    from graphutil import wait_episodes_heard

    wait_episodes_heard(probe, [r["episode_id"] for r in results], EPISODE_STEPS)


def last_json(proc) -> dict:
    """The JSON summary a grasp process printed (stderr log lines may interleave after it)."""
    return json.loads(next(ln for ln in reversed(proc.lines) if ln.startswith("{")))


def episode_joint_states(probe, episode_id: int) -> dict[int, np.ndarray]:
    """step -> joint positions of one episode, joined with /episode_status by stamp: each step's
    first stamp (a deactivated sim goes on publishing its last step's status under later stamps,
    with the state its held physics reaches)."""
    from tog_ros.stamps import join_by_stamp

    steps = join_by_stamp({"/joint_states": probe.got("/joint_states"), "/episode_status": probe.got("/episode_status")})
    out: dict[int, np.ndarray] = {}
    for _, m in sorted(steps.items()):
        if m["/episode_status"].episode_id == episode_id:
            out.setdefault(m["/episode_status"].step, np.array(m["/joint_states"].position))
    return out


def env_joint_states(object_name: str, intent: str, seed: int,
                     checkpoint=None) -> tuple[dict[int, np.ndarray], bool]:
    """The trainer's env at batch size 1 with the same policy (scripted, or the checkpoint's
    deterministic action): step -> joint positions."""
    from tog_sim import constants as C
    from tog_sim.config import load_config
    from tog_sim.env import BatchedGraspEnv, EnvConfig
    from tog_sim.scripted import ScriptedGrasp
    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    cfg = load_config(EnvConfig, GRAPH_ENV)  # what bringup's graph.yaml gives the sim
    env = BatchedGraspEnv(cfg, 1, decoder=load_synergy(default_path(cfg.hand_action_mode, cfg.stand_in_latent_dim)),
                          num_threads=1, auto_reset=False)
    m = env.model
    q = np.array([m.jnt_qposadr[m.joint(n).id] for n in C.ALL_JOINT_NAMES])
    if checkpoint is None:
        policy = ScriptedGrasp(env)
    else:
        from tog_policy.policy import Policy

        policy = Policy.load(checkpoint, batch_size=1)
    obs = env.reset(np.array([seed]), [object_name], [intent])
    states = {0: env.datas[0].qpos[q].copy()}
    for step in range(1, EPISODE_STEPS + 1):
        obs, _, _, done, info = env.step(policy.act(obs))
        states[step] = env.datas[0].qpos[q].copy()
    env.close()
    return states, bool(info["success"][0])


def sim_episode_id(probe) -> int:
    from graphutil import sim_episode_id as episode_id

    return episode_id(probe)


def test_topics_types_and_frames(graph):
    from tf2_msgs.msg import TFMessage

    from tog_sim.constants import ALL_JOINT_NAMES
    from tog_sim.objects import OBJECT_NAMES

    probe = graph["probe"]
    probe.subscribe(TFMessage, "/tf")
    js = probe.wait_for("/joint_states")[-1]
    assert list(js.name) == list(ALL_JOINT_NAMES) and len(js.position) == len(js.velocity) == len(js.effort) == 26
    objects = probe.wait_for("/objects")[-1]
    assert list(objects.names) == list(OBJECT_NAMES) and objects.header.frame_id == "base_link"
    for pose in objects.poses:  # on the table, unit quaternions (x-y-z-w)
        assert 0.15 < pose.position.z < 0.3
        q = pose.orientation
        assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-9)
    tf = probe.wait_for("/tf")[-1]
    frames = {t.child_frame_id for t in tf.transforms}
    assert {"palm", "hammer", "flashlight", "light_bulb", "gen3_bracelet"} <= frames
    wait_until(lambda: {"sim", "osc", "synergy_decoder"} <= {json.loads(m.data)["node"]
                                                                for m in probe.got("/tog/graph_config")},
               10.0, what="graph config from every node")


def test_the_published_robot_description_is_the_simulated_robot_to_a_millimetre(graph):
    """/robot_description as the live graph publishes it (latched), through the suite's own forward
    kinematics (tests/test_urdf.py, nothing of the generator or of yourdfpy), against MuJoCo on the
    graph's model: every body and the palm frame within 1 mm and 1 mrad over 20 joint configurations."""
    from std_msgs.msg import String
    from test_urdf import random_poses, worst_urdf_vs_mujoco

    from tog_ros.common import LATCHED
    from tog_sim.config import load_config
    from tog_sim.env import EnvConfig
    from tog_sim.scene import build_model

    probe = graph["probe"]
    probe.subscribe(String, "/robot_description", LATCHED)
    published = probe.wait_for("/robot_description")[-1].data
    model = build_model(load_config(EnvConfig, GRAPH_ENV).physics)
    worst_m, worst_rot = worst_urdf_vs_mujoco(published, model, random_poses(model, 20, seed=2))
    assert worst_m < 1e-3 and worst_rot < 1e-3, (worst_m, worst_rot)


def test_reset_and_bad_reset_requests(graph):
    from tog_msgs.srv import ResetEpisode

    probe = graph["probe"]
    ok = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="light_bulb", intention=1, seed=5))
    assert ok.success, ok.message
    assert 0.5 < ok.initial_object_pose.position.x < 0.9
    # the episode id is a field of the answer, and the episode's status messages carry it
    wait_until(lambda: any(m.episode_id == ok.episode_id and m.object_name == "light_bulb"
                           for m in probe.got("/episode_status")), 10.0, what="the new episode's status")
    again = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="hammer", intention=0, seed=5))
    assert again.episode_id == ok.episode_id + 1
    bad = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="anvil", intention=0, seed=1))
    assert not bad.success and "valid objects: hammer, flashlight, light_bulb" in bad.message
    assert bad.episode_id == 0
    bad = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="hammer", intention=9, seed=1))
    assert not bad.success and "0 (use), 1 (handoff)" in bad.message


def test_pause_and_single_step(graph):
    from std_srvs.srv import SetBool, Trigger
    from tog_msgs.srv import ResetEpisode

    from tog_ros.common import stamp_to_ns

    probe = graph["probe"]
    reset = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="hammer", intention=0, seed=2))
    assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=True)).success
    before = stamp_to_ns(reset.start_stamp)  # no policy runs: the sim stays at its reset state, republished
    probe.clear("/joint_states")
    wait_until(lambda: any(stamp_to_ns(m.header.stamp) == before for m in probe.got("/joint_states")), 10.0,
               what="the paused reset state republished")
    step = probe.call(Trigger, "/sim/step", Trigger.Request())
    assert step.success, step.message
    wait_until(lambda: stamp_to_ns(probe.got("/joint_states")[-1].header.stamp) > before, 10.0,
               what="the single step's state")
    assert stamp_to_ns(probe.got("/joint_states")[-1].header.stamp) - before == 40_000_000  # one 25 Hz period
    assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=False)).success


def test_cli_bad_arguments_exit_2(graph):
    bad_intent = grasp(graph, "--intention", "throw")
    assert bad_intent.returncode == 2 and "choose from 'use', 'handoff'" in bad_intent.stderr
    bad_object = grasp(graph, "--intention", "use", "--object", "anvil")
    assert bad_object.returncode == 2 and "'hammer', 'flashlight', 'light_bulb'" in bad_object.stderr
    for wait in ("nan", "-1"):
        bad_wait = grasp(graph, "--intention", "use", "--intention-wait", wait)
        assert bad_wait.returncode == 2 and "--intention-wait must be in [0, 60] seconds" in bad_wait.stderr
    for timeout in ("nan", "-5", "0", "inf"):
        bad_timeout = grasp(graph, "--intention", "use", "--timeout", timeout)
        assert bad_timeout.returncode == 2 and "a number of seconds in (0, 3600]" in bad_timeout.stderr, bad_timeout.stderr
    for args, message in ((("--episodes", "0"), "--episodes must be in [1, 1000000]"),
                          (("--seed", "4294967295", "--episodes", "2"), "--seed must be in [0, 2**32 - episodes]"),
                          (("--results", "/nonexistent/dir/results.jsonl"), "cannot append to --results")):
        bad = grasp(graph, "--intention", "use", *args)
        assert bad.returncode == 2 and message in bad.stderr, bad.stderr
        assert "Traceback" not in bad.stderr
    missing = grasp(graph, "--intention", "use", "--checkpoint", "/nonexistent/ckpt")
    assert missing.returncode == 2 and "cannot load the policy" in missing.stderr, missing.stderr


def test_the_shipped_policy_grasps_in_every_cell_with_lockstep_parity(graph):
    """`ros2 run tog_policy grasp` with no policy flag runs the shipped checkpoint; one episode per
    object x intent (seed 200): every one succeeds, lifting the object with the grasp point nearer
    the commanded intent's target, and its per-step joint states equal the trainer's env driven by
    the same checkpoint. Lockstep makes the episode the env's to the bit, so the bound is exact:
    the shipped policy (~98% over 6000 trials) succeeds at this seed in all six cells, in the graph
    and in the env alike; a policy that cannot grasp fails every cell."""
    from tog_policy.shipped import default_checkpoint_dir

    shipped = default_checkpoint_dir()
    assert (shipped / "meta.json").is_file(), f"no shipped policy at {shipped} (make ship)"
    probe = graph["probe"]
    worst, failed = 0.0, []
    for object_name, intent in CELLS:
        probe.clear("/joint_states")
        result = grasp(graph, "--intention", intent, "--object", object_name, "--seed", "200")
        out = summary(result)
        assert out["episodes"] == 1 and out["policy"] == "checkpoint", result.stderr
        (ep,) = out["results"]
        heard(probe, out["results"])
        graph_states = episode_joint_states(probe, ep["episode_id"])
        env_states, env_success = env_joint_states(object_name, intent, ep["seed"], shipped)
        assert sorted(graph_states) == list(range(EPISODE_STEPS + 1)), "lost or extra steps"
        for step, q in env_states.items():
            worst = max(worst, float(np.max(np.abs(graph_states[step] - q))))
        assert ep["success"] == env_success
        if not (ep["success"] and ep["lifted"] and ep["distance_to_intent_target_m"] < ep["distance_to_other_target_m"]
                and result.returncode == 0):
            failed.append(f"{object_name} {intent}: {ep} (exit {result.returncode})")
    assert worst <= 1e-9, f"largest joint deviation graph vs env: {worst:.3e} rad"
    assert not failed, "the shipped policy failed in the graph:\n" + "\n".join(failed)


def test_lockstep_parity_with_the_trainer_env(graph):
    """30 episodes (5 seeds x 3 objects x 2 intents): per-step joint states equal the env's."""
    probe = graph["probe"]
    worst, successes, episodes = 0.0, 0, 0
    for object_name in ("hammer", "flashlight", "light_bulb"):
        for intent in ("use", "handoff"):
            probe.clear("/joint_states")
            probe.clear("/episode_status")
            result = grasp(graph, "--intention", intent, "--object", object_name, "--scripted",
                           "--episodes", "5", "--seed", "100")
            out = summary(result)
            assert out["episodes"] == 5, result.stderr
            heard(probe, out["results"])
            for ep in out["results"]:
                graph_states = episode_joint_states(probe, ep["episode_id"])
                env_states, env_success = env_joint_states(object_name, intent, ep["seed"])
                assert sorted(graph_states) == list(range(EPISODE_STEPS + 1)), "lost or extra steps"
                for step, q in env_states.items():
                    worst = max(worst, float(np.max(np.abs(graph_states[step] - q))))
                assert ep["success"] == env_success
                successes += ep["success"]
                episodes += 1
    assert episodes == 30
    assert successes / episodes >= 0.3, f"scripted policy succeeded in {successes}/30: parity needs >= 30%"
    assert worst <= 1e-9, f"largest joint deviation graph vs env: {worst:.3e} rad"


def test_lockstep_is_deterministic(graph):
    probe = graph["probe"]
    runs = []
    for _ in range(2):
        probe.clear("/joint_states")
        probe.clear("/episode_status")
        out = summary(grasp(graph, "--intention", "handoff", "--object", "flashlight", "--scripted", "--seed", "9"))
        heard(probe, out["results"])
        runs.append(episode_joint_states(probe, out["results"][0]["episode_id"]))
    assert sorted(runs[0]) == sorted(runs[1]) == list(range(EPISODE_STEPS + 1))
    assert all(np.array_equal(runs[0][k], runs[1][k]) for k in runs[0])


def test_intention_topic_precedence_and_out_of_range_values(graph):
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED

    probe = graph["probe"]
    pub = probe.node.create_publisher(GraspIntention, "/intention", LATCHED)
    try:
        # The latched /intention reaches the policy once discovery matches the two, which has
        # no "done" signal (make bench-discovery: up to 3.2 s here, more under load): a long
        # --intention-wait, which returns as soon as the message arrives, takes timing out of it.
        pub.publish(GraspIntention(intention=7, object_name=""))
        ignored = grasp(graph, "--intention", "use", "--object", "light_bulb", "--scripted", "--intention-wait", "30")
        assert summary(ignored)["results"][0]["intent"] == "use"
        assert "ignored /intention with out-of-range value 7" in ignored.stderr, ignored.stderr
        pub.publish(GraspIntention(intention=GraspIntention.HANDOFF, object_name=""))
        topic_wins = grasp(graph, "--intention", "use", "--object", "light_bulb", "--scripted", "--episodes", "2",
                           "--intention-wait", "30")
        assert [r["intent"] for r in summary(topic_wins)["results"]] == ["handoff", "handoff"], topic_wins.stderr
    finally:
        probe.node.destroy_publisher(pub)


def _copy_state(template, sec: int, frame: str):
    """A copy of the joint state ``template`` stamped ``sec`` s (far from any sim time) in ``frame``."""
    from sensor_msgs.msg import JointState

    msg = JointState(name=list(template.name), position=list(template.position),
                     velocity=list(template.velocity), effort=list(template.effort))
    msg.header.stamp.sec, msg.header.frame_id = sec, frame
    return msg


def test_bad_commands_are_refused_and_the_graph_holds(graph):
    """NaN twist -> OSC holds (finite torques); wrong-length latent -> decoder holds; bad effort -> sim counts.

    The holds are one-off answers, 0.5 s after the bad command, to the probe's brand-new
    subscriptions; discovery matches each side of an endpoint pair in its own time (over a second
    under load), and the probe seeing its side matched says nothing of the node's: an answer sent
    before the node's writer has matched the probe is lost for good ("timed out waiting for the
    OSC's hold answer"). So the round trips are proven first, with valid commands on states of the
    probe's own (stamped far from any sim time, in a frame of their own) until both nodes' answers
    come back; the bad commands then go on one more such state."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from tog_msgs.msg import SynergyCommand

    from tog_ros.common import RELIABLE, stamp_to_ns
    from tog_sim.config import load_config
    from tog_sim.env import EnvConfig
    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    cfg = load_config(EnvConfig, GRAPH_ENV)
    model = load_synergy(default_path(cfg.hand_action_mode, cfg.stand_in_latent_dim))
    inside_box = [float(x) for x in (np.asarray(model.latent_low) + np.asarray(model.latent_high)) / 2]
    probe = graph["probe"]
    efforts = probe.subscribe(JointState, "/arm/effort_cmd")
    targets = probe.subscribe(JointState, "/hand/joint_targets")
    state_pub = probe.node.create_publisher(JointState, "/joint_states", RELIABLE)
    twist_pub = probe.node.create_publisher(TwistStamped, "/arm/twist_cmd", RELIABLE)
    latent_pub = probe.node.create_publisher(SynergyCommand, "/hand/synergy_cmd", RELIABLE)
    effort_pub = probe.node.create_publisher(JointState, "/arm/effort_cmd", RELIABLE)
    template = probe.wait_for("/joint_states")[-1]
    proofs = [0]

    def send(state, twist_x: float, latent: list[float]) -> None:
        state_pub.publish(state)
        twist = TwistStamped()
        twist.header = state.header
        twist.twist.linear.x = twist_x
        twist_pub.publish(twist)
        command = SynergyCommand(latent=latent)
        command.header = state.header
        latent_pub.publish(command)

    def prove() -> None:
        proofs[0] += 1
        send(_copy_state(template, 2_000_000 + proofs[0], "bad_commands_proof"), 0.0, inside_box)

    def answered(topic: str, frame: str) -> list:
        return [m for m in probe.got(topic) if m.header.frame_id == frame]

    try:
        probe.wait_matched(state_pub, twist_pub, latent_pub, effort_pub, efforts, targets)
        wait_until(lambda: answered("/arm/effort_cmd", "bad_commands_proof")
                   and answered("/hand/joint_targets", "bad_commands_proof"), 30.0,
                   lambda: (prove(), time.sleep(0.3)), "the OSC and the decoder answering the probe's own states")
        state = _copy_state(template, 3_000_000, "bad_commands")
        send(state, float("nan"), [0.1, 0.2, 0.3, 0.4, 0.5])
        wait_until(lambda: answered("/arm/effort_cmd", "bad_commands"), 10.0, what="the OSC's hold answer")
        (held,) = answered("/arm/effort_cmd", "bad_commands")
        assert stamp_to_ns(held.header.stamp) == stamp_to_ns(state.header.stamp)
        assert len(held.effort) == 7 and np.all(np.isfinite(held.effort))
        wait_until(lambda: answered("/hand/joint_targets", "bad_commands"), 10.0, what="the decoder's held target")
        (kept,) = answered("/hand/joint_targets", "bad_commands")
        assert len(kept.position) == 16 and np.all(np.isfinite(kept.position))
        # the sim counts each bad effort it gets: sent until one is counted
        wait_until(lambda: json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)
                   ["rejected_commands"] >= 1, 10.0,
                   lambda: (effort_pub.publish(JointState(name=["gen3_joint_1"], effort=[float("nan")])),
                            time.sleep(0.2)), "the sim counting the bad effort")
    finally:
        for pub in (state_pub, twist_pub, latent_pub, effort_pub):
            probe.node.destroy_publisher(pub)
    # The graph still works after the bad input.
    out = summary(grasp(graph, "--intention", "use", "--object", "flashlight", "--scripted", "--seed", "3"))
    assert out["results"][0]["steps"] == EPISODE_STEPS


@contextlib.contextmanager
def _paused_mid_episode(graph, argv: list[str], step: int = 10) -> Iterator[Process]:
    """The grasp run ``argv`` with the sim paused from before its reset, its first episode stepped
    to ``step`` with /sim/step: the block acts on an episode under way however fast lockstep runs
    (an episode is ~0.4 s; the probe, whose callbacks lag a loaded machine, can hear a whole run
    end before it hears step 10). The sim resumes on the way out; the run is stopped after."""
    from std_srvs.srv import SetBool, Trigger

    probe = graph["probe"]
    before = sim_episode_id(probe)
    assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=True)).success
    try:
        with Process(argv, env=graph["env"]) as run:
            run.wait_progressing(lambda: any(m.episode_id > before for m in probe.got("/episode_status")),
                                 "the run's first episode reset")
            for _ in range(step):
                assert probe.call(Trigger, "/sim/step", Trigger.Request()).success
            yield run
    finally:
        assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=False)).success


def test_killed_node_is_restarted_and_the_episode_completes(graph):
    """SIGKILL the osc mid-episode (the sim paused at step 10): sim and policy keep running,
    bringup restarts osc, and once the sim resumes lockstep goes on to the episode's end."""
    from std_srvs.srv import SetBool

    bringup = graph["bringup"]
    probe = graph["probe"]
    with _paused_mid_episode(graph, ["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                                     "--scripted", "--seed", "11", "--intention-wait", "0", "--timeout", "120"]) as run:
        osc_pid = [int(ln.split("osc (pid ")[1].split(")")[0]) for ln in bringup.lines if "osc (pid " in ln][-1]
        os.kill(osc_pid, signal.SIGKILL)
        bringup.wait_for_line("osc exited with -9", timeout_s=10)
        bringup.wait_for_line("restarted osc", timeout_s=20)
        assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=False)).success
        run.wait_exit(lambda: (probe.progress(), len(bringup.lines)))
    assert last_json(run)["results"][0]["steps"] == EPISODE_STEPS, run.output


def test_watchdog_stops_commanding_while_the_sim_is_silent(graph):
    """SIGSTOP the sim mid-episode (paused at step 10; a paused sim still republishes its state):
    the policy stops commanding and says why; SIGCONT: it resumes, and the episode runs to its end."""
    from std_srvs.srv import SetBool

    bringup = graph["bringup"]
    sim_pid = [int(ln.split("sim (pid ")[1].split(")")[0]) for ln in bringup.lines if "sim (pid " in ln][-1]
    probe = graph["probe"]
    with _paused_mid_episode(graph, ["ros2", "run", "tog_policy", "grasp", "--intention", "handoff", "--object",
                                     "flashlight", "--scripted", "--intention-wait", "0", "--timeout", "120"]) as run:
        os.kill(sim_pid, signal.SIGSTOP)
        try:
            run.wait_for_line("stopped commanding", timeout_s=10)
        finally:
            os.kill(sim_pid, signal.SIGCONT)
        run.wait_for_line("joint states are back", timeout_s=20)
        assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=False)).success
        run.wait_exit(probe.progress)
    assert last_json(run)["results"][0]["steps"] == EPISODE_STEPS, run.output


def test_ctrl_c_stops_the_policy_without_a_traceback_and_prints_what_completed(graph, tmp_path):
    """Results stream: one JSON line per episode as it ends (stdout and --results FILE); Ctrl-C
    ends the run with the summary of the completed episodes, exit 130, no traceback."""
    results_file = tmp_path / "results.jsonl"
    probe = graph["probe"]
    with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--scripted", "--episodes", "50",
                  "--intention-wait", "0", "--results", str(results_file)], env=graph["env"]) as run:
        run.wait_progressing(lambda: results_file.is_file() and len(results_file.read_text().splitlines()) >= 2,
                             "two episodes reported in the results file", probe.progress)
        code = run.stop(signal.SIGINT)
    assert code == 130, f"exit code {code}:\n{run.output}"
    assert "Traceback" not in run.output, run.output
    out = last_json(run)
    assert out["interrupted"] and out["episodes"] >= 2 and len(out["results"]) == out["episodes"]
    streamed = [json.loads(ln) for ln in run.lines if ln.startswith('{"episode_id"')]
    assert streamed == out["results"], "each completed episode was printed as it ended"
    in_file = [json.loads(ln) for ln in results_file.read_text().splitlines()]
    assert in_file[:-1] == out["results"] and in_file[-1] == out


def test_results_file_keeps_every_reported_episode_through_a_sigkill(graph, tmp_path):
    results_file = tmp_path / "results.jsonl"
    probe = graph["probe"]
    with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "handoff", "--scripted", "--episodes", "50",
                  "--seed", "40", "--intention-wait", "0", "--results", str(results_file)], env=graph["env"]) as run:
        run.wait_progressing(lambda: results_file.is_file() and len(results_file.read_text().splitlines()) >= 1,
                             "an episode reported in the results file", probe.progress)
        os.killpg(run.proc.pid, signal.SIGKILL)
        run.proc.wait(10)
    lines = results_file.read_text().splitlines()
    assert lines and all(json.loads(ln)["intent"] == "handoff" for ln in lines)
    assert [json.loads(ln)["seed"] for ln in lines] == list(range(40, 40 + len(lines)))


def test_decoder_refuses_an_artifact_with_another_sha256(graph):
    for value, message in (("deadbeef", "differs from expected_sha256 deadbeef"),
                           ("0123", "expecting type 'STRING'")):  # a wrong-typed parameter: reason, no traceback
        try:
            result = subprocess.run(["ros2", "run", "tog_synergy", "decoder", "--ros-args", "-p",
                                     f"expected_sha256:={value}"], capture_output=True, text=True, timeout=60,
                                    env={**graph["env"], "PYTHONFAULTHANDLER": "1"})
        except subprocess.TimeoutExpired as exc:  # it exits in under a second: a hang says where it stood
            raise AssertionError(f"the refusing decoder did not exit in 60 s; its output so far:\n"
                                 f"{exc.stdout!r}\n{exc.stderr!r}") from None
        assert result.returncode == 1 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_grasp_cli_starts_and_stops_cleanly_back_to_back(graph):
    """The grasp CLI run to the end and stopped by Ctrl-C at several points of its life, back to
    back: never an abort (exit 134 / -6, "terminate called"), never a traceback. The spin threads
    are stopped and joined before the nodes are destroyed (scripts/grasp_start_stop.py --runs 20
    is the long form)."""
    import importlib.util
    import sys

    from rosutil import REPO

    spec = importlib.util.spec_from_file_location("grasp_start_stop", REPO / "scripts" / "grasp_start_stop.py")
    start_stop = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = start_stop  # its dataclass looks its module up there
    spec.loader.exec_module(start_stop)
    runs = [("finish", 0.0), ("sigint", 0.5), ("sigint", 2.5), ("finish", 0.0), ("sigint", 4.0)]
    # A SIGINT before any code of ours (the interpreter's start-up, setuptools' entry-point wrapper)
    # is retried later: under load that window can pass 0.5 s (seen: site.py at 0.3 s, the wrapper at 0.5 s).
    outcomes = [start_stop.run_past_our_start_up(kind, graph["env"], delay) for kind, delay in runs]
    assert all(o.ok for o in outcomes), [o for o in outcomes if not o.ok]
    assert [o.returncode for o in outcomes] == [0, 130, 130, 0, 130]


def test_decoder_node_decodes_by_the_trainers_step(graph):
    """The decoder node's targets equal ``finger_targets_from_latent`` on the same float32 latent
    (decode, NaN -> open hand, clip to the joint limits), bit for bit, across the latent box."""
    from sensor_msgs.msg import JointState
    from tog_msgs.msg import SynergyCommand

    from tog_ros.common import RELIABLE
    from tog_sim.config import load_config
    from tog_sim.decoders import FINGER_LOWER_RAD, FINGER_UPPER_RAD, finger_targets_from_latent
    from tog_sim.env import EnvConfig
    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    cfg = load_config(EnvConfig, GRAPH_ENV)
    model = load_synergy(default_path(cfg.hand_action_mode, cfg.stand_in_latent_dim))
    low, high = np.asarray(model.latent_low), np.asarray(model.latent_high)
    latents = np.array([low, high, (low + high) / 2, low + 0.1 * (high - low), [low[0], high[1]]], dtype=np.float32)
    probe = graph["probe"]
    probe.subscribe(JointState, "/hand/joint_targets")
    pub = probe.node.create_publisher(SynergyCommand, "/hand/synergy_cmd", RELIABLE)
    try:
        wait_until(lambda: pub.get_subscription_count() >= 1, 10.0, what="the decoder subscribing")
        for k, z in enumerate(latents):
            cmd = SynergyCommand(latent=[float(x) for x in z], step=k)
            cmd.header.stamp.sec, cmd.header.frame_id = 900_000 + k, "decoder_test"
            pub.publish(cmd)
        got = {}
        wait_until(lambda: len(got.update({m.header.stamp.sec - 900_000: m for m in probe.got("/hand/joint_targets")
                                           if m.header.frame_id == "decoder_test"}) or got) == len(latents),
                   10.0, what="the decoder's answers")
    finally:
        probe.node.destroy_publisher(pub)
    for k in range(len(latents)):  # one latent a time, as the env at batch size 1 (float32 sums depend on the batch)
        expected = finger_targets_from_latent(model, latents[k:k + 1])[0]
        assert np.array_equal(np.array(got[k].position), expected), k
        assert np.all(expected >= FINGER_LOWER_RAD) and np.all(expected <= FINGER_UPPER_RAD)


def _rejections(probe, service: str) -> dict:
    from std_srvs.srv import Trigger

    return json.loads(probe.call(Trigger, service, Trigger.Request()).message)


def test_a_second_publishers_bad_commands_on_the_current_stamp_do_not_stop_the_episode(graph):
    """A NaN twist and an out-of-box latent, on every state's stamp, from a second publisher:
    they are rejected and counted, take no stamp slot, and the policy's episode still succeeds
    (the same episode as without them: lockstep). The policy runs beside the second publisher
    only with --allow-shared-commands, and flags the episode contended. Each command topic warns
    once about the extra publisher. The OSC's and the decoder's ``reject_hold_after_s`` is raised
    for the episode (a run-time change; a negative one is refused): on a loaded machine the
    policy's twist can trail the saboteur's by 0.46 s, and a fallback would change the episode."""
    from geometry_msgs.msg import TwistStamped
    from graphutil import set_double_parameter, wait_status
    from sensor_msgs.msg import JointState
    from tog_msgs.msg import GraspIntention, SynergyCommand

    from tog_policy.binding import short_gid
    from tog_policy.nodes.bound import publisher_gid
    from tog_ros.common import LATCHED, RELIABLE

    probe = graph["probe"]
    clean = summary(grasp(graph, "--intention", "use", "--object", "hammer", "--scripted", "--seed", "21"))
    twist_pub = probe.node.create_publisher(TwistStamped, "/arm/twist_cmd", RELIABLE)
    latent_pub = probe.node.create_publisher(SynergyCommand, "/hand/synergy_cmd", RELIABLE)
    go = probe.node.create_publisher(GraspIntention, "/intention", LATCHED)
    before_osc = _rejections(probe, "/osc/rejections").get("non_finite_twist", 0)
    before_decoder = _rejections(probe, "/synergy_decoder/rejections").get("latent_outside_box", 0)

    sent = []  # stamps sabotaged

    def sabotage(state):
        sent.append(state.header.stamp)
        bad = TwistStamped()
        bad.header = state.header
        bad.twist.linear.x = float("nan")
        twist_pub.publish(bad)
        latent = SynergyCommand(latent=[1e30, 0.0])
        latent.header = state.header
        latent_pub.publish(latent)

    saboteur = probe.node.create_subscription(JointState, "/joint_states", sabotage, RELIABLE)
    counts = {}

    def all_counted() -> bool:
        counts["osc"] = _rejections(probe, "/osc/rejections")
        counts["decoder"] = _rejections(probe, "/synergy_decoder/rejections")
        return (len(sent) >= EPISODE_STEPS
                and counts["osc"].get("non_finite_twist", 0) - before_osc >= len(sent)
                and counts["decoder"].get("latent_outside_box", 0) - before_decoder >= len(sent))
    for node in ("osc", "synergy_decoder"):
        refused = set_double_parameter(probe, node, "reject_hold_after_s", -1.0)
        assert not refused.successful and "finite number of seconds >= 0" in refused.reason, refused
        assert set_double_parameter(probe, node, "reject_hold_after_s", STALL_S).successful
    try:
        probe.wait_matched(twist_pub, latent_pub, saboteur)  # else the first states go unsabotaged (CI: 112 of 125)
        gids = [short_gid(publisher_gid(p)) for p in (twist_pub, latent_pub)]
        # The policy checks the command topics' publishers before its episode and sees the saboteur's
        # once DDS discovery has listed them in its process, which has no "done" signal (seconds under
        # load). Its /diagnostics name what that check would flag (contended_by): the episode starts
        # only once they name both publishers, when the latched /intention ends the policy's wait for
        # one (--intention-wait 60, the longest it takes, is never waited out).
        with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer", "--scripted",
                      "--seed", "21", "--allow-shared-commands", "--intention-wait", "60"], env=graph["env"]) as run:
            wait_status(probe, run, "tog_policy: grasp_policy", lambda v: all(g in v.get("contended_by", "") for g in gids),
                        f"the policy's /diagnostics naming the saboteur's publishers {gids} in contended_by")
            go.publish(GraspIntention(intention=GraspIntention.USE, object_name=""))
            run.wait_exit(probe.progress)
        attacked = last_json(run)
        # The probe's callbacks can run behind a lockstep graph (CI: 91 of 125 counted when the
        # episode ended), so keep sabotaging until every state of the episode has had its bad
        # commands, and wait for both nodes to have counted each one the probe sent.
        try:
            wait_until(all_counted, 20.0, lambda: time.sleep(0.2), "every sabotage sent and counted by both nodes")
        except AssertionError as exc:
            raise AssertionError(f"{exc}: {len(sent)} states sabotaged, counted {counts}") from exc
    finally:
        probe.node.destroy_subscription(saboteur)
        probe.node.destroy_publisher(twist_pub)
        probe.node.destroy_publisher(latent_pub)
        probe.node.destroy_publisher(go)
        for node in ("osc", "synergy_decoder"):
            set_double_parameter(probe, node, "reject_hold_after_s", 0.5)
    assert attacked["results"][0]["steps"] == EPISODE_STEPS
    assert attacked["results"][0]["contended"] and attacked["contended_episodes"] == 1, attacked
    assert attacked["results"][0]["success"] == clean["results"][0]["success"] is True
    assert attacked["results"][0]["lift_height_m"] == clean["results"][0]["lift_height_m"]
    log = graph["bringup"].output
    assert "publishers on /arm/twist_cmd" in log and "publishers on /hand/synergy_cmd" in log, log[-3000:]


def test_a_serving_policy_outlives_a_foreign_publisher_at_start_up_and_serves_once_it_is_gone(graph):
    """``grasp --serve`` started while another node publishes on /arm/twist_cmd: its graph check
    refuses the graph, and the server lives on (no exit), saying why and retrying; once the other
    publisher is gone it binds and serves."""
    from geometry_msgs.msg import TwistStamped

    from tog_ros.common import RELIABLE

    probe = graph["probe"]
    foreign = probe.node.create_publisher(TwistStamped, "/arm/twist_cmd", RELIABLE)
    try:
        with Process(["ros2", "run", "tog_policy", "grasp", "--serve", "--intention", "use", "--scripted"],
                     env=graph["env"]) as server:
            line = server.wait_for_line("not serving the Grasp action yet", timeout_s=STALL_S)
            assert "another publisher on the command topics: /arm/twist_cmd" in line, line
            assert server.proc.poll() is None, server.output
            probe.node.destroy_publisher(foreign)
            foreign = None
            server.wait_for_line("serving the Grasp action on /grasp", timeout_s=STALL_S)
            assert server.proc.poll() is None, server.output
            code = server.stop(signal.SIGINT, timeout_s=15)
            assert code == 0 and "Traceback" not in server.output, server.output
    finally:
        if foreign is not None:
            probe.node.destroy_publisher(foreign)


def test_absurd_commands_are_rejected_by_name_and_limit_and_counted(graph):
    """Finite but absurd values (1e30) on every command topic: rejected with the field and the
    limit named, counted by reason (/sim/stats, ~/rejections); the episode after them succeeds."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from tog_msgs.msg import SynergyCommand

    from tog_ros.common import RELIABLE
    from tog_sim.constants import ARM_JOINT_NAMES, FINGER_JOINT_NAMES

    probe = graph["probe"]
    state = probe.wait_for("/joint_states")[-1]
    pubs = {topic: probe.node.create_publisher(cls, topic, RELIABLE) for topic, cls in (
        ("/arm/effort_cmd", JointState), ("/hand/joint_targets", JointState),
        ("/arm/twist_cmd", TwistStamped), ("/hand/synergy_cmd", SynergyCommand))}
    try:
        wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 10.0, what="subscribers")
        effort = JointState(name=list(ARM_JOINT_NAMES), effort=[1e30] * 7)
        targets = JointState(name=list(FINGER_JOINT_NAMES), position=[1e30] * 16)
        twist = TwistStamped()
        twist.twist.linear.x = 1e30
        latent = SynergyCommand(latent=[1e30, 1e30])
        for topic, msg in (("/arm/effort_cmd", effort), ("/hand/joint_targets", targets),
                           ("/arm/twist_cmd", twist), ("/hand/synergy_cmd", latent)):
            msg.header = state.header
            pubs[topic].publish(msg)

        def counted() -> bool:
            sim = json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)["rejected"]
            return (sim.get("effort_over_limit", 0) >= 1 and sim.get("target_out_of_range", 0) >= 1
                    and _rejections(probe, "/osc/rejections").get("twist_over_limit", 0) >= 1
                    and _rejections(probe, "/synergy_decoder/rejections").get("latent_outside_box", 0) >= 1)
        wait_until(counted, 10.0, what="every absurd command counted")
    finally:
        for pub in pubs.values():
            probe.node.destroy_publisher(pub)
    log = graph["bringup"].output
    assert "effort 1e+30 N m for gen3_joint_1 exceeds its torque limit 39 N m" in log, log[-3000:]
    assert "for rh8d_" in log and "is outside its joint limits" in log
    assert "exceeds max_linear_m_s" in log and "is outside the synergy's latent box" in log
    out = summary(grasp(graph, "--intention", "use", "--object", "flashlight", "--scripted", "--seed", "3"))
    assert out["results"][0]["steps"] == EPISODE_STEPS


def test_reset_names_match_exactly_and_bad_input_is_echoed_short(graph):
    from tog_msgs.srv import ResetEpisode

    probe = graph["probe"]
    for name in ("hammer ", "Hammer", "hammer\t", "x" * 100_000):
        bad = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name=name, intention=0, seed=1))
        assert not bad.success and "valid objects: hammer, flashlight, light_bulb" in bad.message
        assert len(bad.message) < 200, len(bad.message)


def _after_the_interruption(results: list[dict]) -> dict:
    """The result of the episode after the one interrupted; exactly one episode was interrupted.

    The probe's view of /episode_status can lag a loaded machine by a whole episode, so the
    interruption may land in the run's first or second episode; the runs ask for three so that
    an episode always follows it."""
    interrupted = [i for i, r in enumerate(results) if r["interrupted"]]
    assert len(interrupted) == 1, results
    assert interrupted[0] + 1 < len(results), f"the interrupted episode was the run's last: {results}"
    return results[interrupted[0] + 1]


def _interrupted_line(run) -> dict | None:
    for line in run.lines:
        if line.startswith('{"episode_id"'):
            result = json.loads(line)
            if result["interrupted"]:
                return result
    return None


def test_an_external_reset_ends_the_running_episode_at_once_and_the_next_succeeds(graph):
    from tog_msgs.srv import ResetEpisode

    probe = graph["probe"]
    before = sim_episode_id(probe)
    with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer", "--scripted",
                  "--episodes", "3", "--seed", "30", "--intention-wait", "0", "--timeout", "120"], env=graph["env"]) as run:
        run.wait_progressing(lambda: any(m.episode_id > before and m.step >= 20 for m in probe.got("/episode_status")),
                             "our episode under way", probe.progress)
        other = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="flashlight", intention=1,
                                                                            seed=99))
        reset_at = time.monotonic()
        run.wait_until(lambda: _interrupted_line(run) is not None, 10.0, what="the episode reported interrupted")
        noticed_s = time.monotonic() - reset_at
        run.wait_exit(probe.progress)
    assert noticed_s <= NOTICE_BOUND_S, f"the external reset was noticed after {noticed_s:.2f} s"
    interrupted = _interrupted_line(run)
    assert f"episode {other.episode_id}" in interrupted["message"] and "another client reset it" in interrupted["message"]
    out = last_json(run)
    after = _after_the_interruption(out["results"])
    assert after["steps"] == EPISODE_STEPS and after["success"], run.output


def test_a_sim_restart_ends_the_running_episode_and_the_next_succeeds(graph):
    """SIGKILL the sim mid-episode: bringup restarts it; the new instance announces itself on
    /tog/graph_config and the policy ends the episode as interrupted soon after (NOTICE_BOUND_S,
    not after its --timeout), then runs the next episode on the new sim.

    The new sim's clock starts again at zero, below the stamps the OSC still holds from the old
    one (each episode's final state is never answered). With eight such leftovers piled up the
    graph would hang here: the OSC's stamp join would drop every state of the new sim as the
    "oldest". Eight states stamped far ahead of any sim time are published first, so the OSC's
    join is full of higher stamps whatever ran before this test."""
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool, Trigger

    from tog_ros.common import RELIABLE

    bringup = graph["bringup"]
    probe = graph["probe"]
    leftovers = probe.node.create_publisher(JointState, "/joint_states", RELIABLE)
    try:
        probe.wait_matched(leftovers)
        far = [10**6 + i for i in range(8)]  # seconds: about 11.6 days of sim time
        for sec in far:
            msg = JointState()
            msg.header.stamp.sec = sec
            leftovers.publish(msg)
        wait_until(lambda: sum(m.header.stamp.sec in far for m in probe.got("/joint_states")) == 8, 10.0,
                   what="the eight far-stamped states delivered (here, so at the OSC too)")
    finally:
        probe.node.destroy_publisher(leftovers)
    probe.clear("/joint_states")

    def sim_instances() -> list[str]:
        return [json.loads(m.data)["fields"].get("sim_instance", "") for m in probe.got("/tog/graph_config")
                if json.loads(m.data)["node"] == "sim"]

    seen = len(set(sim_instances()))
    before = sim_episode_id(probe)
    # the sim paused from before the run's reset, stepped to step 20 by hand: the kill lands in the
    # run's first episode however far a lagging probe is behind (a running lockstep sim ends an
    # episode in ~0.4 s; the restarted sim starts unpaused)
    assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=True)).success
    with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "handoff", "--object", "flashlight",
                  "--scripted", "--episodes", "3", "--seed", "31", "--intention-wait", "0", "--timeout", "120"],
                 env=graph["env"]) as run:
        try:
            run.wait_progressing(lambda: any(m.episode_id > before for m in probe.got("/episode_status")),
                                 "the run's first episode reset", probe.progress)
            for _ in range(20):
                assert probe.call(Trigger, "/sim/step", Trigger.Request()).success
        except BaseException:
            probe.call(SetBool, "/sim/pause", SetBool.Request(data=False))
            raise
        sim_pid = [int(ln.split("sim (pid ")[1].split(")")[0]) for ln in bringup.lines if "sim (pid " in ln][-1]
        os.kill(sim_pid, signal.SIGKILL)
        bringup.wait_for_line("sim exited with -9", timeout_s=10)
        # The run hears the new sim on its own subscription and may run its remaining episodes to
        # the end before this probe, whose callbacks can lag a loaded machine by seconds, has heard
        # the announcement: the run's exit is no failure here.
        wait_progressing(lambda: len(set(sim_instances())) > seen,
                         lambda: (len(bringup.lines), len(run.lines), probe.progress()),
                         what="the restarted sim announcing itself")
        up_at = time.monotonic()
        run.wait_until(lambda: _interrupted_line(run) is not None, 10.0, what="the episode reported interrupted")
        noticed_s = time.monotonic() - up_at
        run.wait_exit(probe.progress)
    assert noticed_s <= NOTICE_BOUND_S, f"the restarted sim was noticed {noticed_s:.2f} s after it announced itself"
    assert "the sim restarted" in _interrupted_line(run)["message"]
    out = last_json(run)
    assert _after_the_interruption(out["results"])["steps"] == EPISODE_STEPS, run.output


# ("synergy_sha256", "0" * 64, "synergy_decoder") passes too (the decoder's field); left out for time (14 s)
@pytest.mark.parametrize("field, value, node", [("episode_s", 6.0, "sim")])
def test_a_checkpoint_whose_fingerprint_differs_from_the_graph_is_refused_naming_the_field(graph, tmp_path, field,
                                                                                          value, node):
    """The README's refusal, through the node: the shipped policy with one fingerprint field of
    its meta.json changed (weights untouched, their sha256 still holds) is refused by `grasp`
    against this graph before any episode: exit 1, one line naming the field, the node that
    published it, both values and what to do."""
    import shutil

    from tog_policy.shipped import default_checkpoint_dir

    checkpoint = tmp_path / "policy"
    shutil.copytree(default_checkpoint_dir(), checkpoint)
    meta = json.loads((checkpoint / "meta.json").read_text())
    graph_value = meta["fingerprint"][field]  # the shipped policy matches this graph (test above)
    meta["fingerprint"][field] = value
    (checkpoint / "meta.json").write_text(json.dumps(meta))
    run = grasp(graph, "--intention", "use", "--checkpoint", str(checkpoint))
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr
    errors = [ln for ln in run.stderr.splitlines() if ln.startswith("grasp: error:")]
    assert errors == [f"grasp: error: graph field {field!r} from node {node!r} is {graph_value!r}, the policy was "
                      f"built for {value!r}: start the graph with the checkpoint's configuration"], run.stderr
    assert '"episode_id"' not in run.stdout, "an episode ran against a refused graph"


def _in_force(probe) -> list:
    """The intents the policy node published as in force (its own frame on /intention)."""
    from tog_policy.nodes.grasp_node import IN_FORCE_FRAME

    return [m for m in probe.got("/intention") if m.header.frame_id == IN_FORCE_FRAME]


def _run_with_intent_mid_episode(graph, argv: list[str], intention: int, then) -> Process:
    """Start the grasp run ``argv`` with the sim paused, step its first episode to step 10 with
    /sim/step, publish ``intention`` latched on /intention, wait for ``then(run)``, resume; returns
    the run (the caller's ``with`` stops it). The sim stays paused from before the run's reset to
    the intent's arrival, so the intent lands mid-episode however fast the graph runs: with the sim
    running, an episode (125 lockstep steps, ~0.4 s) could end between the probe seeing step 10
    and the pause reaching the sim (CI of 97595ac). The caller clears /episode_status first."""
    from std_srvs.srv import SetBool, Trigger
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED

    probe = graph["probe"]  # the caller subscribed it to /intention
    assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=True)).success
    pub = probe.node.create_publisher(GraspIntention, "/intention", LATCHED)
    probe.clear("/intention")
    run = None
    try:
        run = Process(argv, env=graph["env"])
        # the run's reset: the node publishes its intent in force once the sim answered it (a step-0
        # status alone may be the paused sim's own episode, from before the run's node is up)
        run.wait_progressing(lambda: _in_force(probe) and any(m.step == 0 for m in probe.got("/episode_status")),
                             "the run's first episode reset")
        for _ in range(10):
            assert probe.call(Trigger, "/sim/step", Trigger.Request()).success
        assert max(m.step for m in probe.got("/episode_status")) <= 10
        pub.publish(GraspIntention(intention=intention, object_name=""))
        run.wait_until(lambda: then(run), 30.0, what="the policy hearing the intent mid-episode")
    except BaseException:
        if run is not None:
            run.stop()
        raise
    finally:
        assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=False)).success
        probe.node.destroy_publisher(pub)
    return run


def _episode_intentions(probe, episode_ids) -> dict[int, set]:
    """episode id -> the intentions /episode_status reported for it (the sim's, from its reset)."""
    def ended() -> bool:
        return all(any(m.done for m in probe.got("/episode_status") if m.episode_id == e) for e in episode_ids)
    wait_until(ended, 10.0, what="the episodes' last status")
    return {e: {m.intention for m in probe.got("/episode_status") if m.episode_id == e} for e in episode_ids}


def test_an_intent_published_mid_episode_applies_from_the_next_episode(graph):
    """`grasp --intention use --episodes 2`; /intention says handoff at step 10 of the first
    episode (the sim paused, so it lands mid-episode): the node says it applies from the next
    episode; the first episode stays use to its end, the second is reset as handoff."""
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED

    probe = graph["probe"]
    probe.subscribe(GraspIntention, "/intention", LATCHED)
    probe.clear("/episode_status")
    run = _run_with_intent_mid_episode(
        graph, ["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "light_bulb", "--scripted",
                "--episodes", "2", "--seed", "60", "--intention-wait", "0", "--timeout", "120"],
        GraspIntention.HANDOFF, lambda r: any("intent handoff applies from the next episode" in ln for ln in r.lines))
    with run:
        run.wait_exit(probe.progress)
    results = last_json(run)["results"]
    assert [r["intent"] for r in results] == ["use", "handoff"], run.output
    assert all(r["steps"] == EPISODE_STEPS for r in results), run.output
    ids = [r["episode_id"] for r in results]
    assert _episode_intentions(probe, ids) == {ids[0]: {GraspIntention.USE}, ids[1]: {GraspIntention.HANDOFF}}


def test_allow_intent_switch_applies_a_mid_episode_intent_at_once(graph):
    """The same with `--allow-intent-switch`: the node takes the new intent in the running
    episode (it publishes it as in force mid-episode, the episode's result carries it) and says
    nothing of a next episode."""
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED

    probe = graph["probe"]
    probe.subscribe(GraspIntention, "/intention", LATCHED)
    probe.clear("/episode_status")
    run = _run_with_intent_mid_episode(
        graph, ["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "light_bulb", "--scripted",
                "--seed", "61", "--intention-wait", "0", "--allow-intent-switch", "--timeout", "120"],
        GraspIntention.HANDOFF, lambda _r: any(m.intention == GraspIntention.HANDOFF for m in _in_force(probe)))
    with run:
        run.wait_exit(probe.progress)
    (result,) = last_json(run)["results"]
    assert result["intent"] == "handoff" and result["steps"] == EPISODE_STEPS, run.output
    assert [m.intention for m in _in_force(probe)] == [GraspIntention.USE, GraspIntention.HANDOFF]
    assert "applies from the next episode" not in run.output
