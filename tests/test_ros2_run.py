"""``ros2 run`` through the installed entry point, resolved via the ament index."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import REPO, Process, fresh_domain_id, ros_available, ros_env

pytestmark = pytest.mark.skipif(not ros_available() or shutil.which("ros2") is None,
                                reason="needs the sourced workspace and the ros2 entry point (make test)")


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(["ros2", *args], capture_output=True, text=True, timeout=timeout,
                          env=ros_env(fresh_domain_id()))


def test_runs_our_executable_and_passes_arguments():
    result = ros2("run", "tog_sim", "describe", "--json", "--object", "hammer")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert [o["name"] for o in data["objects"]] == ["hammer"]
    assert len(data["joints"]) == 26


def test_returns_the_childs_exit_code():
    result = ros2("run", "tog_sim", "describe", "--object", "anvil")
    assert result.returncode == 2
    assert "valid objects: hammer, flashlight, light_bulb" in result.stderr


def test_doctor_round_trips_over_dds():
    result = ros2("run", "tog_policy", "doctor")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "[ok] GraspIntention round trip over DDS" in result.stdout


def test_unknown_package_is_ros2runs_message_and_code_1():
    result = ros2("run", "tog_no_such_package", "describe")
    assert result.returncode == 1
    assert result.stderr.strip() == "Package 'tog_no_such_package' not found"


def test_unknown_executable_is_ros2runs_message_and_code_1():
    result = ros2("run", "tog_sim", "no_such_executable")
    assert result.returncode == 1
    assert result.stderr.splitlines()[0] == "No executable found"
    assert "describe" in result.stderr  # lists what the package has


def test_other_verbs_say_only_run_is_provided():
    result = ros2("topic", "list")
    assert result.returncode == 2
    assert "only 'ros2 run' is provided" in result.stderr and "ROS 2 Jazzy install" in result.stderr


def test_exec_passes_signals_and_exit_code_through():
    """The executable replaces ros2 (same pid): a signal to ros2 reaches the child itself."""
    child = ("import os, signal, sys, time; "
             "signal.signal(signal.SIGTERM, lambda *a: sys.exit(43)); "
             "print('PID', os.getpid(), flush=True); time.sleep(30)")
    prefix = f"{sys.executable} -c \"{child}\""
    with Process(["ros2", "run", "--prefix", prefix, "tog_sim", "describe"],
                 env=ros_env(fresh_domain_id())) as proc:
        line = proc.wait_for_line("PID")
        assert int(line.split()[1]) == proc.proc.pid
        assert proc.stop(signal.SIGTERM) == 43


def test_shim_is_not_installed_where_ros2cli_exists(tmp_path: Path):
    fake_pkg = tmp_path / "site" / "ros2cli"
    fake_pkg.mkdir(parents=True)
    (fake_pkg / "__init__.py").write_text("")
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").symlink_to(sys.executable)
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "site"))
    out = subprocess.run(["bash", str(REPO / "scripts" / "install_ros2_shim.sh"), str(venv)],
                         capture_output=True, text=True, env=env, check=True, timeout=60)
    assert "ros2cli is importable" in out.stdout
    assert not (venv / "bin" / "ros2").exists()


def test_shim_is_not_installed_over_another_ros2_on_path(tmp_path: Path):
    other = tmp_path / "opt_ros" / "ros2"
    other.parent.mkdir()
    other.write_text("#!/bin/sh\n")
    other.chmod(0o755)
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").symlink_to(sys.executable)
    env = dict(os.environ, PATH=f"{other.parent}:{os.environ['PATH']}")
    out = subprocess.run(["bash", str(REPO / "scripts" / "install_ros2_shim.sh"), str(venv)],
                         capture_output=True, text=True, env=env, check=True, timeout=60)
    assert f"a ros2 command exists at {other}" in out.stdout
    assert not (venv / "bin" / "ros2").exists()
