"""The message-passing floor of a lockstep step: the graph's topics and messages with no work behind them.

    python benchmarks/bench_floor.py [--steps 1500] [--modes processes,composed,one_process]
                                     [--executor events] [--no-intra-process] [--period-ms 40]

Four stand-in nodes exchange, per control step, exactly what the graph's nodes exchange in
lockstep (same topics, message types, names, array sizes and QoS; ``use_sim_time`` nodes on the
sim's /clock), and compute nothing:

- ``sim``: publishes /clock, /joint_states (23 joints), /objects (3 poses and twists) and
  /episode_status, then waits for /arm/effort_cmd and /hand/joint_targets of that stamp, then
  publishes the next stamp's state (with ``--period-ms``, not before a period has passed since
  the last one: the realtime graph's rhythm, every process idle between the steps);
- ``policy``: on /joint_states, /objects and /episode_status of one stamp, publishes
  /arm/twist_cmd and /hand/synergy_cmd (latent of 2) with it;
- ``osc``: on /joint_states and /arm/twist_cmd of one stamp, publishes /arm/effort_cmd (7 joints);
- ``decoder``: on /hand/synergy_cmd, publishes /hand/joint_targets (16 joints).

Each mode places them as the graph does (``processes``: one process each, as ``bringup``;
``composed``: sim, osc and decoder in one process on the intra-process bus, the policy in its
own, as ``bringup --composed`` + ``grasp``; ``one_process``: all four on the bus, as
``grasp --composed``), spun by the graph's own helpers (``tog_ros.executors``,
``tog_ros.intra``). The sim times ``--steps`` steps after a warm-up. The figure is the
most control steps per second rclpy lets the graph's message pattern run at on this machine
in that placement, whatever the physics and the policy cost: the lockstep benchmark's
(``bench_lockstep.py``) ceiling. Prints a line per mode, then one JSON object as the last line:
``{"<mode>": {"control_steps_per_s", "real_time_factor", "step_ms_median", "step_ms_p99",
"answer_ms_median", "answer_ms_p99", "timed_steps", "republished", "cpu_ms_per_step_upper": {process:
ms}}, ...}``. ``answer_ms`` is the real sim's command latency (``/sim/stats``): from the end of a
state's publishing to the receipt of both commands answering it; with ``--period-ms 40`` it is the
floor under ``make bench-graph``'s latency. The CPU figure counts the warm-up and part of the
start-up too: an upper bound.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lockstep import cpu_s  # noqa: E402  (a process's CPU seconds from /proc)

ROLES = ("sim", "policy", "osc", "decoder")
MODES = {
    "processes": (("sim",), ("policy",), ("osc",), ("decoder",)),
    "composed": (("sim", "osc", "decoder"), ("policy",)),
    "one_process": (("sim", "policy", "osc", "decoder"),),
}
"""Mode -> its processes, each the roles it runs."""
CONTROL_HZ = 25.0
WARMUP_STEPS = 100


def _nodes(roles: list[str], steps: int, result_path: str, period_s: float = 0.0):
    """The stand-in nodes of ``roles`` (run in a role process, after rclpy.init)."""
    from geometry_msgs.msg import Pose, Twist, TwistStamped
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from tog_msgs.msg import EpisodeStatus, ObjectStates, SynergyCommand

    from tog_ros import intra
    from tog_ros.common import RELIABLE, PublishCounts, ns_to_stamp
    from tog_ros.stamps import StampJoin
    from tog_sim import constants as C
    from tog_sim.objects import OBJECT_NAMES
    from tog_sim.topics import (
        ARM_EFFORT_CMD,
        ARM_TWIST_CMD,
        CLOCK,
        EPISODE_STATUS,
        HAND_JOINT_TARGETS,
        HAND_SYNERGY_CMD,
        JOINT_STATES,
        OBJECTS,
    )

    period_ns = round(1e9 / CONTROL_HZ)
    sim_time = [Parameter("use_sim_time", value=True)]

    class Joiner:
        """The graph nodes' own StampJoin, calling ``done(stamp, msgs)`` (in ``streams`` order) once
        every stream has a message of one stamp."""

        def __init__(self, streams: tuple[str, ...], done):
            self.streams, self.done, self.join = streams, done, StampJoin(streams, keep=8)

        def put(self, stream: str, msg) -> None:
            stamp = self.join.add(stream, msg)
            step = self.join.complete(stamp)
            if step is not None:
                self.join.pop(stamp)
                self.done(stamp, [step[k] for k in self.streams])

    class Sim(Node):
        def __init__(self):
            super().__init__("floor_sim")
            self.counts = PublishCounts(self)
            self.pubs = {t: self.create_publisher(m, t, RELIABLE) for t, m in (
                (CLOCK, Clock), (JOINT_STATES, JointState), (OBJECTS, ObjectStates), (EPISODE_STATUS, EpisodeStatus))}
            self.join = Joiner((ARM_EFFORT_CMD, HAND_JOINT_TARGETS), self.on_commands)
            for topic in self.join.streams:
                intra.subscribe(self, JointState, topic, lambda m, t=topic: self.join.put(t, m), RELIABLE)
            self.stamp_ns, self.step, self.times, self.answers = 0, 0, [], []
            self.next_at = 0.0  # with a period: when the next state may go out (monotonic s)
            self.started, self.republished, self.published_at = False, 0, time.monotonic()
            self.create_timer(0.05, self.maybe_start)

        def maybe_start(self) -> None:
            """Start the chain once every peer endpoint matched; later, republish a state nobody
            answered within 0.5 s (a first message lost to a reader that matched late: the real
            sim's republish timer does the same)."""
            if self.started:
                if self.step <= WARMUP_STEPS + steps and time.monotonic() - self.published_at > 0.5:
                    self.republished += 1
                    self.stamp_ns -= period_ns
                    self.publish_state()
                return
            expected = {CLOCK: 3, JOINT_STATES: 2, OBJECTS: 1, EPISODE_STATUS: 1}
            if any(self.pubs[t].get_subscription_count() < n for t, n in expected.items()):
                return
            if self.count_publishers(ARM_EFFORT_CMD) < 1 or self.count_publishers(HAND_JOINT_TARGETS) < 1:
                return
            self.started = True
            self.publish_state()

        def publish_state(self) -> None:
            self.stamp_ns += period_ns
            self.next_at = time.monotonic() + period_s
            clock = Clock()
            ns_to_stamp(self.stamp_ns, clock.clock)
            self.counts.publish(self.pubs[CLOCK], clock)
            joints = JointState(name=list(C.ALL_JOINT_NAMES))
            ns_to_stamp(self.stamp_ns, joints.header.stamp)
            joints.header.frame_id = "base_link"
            zeros = [0.0] * len(C.ALL_JOINT_NAMES)
            joints.position, joints.velocity, joints.effort = list(zeros), list(zeros), list(zeros)
            self.counts.publish(self.pubs[JOINT_STATES], joints)
            objects = ObjectStates(names=list(OBJECT_NAMES))
            objects.header = joints.header
            for _ in OBJECT_NAMES:
                pose, twist = Pose(), Twist()
                pose.position.x, pose.position.y, pose.position.z = 0.5, 0.0, 0.1
                pose.orientation.w = 1.0
                objects.poses.append(pose)
                objects.twists.append(twist)
            self.counts.publish(self.pubs[OBJECTS], objects)
            status = EpisodeStatus(episode_id=1, step=self.step, object_name="hammer", intention=0,
                                   lift_height_m=0.0, distance_to_target_m=0.1, distance_to_other_target_m=0.1)
            status.header = joints.header
            self.counts.publish(self.pubs[EPISODE_STATUS], status)
            self.published_at = time.monotonic()

        def on_commands(self, stamp: int, _msgs) -> None:
            if stamp != self.stamp_ns:
                return
            self.step += 1
            if self.step == WARMUP_STEPS + 1:
                self.republished = 0  # those of the warm-up do not count
            if self.step > WARMUP_STEPS:
                self.times.append(time.perf_counter())
                self.answers.append(time.monotonic() - self.published_at)
            if self.step >= WARMUP_STEPS + steps + 1:
                with open(result_path, "w") as f:
                    json.dump({"times": self.times, "answers": self.answers, "republished": self.republished}, f)
                return  # the chain ends here
            wait = self.next_at - time.monotonic()
            if wait > 0:  # a stand-in: nothing else of this process needs the thread meanwhile
                time.sleep(wait)
            self.publish_state()

    class Policy(Node):
        def __init__(self):
            super().__init__("floor_policy", parameter_overrides=sim_time)
            intra.attach_time_source(self)
            self.counts = PublishCounts(self)
            self.twist = self.create_publisher(TwistStamped, ARM_TWIST_CMD, RELIABLE)
            self.synergy = self.create_publisher(SynergyCommand, HAND_SYNERGY_CMD, RELIABLE)
            self.join = Joiner((JOINT_STATES, OBJECTS, EPISODE_STATUS), self.answer)
            for t, m in ((JOINT_STATES, JointState), (OBJECTS, ObjectStates), (EPISODE_STATUS, EpisodeStatus)):
                intra.subscribe(self, m, t, lambda msg, t=t: self.join.put(t, msg), RELIABLE)

        def answer(self, _stamp: int, msgs) -> None:
            header = msgs[0].header
            twist = TwistStamped()
            twist.header = header
            twist.twist.linear.x = 0.01
            self.counts.publish(self.twist, twist)
            cmd = SynergyCommand(latent=[0.1, -0.2], step=msgs[2].step)
            cmd.header = header
            self.counts.publish(self.synergy, cmd)

    class Osc(Node):
        def __init__(self):
            super().__init__("floor_osc", parameter_overrides=sim_time)
            intra.attach_time_source(self)
            self.counts = PublishCounts(self)
            self.pub = self.create_publisher(JointState, ARM_EFFORT_CMD, RELIABLE)
            self.join = Joiner((JOINT_STATES, ARM_TWIST_CMD), self.answer)
            intra.subscribe(self, JointState, JOINT_STATES, lambda m: self.join.put(JOINT_STATES, m), RELIABLE)
            intra.subscribe(self, TwistStamped, ARM_TWIST_CMD, lambda m: self.join.put(ARM_TWIST_CMD, m), RELIABLE)

        def answer(self, _stamp: int, msgs) -> None:
            out = JointState(name=list(C.ARM_JOINT_NAMES), effort=[0.0] * len(C.ARM_JOINT_NAMES))
            out.header = msgs[1].header
            self.counts.publish(self.pub, out)

    class Decoder(Node):
        def __init__(self):
            super().__init__("floor_decoder", parameter_overrides=sim_time)
            intra.attach_time_source(self)
            self.counts = PublishCounts(self)
            self.pub = self.create_publisher(JointState, HAND_JOINT_TARGETS, RELIABLE)
            intra.subscribe(self, SynergyCommand, HAND_SYNERGY_CMD, self.answer, RELIABLE)

        def answer(self, msg) -> None:
            out = JointState(name=list(C.FINGER_JOINT_NAMES), position=[0.0] * len(C.FINGER_JOINT_NAMES))
            out.header = msg.header
            self.counts.publish(self.pub, out)

    kinds = {"sim": Sim, "policy": Policy, "osc": Osc, "decoder": Decoder}
    return [kinds[r]() for r in roles]


def run_roles(roles: list[str], steps: int, result_path: str, executor_name: str, intra_process: bool,
              period_s: float = 0.0) -> int:
    """A role process: its stand-in nodes on one executor until SIGINT/SIGTERM."""
    import rclpy

    from tog_ros import intra
    from tog_ros.executors import make_executor, spin_until_shutdown

    rclpy.init()
    bus = intra.enable() if intra_process and len(roles) > 1 else None
    nodes = _nodes(roles, steps, result_path, period_s)
    executor = make_executor(executor_name)
    for node in nodes:
        executor.add_node(node)
    try:
        spin_until_shutdown(executor, bus)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def measure(mode: str, steps: int, executor: str, intra_process: bool, timeout_s: float, domain: int,
            period_ms: float = 0.0) -> dict:
    """One mode: start its processes on ``domain``, wait for the sim's timed steps."""
    domain = str(domain)
    env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    result = Path(f"/tmp/tog_bench_floor_{os.getpid()}_{mode}.json")
    result.unlink(missing_ok=True)
    procs = {}
    try:
        for roles in MODES[mode]:
            argv = [sys.executable, __file__, "--role", ",".join(roles), "--steps", str(steps), "--result",
                    str(result), "--executor", executor, "--period-ms", str(period_ms)] + (
                        [] if intra_process else ["--no-intra-process"])
            procs["+".join(roles)] = subprocess.Popen(argv, env=env, start_new_session=True)
        deadline = time.monotonic() + timeout_s
        cpu0 = None
        while not result.exists():
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs.values()):
                codes = {n: p.poll() for n, p in procs.items()}
                raise RuntimeError(f"{mode}: no result within {timeout_s} s (exit codes {codes})")
            if cpu0 is None:
                cpu0 = {n: cpu_s(p.pid) for n, p in procs.items()}  # start-up included: subtracted below
            time.sleep(0.02)
        cpu1 = {n: cpu_s(p.pid) for n, p in procs.items()}
        time.sleep(0.05)
        done = json.loads(result.read_text())
        times = done["times"]
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        result.unlink(missing_ok=True)
    gaps = sorted(b - a for a, b in zip(times, times[1:]))
    answers = sorted(done["answers"])
    rate = (len(times) - 1) / (times[-1] - times[0])
    return {
        "control_steps_per_s": rate,
        "real_time_factor": rate / CONTROL_HZ,
        "step_ms_median": 1e3 * statistics.median(gaps),
        "step_ms_p99": 1e3 * gaps[int(0.99 * (len(gaps) - 1))],
        "answer_ms_median": 1e3 * statistics.median(answers),
        "answer_ms_p99": 1e3 * answers[int(0.99 * (len(answers) - 1))],
        "timed_steps": len(times) - 1,
        "republished": done["republished"],  # states nobody answered in 0.5 s, within the timed steps
        # whole-process CPU from the first poll to the result: start-up after the first poll and the
        # warm-up are in it; per timed step, an upper bound of what the steps cost each process
        "cpu_ms_per_step_upper": {n: 1e3 * (cpu1[n] - cpu0[n]) / (len(times) - 1) for n in procs},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1500, help="timed control steps per mode (after a warm-up)")
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument("--executor", default="events", help="events | single | multi (the graph's default: events)")
    parser.add_argument("--no-intra-process", action="store_true", help="composed processes without the bus (DDS)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per mode")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random in 100-200)")
    parser.add_argument("--period-ms", type=float, default=0.0,
                        help="a state at most every this many ms (the realtime rhythm, e.g. 40); 0: lockstep")
    parser.add_argument("--role", help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role:
        return run_roles(args.role.split(","), args.steps, args.result, args.executor, not args.no_intra_process,
                         args.period_ms * 1e-3)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = [m for m in modes if m not in MODES]
    if unknown or not modes:
        parser.error(f"unknown mode(s) {', '.join(unknown) or '(none)'}; valid: {', '.join(MODES)}")
    if args.steps < 10:
        parser.error("--steps must be at least 10")
    if not 0.0 <= args.period_ms <= 1000.0:
        parser.error("--period-ms must be in [0, 1000]")
    out = {}
    for mode in modes:
        domain = args.domain_id if args.domain_id is not None else random.randint(100, 200)
        r = out[mode] = measure(mode, args.steps, args.executor, not args.no_intra_process, args.timeout, domain,
                                args.period_ms)
        print(f"{mode:12s} {r['control_steps_per_s']:7.1f} steps/s ({r['real_time_factor']:.1f}x real time), "
              f"step median {r['step_ms_median']:.2f} ms, p99 {r['step_ms_p99']:.2f} ms; answer median "
              f"{r['answer_ms_median']:.2f} ms, p99 {r['answer_ms_p99']:.2f} ms", flush=True)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
