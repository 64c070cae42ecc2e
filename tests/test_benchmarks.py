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
