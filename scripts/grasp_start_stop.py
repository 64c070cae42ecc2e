"""Start and stop ``ros2 run tog_policy grasp`` back to back; count how each run ended.

    python scripts/grasp_start_stop.py --runs 20             # needs a running graph (bringup)
    python scripts/grasp_start_stop.py --runs 20 --bringup   # starts one itself, on a fresh domain

Runs alternate between a run left to finish (one scripted episode, expected exit 0) and a
run stopped with SIGINT (Ctrl-C) after a delay drawn from ``--delay`` (seconds; the default
range covers start-up, imports, DDS discovery and the episode itself; expected exit 130).
An abort (exit 134 / -6, "terminate called without an active exception") or a traceback is
what this is looking for. Prints one line per run and a JSON summary last; exit 1 if any run
ended otherwise than expected.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass

EXPECTED = {"finish": 0, "sigint": 130}
"""Exit code each kind of run must end with."""


@dataclass
class RunOutcome:
    """How one grasp run ended."""

    kind: str
    delay_s: float
    returncode: int
    wall_s: float
    traceback: bool
    aborted: bool
    output_tail: str = ""
    before_our_code: bool = False
    """The SIGINT landed before any code of ours ran: while the interpreter was still initialising
    (``site``: the venv's .pth files), or in the console-script wrapper that setuptools generates
    (``importlib.metadata`` looking up the entry point) before it imports ``tog_policy.nodes.grasp``,
    whose first statement installs the quiet handler. Python prints a traceback there, with no frame
    of ours in it, and no program can handle it. Not a defect of the grasp CLI; a loaded machine
    widens that window past 0.5 s (seen: a Ctrl-C at 0.5 s in the wrapper's importlib, load ~6)."""

    @property
    def ok(self) -> bool:
        return self.returncode == EXPECTED[self.kind] and not self.traceback and not self.aborted


_OUR_FRAME = re.compile(r'File "[^"]*/tog_(?:policy|sim|synergy|bringup)/[^"]*\.py"')


def interrupted_before_our_code(output: str) -> bool:
    """A KeyboardInterrupt traceback none of whose frames is a source file of our packages."""
    return "KeyboardInterrupt" in output and "Traceback" in output and not _OUR_FRAME.search(output)


def run_once(kind: str, env: dict[str, str], delay_s: float = 0.0, timeout_s: float = 120.0) -> RunOutcome:
    """One grasp run: ``finish`` (one scripted episode) or ``sigint`` (SIGINT after ``delay_s``)."""
    if kind not in EXPECTED:
        raise ValueError(f"kind must be one of {', '.join(EXPECTED)}, got {kind!r}")
    argv = ["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--scripted", "--intention-wait", "0",
            "--episodes", "1" if kind == "finish" else "50"]
    start = time.monotonic()
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        if kind == "sigint":
            try:
                proc.wait(delay_s)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
    outcome = RunOutcome(kind, delay_s, proc.returncode, time.monotonic() - start, "Traceback" in output,
                         proc.returncode in (134, -6) or "terminate called" in output,
                         before_our_code=interrupted_before_our_code(output))
    if not outcome.ok:
        outcome.output_tail = output[-3000:]
    return outcome


def run_past_our_start_up(kind: str, env: dict[str, str], delay_s: float, tries: int = 4,
                          step_s: float = 0.5) -> RunOutcome:
    """``run_once``, again ``step_s`` later while the SIGINT landed before any code of ours (see
    ``RunOutcome.before_our_code``), at most ``tries`` times."""
    for attempt in range(tries):
        outcome = run_once(kind, env, delay_s + attempt * step_s)
        if not outcome.before_our_code:
            return outcome
    return outcome


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20, help="number of grasp runs (>= 1)")
    parser.add_argument("--delay", type=float, nargs=2, default=(0.3, 6.0), metavar=("MIN", "MAX"),
                        help="range of the SIGINT delay after start (s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the delays")
    parser.add_argument("--bringup", action="store_true", help="start the graph (fresh ROS_DOMAIN_ID) and stop it after")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    if not 0.0 <= args.delay[0] <= args.delay[1] <= 600.0:  # also refuses nan
        parser.error("--delay needs 0 <= MIN <= MAX <= 600")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    bringup = None
    if args.bringup:
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(101, 200))
        bringup = subprocess.Popen(["ros2", "run", "tog_bringup", "bringup"], env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, start_new_session=True)
    rng = random.Random(args.seed)
    outcomes = []
    try:
        for k in range(args.runs):
            kind = "finish" if k % 2 == 0 else "sigint"
            delay = rng.uniform(*args.delay) if kind == "sigint" else 0.0
            outcome = run_past_our_start_up(kind, env, delay)
            outcomes.append(outcome)
            print(f"run {k + 1}: {kind} delay {delay:.2f} s -> exit {outcome.returncode} in {outcome.wall_s:.1f} s"
                  + ("" if outcome.ok else "  UNEXPECTED"), flush=True)
    finally:
        if bringup is not None:
            bringup.send_signal(signal.SIGINT)
            bringup.wait(20)
    summary = {
        "runs": len(outcomes),
        "exit_codes": {kind: sorted({o.returncode for o in outcomes if o.kind == kind}) for kind in EXPECTED},
        "aborts": sum(o.aborted for o in outcomes),
        "tracebacks": sum(o.traceback for o in outcomes),
        "unexpected": [asdict(o) for o in outcomes if not o.ok],
    }
    print(json.dumps(summary), flush=True)
    return 0 if not summary["unexpected"] else 1


if __name__ == "__main__":
    sys.exit(main())
