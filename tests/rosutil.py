"""Helpers for tests that run real ROS 2 processes over Fast DDS on localhost.

One deadline helper (``wait_until``) instead of copied wait loops, and one for waits on a process
that makes progress (``wait_progressing``: it fails when the progress stops, never on a budget for
the whole job); a ``ROS_DOMAIN_ID`` per use that no concurrent test run holds (a lock file per id);
and ``Process``: a child process started with the test's ROS environment that is always stopped
(SIGINT, then SIGKILL).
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

    A failed import is an error, not a reason to skip: it raises ImportError with the cause, so a
    broken ``tog_msgs`` build fails the suite, whatever the environment says (there is no switch).
    """
    try:
        import rclpy  # noqa: F401
        import tog_msgs.msg  # noqa: F401
    except ImportError as exc:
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


STALL_S = 60.0
"""How long a wait on a working process may see no progress (no new output line, no new episode
step) before it fails: a stuck process fails within a minute, a slow one on a loaded machine is
never cut off. It must exceed the longest quiet stretch of a live run: a grasp run's start-up
(imports, the policy's load, discovery of the graph) before its first episode step."""


def wait_progressing(predicate: Callable[[], bool], progress: Callable[[], object], stall_s: float = STALL_S,
                     what: str = "condition") -> None:
    """Wait until ``predicate()`` holds; AssertionError once ``progress()`` has returned the same
    value for ``stall_s`` seconds. No total budget: a long job that keeps moving is waited for."""
    last, since = progress(), time.monotonic()
    while not predicate():
        now, value = time.monotonic(), progress()
        if value != last:
            last, since = value, now
        elif now - since > stall_s:
            raise AssertionError(f"no progress in {stall_s} s (stuck at {value!r}) waiting for {what}")
        time.sleep(0.01)


class Process:
    """A child process whose output lines are collected; use as a context manager.

    ``lines`` holds stdout and stderr as they come; with ``split_stderr`` the two are also kept
    apart (``stdout``, ``stderr``), for a caller that parses what a program prints on stdout."""

    def __init__(self, argv: list[str], env: dict[str, str], cwd: Path = REPO, split_stderr: bool = False):
        self.argv = argv
        self.proc = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE if split_stderr else subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        self.lines: list[str] = []
        self._by_stream: dict[str, list[str]] = {"stdout": [], "stderr": []}
        self._readers = [threading.Thread(target=self._read, args=(self.proc.stdout, "stdout"), daemon=True)]
        if split_stderr:
            self._readers.append(threading.Thread(target=self._read, args=(self.proc.stderr, "stderr"), daemon=True))
        for reader in self._readers:
            reader.start()

    def _read(self, stream, name: str) -> None:
        for line in stream:
            line = line.rstrip("\n")
            self._by_stream[name].append(line)
            self.lines.append(line)

    def _join_readers(self, timeout_s: float) -> None:
        for reader in self._readers:
            reader.join(timeout_s)

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    @property
    def stdout(self) -> str:
        """What it printed on stdout (everything, unless ``split_stderr``)."""
        return "\n".join(self._by_stream["stdout"])

    @property
    def stderr(self) -> str:
        """What it printed on stderr (with ``split_stderr``; else empty: it is in ``stdout``)."""
        return "\n".join(self._by_stream["stderr"])

    def wait_for_line(self, text: str, timeout_s: float = 20.0) -> str:
        """Wait until a line containing ``text`` is printed; fail with the output so far."""
        self.wait_until(lambda: any(text in ln for ln in self.lines), timeout_s,
                        what=f"{text!r} from {' '.join(self.argv)}")
        return next(ln for ln in self.lines if text in ln)

    def _holds_while_alive(self, predicate: Callable[[], bool], what: str) -> Callable[[], bool]:
        """``predicate`` that raises, naming the output, once this process has exited without it."""
        def holds() -> bool:
            if predicate():
                return True
            if self.proc.poll() is not None:
                self._join_readers(1.0)  # its last lines in, the predicate gets one more look
                if predicate():
                    return True
                raise AssertionError(f"{' '.join(self.argv)} exited ({self.proc.returncode}) while waiting for "
                                     f"{what}:\n{self.output}")
            return False
        return holds

    def _with_output(self, wait: Callable[[], None]) -> None:
        try:
            wait()
        except AssertionError as exc:
            if self.proc.poll() is not None:
                raise  # the exit message carries the output already
            raise AssertionError(f"{exc}\noutput so far:\n{self.output}") from None

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str = "condition") -> None:
        """``wait_until(predicate)`` for something this process should bring about: fails at once if
        the process exits first (instead of waiting out the deadline); either failure shows its output."""
        self._with_output(lambda: wait_until(self._holds_while_alive(predicate, what), timeout_s, what=what))

    def wait_progressing(self, predicate: Callable[[], bool], what: str, progress: Callable[[], object] | None = None,
                         stall_s: float = STALL_S) -> None:
        """``wait_progressing(predicate)``: fails when neither this process's output nor ``progress()``
        (e.g. the episode steps a probe heard) has moved for ``stall_s``, or when it exits first."""
        def moved() -> tuple:
            return len(self.lines), progress() if progress is not None else None
        self._with_output(lambda: wait_progressing(self._holds_while_alive(predicate, what), moved, stall_s, what))

    def wait_exit(self, progress: Callable[[], object] | None = None, stall_s: float = STALL_S) -> int:
        """Wait for the process to end on its own while it makes progress (see ``wait_progressing``);
        returns its exit code, all its output read."""
        def moved() -> tuple:
            return len(self.lines), progress() if progress is not None else None
        self._with_output(lambda: wait_progressing(lambda: self.proc.poll() is not None, moved, stall_s,
                                                   f"{' '.join(self.argv)} to finish"))
        self._join_readers(5.0)
        return self.proc.returncode

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Send ``sig``; SIGKILL the process group after ``timeout_s``. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._join_readers(2.0)
        return self.proc.returncode

    def __enter__(self) -> Process:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()
        if exc is not None:  # a failed wait inside the block: show what the process said
            tail = "\n".join(self.lines[-60:])
            exc.add_note(f"--- last output of {' '.join(self.argv)} (exit {self.proc.returncode}):\n{tail}")


def run_to_end(argv: list[str], env: dict[str, str], progress: Callable[[], object] | None = None,
               stall_s: float = STALL_S) -> subprocess.CompletedProcess:
    """Run ``argv`` to its end, waiting as long as it makes progress (``Process.wait_exit``);
    returns its exit code, stdout and stderr."""
    with Process(argv, env=env, split_stderr=True) as proc:
        proc.wait_exit(progress, stall_s)
    return subprocess.CompletedProcess(argv, proc.proc.returncode, proc.stdout, proc.stderr)


def python_process(script: Path, *args: str, env: dict[str, str]) -> Process:
    """Run a Python script of the test suite with this interpreter."""
    return Process([sys.executable, str(script), *args], env=env)
