"""``examples/hri_pick_and_handover.py`` against the graph its docstring brings up, as an HRI stack
runs it: bringup, the stand-in perception node and the shipped policy serving the Grasp action on
that node's poses, each started with the docstring's own command, on a ROS domain of its own.

The perception node runs with a quiet camera (``QUIET_CAMERA``:
1 mm / 0.25 deg per-frame noise, no latency, no bias, no dropouts), not the default
camera-grade one (5 mm / 2 deg bias, 5 mm / 3 deg noise, 0-4 frames late, 2% dropouts): the shipped
policy was trained on camera-grade poses, but on them it succeeds in about 93% of the trials (the
bulb's handoff worst, ``docs/policy.md``), so six of six would fail about one run in three by chance,
not by a defect of the graph. The camera-grade success rate of the HRI graph is
``scripts/hri_episodes.py``'s figure. The path under test is the same: the sim's poses reach the
policy only through the perception node, late and noisy."""

from __future__ import annotations

import ast
import math
import shlex
import signal
import statistics
import sys

import pytest
from graphutil import bringup_graph
from rosutil import REPO, Process, ros_available, run_to_end

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

EXAMPLE = REPO / "examples" / "hri_pick_and_handover.py"
QUIET_CAMERA = {
    "perception_position_bias_m": 0.0,
    "perception_rotation_bias_rad": 0.0,
    "perception_position_noise_m": 0.001,
    "perception_rotation_noise_rad": math.radians(0.25),
    "perception_max_latency_steps": 0,
    "perception_dropout_rate": 0.0,
}
"""The perception node's camera in this test: far within the noise the shipped policy was trained with."""
GOAL_LINES = [f"{o} to {i}: success;" for o in ("hammer", "flashlight", "light_bulb") for i in ("use", "handoff")]


def docstring_commands() -> list[list[str]]:
    """The ``ros2 run ... &`` lines of the example's docstring, as argv lists, in order."""
    doc = ast.get_docstring(ast.parse(EXAMPLE.read_text()))
    return [shlex.split(line.strip().removesuffix("&")) for line in doc.splitlines()
            if line.strip().startswith("ros2 run ")]


def test_the_docstring_graph_grasps_all_six_goals_on_perceived_poses():
    """The six goals (a use and a handoff grasp of each object) succeed, the example says so and
    exits 0; meanwhile the perception node's poses differ from the sim's true ones (camera noise),
    so the policy grasps on estimates."""
    from tog_msgs.msg import EpisodeStatus, ObjectStates

    bringup, perceive, serve = docstring_commands()
    assert bringup[:4] == ["ros2", "run", "tog_bringup", "bringup"] and perceive[:4] == ["ros2", "run", "tog_sim",
                                                                                         "perceive"]
    assert serve[:4] == ["ros2", "run", "tog_policy", "grasp"] and "--serve" in serve
    perceive += [] if "--ros-args" in perceive else ["--ros-args"]
    perceive += [a for name, value in QUIET_CAMERA.items() for a in ("-p", f"{name}:={value!r}")]
    with bringup_graph(*bringup[4:], probe_name="tog_test_hri_probe") as graph:
        probe, env = graph["probe"], graph["env"]
        probe.subscribe(EpisodeStatus, "/episode_status")
        probe.subscribe(ObjectStates, "/objects")
        probe.subscribe(ObjectStates, "/perception/objects")
        with Process(perceive, env=env) as perception, Process(serve, env=env) as server:
            perception.wait_until(lambda: any("-> /perception/objects" in ln for ln in perception.lines), 120.0,
                                  "perceive up")
            server.wait_progressing(lambda: any("serving the Grasp action" in ln for ln in server.lines),
                                    "the server ready")
            run = run_to_end([sys.executable, str(EXAMPLE)], env, probe.progress)
            assert server.stop(signal.SIGINT, timeout_s=15) == 0, server.output[-3000:]
            assert perception.stop(signal.SIGINT, timeout_s=15) == 0, perception.output[-3000:]
        lines = run.stdout.strip().splitlines()
        assert len(lines) == 7, f"{run.stdout}\n{run.stderr[-2000:]}\n{server.output[-3000:]}"
        failed = [got for want, got in zip(GOAL_LINES, lines) if not got.startswith(want)]
        assert not failed and lines[6] == "6 of 6 grasps succeeded", "goals not as expected:\n" + run.stdout
        assert run.returncode == 0, run.stderr[-2000:]
        # every state has a stamp of its own (sim time runs on across episodes): an estimate
        # against the true pose of the frame it describes
        truth = {_stamp_ns(m): m for m in probe.got("/objects")}
        errors = [math.dist(_xyz(m.poses[0]), _xyz(truth[_stamp_ns(m)].poses[0]))
                  for m in probe.got("/perception/objects") if _stamp_ns(m) in truth]
        assert len(errors) > 300 and statistics.median(errors) > 5e-4, (len(errors), statistics.median(errors or [0]))


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _xyz(pose) -> tuple[float, float, float]:
    return pose.position.x, pose.position.y, pose.position.z
