"""Episode bags: written with rosbags (MCAP, metadata v9), read back by rosbags and mcap."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tog_sim import bags


@pytest.fixture(scope="module")
def store():
    return bags.tog_typestore()


def joint_state_bytes(store, i: int) -> bytes:
    t = store.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=5), frame_id="base_link"),
        name=["gen3_joint_1", "gen3_joint_2"], position=np.array([i * 0.1, -i * 0.2]),
        velocity=np.array([0.0, 1.0]), effort=np.array([2.0, 3.0]))
    return store.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def intention_bytes(store) -> bytes:
    t = store.types
    msg = t["tog_msgs/msg/GraspIntention"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
        intention=1, object_name="hammer")
    return store.serialize_cdr(msg, "tog_msgs/msg/GraspIntention")


TOPICS = {"/joint_states": "sensor_msgs/msg/JointState", "/intention": "tog_msgs/msg/GraspIntention"}


def write_episode(store, path: Path, n: int = 20) -> Path:
    writer = bags.EpisodeBagWriter(path, TOPICS, store, transient_local=("/intention",))
    writer.write("/intention", 0, intention_bytes(store))
    for i in range(n):
        writer.write("/joint_states", i * 50_000_000, joint_state_bytes(store, i))
    assert writer.counts == {"/joint_states": n, "/intention": 1}
    return writer.close(bags.episode_metadata(object="hammer", intent="handoff", seed=7, success=True))


@pytest.mark.parametrize("reader", ["rosbags", "anyreader", "mcap"])
def test_round_trip_with_each_reader(store, tmp_path, reader):
    write_episode(store, tmp_path / "ep0")
    if reader == "mcap":
        got = bags.read_mcap(tmp_path / "ep0")
        position = lambda m: list(m.position)  # noqa: E731
    else:
        got = bags.read_rosbags(tmp_path / "ep0", any_reader=reader == "anyreader")
        position = lambda m: m.position.tolist()  # noqa: E731
    assert got.complete, got.error
    assert got.counts == {"/joint_states": 20, "/intention": 1}
    assert got.custom == {"object": "hammer", "intent": "handoff", "seed": "7", "success": "true"}
    stamp, last = got.messages["/joint_states"][-1]
    assert stamp == 19 * 50_000_000 and position(last) == pytest.approx([1.9, -3.8])
    assert got.messages["/intention"][0][1].object_name == "hammer"


def test_mcap_file_alone_carries_the_metadata(store, tmp_path):
    """A reader handed only the .mcap (no metadata.yaml next to it) still sees the custom data."""
    mcap = write_episode(store, tmp_path / "ep0")
    lone = tmp_path / "lone.mcap"
    lone.write_bytes(mcap.read_bytes())
    got = bags.read_mcap(lone)
    assert got.custom["intent"] == "handoff" and got.counts["/joint_states"] == 20


def test_unwritable_and_full_directories_are_refused(tmp_path):
    target = tmp_path / "ro"
    target.mkdir()
    target.chmod(0o500)
    mounted = False
    try:
        if os.geteuid() == 0:  # root writes through mode bits, not through a read-only mount
            subprocess.run(["mount", "--bind", str(target), str(target)], check=True, timeout=30)
            mounted = True
            subprocess.run(["mount", "-o", "remount,ro,bind", str(target)], check=True, timeout=30)
        with pytest.raises(bags.BagError, match="not writable"):
            bags.check_writable(target)
    finally:
        if mounted:
            subprocess.run(["umount", str(target)], check=True, timeout=30)
        target.chmod(0o700)
    with pytest.raises(bags.BagError, match="MiB free"):
        bags.check_writable(tmp_path, min_free_bytes=2**62)
    with pytest.raises(bags.BagError, match="cannot be created"):
        bags.check_writable(Path("/proc/tog_no_such_dir"))


def test_writer_killed_before_close_leaves_an_incomplete_but_readable_bag(store, tmp_path):
    """SIGKILL mid-episode: no metadata.yaml; the reader reports it incomplete, keeps flushed chunks."""
    script = textwrap.dedent(f"""
        import os, signal, sys, numpy as np
        sys.path[:0] = {sys.path!r}
        from tog_sim import bags
        store = bags.tog_typestore()
        t = store.types
        w = bags.EpisodeBagWriter({str(tmp_path / 'killed')!r}, {{"/joint_states": "sensor_msgs/msg/JointState"}}, store)
        for i in range(4000):  # several 1 MiB chunks
            msg = t["sensor_msgs/msg/JointState"](
                header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="x"),
                name=["j"] * 26, position=np.zeros(26), velocity=np.zeros(26), effort=np.zeros(26))
            w.write("/joint_states", i, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    got = bags.read_mcap(tmp_path / "killed")
    assert not got.complete and got.error
    assert 0 < got.counts.get("/joint_states", 0) < 4000  # the flushed chunks, not the in-memory one
