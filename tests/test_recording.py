"""Episode bags from the real graph, read back by rosbags and mcap; replay; the Grasp action.

One bringup for the module (camera on: its frames are recorded, and an episode takes tens of
seconds with software rendering). Runs are waited for as long as the graph's episodes move
(rosutil.wait_progressing on the probe's /episode_status), never on a budget per episode. The
serving policy (``grasp --serve``) runs only for the tests that send it goals (``TestGraspAction``).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from rosutil import REPO, Process, ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")


@pytest.fixture(scope="module")
def graph():
    from graphutil import bringup_graph, start_episode
    from sensor_msgs.msg import JointState
    from tog_msgs.msg import EpisodeStatus

    with bringup_graph("-p", "camera_hz:=10.0", probe_name="tog_recording_probe") as graph:
        graph["probe"].subscribe(JointState, "/joint_states")
        graph["probe"].subscribe(EpisodeStatus, "/episode_status")  # the progress signal of every wait
        start_episode(graph["probe"])
        yield graph


def grasp(graph, *args: str) -> subprocess.CompletedProcess:
    """``ros2 run tog_policy grasp *args`` to its end (graphutil.run_grasp: --intention-wait 0)."""
    from graphutil import run_grasp

    return run_grasp(graph, *args)


def last_summary(result: subprocess.CompletedProcess) -> dict:
    from graphutil import summary

    return summary(result)


def publish_counts(probe, service: str) -> dict:
    from std_srvs.srv import Trigger

    message = probe.call(Trigger, service, Trigger.Request()).message
    data = json.loads(message)
    return data.get("publish_counts", data)


def graph_counts(probe) -> dict:
    counts = dict(publish_counts(probe, "/sim/stats"))
    for service in ("/osc/publish_counts", "/synergy_decoder/publish_counts"):
        for topic, n in publish_counts(probe, service).items():
            counts[topic] = counts.get(topic, 0) + n
    return counts


def _stamp_diff(probe, mc) -> str:
    """For a failed count: which /joint_states stamps the probe heard that the bag lacks, and back."""
    from collections import Counter

    from tog_ros.common import stamp_to_ns

    heard = Counter(stamp_to_ns(m.header.stamp) for m in probe.got("/joint_states"))
    kept = Counter(stamp_to_ns(m.header.stamp) for _, m in mc.messages["/joint_states"])
    first = min(kept) if kept else 0
    return (f"; /joint_states stamps (ms after the bag's first) heard not kept: "
            f"{sorted((t - first) // 10**6 for t in (heard - kept).elements())}, kept not heard: "
            f"{sorted((t - first) // 10**6 for t in (kept - heard).elements())}")


def sim_episode_id(probe) -> int:
    from graphutil import sim_episode_id as episode_id

    return episode_id(probe)


def test_recorded_bags_are_lossless_and_readable_by_both_libraries(graph, tmp_path):
    """Every message of an episode is in its bag: bag counts equal the publishers' own counts
    (the sim's counts since the episode's reset; the osc's, decoder's and policy's, which only
    publish in answer to an episode's states, over the whole run)."""
    from std_srvs.srv import Trigger

    from tog_ros.common import stamp_to_ns
    from tog_sim import bags

    probe = graph["probe"]
    for seed in (0, 1):
        before = graph_counts(probe)
        probe.clear("/joint_states")
        run = grasp(graph, "--intention", "handoff", "--object", "light_bulb", "--scripted", "--seed", str(seed),
                    "--record", str(tmp_path))
        summary = last_summary(run)
        after = graph_counts(probe)
        sim_episode = json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)["episode_publish_counts"]
        published = {t: after.get(t, 0) - before.get(t, 0) for t in after}
        published.update(sim_episode)
        published.update(summary["published"])  # the policy node's own topics
        path = Path(summary["results"][0]["bag_path"])
        rb = bags.read_rosbags(path)
        ar = bags.read_rosbags(path, any_reader=True)
        mc = bags.read_mcap(path)
        assert rb.counts == ar.counts == mc.counts and mc.complete
        assert rb.custom == mc.custom  # the .mcap alone carries the metadata too
        assert mc.custom["object"] == "light_bulb" and mc.custom["intent"] == "handoff"
        assert mc.custom["seed"] == str(seed)
        assert set(mc.custom) >= {"success", "checkpoint_fingerprint", "synergy_sha256", "tog_version"}
        for topic in ("/joint_states", "/objects", "/arm/twist_cmd", "/arm/effort_cmd", "/hand/joint_targets",
                      "/intention", "/episode_status", "/tf", "/clock", "/camera/image/compressed"):
            assert mc.counts.get(topic, 0) > 0, f"{topic} missing from {path.name}"
            assert mc.counts[topic] == published[topic], \
                f"{topic}: recorded {mc.counts[topic]}, published {published[topic]}" + _stamp_diff(probe, mc)
        assert mc.counts["/tf_static"] == 1  # the sim's latched static frames, written at each bag's start
        frames = {t.child_frame_id for t in mc.messages["/tf_static"][0][1].transforms}
        assert frames == {"base_link", "table"}
        image = mc.messages["/camera/image/compressed"][0][1]
        from PIL import Image

        assert image.format == "jpeg" and Image.open(io.BytesIO(bytes(image.data))).size == (320, 240)
        stamps = {stamp_to_ns(m.header.stamp) for _, m in mc.messages["/joint_states"]}
        assert len(stamps) == 126  # reset state + 125 steps (a stalled step may be republished)
        # decoded values equal what the probe received, stamp by stamp
        sent = {stamp_to_ns(m.header.stamp): list(m.position) for m in probe.got("/joint_states")}
        for _, msg in mc.messages["/joint_states"]:
            assert list(msg.position) == sent[stamp_to_ns(msg.header.stamp)]
        # stamped in sim time: each /clock message's log time is its own clock value
        assert [t for t, _ in mc.messages["/clock"]] == [stamp_to_ns(m.clock) for _, m in mc.messages["/clock"]]


def test_replay_is_exact_and_the_summary_lists_every_bag(graph, tmp_path):
    env = graph["env"]
    run = grasp(graph, "--intention", "use", "--object", "flashlight", "--scripted", "--record", str(tmp_path),
                "--seed", "3")
    bag = last_summary(run)["results"][0]["bag_path"]
    replay = subprocess.run(["ros2", "run", "tog_sim", "replay", bag], capture_output=True, text=True, env=env, timeout=180)
    assert replay.returncode == 0, replay.stderr
    report = json.loads(replay.stdout.strip().splitlines()[-1])
    assert report["max_joint_deviation_rad"] == 0.0 and report["states_compared"] == report["states_recorded"]
    assert report["replayed_success"] == (report["recorded_success"] == "true")
    # an unclosed bag next to it: listed as incomplete
    killed = tmp_path / "killed_episode"
    script = (f"import sys; sys.path[:0] = {[str(REPO / 'ros2_ws/src/tog_sim')]!r}\n"
              "import os, signal\nfrom tog_sim import bags\n"
              f"w = bags.EpisodeBagWriter({str(killed)!r}, {{'/clock': 'rosgraph_msgs/msg/Clock'}}, bags.tog_typestore())\n"
              "w.write('/clock', 1, bytes([0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0]))\nos.kill(os.getpid(), signal.SIGKILL)\n")
    subprocess.run(["python", "-c", script], env=env, timeout=180)
    plot = tmp_path / "grasps.png"
    summary = subprocess.run(["ros2", "run", "tog_sim", "bag_summary", str(tmp_path), "--plot", str(plot), "--json"],
                             capture_output=True, text=True, env=env, timeout=180)
    assert summary.returncode == 0, summary.stderr
    rows = json.loads(summary.stdout.strip().splitlines()[-1])
    by_name = {r["bag"]: r for r in rows}
    assert by_name["killed_episode"]["complete"] is False
    assert Path(bag).name in by_name and by_name[Path(bag).name]["complete"]
    assert "INCOMPLETE" in summary.stdout and plot.stat().st_size > 10_000


def test_unwritable_record_directory_is_refused_before_the_episode(graph, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    run = grasp(graph, "--intention", "use", "--scripted", "--record", str(blocker / "bags"))
    assert run.returncode == 1 and "cannot be created" in run.stderr


def test_sigkilled_recorder_leaves_finished_bags_intact(graph, tmp_path):
    """SIGKILL the recording policy mid-episode: finished bags read back whole, the interrupted
    one is listed as incomplete by the summary tool."""
    from tog_msgs.msg import EpisodeStatus

    from tog_sim import bags

    probe = graph["probe"]
    probe.wait_matched(probe.subscribe(EpisodeStatus, "/episode_status"))
    before = sim_episode_id(probe)
    with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "flashlight",
                  "--scripted", "--episodes", "3", "--seed", "3", "--intention-wait", "0", "--record", str(tmp_path)],
                 env=graph["env"]) as run:
        def second_episode_running() -> bool:
            ids = {m.episode_id for m in probe.got("/episode_status") if m.episode_id > before and m.step >= 30}
            return len(ids) >= 2
        run.wait_progressing(second_episode_running, "the second episode under way", probe.progress)
        os.killpg(run.proc.pid, signal.SIGKILL)
        run.proc.wait(10)
    bag_dirs = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert len(bag_dirs) == 2, bag_dirs
    finished = bags.read_mcap(bag_dirs[0])
    assert finished.complete and finished.counts["/joint_states"] >= 126
    assert bags.read_rosbags(bag_dirs[0]).counts == finished.counts
    summary = subprocess.run(["ros2", "run", "tog_sim", "bag_summary", str(tmp_path), "--json"],
                             capture_output=True, text=True, env=graph["env"], timeout=180)
    rows = {r["bag"]: r for r in json.loads(summary.stdout.strip().splitlines()[-1])}
    assert rows[bag_dirs[0].name]["complete"] and not rows[bag_dirs[1].name]["complete"]


def test_sigkilled_recording_is_recovered_by_bag_reindex_to_within_a_second(graph, tmp_path):
    """SIGKILL a recording grasp mid-episode: its bag already holds the episode up to at most
    about a second before the kill (chunks flushed each second); ``bag_reindex`` turns it into a
    closed bag that rosbags (Reader, AnyReader), mcap, bag_summary and replay all read."""
    from tog_msgs.msg import EpisodeStatus

    from tog_ros.common import RELIABLE
    from tog_ros.stamps import stamp_to_ns
    from tog_sim import bags

    probe = graph["probe"]
    heard: list[tuple[float, int, int]] = []  # (receipt time, episode id, step) of every status
    listener = probe.node.create_subscription(
        EpisodeStatus, "/episode_status", lambda m: heard.append((time.monotonic(), m.episode_id, m.step)), RELIABLE)
    before = max((e for _, e, _ in heard), default=-1)
    probe.wait_matched(listener)
    try:
        with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer", "--scripted",
                      "--seed", "8", "--intention-wait", "0", "--record", str(tmp_path), "--timeout", "300"],
                     env=graph["env"]) as run:
            run.wait_progressing(lambda: any(e > before and s >= 70 for _, e, s in heard), "the episode at step 70",
                                 lambda: len(heard))
            time.sleep(0.3)  # not a wait for anything: the kill lands between chunk flushes
            killed_at = time.monotonic()
            os.killpg(run.proc.pid, signal.SIGKILL)
            run.proc.wait(10)
    finally:
        probe.node.destroy_subscription(listener)
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert not (bag / "metadata.yaml").exists()
    recovered = subprocess.run(["ros2", "run", "tog_sim", "bag_reindex", str(bag)], capture_output=True, text=True,
                               timeout=120, env=graph["env"])
    assert recovered.returncode == 0 and "Traceback" not in recovered.stderr, recovered.stderr
    report = json.loads(recovered.stdout.strip().splitlines()[-1])
    assert report["custom"]["object"] == "hammer" and report["custom"]["seed"] == "8"
    mc, rb, ar = bags.read_mcap(bag), bags.read_rosbags(bag), bags.read_rosbags(bag, any_reader=True)
    assert mc.complete and mc.counts == rb.counts == ar.counts == report["counts"]
    assert mc.custom["recovered_by"] == "bag_reindex" and mc.custom["intent"] == "use"
    steps = sorted({m.step for _, m in mc.messages["/episode_status"]})  # a stalled step may be republished
    assert steps == list(range(steps[0], steps[-1] + 1)) and steps[0] == 0, "a gap in the recovered episode"
    episode = max(e for _, e, _ in heard if e > before)
    last_recorded_heard_at = max(t for t, e, s in heard if e == episode and s == steps[-1])
    lost_s = killed_at - last_recorded_heard_at
    # flushed each second, checked every 0.1 s: 1.1 s at most, plus the recorder's and this
    # probe's scheduling delays on a loaded 2-core machine (1.71 s seen at load average 6)
    assert lost_s <= 2.5, f"the bag ends {lost_s:.2f} s before the kill (flushed each second)"
    states = {stamp_to_ns(m.header.stamp) for _, m in mc.messages["/joint_states"]}
    # every recovered status has its state; the kill may fall between a state and its status (the
    # sim publishes the state first), so the states may run one step ahead (seen in CI: 65 vs 64)
    assert len(steps) <= len(states) <= len(steps) + 1, (len(states), len(steps))
    summary = subprocess.run(["ros2", "run", "tog_sim", "bag_summary", str(tmp_path), "--json"],
                             capture_output=True, text=True, env=graph["env"], timeout=120)
    assert json.loads(summary.stdout.strip().splitlines()[-1])[0]["complete"], summary.stderr
    replay = subprocess.run(["ros2", "run", "tog_sim", "replay", str(bag)], capture_output=True, text=True,
                            env=graph["env"], timeout=120)
    out = json.loads(replay.stdout.strip().splitlines()[-1])
    assert out["states_compared"] == len(states) and out["max_joint_deviation_rad"] == 0.0, replay.stdout
    again = subprocess.run(["ros2", "run", "tog_sim", "bag_reindex", str(bag)], capture_output=True, text=True,
                           timeout=60, env=graph["env"])
    assert again.returncode == 1 and "nothing to reindex" in again.stderr


def test_a_full_disk_stops_recording_cleanly_and_the_run_goes_on(graph, tmp_path):
    """The record directory is a small tmpfs that fills mid-episode: recording stops with one
    clear message, the episode and the next one go on (unrecorded), every result is printed,
    no traceback."""
    disk = tmp_path / "disk"
    disk.mkdir()
    size_mib = 66  # the recorder refuses to start an episode with less than 64 MiB free
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mib}m", "tmpfs", str(disk)],
                             capture_output=True, text=True, timeout=180)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        probe = graph["probe"]
        from tog_msgs.msg import EpisodeStatus

        probe.subscribe(EpisodeStatus, "/episode_status")
        before = sim_episode_id(probe)
        with Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                      "--scripted", "--episodes", "2", "--seed", "2", "--intention-wait", "0", "--record", str(disk)],
                     env=graph["env"]) as run:
            run.wait_progressing(lambda: any(m.episode_id > before and m.step >= 20
                                             for m in probe.got("/episode_status")),
                                 "the first episode under way", probe.progress)
            with open(disk / "filler", "wb", buffering=0) as f:  # fill it up: the next flush cannot land
                try:
                    while True:
                        f.write(b"\0" * (256 * 1024))
                except OSError:
                    pass
            run.wait_exit(probe.progress)
        out = json.loads(next(ln for ln in reversed(run.lines) if ln.startswith('{"episodes"')))
        assert out["episodes"] == 2 and all(r["steps"] == 125 for r in out["results"]), run.output
        assert "Traceback" not in run.output, run.output
        assert any("recording stopped" in ln for ln in run.lines), run.output
        assert any("not recording this episode" in ln for ln in run.lines), run.output
        assert "recording stopped" in out["results"][0]["message"]
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True, timeout=180)


def _goal_in_thread(client, object_name: str, intent: str) -> tuple[threading.Thread, dict]:
    """Send a Grasp goal from a thread; the dict gets its "result" (or the "error" it raised)."""
    out: dict = {}

    def run():
        try:
            out["result"] = client.grasp(object_name, intent)
        except Exception as exc:  # noqa: BLE001 - the test asserts on it
            out["error"] = exc
    thread = threading.Thread(target=run)
    thread.start()
    return thread, out


def _episode_under_way(probe, before: int, step: int = 5) -> Callable[[], bool]:
    return lambda: any(m.episode_id > before and m.step >= step for m in probe.got("/episode_status"))


@contextlib.contextmanager
def _server_output_on_failure(server: Process):
    """A failure in the block carries the Grasp server's last output lines (whether a goal arrived,
    why it was rejected): the class's server outlives the test, so its own ``with`` shows nothing."""
    try:
        yield
    except BaseException as exc:
        exc.add_note("--- last output of the Grasp server:\n" + "\n".join(server.lines[-60:]))
        raise


class TestGraspAction:
    """The Grasp action served by the shipped policy (``grasp --serve``), started for these tests
    only and stopped after them. Goal k runs seed k; the cells and seeds the goals use succeed in
    the trainer's env too."""

    @pytest.fixture(scope="class")
    @classmethod
    def server(cls, graph, tmp_path_factory):
        with Process(["ros2", "run", "tog_policy", "grasp", "--serve", "--intention", "use", "--intention-wait", "0",
                      "--record-dir", str(tmp_path_factory.mktemp("action_bags"))], env=graph["env"]) as proc:
            proc.wait_progressing(lambda: any("serving the Grasp action" in ln for ln in proc.lines),
                                  "the server ready")
            yield proc
            assert proc.stop(signal.SIGINT, timeout_s=15) == 0, proc.output

    def test_action_success_reject_cancel_and_bad_goal(self, graph, server):
        from tog_msgs.action import Grasp

        from tog_policy.client import GraspClient, GraspRejected

        probe = graph["probe"]
        with _server_output_on_failure(server):
            client = GraspClient(node=probe.node)
            feedback = []
            result = client.grasp("flashlight", "handoff", record=True, feedback=feedback.append)
            assert result.success, result.message
            assert result.distance_to_intent_target_m < result.distance_to_other_target_m
            assert Path(result.bag_path).is_dir()
            # every step's feedback, through every phase of a grasp that succeeds, in order
            phases = [f.phase for f in feedback]
            assert len(feedback) >= 100 and phases[0] == "approach" and phases[-1] == "hold", phases
            firsts = [phases.index(p) for p in ("approach", "grasp", "lift", "hold")]
            assert firsts == sorted(firsts), phases
            assert [f.step for f in feedback] == sorted(f.step for f in feedback)

            bad = client.send(Grasp.Goal(object_name="anvil", intention=0))
            assert not bad.success and "valid objects: hammer, flashlight, light_bulb" in bad.message

            before = sim_episode_id(probe)
            results: dict = {}
            first = threading.Thread(target=lambda: results.setdefault("first", client.grasp("hammer", "use")))
            first.start()
            try:
                server.wait_progressing(_episode_under_way(probe, before, 0), "the first goal's episode under way",
                                        probe.progress)
                second = GraspClient(node=probe.node)
                with pytest.raises(GraspRejected):
                    second.grasp("flashlight", "use")
                client.cancel()
            finally:
                first.join(60)
            assert "canceled" in results["first"].message and not results["first"].success

    def test_a_goals_intent_wins_over_the_intention_topic(self, graph, server):
        """Precedence through the server (started with --intention use): /intention says handoff
        in the middle of a `use` goal's episode (the sim paused, so it lands mid-episode; the
        server says it applies from the next episode). The next goal, `use`, is reset as `use`,
        although the latest /intention the server heard says handoff. Both goals are canceled once
        their episodes show their intent."""
        from std_srvs.srv import SetBool
        from tog_msgs.msg import EpisodeStatus, GraspIntention

        from tog_policy.client import GraspClient
        from tog_ros.common import LATCHED, RELIABLE

        with _server_output_on_failure(server):
            probe = graph["probe"]
            heard: list = []
            listener = probe.node.create_subscription(EpisodeStatus, "/episode_status", heard.append, RELIABLE)
            pub = probe.node.create_publisher(GraspIntention, "/intention", LATCHED)
            client = GraspClient(node=probe.node)
            episodes: list[int] = []
            try:
                for k in range(2):
                    before = max((m.episode_id for m in heard), default=-1)
                    thread, out = _goal_in_thread(client, "light_bulb", "use")
                    try:
                        server.wait_progressing(lambda before=before, thread=thread: not thread.is_alive()
                                                or any(m.episode_id > before and m.step >= 5 for m in heard),
                                                "the goal's episode under way", probe.progress)
                        assert thread.is_alive(), out
                        episodes.append(min(m.episode_id for m in heard if m.episode_id > before))
                        if k == 0:
                            assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=True)).success
                            try:
                                pub.publish(GraspIntention(intention=GraspIntention.HANDOFF, object_name=""))
                                server.wait_for_line("intent handoff applies from the next episode", timeout_s=30)
                            finally:
                                assert probe.call(SetBool, "/sim/pause", SetBool.Request(data=False)).success
                        client.cancel()
                    finally:
                        thread.join(60)
                    assert "canceled" in out["result"].message, out
            finally:
                probe.node.destroy_subscription(listener)
                probe.node.destroy_publisher(pub)
            assert episodes[1] > episodes[0]
            assert {e: {m.intention for m in heard if m.episode_id == e} for e in episodes} == \
                {e: {GraspIntention.USE} for e in episodes}
