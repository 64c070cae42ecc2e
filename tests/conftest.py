"""Test setup shared by the whole suite.

The ROS-free core is importable straight from the source tree; ROS tests need the sourced
workspace (see scripts/env.sh).

A skip is a failure: a test that cannot run here (a broken ``tog_msgs`` build, a missing tool)
must not let the suite pass. The only skips allowed are the ones in ``ALLOWED_SKIPS`` below,
each with its reason, and the run lists them by name at the end. No environment variable turns
this off.

After the run, no ``MUJOCO_LOG.TXT`` may have appeared in the checkout: MuJoCo's warnings go
through Python logging (tog_sim.mujoco_log), and a file there means a process bypassed it. And no
process the run started may outlive it, whatever its ROS domain and whether it uses ROS at all:
the run puts a token of its own in the environment it hands down (``TOG_TEST_RUN``), and makes
itself the subreaper of its descendants (``PR_SET_CHILD_SUBREAPER``), so that a process that
daemonized away from its parent, even with an environment of its own, is still its descendant.
Any process still running that carries the token, descends from the run, or runs on one of the
run's locked ROS domains (rosutil.fresh_domain_id) is named, killed, and fails the run.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
import uuid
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

MUJOCO_LOG = "MUJOCO_LOG.TXT"
RUN_TOKEN_VAR = "TOG_TEST_RUN"
LEAK_GRACE_S = 10.0
"""How long a process the run told to stop may take to go before it counts as left running."""
_PR_SET_CHILD_SUBREAPER = 36  # linux/prctl.h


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
    if report.skipped and not hasattr(report, "wasxfail") and _node_id(report.nodeid) not in ALLOWED_SKIPS:
        _fail_skip(report, "test")


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """A whole module skipped at import (importorskip, allow_module_level) fails the same way."""
    outcome = yield
    report = outcome.get_result()
    if report.skipped and _node_id(report.nodeid) not in ALLOWED_SKIPS:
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
    token = uuid.uuid4().hex
    environ = pytest.MonkeyPatch()  # undone at the session's end
    environ.setenv(RUN_TOKEN_VAR, token)
    session.config._tog_token, session.config._tog_environ = token, environ
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)


def _left_running(token: str, since: float) -> list:
    """Processes (not this one) that this run started and that still run: they carry its token in
    their environment, descend from it, or run on a ROS domain it holds (started since ``since``)."""
    import psutil

    held = set()
    if "rosutil" in sys.modules:
        held = {str(d) for d in sys.modules["rosutil"]._held_domains}
    me = psutil.Process()
    found = {p.pid: p for p in me.children(recursive=True)}
    for proc in psutil.process_iter(["pid", "create_time"]):
        if proc.pid == me.pid or proc.pid in found or proc.info["create_time"] < since - 1.0:
            continue
        try:
            env = proc.environ()
        except psutil.Error:  # gone meanwhile, or not ours to read
            continue
        if env.get(RUN_TOKEN_VAR) == token or env.get("ROS_DOMAIN_ID") in held:
            found[proc.pid] = proc
    alive = []
    for proc in found.values():
        try:
            if proc.status() != psutil.STATUS_ZOMBIE:
                alive.append(proc)
        except psutil.Error:
            continue
    return alive


def _describe(proc) -> str:
    import psutil

    try:
        return f"pid {proc.pid}: {' '.join(proc.cmdline())[:160]}"
    except psutil.Error:
        return f"pid {proc.pid}: (gone)"


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Name the allow-listed skips that happened."""
    skipped = [r for r in terminalreporter.stats.get("skipped", []) if not hasattr(r, "wasxfail")]
    allowed = sorted({_node_id(r.nodeid) for r in skipped if _node_id(r.nodeid) in ALLOWED_SKIPS})
    terminalreporter.write_line(f"tog: {len(allowed)} allow-listed skip(s)"
                                + "".join(f"\n  {n}: {ALLOWED_SKIPS[n]}" for n in allowed))


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """pytest-xdist: a worker has finished; keep what it left running (it killed them) for the report."""
    node.config._tog_worker_leaks = getattr(node.config, "_tog_worker_leaks", []) + list(
        getattr(node, "workeroutput", {}).get("tog_leaked", []))


@pytest.hookimpl(trylast=True)  # after pytest-xdist has shut its workers down
def pytest_sessionfinish(session, exitstatus):
    """Fail the run on a process it left running, or a MUJOCO_LOG.TXT that appeared (or grew).

    Under pytest-xdist each worker checks the processes its own tests started (its token, its
    descendants, its ROS domains), kills them and hands their names to the controller, which
    reports them with its own and fails the run."""
    config = session.config
    started, token = getattr(config, "_tog_started", None), getattr(config, "_tog_token", None)
    leaked = []
    if started is not None and token is not None:
        deadline = time.monotonic() + LEAK_GRACE_S  # a process told to stop may take a moment to go
        while (leaked := _left_running(token, started)) and time.monotonic() < deadline:
            time.sleep(0.5)
        config._tog_environ.undo()
    names = [_describe(p) for p in leaked]
    for proc in leaked:
        try:
            os.kill(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if hasattr(config, "workeroutput"):  # an xdist worker: the controller reports and fails the run
        config.workeroutput["tog_leaked"] = names
        return
    names += getattr(config, "_tog_worker_leaks", [])
    if names:
        listed = "\n".join(f"  {n}" for n in names)
        config.get_terminal_writer().line(
            f"\ntog: {len(names)} process(es) started by this run still running (killed now); a test must "
            f"stop what it starts (rosutil.Process as a context manager):\n{listed}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    if _mujoco_log_size() > getattr(session.config, "_tog_mujoco_log_size", -1):
        session.config.get_terminal_writer().line(
            f"tog: {REPO / MUJOCO_LOG} appeared or grew during the run: a process wrote MuJoCo's warnings to a "
            "file instead of logging them (tog_sim.mujoco_log); the run fails", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
