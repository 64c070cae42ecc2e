"""The suite's own rules, checked on its source (ast): every subprocess call has a timeout, no test
changes os.environ without restoring it (monkeypatch), no test writes to a fixed /tmp path
(tmp_path). The runtime rules (skips fail, no process outlives the run, no MUJOCO_LOG.TXT) are in
conftest.py."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
SUBPROCESS_CALLS = {"subprocess.run", "subprocess.call", "subprocess.check_call", "subprocess.check_output"}
ENV_MUTATORS = {"update", "pop", "setdefault", "clear", "popitem"}
# rosutil.py: the domain-id lock directory, shared between concurrent runs by design; this file:
# the prefix it looks for.
TMP_ALLOWED = {"rosutil.py", "test_suite_hygiene.py"}
# Files whose owner has not fixed them yet: each entry must still break the rule (so a fixed file
# cannot stay listed) and names who fixes it.
KNOWN_UNFIXED: dict[tuple[str, str], str] = {}
"""(file, rule) pairs not fixed yet, with who fixes them (none today)."""


def _violations(path: Path) -> dict[str, list[str]]:
    tree = ast.parse(path.read_text(), str(path))
    found: dict[str, list[str]] = {"timeout": [], "environ": [], "tmp": []}
    for node in ast.walk(tree):
        where = f"{path.name}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Call):
            name = ast.unparse(node.func)
            if name in SUBPROCESS_CALLS and not any(k.arg == "timeout" for k in node.keywords):
                found["timeout"].append(f"{where}: {name} without timeout=")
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


@pytest.mark.parametrize("rule", ["timeout", "environ", "tmp"])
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
                      "out = '/tmp/shared_dir'\n")
    found = _violations(sample)
    assert len(found["timeout"]) == 1 and len(found["environ"]) == 3 and len(found["tmp"]) == 1, found
