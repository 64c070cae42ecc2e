"""The stand-in perception: ``tog_sim.perception.PoseEstimator`` (ROS-free) and the ``perceive``
node in a real process against the real sim."""

import json
import math

import numpy as np
import pytest

from tog_sim.perception import PoseEstimator
from tog_sim.randomization import PERCEPTION, RandomizationConfig


def _frames(n: int, k: int = 3):
    for t in range(n):
        pos = np.tile([float(t), 0.0, 0.0], (k, 1))
        yield t * 40_000_000, pos, np.tile([1.0, 0.0, 0.0, 0.0], (k, 1))


def test_an_estimate_carries_the_stamp_of_the_frame_it_describes():
    cfg = RandomizationConfig(profile="custom", perception_max_latency_steps=4)
    for seed in range(12):
        est = PoseEstimator(cfg, 3, np.random.default_rng(seed))
        lag = est.latency_frames
        assert 0 <= lag <= 4
        for t, (stamp, pos, quat) in enumerate(_frames(10)):
            out = est.estimate(stamp, pos, quat)
            described = max(0, t - lag)
            assert out.stamp_ns == described * 40_000_000  # no noise: the pose is that frame's
            np.testing.assert_array_equal(out.positions[:, 0], described)


def test_a_dropout_publishes_nothing_and_a_new_episode_redraws_latency_and_bias():
    cfg = RandomizationConfig(profile="custom", perception_dropout_rate=0.2, perception_dropout_max_steps=3,
                              perception_position_bias_m=0.01, perception_max_latency_steps=4)
    est = PoseEstimator(cfg, 3, np.random.default_rng(3))
    outs = [est.estimate(*f) for f in _frames(400)]
    missing = sum(o is None for o in outs)
    assert missing == est.dropped_frames and 0.15 < missing / 400 < 0.5
    bias = {o.positions[0, 1] for o in outs if o is not None}
    assert len(bias) == 1  # no per-frame noise configured: the bias alone, fixed within the episode
    draws = set()
    for _ in range(20):
        est.new_episode()
        draws.add((est.latency_frames, float(est._bias_pos[0, 1])))
    assert len(draws) == 20


def test_camera_noise_has_the_configured_spread():
    cfg = RandomizationConfig(profile="custom", **{k: v for k, v in PERCEPTION.items() if "noise" in k})
    est = PoseEstimator(cfg, 500, np.random.default_rng(0))
    out = est.estimate(0, np.zeros((500, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (500, 1)))
    assert np.std(out.positions) == pytest.approx(0.005, rel=0.1)
    angle = np.degrees(2 * np.arccos(np.clip(out.quats[:, 0], -1, 1)))
    assert np.median(angle) == pytest.approx(1.538 * math.degrees(PERCEPTION["perception_rotation_noise_rad"]), rel=0.1)
    assert np.all(out.quats[:, 0] >= 0)


EPISODE_STEPS = 125  # EnvConfig defaults: 5 s at 25 Hz
PERCEIVED_EPISODES = 8
PERCEIVED_SUCCESSES = 6


def test_the_policy_grasps_with_the_objects_a_perception_node_reports():
    """The HRI path in real processes: the sim's true poses go to /sim/objects, ``perceive`` turns
    them into camera-grade estimates on /objects, and the shipped policy, bound to ``perceive`` as
    its object source, grasps on them; the estimates lag the state (each stamped with its frame),
    and the lockstep sim waits while a step waits for its objects, so every step is answered.

    The bound, at least 6 of 8 hammer/use grasps: the shipped policy (it observes the grasp point,
    trained without the camera model) does not grasp every time on camera-grade estimates.
    Measured: hammer/use 95.0% [91.0, 97.3] in its env with the camera model (``python -m
    training.robust --checkpoint ros2_ws/src/tog_policy/tog_policy/policies/default --conditions
    perception --trials 1200 --seed 0``; 69.5% over all cells, hammer/handoff 84%), and 144 of 149
    hammer/use episodes (96.6%) on this graph: its latency alone costs 2%, its noise alone 2%.
    Requiring all 8 would fail a working run about one time in four; at least 6 fails it about
    once in 500 (binomial, 96.6%), and fails a graph whose objects do not reach the policy (no
    grasp at all) or a policy that grasps on them half the time or less (passes with p <= 0.15)."""
    import signal

    from rosutil import Process, fresh_domain_id, ros_env, run_to_end, wait_until

    env = ros_env(fresh_domain_id())
    params = ["--ros-args", "--params-file", "ros2_ws/src/tog_bringup/config/graph.yaml"]
    nodes = [
        ["ros2", "run", "tog_sim", "sim", *params, "-r", "/objects:=/sim/objects"],
        ["ros2", "run", "tog_sim", "osc", *params],
        ["ros2", "run", "tog_synergy", "decoder", *params],
        ["ros2", "run", "tog_sim", "perceive", "--ros-args", "-p", "input_topic:=/sim/objects",
         "-p", "output_topic:=/objects", "-p", "seed:=3"],
    ]
    started: list[Process] = []
    try:
        for argv in nodes:
            started.append(Process(argv, env=env))
        # the perception node is up (its one start-up line) before the policy looks for its object source
        wait_until(lambda: any("-> /objects" in line for line in started[-1].lines), 60.0)
        result = run_to_end(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                             "--object-source", "perceive", "--episodes", str(PERCEIVED_EPISODES),
                             "--intention-wait", "0"], env)
    finally:
        for proc in started:
            proc.stop(signal.SIGINT, timeout_s=15)
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith("{")]
    assert lines, result.stderr[-3000:]
    summary = json.loads(lines[-1])
    assert summary["object_source"] == "/perceive" and summary["episodes"] == PERCEIVED_EPISODES, summary
    assert all(r["steps"] == EPISODE_STEPS and not r["interrupted"] for r in summary["results"]), summary["results"]
    assert summary["successes"] >= PERCEIVED_SUCCESSES, (summary, result.stderr[-2000:])
    # every step answered once: acted on objects at or before its state, or held after waiting for them
    assert summary["answers"]["computed"] + summary["stale_objects_held"] == PERCEIVED_EPISODES * EPISODE_STEPS
    lags = {int(k): v for k, v in summary["objects_lag_steps"].items()}
    assert max(lags) >= 1 and sum(lags.values()) == summary["answers"]["computed"]  # the estimates lag their states
