"""The graph in realtime mode (``-p mode:=realtime``, as the README gives it): the sim steps on
the wall clock, not when commands arrive, and the shipped policy's episode runs to its end and
succeeds.

One bringup for the module. The checks are conditions, not timings: with no policy running
the sim's /clock still advances (in lockstep it would stand still, republishing one state);
sim time per wall second, by the sim's own clock, is checked only loosely (0.5-1.5, the machine is
shared)."""

from __future__ import annotations

import json
import threading
import time

import pytest
from rosutil import ros_available, run_to_end, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

EPISODE_STEPS = 125  # EnvConfig defaults: 5 s at 25 Hz


@pytest.fixture(scope="module")
def realtime_graph():
    """bringup in realtime mode + a probe recording (receipt time, sim time) of every /clock."""
    from graphutil import bringup_graph
    from rosgraph_msgs.msg import Clock
    from tog_msgs.msg import EpisodeStatus

    from tog_ros.common import RELIABLE, stamp_to_ns

    clock: list[tuple[float, int]] = []
    lock = threading.Lock()

    def on_clock(msg):
        with lock:
            clock.append((time.monotonic(), stamp_to_ns(msg.clock)))

    with bringup_graph("-p", "mode:=realtime", probe_name="tog_realtime_probe") as graph:
        probe = graph["probe"]
        probe.node.create_subscription(Clock, "/clock", on_clock, RELIABLE)
        probe.subscribe(EpisodeStatus, "/episode_status")
        graph["bringup"].wait_for_line("realtime at 25 Hz control", timeout_s=60)
        yield {**graph, "clock": lambda: list(clock)}


def _stats(probe) -> dict:
    from std_srvs.srv import Trigger

    return json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)


def test_the_clock_advances_at_about_wall_time_with_no_policy_running(realtime_graph):
    """A reset and no commands at all: the sim steps on its own, holding the arm (each period a
    missed one), so /clock passes the episode start by 2 s of sim time; lockstep would wait for
    commands forever."""
    from tog_msgs.srv import ResetEpisode

    from tog_ros.common import stamp_to_ns

    probe = realtime_graph["probe"]
    before = _stats(probe)
    response = probe.call(ResetEpisode, "/sim/reset", ResetEpisode.Request(object_name="hammer", intention=0, seed=4),
                          timeout_s=40)
    assert response.success, response.message
    start = stamp_to_ns(response.start_stamp)
    wait_until(lambda: any(ns >= start + 2_000_000_000 for _, ns in realtime_graph["clock"]()), 20.0,
               what="the sim's clock 2 s past the reset with no policy running")
    after = _stats(probe)
    # the pace by the sim's own clock (see the next test for why not by receipt times here)
    assert after["episode_sim_s"] >= 2.0 and 0.5 <= after["episode_sim_s"] / after["episode_wall_s"] <= 1.5, after
    assert after["missed_periods"] - before["missed_periods"] >= 40, (before, after)  # 50 periods in 2 s
    assert after["held_arm"] - before["held_arm"] >= 40, (before, after)


def test_the_shipped_policy_grasps_in_realtime(realtime_graph):
    """The shipped policy against the realtime sim: the episode ends after its 125 steps (not
    interrupted, not timed out) and succeeds, sim time running at about wall time meanwhile. A
    command later than its period is replaced by a hold in this mode; the graph's commands come
    back well within the 40 ms period (the README's realtime latency figures), and a few late
    ones under load do not cost the grasp (this cell and seed succeed in lockstep too)."""
    from graphutil import summary

    from tog_ros.common import stamp_to_ns

    probe = realtime_graph["probe"]
    run = run_to_end(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                      "--seed", "0", "--intention-wait", "0", "--timeout", "60"], realtime_graph["env"], probe.progress)
    assert "Traceback" not in run.stderr, run.stderr
    out = summary(run)
    assert out["policy"] == "checkpoint", out
    (result,) = out["results"]
    assert result["steps"] == EPISODE_STEPS and not result["interrupted"] and result["message"] == "", result
    stats = _stats(probe)
    assert result["success"] and run.returncode == 0, (result, stats)

    def statuses() -> list:
        return [m for m in probe.got("/episode_status") if m.episode_id == result["episode_id"]]
    wait_until(lambda: any(m.done for m in statuses()), 10.0, what="the episode's last status")
    stamps = [stamp_to_ns(m.header.stamp) for m in statuses()]
    assert (max(stamps) - min(stamps)) * 1e-9 == pytest.approx(EPISODE_STEPS / 25.0, abs=0.05)
    # The pace by the sim's own clock, reset to last step: the /clock receipt times of this
    # process are not used here, since a stalled probe receives a whole episode in one burst
    # (CI at d772c0d: 5 s of /clock in 0.12 s of receipt time).
    assert stats["episode_sim_s"] == pytest.approx(EPISODE_STEPS / 25.0, abs=0.05), stats
    assert 0.5 <= stats["episode_sim_s"] / stats["episode_wall_s"] <= 1.5, stats
