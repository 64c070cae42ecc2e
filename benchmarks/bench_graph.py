"""``make bench-graph``: the node graph in realtime mode, measured.

Starts the graph (``ros2 run tog_bringup bringup``, sim in ``realtime`` mode) and a grasp policy
running episodes back to back, lets it run for ``--seconds`` (default 120), and reads the
sim's own counters (``/sim/stats``). Prints, as its last line, JSON with the achieved
control rate, the share of missed control periods (a period whose commands had not both
arrived when the sim stepped: it then held the arm), the latency from the sim publishing a
state to its receipt of both commands answering it (median, p99), and the real-time factor.
``--composed`` runs sim, osc and decoder in one process instead (the default is one process
each); ``--both`` measures both, one after the other, in the same run. ``--foxglove`` adds the
Foxglove WebSocket server (``bringup --foxglove``) with one client subscribed to every channel;
``--foxglove-ab`` measures without it, then with it, in the same run. ``--one-process`` also
measures, last, the whole graph in the policy's process (``grasp --composed`` with graph.yaml's
sim in realtime mode; its commands then reach the sim over the intra-process bus).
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
import threading
import time
from pathlib import Path


class StatsClient:
    """The sim's /sim/stats from one node of this process, discovered once (a fresh node per call
    takes a discovery round each time: longer than a lockstep episode of the one-process graph)."""

    def __init__(self):
        import rclpy
        from std_srvs.srv import Trigger

        self.node = rclpy.create_node(f"bench_graph_{os.getpid()}_{random.randrange(10**6)}")
        self.client = self.node.create_client(Trigger, "/sim/stats")
        self._request = Trigger.Request

    def __call__(self) -> dict:
        import rclpy

        if not self.client.wait_for_service(timeout_sec=20):
            raise RuntimeError("no /sim/stats service: the graph did not come up")
        for _attempt in range(3):
            future = self.client.call_async(self._request())
            rclpy.spin_until_future_complete(self.node, future, timeout_sec=30)
            if future.done() and future.result() is not None:
                return json.loads(future.result().message)
        raise RuntimeError("/sim/stats did not answer")

    def close(self) -> None:
        self.node.destroy_node()


def stats() -> dict:
    """/sim/stats once, from a node of its own."""
    client = StatsClient()
    try:
        return client()
    finally:
        client.close()


def foxglove_client(port: int, stop: threading.Event, counts: dict) -> None:
    """Subscribe to every channel of the Foxglove server on ``port`` and read until ``stop``."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    while not stop.is_set():
        try:
            ws_cm = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                            max_size=None)
            break
        except OSError:
            time.sleep(0.5)
    else:
        return
    with ws_cm as ws:
        subscribed: set[int] = set()
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:  # the graph is stopping
                return
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "advertise":
                    new = [c["id"] for c in op["channels"] if c["id"] not in subscribed]
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": 1000 + cid, "channelId": cid} for cid in new]}))
                    subscribed.update(new)
            else:
                counts["messages"] = counts.get("messages", 0) + 1


def realtime_params_file(directory: Path) -> Path:
    """The bringup's graph.yaml with the sim in realtime mode (for ``grasp --composed``, which takes
    its graph's parameters from a file)."""
    from tog_bringup.composition import default_params_file

    text = default_params_file().read_text()
    if "mode: lockstep" not in text:
        raise RuntimeError("graph.yaml has no 'mode: lockstep' line to turn into realtime")
    path = directory / "graph_realtime.yaml"
    path.write_text(text.replace("mode: lockstep", "mode: realtime", 1))
    return path


def measure(seconds: float, composed: bool, policy_args: list[str], foxglove: bool = False,
            one_process: bool = False) -> dict:
    """One realtime graph and a policy: processes, composed (``composed``), or the whole graph in
    the policy's process (``one_process``: ``grasp --composed``, no bringup, no Foxglove)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)))
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    import rclpy

    rclpy.init()
    bringup_cmd = ["ros2", "run", "tog_bringup", "bringup", "-p", "sim:mode:=realtime"] + (["--composed"] if composed else [])
    port = random.randint(20000, 40000)
    if foxglove:
        bringup_cmd += ["--foxglove", "-p", f"foxglove:port:={port}"]
    stop_client, client_counts = threading.Event(), {}
    work = Path(tempfile.mkdtemp(prefix="tog_bench_graph_"))
    bringup = policy = None
    if not one_process:
        bringup = subprocess.Popen(bringup_cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   start_new_session=True)
    try:
        if bringup is not None:
            stats()  # the graph is up
        if foxglove:
            threading.Thread(target=foxglove_client, args=(port, stop_client, client_counts), daemon=True).start()
        composed_args = ["--composed", "--params-file", str(realtime_params_file(work))] if one_process else []
        policy = subprocess.Popen(["ros2", "run", "tog_policy", "grasp", "--episodes", "100000", *composed_args,
                                   *policy_args],
                                  env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        time.sleep(10.0)  # discovery and the first episode's start
        first, t0 = stats(), time.monotonic()
        time.sleep(seconds)
        last, t1 = stats(), time.monotonic()
    finally:
        stop_client.set()
        for proc in (policy, bringup):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in (policy, bringup):
            if proc is not None:
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    proc.kill()
        rclpy.try_shutdown()
        shutil.rmtree(work, ignore_errors=True)
    wall = t1 - t0
    steps = last["steps"] - first["steps"]
    missed = last["missed_periods"] - first["missed_periods"]
    sim_s = last["sim_time_s"] - first["sim_time_s"]
    return {
        "composed": composed, "one_process": one_process, "wall_s": round(wall, 2), "control_steps": steps,
        "achieved_control_hz": steps / wall,
        "missed_period_share": missed / max(steps, 1),
        "latency_ms_median": last["latency_ms_median"], "latency_ms_p99": last["latency_ms_p99"],
        "real_time_factor": sim_s / wall,
        "held_arm_steps": last["held_arm"] - first["held_arm"],
        "foxglove": foxglove, "foxglove_messages_received": client_counts.get("messages", 0),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0)
    parser.add_argument("--composed", action="store_true")
    parser.add_argument("--both", action="store_true", help="measure processes, then composed")
    parser.add_argument("--one-process", action="store_true",
                        help="also measure the whole graph in the policy's process (grasp --composed), last")
    parser.add_argument("--foxglove", action="store_true", help="with the Foxglove server and one client")
    parser.add_argument("--foxglove-ab", action="store_true", help="measure without, then with the Foxglove server")
    parser.add_argument("--policy", nargs=argparse.REMAINDER,
                        default=["--intention", "handoff", "--object", "hammer", "--scripted"],
                        help="arguments for ros2 run tog_policy grasp (default: the scripted grasp)")
    args = parser.parse_args(argv)
    if args.foxglove_ab:
        runs = [(args.composed, False), (args.composed, True)]
    else:
        runs = [(composed, args.foxglove) for composed in ([False, True] if args.both else [args.composed])]
    results = [measure(args.seconds, composed, args.policy, fox) for composed, fox in runs]
    if args.one_process:
        results.append(measure(args.seconds, False, args.policy, one_process=True))
    for r in results:
        name = "one process" if r["one_process"] else "composed" if r["composed"] else "processes"
        print(f"{name}{' + foxglove' if r['foxglove'] else ''}: "
              f"{r['achieved_control_hz']:.2f} Hz, missed "
              f"{100 * r['missed_period_share']:.2f}%, latency median {r['latency_ms_median']:.2f} ms, "
              f"p99 {r['latency_ms_p99']:.2f} ms, RTF {r['real_time_factor']:.3f}", flush=True)
    out = dict(results[0])
    from tog_sim.env_config import EnvConfig

    out["target_control_hz"] = EnvConfig().control_hz
    if args.both:
        out["composed_run"] = results[1]
    if args.foxglove_ab:
        out["foxglove_run"] = results[1]
        out["foxglove_added_latency_ms_median"] = results[1]["latency_ms_median"] - results[0]["latency_ms_median"]
    if args.one_process:
        out["one_process_run"] = results[-1]
    out["policy"] = " ".join(args.policy)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
