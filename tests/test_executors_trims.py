"""The per-step trims of the graph's nodes keep the numbers and the topics' behaviour.

- ``quat_to_matrix_batch`` and ``canonical_quat`` (one ufunc call per operation over all entries)
  give bit for bit what the per-column formula and ``np.linalg.norm`` gave, and agree with
  MuJoCo's ``mju_quat2Mat``;
- the sim builds and publishes ``/tf`` only while someone subscribes (a real sim process);
- the bus spin loop's thread runs with a 1 ns timer slack, and only that thread.
"""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest
from rosutil import Process, fresh_domain_id, ros_available, ros_env, wait_until


def _reference_matrix(quat: np.ndarray) -> np.ndarray:
    """The per-column formula quat_to_matrix_batch used before the trim."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    rot = np.empty((q.shape[0], 3, 3))
    rot[:, 0, 0] = 1 - 2 * (y * y + z * z)
    rot[:, 0, 1] = 2 * (x * y - w * z)
    rot[:, 0, 2] = 2 * (x * z + w * y)
    rot[:, 1, 0] = 2 * (x * y + w * z)
    rot[:, 1, 1] = 1 - 2 * (x * x + z * z)
    rot[:, 1, 2] = 2 * (y * z - w * x)
    rot[:, 2, 0] = 2 * (x * z - w * y)
    rot[:, 2, 1] = 2 * (y * z + w * x)
    rot[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return rot


@pytest.mark.parametrize("batch", [1, 3, 256])
def test_quat_to_matrix_batch_is_bitwise_the_per_column_formula_and_matches_mujoco(batch):
    import mujoco

    from tog_sim.observation import canonical_quat, quat_to_matrix_batch

    rng = np.random.default_rng(batch)
    for scale in (1e-3, 1.0, 1e3):
        q = rng.normal(size=(batch, 4)) * scale
        q[0] = [1.0, 0.0, 0.0, 0.0] if scale == 1.0 else q[0]
        got, want = quat_to_matrix_batch(q), _reference_matrix(q)
        assert got.shape == (batch, 3, 3)
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), "not bit for bit the formula"
        reference_canonical = q / np.linalg.norm(q, axis=-1, keepdims=True)
        reference_canonical = np.where(reference_canonical[:, :1] < 0, -reference_canonical, reference_canonical)
        assert np.array_equal(canonical_quat(q).view(np.uint64), reference_canonical.view(np.uint64))
        for k in range(min(batch, 8)):
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, q[k] / np.linalg.norm(q[k]))
            np.testing.assert_allclose(got[k], mat.reshape(3, 3), rtol=0, atol=1e-14)
    nan = np.array([[np.nan, 0.0, 0.0, 1.0]])
    assert np.isnan(quat_to_matrix_batch(nan)).all() and np.isnan(_reference_matrix(nan)).all()


@pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")
def test_the_sim_publishes_tf_only_while_someone_subscribes(monkeypatch):
    """No /tf subscriber: the lockstep sim's republished states carry no /tf (publish counts);
    a subscriber appears: /tf arrives with every frame; it goes: /tf stops again."""
    from graphutil import Probe, start_episode
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from tf2_msgs.msg import TFMessage

    domain = fresh_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with Process(["ros2", "run", "tog_sim", "sim"], env=ros_env(domain)) as sim:
        probe = Probe("tog_test_tf_probe")
        try:
            probe.subscribe(JointState, "/joint_states")
            start_episode(probe)  # the sim now republishes the waiting state every 0.1 s

            def counts() -> dict:
                return json.loads(probe.call(Trigger, "/sim/stats", Trigger.Request()).message)["publish_counts"]

            wait_until(lambda: counts().get("/joint_states", 0) >= 5, 20.0, what="5 republished states")
            assert counts().get("/tf", 0) == 0, counts()
            subscription = probe.subscribe(TFMessage, "/tf")
            tf = probe.wait_for("/tf", timeout_s=20.0)[-1]
            assert {"palm", "hammer", "flashlight", "light_bulb", "gen3_bracelet"} <= {
                t.child_frame_id for t in tf.transforms}
            probe._subscriptions.pop("/tf")
            probe.node.destroy_subscription(subscription)

            def tf_stopped() -> bool:
                first = counts()
                time.sleep(0.6)  # a sampling interval of the condition, not a wait for it
                then = counts()
                return then["/joint_states"] > first["/joint_states"] and then.get("/tf") == first.get("/tf")

            wait_until(tf_stopped, 20.0, what="/tf to stop once its subscriber is gone")
        finally:
            probe.close()
        assert sim.stop(signal.SIGINT, timeout_s=20) == 0, sim.output
    assert "Traceback" not in sim.output, sim.output


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="PR_SET_TIMERSLACK is Linux's")
def test_fine_timer_slack_sets_the_calling_threads_slack_only():
    """The bus spin loop's thread gets a 1 ns timer slack (its zero-timeout spin_once turns would
    otherwise wait out the default 50 us); other threads keep theirs."""
    import ctypes
    import threading

    from tog_ros.executors import fine_timer_slack

    libc = ctypes.CDLL(None)
    pr_get_timerslack = 30
    before = libc.prctl(pr_get_timerslack, 0, 0, 0, 0)
    seen = {}

    def worker():
        seen["ok"] = fine_timer_slack()
        seen["slack"] = libc.prctl(pr_get_timerslack, 0, 0, 0, 0)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert seen == {"ok": True, "slack": 1}
    assert libc.prctl(pr_get_timerslack, 0, 0, 0, 0) == before != 1
