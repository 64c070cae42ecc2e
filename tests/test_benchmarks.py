"""The benchmarks run and print their JSON (figures are quoted from full runs, never asserted)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from rosutil import REPO, ros_available, ros_env

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")


def test_bench_discovery_hears_the_latched_intention():
    run = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_discovery.py"), "--trials", "2",
                          "--peers", "1", "--give-up", "20"], capture_output=True, text=True, timeout=180,
                         env=ros_env(0))
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["trials"] == 2 and out["timeouts"] == 0, run.stdout
    assert 0.0 < out["latency_median_s"] <= out["latency_max_s"] < 20.0
    assert set(out["share_over_s"]) == {"0.5", "1.5", "3.0", "5.0"}


def test_bench_lockstep_prints_every_mode_with_positive_figures():
    """A tiny bench-lockstep (one measured episode per mode): the last line's JSON shape, figures
    finite and > 0; hops, from a probed run of their own, in the two modes with a bringup
    (one_process has no DDS hops to time)."""
    import math

    from rosutil import fresh_domain_id

    run = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_lockstep.py"), "--episodes", "1",
                          "--warmup", "1", "--timeout", "240", "--domain-id", str(fresh_domain_id())],
                         capture_output=True, text=True, timeout=600, env=ros_env(0))
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert set(out) == {"processes", "composed", "one_process", "ratios"}, out
    ratios = out.pop("ratios")
    assert set(ratios) == {"composed_over_processes", "one_process_over_processes", "one_process_over_composed"}
    assert math.isclose(ratios["one_process_over_composed"],
                        out["one_process"]["control_steps_per_s"] / out["composed"]["control_steps_per_s"])
    for mode, r in out.items():
        assert r["episodes"] == 1 and r["control_steps"] > 0, (mode, r)
        for key in ("control_steps_per_s", "real_time_factor"):
            assert math.isfinite(r[key]) and r[key] > 0, (mode, key, r[key])
        assert set(r["hop_ms_median"]) == {"sim_publish", "policy", "osc", "decoder", "sim_step", "step"}
        assert set(r["cpu_ms_per_step"]) >= {"grasp"} and all(v > 0 for v in r["cpu_ms_per_step"].values()), r
        if mode == "one_process":
            assert all(ms is None for ms in r["hop_ms_median"].values()), r["hop_ms_median"]
            assert "hop_run" not in r
            continue
        # the hops come from a probed run of their own, whose rate is reported beside
        assert r["hop_run"]["episodes"] == 1 and r["hop_run"]["control_steps_per_s"] > 0, r["hop_run"]
        for hop, ms in r["hop_ms_median"].items():
            assert ms is not None and math.isfinite(ms) and ms > 0, (mode, hop, ms)
        # a control step is at least its hops in sequence (each measured on the same clock)
        assert r["hop_ms_median"]["step"] >= r["hop_ms_median"]["sim_step"]


def test_bench_floor_runs_the_graphs_message_pattern_in_every_placement():
    """A short bench-floor: every mode's timed steps all ran, figures finite and > 0, one CPU
    figure per process of the placement; with --period-ms the steps keep that period; a bad mode
    is refused naming the valid ones."""
    import math

    from rosutil import fresh_domain_id

    script = str(REPO / "benchmarks" / "bench_floor.py")
    run = subprocess.run([sys.executable, script, "--steps", "40", "--timeout", "120",
                          "--domain-id", str(fresh_domain_id())], capture_output=True, text=True, timeout=420,
                         env=ros_env(0))
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    processes = {"processes": {"sim", "policy", "osc", "decoder"}, "composed": {"sim+osc+decoder", "policy"},
                 "one_process": {"sim+policy+osc+decoder"}}
    assert set(out) == set(processes), out
    for mode, r in out.items():
        assert r["timed_steps"] == 40, (mode, r)
        for key in ("control_steps_per_s", "real_time_factor", "step_ms_median", "step_ms_p99", "answer_ms_median"):
            assert math.isfinite(r[key]) and r[key] > 0, (mode, key, r[key])
        assert r["step_ms_p99"] >= r["step_ms_median"] and r["answer_ms_p99"] >= r["answer_ms_median"]
        assert r["answer_ms_median"] < r["step_ms_median"]  # the answer is part of the step
        assert set(r["cpu_ms_per_step_upper"]) == processes[mode], r
    # the realtime rhythm: a state every 20 ms at most, so the steps come at that period
    paced = subprocess.run([sys.executable, script, "--steps", "20", "--modes", "processes", "--period-ms", "20",
                            "--timeout", "120", "--domain-id", str(fresh_domain_id())], capture_output=True,
                           text=True, timeout=300, env=ros_env(0))
    assert paced.returncode == 0, paced.stdout + paced.stderr
    r = json.loads(paced.stdout.strip().splitlines()[-1])["processes"]
    assert r["timed_steps"] == 20 and 19.0 <= r["step_ms_median"] < 30.0, r
    assert 0 < r["answer_ms_median"] < 20.0, r
    bad = subprocess.run([sys.executable, script, "--modes", "processes,warp"], capture_output=True, text=True,
                         timeout=60, env=ros_env(0))
    assert bad.returncode == 2 and "warp" in bad.stderr and "one_process" in bad.stderr, bad.stderr


def test_bench_graph_measures_processes_and_the_one_process_graph():
    """A short realtime bench-graph with --one-process: both runs report steps at sim pace from
    the sim's own counters, and the one-process run's commands reached its sim."""
    import math

    run = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_graph.py"), "--one-process", "--seconds", "3"],
                         capture_output=True, text=True, timeout=600, env=ros_env(0))
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    for r in (out, out["one_process_run"]):
        assert r["control_steps"] > 0 and 0.0 <= r["missed_period_share"] <= 1.0, r
        assert math.isfinite(r["latency_ms_median"]) and r["latency_ms_median"] > 0, r
        assert r["held_arm_steps"] < r["control_steps"], r  # commands arrived: the arm was not held throughout
    assert out["one_process_run"]["one_process"] and not out["one_process"]
