"""The suite's own rules, checked on its source (ast): every subprocess call has a timeout, no test
changes os.environ without restoring it (monkeypatch), no test writes to a fixed /tmp path
(tmp_path), every process a test starts is stopped on every path out (a ``with`` or try/finally),
and no sleep stands in for a wait on a message. The runtime rules (skips fail, no process outlives
the run, no MUJOCO_LOG.TXT) are in conftest.py; the last test here checks the leak rule on a run of
its own."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
SUBPROCESS_CALLS = {"subprocess.run", "subprocess.call", "subprocess.check_call", "subprocess.check_output"}
ENV_MUTATORS = {"update", "pop", "setdefault", "clear", "popitem"}
PROCESS_STARTS = {"subprocess.Popen", "Popen", "Process", "python_process", "multiprocessing.Process", "mp.Process"}
"""Calls that start a process the caller must stop (rosutil.Process and python_process among them)."""
NOT_A_WAIT = "not a wait"
"""A ``time.sleep`` on a line whose comment says this, and what the pause is for, is not taken for
a wait on a message (a pause that places a signal or a kill, a sampling interval)."""
# rosutil.py: the domain-id lock directory, shared between concurrent runs by design; this file:
# the prefix it looks for.
TMP_ALLOWED = {"rosutil.py", "test_suite_hygiene.py"}
# Files whose owner has not fixed them yet: each entry must still break the rule (so a fixed file
# cannot stay listed) and names who fixes it.
KNOWN_UNFIXED: dict[tuple[str, str], str] = {}
"""(file, rule) pairs not fixed yet, with who fixes them: files this suite's hygiene owner does not edit."""

RULES = ("timeout", "environ", "tmp", "process", "sleep")


def _parents(tree: ast.AST) -> dict[ast.AST, ast.AST]:
    return {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}


def _stopped_on_every_path(call: ast.Call, parents: dict) -> bool:
    """A process-starting call is: a ``with`` item; assigned (``x = ...``) right before a ``with``
    or a try/finally; returned by a factory; an attribute set in a context manager class; or inside
    the body of a try that has a ``finally``."""
    node, child = parents.get(call), call
    while node is not None:
        if isinstance(node, ast.withitem) or isinstance(node, ast.Return):
            return True
        if isinstance(node, ast.Try) and node.finalbody and child in node.body:
            return True
        if isinstance(node, ast.Assign) and child is node.value:
            block = parents.get(node)
            for field in ("body", "orelse", "finalbody", "handlers"):
                siblings = getattr(block, field, None)
                if isinstance(siblings, list) and node in siblings:
                    after = siblings[siblings.index(node) + 1:]
                    nxt = after[0] if after else None
                    if isinstance(nxt, ast.With) or (isinstance(nxt, ast.Try) and nxt.finalbody):
                        return True
            target = node.targets[0]
            if isinstance(target, ast.Attribute) and ast.unparse(target.value) == "self":
                cls = next((n for n in _ancestors(node, parents) if isinstance(n, ast.ClassDef)), None)
                if cls is not None and any(isinstance(f, ast.FunctionDef) and f.name == "__exit__" for f in cls.body):
                    return True
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.Module)):
            return False
        node, child = parents.get(node), node
    return False


def _ancestors(node: ast.AST, parents: dict):
    while (node := parents.get(node)) is not None:
        yield node


def _sleep_is_a_wait(call: ast.Call, parents: dict, lines: list[str]) -> bool:
    """A ``time.sleep`` waits on time, not on a condition, unless it polls (in a ``while`` loop's
    body, or a ``step`` lambda of a wait helper) or its line says it is not a wait."""
    line = lines[call.lineno - 1]
    if "#" in line and NOT_A_WAIT in line[line.index("#"):]:
        return False
    return not any(isinstance(n, (ast.While, ast.Lambda)) for n in _ancestors(call, parents))


def _violations(path: Path) -> dict[str, list[str]]:
    text = path.read_text()
    tree = ast.parse(text, str(path))
    parents, lines = _parents(tree), text.splitlines()
    found: dict[str, list[str]] = {rule: [] for rule in RULES}
    for node in ast.walk(tree):
        where = f"{path.name}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Call):
            name = ast.unparse(node.func)
            if name in SUBPROCESS_CALLS and not any(k.arg == "timeout" for k in node.keywords):
                found["timeout"].append(f"{where}: {name} without timeout=")
            if name in PROCESS_STARTS and not _stopped_on_every_path(node, parents):
                found["process"].append(f"{where}: {name}(...) outside a with or try/finally")
            if name == "time.sleep" and _sleep_is_a_wait(node, parents, lines):
                found["sleep"].append(f"{where}: time.sleep as a wait (wait_until a condition, or say "
                                      f"'# {NOT_A_WAIT}: ...' and why)")
            if (isinstance(node.func, ast.Attribute) and node.func.attr in ENV_MUTATORS
                    and ast.unparse(node.func.value) == "os.environ"):
                found["environ"].append(f"{where}: {name}() (use monkeypatch.setenv)")
        elif isinstance(node, (ast.Assign, ast.AugAssign, ast.Delete)):
            targets = node.targets if isinstance(node, (ast.Assign, ast.Delete)) else [node.target]
            for target in targets:
                if isinstance(target, ast.Subscript) and ast.unparse(target.value) == "os.environ":
                    found["environ"].append(f"{where}: os.environ[...] changed (use monkeypatch)")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("/tmp/"):
            if path.name not in TMP_ALLOWED:
                found["tmp"].append(f"{where}: {node.value!r} (use tmp_path)")
    return found


SOURCES = sorted(TESTS.glob("*.py"))


@pytest.mark.parametrize("rule", RULES)
def test_the_suite_keeps_its_hygiene_rules(rule):
    broken = []
    stale = []
    for path in SOURCES:
        hits = _violations(path)[rule]
        if (path.name, rule) in KNOWN_UNFIXED:
            if not hits:
                stale.append(f"{path.name}: fixed, remove it from KNOWN_UNFIXED")
        else:
            broken.extend(hits)
    assert not broken and not stale, "\n".join(broken + stale)


def test_the_checker_sees_each_kind_of_violation(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("import os, subprocess\n"
                      "subprocess.run(['true'])\n"
                      "subprocess.run(['true'], timeout=5)\n"
                      "os.environ['X'] = '1'\n"
                      "os.environ.update(Y='2')\n"
                      "del os.environ['X']\n"
                      "out = '/tmp/shared_dir'\n"
                      "import time\n"
                      "from rosutil import Process, wait_until\n"
                      "leaked = Process(['sleep', '9'], env={})\n"
                      "leaked.wait_for_line('x')\n"
                      "kept = Process(['sleep', '9'], env={})\n"
                      "with kept:\n"
                      "    time.sleep(0.2)\n"
                      "with Process(['sleep', '9'], env={}) as p:\n"
                      "    wait_until(lambda: True, 1.0, lambda: time.sleep(0.1))\n"
                      "try:\n"
                      "    inner = subprocess.Popen(['true'])\n"
                      "finally:\n"
                      "    pass\n"
                      "while False:\n"
                      "    time.sleep(0.5)\n"
                      "time.sleep(0.3)  # not a wait: the signal lands mid-episode\n"
                      "def factory():\n"
                      "    return Process(['true'], env={})\n"
                      "def lost():\n"
                      "    bare = subprocess.Popen(['true'])\n"
                      "    return bare\n")
    found = _violations(sample)
    assert len(found["timeout"]) == 1 and len(found["environ"]) == 3 and len(found["tmp"]) == 1, found
    assert [v.split(":")[1] for v in found["process"]] == ["10", "27"], found["process"]
    assert [v.split(":")[1] for v in found["sleep"]] == ["14"], found["sleep"]


@pytest.mark.parametrize("workers", [[], ["-n", "1"]], ids=["in-process", "xdist-worker"])
def test_a_process_left_running_fails_the_run_whatever_its_domain_and_kind(tmp_path, workers):
    """A run of its own (this suite's conftest as a plugin) whose test leaves three processes: one
    daemonized (its parent gone) with an environment of its own, one on a benchmark's ROS domain
    (101-200, which the run never locks), one plain non-ROS child. The run fails, names each, and
    kills them; the same when the test runs in a pytest-xdist worker (as ``make test`` runs it)."""
    import psutil

    pids = tmp_path / "pids"
    (tmp_path / "test_leaks.py").write_text(
        "import os, subprocess, sys\n"
        "import conftest\n"
        "conftest.LEAK_GRACE_S = 1.0\n"
        "def test_leaves_processes():\n"
        "    daemon = subprocess.run(['sh', '-c', 'sleep 300 >/dev/null 2>&1 & echo $!'], env={'PATH': '/usr/bin:/bin'},\n"
        "                            capture_output=True, text=True, timeout=30).stdout.split()[0]\n"
        "    benchmark = subprocess.Popen(['sleep', '301'], env=dict(os.environ, ROS_DOMAIN_ID='150'))\n"
        "    plain = subprocess.Popen(['sleep', '302'])\n"
        f"    open({str(pids)!r}, 'w').write(' '.join([daemon, str(benchmark.pid), str(plain.pid)]))\n")
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest", "-p", "no:cacheprovider", *workers,
                          "--rootdir", str(tmp_path), str(tmp_path / "test_leaks.py")],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path,
                         env={**__import__("os").environ, "PYTHONPATH": str(TESTS)})
    leaked = [int(p) for p in pids.read_text().split()]
    assert run.returncode != 0, run.stdout
    assert "3 process(es) started by this run still running" in run.stdout, run.stdout
    for pid, seconds in zip(leaked, ("300", "301", "302"), strict=True):
        assert f"pid {pid}: sleep {seconds}" in run.stdout, run.stdout
        assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
