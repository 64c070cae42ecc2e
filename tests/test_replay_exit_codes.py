"""``ros2 run tog_sim replay`` and ``bag_reindex`` on bags that cannot be replayed as they are:
a missing path, a directory with no .mcap, a bag never closed, a closed bag truncated mid-chunk.
Each gets its documented exit code (replay: 2, 3, 3, 4; see tog_sim/replay.py) and one
``error:`` line naming the bag, never a traceback; bag_reindex rebuilds a truncated bag (closed or
not), and a renamed one from the chunks before the damage, and refuses
the rest by name."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosutil import ros_available

from tog_sim import bags
from tog_sim import constants as C

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

MESSAGES = 3000  # about 4 MB of 26-joint states: 16 chunks
PERIOD_NS = 40_000_000


@pytest.fixture(scope="module")
def closed_bag(tmp_path_factory) -> Path:
    """A closed episode bag (tog metadata: object, intent, seed) of MESSAGES /joint_states."""
    store = bags.tog_typestore()
    t = store.types
    path = tmp_path_factory.mktemp("replay_codes") / "episode"
    writer = bags.EpisodeBagWriter(path, {"/joint_states": "sensor_msgs/msg/JointState"}, store)
    for i in range(MESSAGES):
        msg = t["sensor_msgs/msg/JointState"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
                sec=i * PERIOD_NS // 10**9, nanosec=i * PERIOD_NS % 10**9), frame_id="base_link"),
            name=list(C.ALL_JOINT_NAMES), position=np.full(26, i * 1e-3), velocity=np.zeros(26), effort=np.zeros(26))
        writer.write("/joint_states", i * PERIOD_NS, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    writer.close(bags.episode_metadata(object="hammer", intent="use", seed=1, success=True))
    return path


def _chunks(mcap: Path) -> list:
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        return sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def _mid_chunk_cut(mcap: Path) -> tuple[int, int]:
    """A byte offset in the middle of the bag's middle chunk, and how many messages lie wholly before it."""
    chunks = _chunks(mcap)
    assert len(chunks) >= 4, f"{len(chunks)} chunks: the test needs a bag of several"
    middle = chunks[len(chunks) // 2]
    cut = middle.chunk_start_offset + middle.chunk_length // 2
    before = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
    return cut, max(c.message_end_time for c in before) // PERIOD_NS + 1


def _truncated_copy(closed_bag: Path, parent: Path, keep_metadata: bool) -> tuple[Path, int]:
    """A copy of the bag (same directory name: its .mcap is named after it) cut mid-chunk."""
    where = parent / closed_bag.name
    shutil.copytree(closed_bag, where)
    mcap = bags.mcap_file(where)
    cut, whole = _mid_chunk_cut(mcap)
    mcap.write_bytes(mcap.read_bytes()[:cut])
    if not keep_metadata:
        (where / "metadata.yaml").unlink()
    return where, whole


def replay(bag: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["ros2", "run", "tog_sim", "replay", str(bag)], capture_output=True, text=True, timeout=120)


def _one_error_line(run: subprocess.CompletedProcess, prog: str) -> str:
    assert "Traceback" not in run.stderr, run.stderr
    errors = [ln for ln in run.stderr.splitlines() if ln.startswith(f"{prog}: error:")]
    assert len(errors) == 1, run.stderr
    return errors[0]


def test_replay_of_the_whole_bag_runs(closed_bag):
    """The baseline: the undamaged bag is read and replayed (its made-up states deviate: exit 1,
    the deviation exit code, with the JSON report)."""
    run = replay(closed_bag)
    assert run.returncode == 1, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["states_recorded"] == MESSAGES and report["max_joint_deviation_rad"] > 0


def test_replay_refuses_a_missing_path_with_exit_2(tmp_path):
    missing = tmp_path / "no_such_bag"
    run = replay(missing)
    assert run.returncode == 2, run.stderr
    assert f"{missing} does not exist" in _one_error_line(run, "replay")


def test_replay_refuses_a_directory_with_no_mcap_with_exit_3(closed_bag, tmp_path):
    empty = tmp_path / "no_mcap"
    empty.mkdir()
    shutil.copy(closed_bag / "metadata.yaml", empty)  # a metadata.yaml alone is not a bag either
    run = replay(empty)
    assert run.returncode == 3, run.stderr
    assert f"{empty} holds no .mcap file" in _one_error_line(run, "replay")


def test_replay_refuses_a_bag_never_closed_with_exit_3_and_names_bag_reindex(closed_bag, tmp_path):
    bag, _ = _truncated_copy(closed_bag, tmp_path / "unclosed", keep_metadata=False)
    run = replay(bag)
    assert run.returncode == 3, run.stderr
    line = _one_error_line(run, "replay")
    assert "never closed" in line and f"ros2 run tog_sim bag_reindex {bag}" in line


@pytest.mark.parametrize("given", ["directory", "mcap file"])
def test_replay_refuses_a_closed_bag_truncated_mid_chunk_with_exit_4(closed_bag, tmp_path, given):
    bag, _ = _truncated_copy(closed_bag, tmp_path / "truncated", keep_metadata=True)
    target = bag if given == "directory" else bags.mcap_file(bag)
    run = replay(target)
    assert run.returncode == 4, run.stderr
    line = _one_error_line(run, "replay")
    assert f"{target} is damaged" in line and "truncated or garbled" in line


def test_bag_reindex_rebuilds_a_bag_truncated_mid_chunk_from_the_chunks_before_the_cut(closed_bag, tmp_path):
    bag, whole = _truncated_copy(closed_bag, tmp_path / "killed", keep_metadata=False)
    (bag / bags.START_METADATA_FILE).write_text(json.dumps({"object": "hammer", "intent": "use", "seed": "1"}))
    run = subprocess.run(["ros2", "run", "tog_sim", "bag_reindex", str(bag)], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert 0 < whole < MESSAGES
    assert report["messages"] >= whole and report["messages"] < MESSAGES  # at most the cut chunk's are lost
    rebuilt = bags.read_mcap(bag)
    assert rebuilt.complete and bags.read_rosbags(bag).counts == rebuilt.counts
    stamps = [t for t, _ in rebuilt.messages["/joint_states"]]
    assert stamps == [i * PERIOD_NS for i in range(report["messages"])], "not the bag's first messages, in order"
    assert rebuilt.custom["recovered_by"] == "bag_reindex" and rebuilt.custom["object"] == "hammer"


def _reindex(*paths: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["ros2", "run", "tog_sim", "bag_reindex", *map(str, paths)], capture_output=True,
                          text=True, timeout=120)


def _assert_rebuilt_prefix(bag: Path, run: subprocess.CompletedProcess, whole: int) -> dict:
    """The rebuilt bag holds the original's first messages in order (at most the damaged chunk's lost),
    and both readers open it through its metadata.yaml."""
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert whole <= report["messages"] < MESSAGES
    rebuilt = bags.read_mcap(bag)
    assert rebuilt.complete and bags.read_rosbags(bag).counts == rebuilt.counts == report["counts"]
    assert [t for t, _ in rebuilt.messages["/joint_states"]] == [i * PERIOD_NS for i in range(report["messages"])]
    return report


def test_bag_reindex_rebuilds_a_closed_bag_damaged_since_and_keeps_its_old_metadata(closed_bag, tmp_path):
    """A closed bag truncated mid-chunk afterwards (a copy cut short, a full disk on a later
    copy): replay refuses it (exit 4); bag_reindex rebuilds it like a killed one."""
    bag, whole = _truncated_copy(closed_bag, tmp_path / "cut_after_closing", keep_metadata=True)
    old_metadata = (bag / "metadata.yaml").read_text()
    _assert_rebuilt_prefix(bag, _reindex(bag), whole)
    assert (bag / "metadata.yaml.damaged").read_text() == old_metadata
    assert replay(bag).returncode == 1  # readable again: replayed (its made-up states deviate)


def test_bag_reindex_of_a_renamed_bag_names_the_rebuilt_file_as_its_metadata_says(closed_bag, tmp_path):
    """A killed bag whose directory was renamed before the reindex: the rebuilt .mcap is named
    after the directory as it is now, the name its new metadata.yaml records (rosbags opens the
    bag through that name)."""
    bag, whole = _truncated_copy(closed_bag, tmp_path / "renamed", keep_metadata=False)
    moved = bag.rename(bag.with_name("episode_renamed"))
    _assert_rebuilt_prefix(moved, _reindex(moved), whole)
    assert bags.mcap_file(moved).name.startswith("episode_renamed")


def test_bag_reindex_refuses_what_it_cannot_rebuild_each_by_name_with_exit_1(closed_bag, tmp_path):
    missing, empty = tmp_path / "no_such_bag", tmp_path / "no_mcap"
    empty.mkdir()
    whole = tmp_path / "whole" / closed_bag.name
    shutil.copytree(closed_bag, whole)
    run = _reindex(missing, empty, whole)
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr
    lines = run.stderr.strip().splitlines()
    assert lines == [f"bag_reindex: {missing}: does not exist",
                     f"bag_reindex: {empty}: {empty} holds no .mcap file: not an MCAP rosbag2 bag",
                     f"bag_reindex: {whole}: {whole} has a metadata.yaml and its .mcap is whole: it was closed, "
                     "nothing to reindex"]
    assert run.stdout == ""
