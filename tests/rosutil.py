"""Helpers for tests that run real ROS 2 processes over Fast DDS on localhost.

One deadline helper (``wait_until``) instead of copied wait loops, a ``ROS_DOMAIN_ID`` per use
that no concurrent test run holds (a lock file per id), and ``Process``: a child process
started with the test's ROS environment that is always stopped (SIGINT, then SIGKILL).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def ros_available() -> bool:
    """True when the sourced workspace provides rclpy and tog_msgs (``make test`` does this).

    A failed import is an error, not a reason to skip: it raises ImportError with the cause, so
    a broken ``tog_msgs`` build fails the suite. Only with ``TOG_ALLOW_SKIPS=1`` (a quick local
    run without the workspace, see tests/conftest.py) does it return False instead.
    """
    try:
        import rclpy  # noqa: F401
        import tog_msgs.msg  # noqa: F401
    except ImportError as exc:
        if os.environ.get("TOG_ALLOW_SKIPS") == "1":
            return False
        raise ImportError(f"the ROS tests need rclpy and tog_msgs from the sourced workspace "
                          f"(source scripts/env.sh; make setup rebuilds it): {exc!r}") from exc
    return True


DOMAIN_IDS = range(1, 101)  # 0 is ROS's default (other software); above ~101 Fast DDS ports clash
DOMAIN_LOCK_DIR = Path("/tmp/tog_ros_domain_locks")
_held_domains: dict[int, int] = {}  # domain id -> open lock file descriptor, held until exit
_next_domain = [0]


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..100 that no other process holds, locked by this process until it exits.

    Each id has a lock file under /tmp; ``flock`` on it is released by the kernel when the holder
    dies, so a crashed run frees its ids. Ids go round-robin, so this process reuses one of its
    own ids (an earlier test's, whose processes are stopped) only after it has gone through all.
    """
    DOMAIN_LOCK_DIR.mkdir(mode=0o777, exist_ok=True)
    for offset in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(_next_domain[0] + offset) % len(DOMAIN_IDS)]
        if domain not in _held_domains:
            fd = os.open(DOMAIN_LOCK_DIR / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            _held_domains[domain] = fd
        _next_domain[0] = (DOMAIN_IDS.index(domain) + 1) % len(DOMAIN_IDS)
        return domain
    raise RuntimeError(f"every ROS domain id in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is held by another "
                       f"test run (lock files in {DOMAIN_LOCK_DIR}); wait for them to finish")


def ros_env(domain_id: int, **extra: str) -> dict[str, str]:
    """The current environment with DDS kept on localhost and the given domain."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def wait_until(predicate: Callable[[], bool], timeout_s: float, step: Callable[[], None] | None = None,
               what: str = "condition") -> None:
    """Call ``step`` (e.g. spin_once) until ``predicate()`` holds; AssertionError after the deadline."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        if step is not None:
            step()
        else:
            time.sleep(0.01)


class Process:
    """A child process whose output lines are collected; use as a context manager."""

    def __init__(self, argv: list[str], env: dict[str, str], cwd: Path = REPO):
        self.argv = argv
        self.proc = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for_line(self, text: str, timeout_s: float = 20.0) -> str:
        """Wait until a line containing ``text`` is printed; fail with the output so far."""
        self.wait_until(lambda: any(text in ln for ln in self.lines), timeout_s,
                        what=f"{text!r} from {' '.join(self.argv)}")
        return next(ln for ln in self.lines if text in ln)

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str = "condition") -> None:
        """``wait_until(predicate)`` for something this process should bring about: fails at once if
        the process exits first (instead of waiting out the deadline); either failure shows its output."""
        def holds() -> bool:
            if predicate():
                return True
            if self.proc.poll() is not None:
                self._reader.join(1.0)  # its last lines in, the predicate gets one more look
                if predicate():
                    return True
                raise AssertionError(f"{' '.join(self.argv)} exited ({self.proc.returncode}) while waiting for "
                                     f"{what}:\n{self.output}")
            return False
        try:
            wait_until(holds, timeout_s, what=what)
        except AssertionError as exc:
            if self.proc.poll() is not None:
                raise  # the exit message carries the output already
            raise AssertionError(f"{exc}\noutput so far:\n{self.output}") from None

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Send ``sig``; SIGKILL the process group after ``timeout_s``. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._reader.join(2.0)
        return self.proc.returncode

    def __enter__(self) -> Process:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()
        if exc is not None:  # a failed wait inside the block: show what the process said
            tail = "\n".join(self.lines[-60:])
            exc.add_note(f"--- last output of {' '.join(self.argv)} (exit {self.proc.returncode}):\n{tail}")


def python_process(script: Path, *args: str, env: dict[str, str]) -> Process:
    """Run a Python script of the test suite with this interpreter."""
    return Process([sys.executable, str(script), *args], env=env)
