"""Soak: N lockstep episodes with recording on one graph; does any node's memory grow?

    python benchmarks/bench_soak.py                      # 1000 episodes (make soak)
    python benchmarks/bench_soak.py --episodes 60 --warmup 10

Starts the graph (``ros2 run tog_bringup bringup``, fresh ROS_DOMAIN_ID) and one ``grasp``
run of ``--episodes`` scripted episodes with ``--record`` (bags in a temporary directory,
each deleted once the next episode has started, so the disk does not fill) and ``--results``.
Each node's resident set size (VmRSS from /proc) is read once ``--warmup`` episodes have
ended and again at the end. Prints JSON last: episodes, success rate, episodes per minute and,
per node, RSS after the warm-up, at the end, and the growth in percent.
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


def rss_kib(pid: int) -> int:
    """Resident set size of a process (KiB), 0 if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def node_pids(bringup_log: Path) -> dict[str, int]:
    """name -> pid of the graph's nodes, from bringup's "started ..." and "restarted ..." lines."""
    pids = {}
    for line in bringup_log.read_text().splitlines():
        for part in line.replace("bringup: started ", "").split(", "):
            if " (pid " in part:
                name, pid = part.split(" (pid ")
                pids[name.replace("bringup: restarted ", "").strip()] = int(pid.rstrip(")"))
    return pids


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes in the run (> --warmup)")
    parser.add_argument("--warmup", type=int, default=50, help="episodes before the first RSS reading")
    args = parser.parse_args(argv)
    if not 1 <= args.warmup < args.episodes:
        parser.error("need 1 <= --warmup < --episodes")
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randint(101, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    work = Path(tempfile.mkdtemp(prefix="tog_soak_"))
    bringup_log = work / "bringup.log"
    with open(bringup_log, "w") as log:
        bringup = subprocess.Popen(["ros2", "run", "tog_bringup", "bringup"], env=env, stdout=log,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    results, bags = work / "results.jsonl", work / "bags"
    try:
        grasp = subprocess.Popen(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--scripted",
                                  "--episodes", str(args.episodes), "--record", str(bags), "--results", str(results),
                                  "--intention-wait", "0"],
                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        start = time.monotonic()
        warm: dict[str, int] = {}
        final: dict[str, int] = {}
        while grasp.poll() is None:
            time.sleep(0.5)
            done = len(results.read_text().splitlines()) if results.is_file() else 0
            finished = sorted(p for p in bags.iterdir() if p.is_dir()) if bags.is_dir() else []
            for old in finished[:-1]:  # every bag but the one being written
                shutil.rmtree(old, ignore_errors=True)
            if not warm and done >= args.warmup:
                warm = {name: rss_kib(pid) for name, pid in {**node_pids(bringup_log), "grasp": grasp.pid}.items()}
                warm_at, warm_done = time.monotonic(), done
            if warm:  # the last reading of each process while it still ran
                now = {name: rss_kib(pid) for name, pid in {**node_pids(bringup_log), "grasp": grasp.pid}.items()}
                final = {**final, **{name: kib for name, kib in now.items() if kib}}
                final_done = done
        wall_min = (time.monotonic() - start) / 60.0
        lines = [json.loads(ln) for ln in results.read_text().splitlines()] if results.is_file() else []
        episodes = [r for r in lines if "episode_id" in r]
        report = {
            "episodes": len(episodes),
            "success_rate": sum(r["success"] for r in episodes) / len(episodes) if episodes else 0.0,
            "episodes_per_minute": len(episodes) / wall_min if wall_min else 0.0,
            "rss_kib_after_warmup": warm,
            "rss_kib_at_end": final,
            "rss_growth_percent": ({n: 100.0 * (final[n] - warm[n]) / warm[n] for n in warm if warm[n] and final.get(n)}
                                   if warm else {}),
            "episodes_between_readings": (final_done - warm_done) if warm else 0,
            "minutes_between_readings": ((time.monotonic() - warm_at) / 60.0) if warm else 0.0,
            "grasp_exit_code": grasp.returncode,
        }
    finally:
        bringup.send_signal(signal.SIGINT)
        try:
            bringup.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(bringup.pid, signal.SIGKILL)
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
