"""The graph as an HRI stack runs it, measured: Grasp goals on the poses ``ros2 run tog_sim perceive``
reports, success per object x intent cell.

    python scripts/hri_episodes.py                      # 60 trials (10 per cell), evaluation seed 1000
    python scripts/hri_episodes.py --trials 12 --seed 0 # a quick look, on a design seed
    python scripts/hri_episodes.py --checkpoint DIR     # another policy than the shipped one
    python scripts/hri_episodes.py --poses sim          # the baseline: no perceive, the sim's true poses

On a ROS domain of its own it starts the graph of ``examples/hri_pick_and_handover.py`` (bringup;
perceive; grasp serving the Grasp action, bound to perceive, its ``/objects`` remapped to
perceive's) and sends the goals through ``tog_policy.client.GraspClient``, one at a time. Trial i
grasps cell i mod 6 (objects outer, intents inner, as ``make eval`` spreads its trials) on sim seed
``training.seeds.evaluation_seeds(SEED)[i]``, the seed ``make eval`` gives trial i; perceive draws
its camera errors from the first of them. Prints one line per trial, one per cell and the
overall success and task success (success with the grasp point nearer the intent's target) with
Wilson 95% intervals, then the same as JSON last. Exit code 0 when every trial ran, whatever its
outcome; 1 when the graph did not come up or a goal got no result.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tog_sim.constants import INTENTS  # noqa: E402
from tog_sim.objects import OBJECT_NAMES  # noqa: E402
from training.evaluate import wilson_interval  # noqa: E402
from training.seeds import REPORTING_SEED, evaluation_seeds  # noqa: E402

CELLS = [(object_name, intent) for object_name in OBJECT_NAMES for intent in INTENTS]
START_UP_S = 180.0
"""Longest wait for a node's start-up line (a loaded 2-CPU host takes tens of seconds)."""


def graph_commands(first_seed: int, checkpoint: Path | None, poses: str) -> dict[str, tuple[list[str], str]]:
    """Each process of the graph in start order: its argv and the line it prints once it is up.
    ``poses``: ``perceive`` (the HRI graph) or ``sim`` (no perception: the policy on the sim's true poses)."""
    policy = ["--checkpoint", str(checkpoint)] if checkpoint is not None else []
    if poses == "perceive":
        policy += ["--object-source", "perceive", "--ros-args", "-r", "/objects:=/perception/objects"]
    commands = {
        "bringup": (["ros2", "run", "tog_bringup", "bringup"], "bringup: started"),
        "perceive": (["ros2", "run", "tog_sim", "perceive", "--ros-args", "-p", f"seed:={first_seed}"],
                     "-> /perception/objects"),
        "grasp": (["ros2", "run", "tog_policy", "grasp", "--serve", "--intention", "use", "--seed", str(first_seed),
                   "--intention-wait", "0", *policy], "serving the Grasp action"),
    }
    if poses == "sim":
        del commands["perceive"]
    return commands


class Graph:
    """The graph's processes, each logging to a file of ``log_dir``; stopped (SIGINT, then SIGKILL) on exit."""

    def __init__(self, env: dict[str, str], log_dir: Path):
        self.env, self.log_dir = env, log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str], ready_line: str) -> None:
        """Start ``argv`` and wait until its log holds ``ready_line``; RuntimeError if it exits or takes too long."""
        log = self.log_dir / f"{name}.log"
        with open(log, "w") as out:
            self.procs[name] = subprocess.Popen(argv, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + START_UP_S
        while ready_line not in log.read_text():
            if self.procs[name].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{name} did not come up ({' '.join(argv)}); its log {log}:\n"
                                   f"{log.read_text()[-3000:]}")
            time.sleep(0.1)

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc) -> None:
        for proc in reversed(list(self.procs.values())):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def rate(successes: int, trials: int) -> dict:
    """A success count with its rate and Wilson 95% interval."""
    return {"trials": trials, "successes": successes, "rate": successes / trials if trials else None,
            "wilson_95": wilson_interval(successes, trials)}


def shown(figure: dict) -> str:
    if not figure["trials"]:
        return "no trials"
    low, high = figure["wilson_95"]
    return (f"{figure['successes']}/{figure['trials']} = {100 * figure['rate']:.1f}% "
            f"[{100 * low:.1f}, {100 * high:.1f}]")


def run_trials(seeds: list[int]) -> list[dict]:
    """Trial i: cell i mod 6, on sim seed ``seeds[i]`` (the server's seeds count up from the first)."""
    from tog_policy.client import GraspClient

    trials = []
    with GraspClient(server_timeout_s=60.0) as robot:
        for i, seed in enumerate(seeds):
            object_name, intent = CELLS[i % len(CELLS)]
            result = robot.grasp(object_name, intent)
            task = result.success and result.distance_to_intent_target_m < result.distance_to_other_target_m
            trials.append({"object": object_name, "intent": intent, "seed": seed, "success": bool(result.success),
                           "task_success": bool(task), "lift_height_m": result.lift_height_m,
                           "distance_to_intent_target_m": result.distance_to_intent_target_m,
                           "distance_to_other_target_m": result.distance_to_other_target_m, "message": result.message})
            print(f"trial {i}: {object_name} to {intent} (seed {seed}): {'success' if result.success else 'failed'}; "
                  f"lift {result.lift_height_m:.3f} m, grasp point {result.distance_to_intent_target_m:.3f} m from "
                  f"the {intent} target; {result.message}", flush=True)
    return trials


def report(trials: list[dict]) -> dict:
    """Success and task success per cell and over all trials."""
    cells = {}
    for object_name, intent in CELLS:
        mine = [t for t in trials if (t["object"], t["intent"]) == (object_name, intent)]
        cells[f"{object_name}/{intent}"] = {"success": rate(sum(t["success"] for t in mine), len(mine)),
                                            "task_success": rate(sum(t["task_success"] for t in mine), len(mine))}
    return {"success": rate(sum(t["success"] for t in trials), len(trials)),
            "task_success": rate(sum(t["task_success"] for t in trials), len(trials)), "cells": cells}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=60, help="Grasp goals, spread evenly over the 6 cells (default 60)")
    parser.add_argument("--seed", type=int, default=REPORTING_SEED,
                        help=f"evaluation run seed (default {REPORTING_SEED}, the reporting seed; design: below it)")
    parser.add_argument("--checkpoint", type=Path, default=None, help="policy checkpoint (default: the shipped one)")
    parser.add_argument("--poses", choices=("perceive", "sim"), default="perceive",
                        help="the policy's object poses: perceive's estimates (default), or the sim's true poses "
                             "(no perceive: the baseline)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: a random one in 101..200)")
    args = parser.parse_args(argv)
    if not 1 <= args.trials <= 6000:
        parser.error("--trials must be in [1, 6000]")
    seeds = [int(s) for s in evaluation_seeds(args.seed, args.trials)]  # ValueError names a bad seed
    domain = str(args.domain_id if args.domain_id is not None else random.SystemRandom().randint(101, 200))
    os.environ.update(ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")  # this process's GraspClient
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    started = time.monotonic()
    log_dir = Path(tempfile.mkdtemp(prefix="tog_hri_episodes_"))
    try:
        with Graph(env, log_dir) as graph:
            for name, (command, ready_line) in graph_commands(seeds[0], args.checkpoint, args.poses).items():
                graph.start(name, command, ready_line)
            trials = run_trials(seeds)
    except (RuntimeError, TimeoutError) as exc:
        print(f"hri_episodes: {exc} (logs in {log_dir})", file=sys.stderr)
        return 1
    shutil.rmtree(log_dir)  # kept only when something failed
    figures = report(trials)
    for cell, figure in figures["cells"].items():
        print(f"{cell}: success {shown(figure['success'])}; task success {shown(figure['task_success'])}")
    print(f"overall: success {shown(figures['success'])}; task success {shown(figures['task_success'])}")
    print(json.dumps({"poses": args.poses, "seed": args.seed,
                      "checkpoint": str(args.checkpoint) if args.checkpoint else "shipped",
                      "wall_s": round(time.monotonic() - started, 1), **figures, "per_trial": trials}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
