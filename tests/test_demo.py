"""``make demo`` as the README gives it (its set-up is a no-op here, its stamps already made): the
graph comes up, the shipped policy hands the hammer over in one recorded episode and succeeds,
both bag libraries read the bag alike, the replay reproduces it exactly, and the graph shuts down.
On its own ROS domain, its bags in the test's directory (``TOG_DEMO_BAGS``)."""

from __future__ import annotations

import json

import pytest
from rosutil import REPO, fresh_domain_id, ros_available, ros_env, run_to_end

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")


def test_make_demo_grasps_records_and_replays_the_episode(tmp_path):
    bags = tmp_path / "bags"
    run = run_to_end(["make", "-s", "-C", str(REPO), "demo"], ros_env(fresh_domain_id(), TOG_DEMO_BAGS=str(bags)))
    out = run.stdout.splitlines()
    assert run.returncode == 0 and "Traceback" not in run.stdout + run.stderr, (run.stdout, run.stderr)
    assert "(shipped policy)" in run.stdout and out[-1] == "demo finished: grasp exit code 0 (0 = the episode succeeded)"
    grasp = json.loads(next(ln for ln in reversed(out) if ln.startswith('{"episodes"')))
    (episode,) = grasp["results"]
    assert (episode["object"], episode["intent"], episode["success"]) == ("hammer", "handoff", True), episode
    counts = {ln.split()[0]: ln.split()[1:] for ln in out if ln.startswith("/")}
    assert counts["/joint_states"][0] == counts["/joint_states"][1] and int(counts["/joint_states"][0]) >= 126, counts
    assert all(a == b for a, b in counts.values()), counts  # rosbags and mcap count the same
    replay = json.loads(next(ln for ln in reversed(out) if ln.startswith('{"') and "max_joint_deviation_rad" in ln))
    assert replay["max_joint_deviation_rad"] == 0.0 and replay["states_compared"] == replay["states_recorded"]
    assert (bags / "grasp.out").is_file() and "Traceback" not in (bags / "bringup.log").read_text()
