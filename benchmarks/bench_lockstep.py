"""``make bench-lockstep``: lockstep episodes of the shipped policy through the graph, per hop.

    python benchmarks/bench_lockstep.py                         # 20 episodes per mode (make bench-lockstep)
    python benchmarks/bench_lockstep.py --episodes 2 --warmup 1 # a quick look
    python benchmarks/bench_lockstep.py --executors single,events,multi   # executors compared in one run
    python benchmarks/bench_lockstep.py --variants "=;-p use_sim_time:=false"  # bringup arguments compared

For each mode (``processes``: sim, osc, decoder one process each; ``composed``: the three in
one process, ``bringup --composed``, on its intra-process bus; ``one_process``: the three and the
policy in the grasp process, ``grasp --composed``, no bringup), each executor named and each
variant (extra bringup arguments; ``one_process`` has no bringup), starts the graph (lockstep,
fresh ROS_DOMAIN_ID) and one ``grasp`` run of ``--warmup`` + ``--episodes`` episodes of the
shipped policy (no recording; the policy on ``--grasp-executor``, default the grasp CLI's own),
and measures the ``--episodes`` after the warm-up:

- ``control_steps_per_s``: control steps per wall second (the sim's ``/sim/stats`` steps);
- ``real_time_factor``: simulated seconds per wall second (steps x control period / wall);
- ``hop_ms_median``: per hop, from the DDS source timestamps (the publisher's clock at publish)
  of every message of a step, read by raw subscriptions of this process: ``sim_publish``
  (/clock to /episode_status of one state), ``policy`` (/episode_status to /arm/twist_cmd:
  the policy's receipt, observation, network and publish), ``osc`` (/arm/twist_cmd to
  /arm/effort_cmd), ``decoder`` (/hand/synergy_cmd to /hand/joint_targets), ``sim_step``
  (the later of the two commands to the next state's /clock: receipt, physics, publish),
  ``step`` (/clock to the next /clock);
- ``cpu_ms_per_step``: CPU time (user + system) of each process per control step.

The hop probe is one more reader on six topics: each publish to it costs the publisher a
shared-memory send and a wake-up of this process, and takes those topics off the composed
nodes' intra-process bus. It slows what it measures (one run of 20 episodes, quiet:
processes 300.7 control steps/s without it, 236.4 with it; composed 365.5 and 235.8), so each
mode with a bringup runs twice: first without the probe, for every figure above but the hops,
then with it, for ``hop_ms_median`` alone; that run's own rate is kept as ``hop_run``
(``control_steps_per_s``, ``real_time_factor``), to show what the probe costs. ``--no-hops``
skips the probed run (hops null); ``one_process`` never has one (with a reader in another
process every hop would go through DDS again, so its hops are null).

Prints one line per run, then as its last line one JSON object ``{"processes": {...},
"composed": {...}, "one_process": {...}, "ratios": {...}}`` for the first executor named (the
default's) and the first variant (``ratios``: each later mode's control steps/s over each earlier
one's, e.g. ``one_process_over_composed``, from this one run), with ``by_executor`` (first
variant) and ``by_variant`` (first executor) added when several were compared.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_graph import StatsClient  # noqa: E402  (the sim's /sim/stats, with retries)
from bench_soak import node_pids  # noqa: E402  (name -> pid from bringup's output)

HOP_TOPICS = ("/clock", "/episode_status", "/arm/twist_cmd", "/arm/effort_cmd", "/hand/synergy_cmd",
              "/hand/joint_targets")
"""Topics whose messages start with a stamp (a header or builtin_interfaces/Time) and mark a hop."""
HOPS = ("sim_publish", "policy", "osc", "decoder", "sim_step", "step")


def _stamp_ns(raw: bytes) -> int:
    """The stamp at the start of a CDR message (4-byte encapsulation, int32 sec, uint32 nanosec)."""
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    return sec * 1_000_000_000 + nanosec


class HopProbe:
    """Raw subscriptions noting each message's DDS source timestamp by topic and stamp (first copy only)."""

    def __init__(self):
        import rclpy
        from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

        from tog_ros.executors import SpinThread, make_executor
        from tog_sim.topics import TOPIC_TYPES

        self.node = rclpy.create_node(f"bench_lockstep_{os.getpid()}")
        self.sent: dict[str, dict[int, int]] = {t: {} for t in HOP_TOPICS}
        self.recording = False
        qos = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)
        for topic in HOP_TOPICS:
            self.node.create_subscription(_message_class(TOPIC_TYPES[topic]), topic, self._noter(topic), qos,
                                          raw=True)
        self.spinner = SpinThread(make_executor("single"), "bench_lockstep_probe")
        self.spinner.executor.add_node(self.node)

    def _noter(self, topic: str):
        sent = self.sent[topic]

        def note(raw: bytes, info) -> None:
            if self.recording:
                sent.setdefault(_stamp_ns(raw), info["source_timestamp"])

        return note

    def close(self) -> None:
        self.spinner.stop()
        self.node.destroy_node()

    def hops_ms(self, period_ns: int) -> dict[str, list[float]]:
        """Per hop, the durations (ms) of every recorded step that has both of its ends."""
        s = self.sent
        out: dict[str, list[float]] = {h: [] for h in HOPS}

        def add(hop: str, start: int | None, end: int | None) -> None:
            if start is not None and end is not None and end >= start:
                out[hop].append((end - start) * 1e-6)

        for stamp, clock_at in s["/clock"].items():
            status_at = s["/episode_status"].get(stamp)
            twist_at, effort_at = s["/arm/twist_cmd"].get(stamp), s["/arm/effort_cmd"].get(stamp)
            latent_at, targets_at = s["/hand/synergy_cmd"].get(stamp), s["/hand/joint_targets"].get(stamp)
            next_clock = s["/clock"].get(stamp + period_ns)
            add("sim_publish", clock_at, status_at)
            add("policy", status_at, twist_at)
            add("osc", twist_at, effort_at)
            add("decoder", latent_at, targets_at)
            if effort_at is not None and targets_at is not None:
                add("sim_step", max(effort_at, targets_at), next_clock)
            add("step", clock_at, next_clock)
        return out


def _message_class(type_name: str):
    import importlib

    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (0 if it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _results(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    return [r for r in (json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()) if "episode_id" in r]


MODES = ("processes", "composed", "one_process")
"""processes: sim, osc, decoder one process each, the policy a fourth; composed: the three in one
process (bringup --composed), the policy its own; one_process: all four in the grasp process
(grasp --composed, no bringup)."""


TAIL_EPISODES = 1000
"""Episodes the grasp run has beyond the measured ones: on a loaded machine two one-process
episodes (about a second) could end before this process had read the last /sim/stats."""


def measure(mode: str, executor: str, episodes: int, warmup: int, timeout_s: float,
            domain_id: int | None = None, grasp_executor: str | None = None,
            bringup_args: tuple[str, ...] = (), hops: bool = True) -> dict:
    """One graph, one grasp run; figures of the episodes after the warm-up."""
    import rclpy

    from tog_sim.env_config import EnvConfig

    domain = str(domain_id if domain_id is not None else random.SystemRandom().randint(101, 200))
    env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    os.environ.update(ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    period_ns = round(1e9 / EnvConfig().control_hz)
    work = Path(tempfile.mkdtemp(prefix="tog_bench_lockstep_"))
    log_path, results = work / "bringup.log", work / "results.jsonl"
    cmd = (["ros2", "run", "tog_bringup", "bringup", "--executor", executor] + (["--composed"] if mode == "composed" else [])
           + list(bringup_args))
    rclpy.init()
    probe = grasp = bringup = stats = None
    if mode != "one_process":
        with open(log_path, "w") as log:
            bringup = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        probe = HopProbe() if hops else None
        stats = StatsClient()
        if bringup is not None:
            stats()  # the graph is up
        grasp = subprocess.Popen(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                                  # more episodes than measured: the process (in one_process mode, the
                                  # sim) is still up for the last /sim/stats; stopped (SIGINT) after it
                                  "--episodes", str(warmup + episodes + TAIL_EPISODES), "--results", str(results),
                                  "--intention-wait", "0"]
                                 + (["--executor", grasp_executor or executor] if grasp_executor or mode == "one_process"
                                    else [])
                                 + (["--composed"] if mode == "one_process" else [])
                                 # the one bringup argument one_process has too: its own bus off
                                 + (["--no-intra-process"] if mode == "one_process" and "--no-intra-process" in bringup_args
                                    else []),
                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + timeout_s
        while len(_results(results)) < warmup and grasp.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        pids = {**(node_pids(log_path) if bringup is not None else {}), "grasp": grasp.pid}
        if mode == "composed":
            pids["composed"] = bringup.pid  # ros2 run execs: bringup is the composed process
        first, t0, cpu0 = stats(), time.monotonic(), {n: cpu_s(p) for n, p in pids.items()}
        if probe is not None:
            probe.recording = True
        while len(_results(results)) < warmup + episodes and grasp.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        last, t1, cpu1 = stats(), time.monotonic(), {n: cpu_s(p) for n, p in pids.items()}
        if probe is not None:
            probe.recording = False
        if len(_results(results)) < warmup + episodes:
            raise RuntimeError(f"only {len(_results(results))} of {warmup + episodes} episodes ended within "
                               f"{timeout_s} s (grasp exit code {grasp.poll()}); bringup log: {log_path}")
        hop_ms = probe.hops_ms(period_ns) if probe is not None else {h: [] for h in HOPS}
    finally:
        if probe is not None:
            probe.close()
        if stats is not None:
            stats.close()
        for proc in (grasp, bringup):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in (grasp, bringup):
            if proc is not None:
                try:
                    proc.wait(20)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
        rclpy.try_shutdown()
    wall = t1 - t0
    steps = last["steps"] - first["steps"]
    measured = _results(results)[warmup:warmup + episodes]
    shutil.rmtree(work, ignore_errors=True)  # kept only when the run failed (the error names its log)
    return {
        "executor": executor, "grasp_executor": grasp_executor or "default", "bringup_args": list(bringup_args),
        "episodes": len(measured),
        "success_rate": sum(r["success"] for r in measured) / max(len(measured), 1),
        "wall_s": round(wall, 3), "control_steps": steps,
        "control_steps_per_s": steps / wall, "real_time_factor": steps * period_ns * 1e-9 / wall,
        "hop_ms_median": {h: statistics.median(v) if v else None for h, v in hop_ms.items()},
        "hop_samples": {h: len(v) for h, v in hop_ms.items()},
        "command_latency_ms_median": last["latency_ms_median"],
        "cpu_ms_per_step": {n: 1e3 * (cpu1[n] - cpu0[n]) / max(steps, 1) for n in cpu0 if n in cpu1},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="measured episodes per run (>= 1)")
    parser.add_argument("--warmup", type=int, default=1, help="episodes before the measurement (>= 1)")
    parser.add_argument("--executors", default=None,
                        help="comma-separated executors to compare (events, single, multi); default: the default one")
    parser.add_argument("--grasp-executor", default=None, choices=("events", "single", "multi"),
                        help="the policy's executor (grasp --executor); default: the grasp CLI's own default")
    parser.add_argument("--variants", default="",
                        help="';'-separated sets of extra bringup arguments to compare (an empty set: none), "
                             "e.g. \"=;-p use_sim_time:=false\" (a leading '=' marks the empty set)")
    parser.add_argument("--no-hops", action="store_true",
                        help="no probed run for the hops (half the time; hop medians are then null)")
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated: {', '.join(MODES)}")
    parser.add_argument("--timeout", type=float, default=1800.0, help="wall-clock limit per run (s)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: a random one in 101..200)")
    args = parser.parse_args(argv)
    from tog_ros.executors import DEFAULT_EXECUTOR, EXECUTORS

    executors = args.executors.split(",") if args.executors else [DEFAULT_EXECUTOR]
    modes = args.modes.split(",")
    if args.episodes < 1 or args.warmup < 1:
        parser.error("--episodes and --warmup must be >= 1")
    if bad := [e for e in executors if e not in EXECUTORS]:
        parser.error(f"unknown executors {bad}; valid: {', '.join(EXECUTORS)}")
    if bad := [m for m in modes if m not in MODES]:
        parser.error(f"unknown modes {bad}; valid: {', '.join(MODES)}")
    variants = [tuple(v.lstrip("=").split()) for v in args.variants.split(";")] if args.variants else [()]
    runs: dict[tuple, dict[str, dict]] = {}
    for variant in variants:
        for executor in executors:
            for mode in modes:
                r = measure(mode, executor, args.episodes, args.warmup, args.timeout, args.domain_id,
                            args.grasp_executor, variant, hops=False)
                if not args.no_hops and mode != "one_process":  # the hops from a probed run of their own
                    probed = measure(mode, executor, args.episodes, args.warmup, args.timeout, args.domain_id,
                                     args.grasp_executor, variant, hops=True)
                    r["hop_ms_median"], r["hop_samples"] = probed["hop_ms_median"], probed["hop_samples"]
                    r["hop_run"] = {k: probed[k] for k in ("episodes", "control_steps_per_s", "real_time_factor")}
                runs.setdefault((executor, variant), {})[mode] = r
                hops = ", ".join(f"{h} {v:.2f}" for h, v in r["hop_ms_median"].items() if v is not None)
                cpu = ", ".join(f"{n} {v:.2f}" for n, v in r["cpu_ms_per_step"].items())
                probed = (f" (probed run: {r['hop_run']['control_steps_per_s']:.1f} steps/s)" if "hop_run" in r
                          else "")
                print(f"{mode} ({executor}{', ' + ' '.join(variant) if variant else ''}): "
                      f"{r['control_steps_per_s']:.1f} steps/s, {r['real_time_factor']:.2f}x real time, success "
                      f"{r['success_rate']:.2f}; CPU ms per step: {cpu}; hop medians (ms): {hops}{probed}", flush=True)
    out: dict = dict(runs[(executors[0], variants[0])])
    # ratios of the modes measured in this run (the host's speed moves all of them together)
    rate = {m: r["control_steps_per_s"] for m, r in out.items()}
    out["ratios"] = {f"{a}_over_{b}": rate[a] / rate[b] for a in MODES for b in MODES
                     if MODES.index(a) > MODES.index(b) and a in rate and b in rate}
    if len(executors) > 1:
        out["by_executor"] = {e: runs[(e, variants[0])] for e in executors}
    if len(variants) > 1:
        out["by_variant"] = {" ".join(v): runs[(executors[0], v)] for v in variants}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
