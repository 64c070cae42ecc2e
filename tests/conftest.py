"""Test setup shared by the whole suite.

The ROS-free core is importable straight from the source tree; ROS tests need the sourced
workspace (see scripts/env.sh).

A skip is a failure: a test that cannot run here (a broken ``tog_msgs`` build, a missing tool)
must not let the suite pass. The only skips allowed are the ones in ``ALLOWED_SKIPS`` below,
each with its reason, and the run lists them by name at the end. ``TOG_ALLOW_SKIPS=1`` turns
the policy off for a quick local run without the workspace (never set by ``make test``).

After the run, no ``MUJOCO_LOG.TXT`` may have appeared in the checkout: MuJoCo's warnings go
through Python logging (tog_sim.mujoco_log), and a file there means a process bypassed it. And no
process the run started may outlive it: any process still running with one of the run's ROS domain
ids (rosutil.fresh_domain_id) in its environment is named, killed, and fails the run.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
for src in ("tog_sim", "tog_synergy", "tog_policy"):
    path = str(REPO / "ros2_ws" / "src" / src)
    if path not in sys.path:
        sys.path.insert(0, path)
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

# node id ("tests/test_x.py::test_name") -> why skipping it here is right. Keep it short.
ALLOWED_SKIPS: dict[str, str] = {}

SKIPS_ALLOWED_EVERYWHERE = os.environ.get("TOG_ALLOW_SKIPS") == "1"
MUJOCO_LOG = "MUJOCO_LOG.TXT"


def _node_id(nodeid: str) -> str:
    """The node id without parametrization brackets, as written in ALLOWED_SKIPS."""
    return nodeid.split("[", 1)[0]


def _skip_reason(longrepr) -> str:
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2])
    return str(longrepr)


def _fail_skip(report, where: str) -> None:
    reason = _skip_reason(report.longrepr)
    report.outcome = "failed"
    report.longrepr = (f"{where} skipped ({reason}), and a skip fails this suite: fix the cause, or put "
                       f"{_node_id(report.nodeid)!r} in ALLOWED_SKIPS (tests/conftest.py) with the reason")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Turn a skip of a test that is not on the allow-list into a failure (xfail stays xfail)."""
    outcome = yield
    report = outcome.get_result()
    if (report.skipped and not hasattr(report, "wasxfail") and not SKIPS_ALLOWED_EVERYWHERE
            and _node_id(report.nodeid) not in ALLOWED_SKIPS):
        _fail_skip(report, "test")


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """A whole module skipped at import (importorskip, allow_module_level) fails the same way."""
    outcome = yield
    report = outcome.get_result()
    if report.skipped and not SKIPS_ALLOWED_EVERYWHERE and _node_id(report.nodeid) not in ALLOWED_SKIPS:
        _fail_skip(report, "module")


@pytest.fixture()
def rclpy_context(monkeypatch):
    """rclpy initialised in this process on a fresh ROS domain (localhost discovery), shut down after."""
    import rclpy
    from rosutil import fresh_domain_id

    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain_id()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def _mujoco_log_size() -> int:
    log = REPO / MUJOCO_LOG
    return log.stat().st_size if log.exists() else -1


def pytest_sessionstart(session):
    session.config._tog_mujoco_log_size = _mujoco_log_size()
    session.config._tog_started = time.time()


def _processes_on_our_domains(since: float) -> list:
    """Processes (not this one) started since ``since`` whose ROS_DOMAIN_ID is one this run holds."""
    import psutil
    import rosutil

    domains = {str(d) for d in rosutil._held_domains}
    found = []
    if not domains:
        return found
    for proc in psutil.process_iter(["pid", "create_time", "cmdline"]):
        if proc.pid == os.getpid() or proc.info["create_time"] < since - 1.0:
            continue
        try:
            if proc.environ().get("ROS_DOMAIN_ID") in domains:
                found.append(proc)
        except psutil.Error:  # gone meanwhile, or not ours to read
            continue
    return found


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Name the allow-listed skips that happened; fail the run if a MUJOCO_LOG.TXT appeared."""
    skipped = [r for r in terminalreporter.stats.get("skipped", []) if not hasattr(r, "wasxfail")]
    allowed = sorted({_node_id(r.nodeid) for r in skipped if _node_id(r.nodeid) in ALLOWED_SKIPS})
    terminalreporter.write_line(f"tog: {len(allowed)} allow-listed skip(s)"
                                + "".join(f"\n  {n}: {ALLOWED_SKIPS[n]}" for n in allowed))
    if SKIPS_ALLOWED_EVERYWHERE:
        terminalreporter.write_line("tog: TOG_ALLOW_SKIPS=1: skips were not counted as failures")


def pytest_sessionfinish(session, exitstatus):
    """Fail the run on a process it left running, or a MUJOCO_LOG.TXT that appeared (or grew)."""
    started = getattr(session.config, "_tog_started", None)
    leaked = []
    if started is not None and "rosutil" in sys.modules:
        deadline = time.monotonic() + 10.0  # a process told to stop may take a moment to go
        while (leaked := _processes_on_our_domains(started)) and time.monotonic() < deadline:
            time.sleep(0.5)
    if leaked:
        names = "\n".join(f"  pid {p.pid}: {' '.join(p.info['cmdline'] or [])[:160]}" for p in leaked)
        session.config.get_terminal_writer().line(
            f"\ntog: {len(leaked)} process(es) started by this run still running (killed now); a test must "
            f"stop what it starts (rosutil.Process as a context manager):\n{names}", red=True)
        for proc in leaked:
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    if _mujoco_log_size() > getattr(session.config, "_tog_mujoco_log_size", -1):
        session.config.get_terminal_writer().line(
            f"tog: {REPO / MUJOCO_LOG} appeared or grew during the run: a process wrote MuJoCo's warnings to a "
            "file instead of logging them (tog_sim.mujoco_log); the run fails", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
