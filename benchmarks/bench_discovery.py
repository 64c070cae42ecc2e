"""``make bench-discovery``: how long a new process takes to hear a latched ``/intention``.

``grasp`` takes the intent another node has latched on ``/intention`` before its first
episode, but it can only hear a publisher that DDS discovery has matched, and discovery has no
"done" signal: the node waits up to ``--intention-wait`` seconds. This measures what that wait
must cover. It latches one ``GraspIntention`` on ``/intention`` from this process (as an HRI
stack would), keeps ``--peers`` other idle participants up (the graph's sim, osc and decoder
processes), then ``--trials`` times starts a fresh subscriber process and times node creation
to the first message (back to back unless ``--gap``; ``--unclean``: each subscriber exits
without shutting down, as a killed node does, which leaves DDS a stale participant). Prints,
as its last line, JSON with the median, p90 and max latency and the share of trials slower
than given waits. Fast DDS on localhost, fresh domain.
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

SUBSCRIBER = """
import sys, time
import rclpy
from tog_msgs.msg import GraspIntention
from tog_ros.common import LATCHED
rclpy.init()
node = rclpy.create_node("bench_discovery_sub")
t0 = time.monotonic()
heard = []
node.create_subscription(GraspIntention, "/intention", lambda _m: heard.append(time.monotonic()), LATCHED)
while not heard and time.monotonic() - t0 < float(sys.argv[1]):
    rclpy.spin_once(node, timeout_sec=0.01)
print(f"{heard[0] - t0:.4f}" if heard else "timeout")
if sys.argv[2] == "clean":  # as grasp exits; a crashed node leaves a participant DDS drops late
    node.destroy_node()
    rclpy.shutdown()
"""

IDLE = """
import rclpy
from rclpy.executors import ExternalShutdownException
rclpy.init()
try:
    rclpy.spin(rclpy.create_node("bench_discovery_peer"))
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--peers", type=int, default=3, help="idle participants besides publisher and subscriber")
    parser.add_argument("--unclean", action="store_true",
                        help="subscribers exit without shutting rclpy down (as a crashed or killed node does)")
    parser.add_argument("--gap", type=float, default=0.0, help="pause between trials (s)")
    parser.add_argument("--give-up", type=float, default=10.0, help="a trial's limit (s)")
    args = parser.parse_args(argv)
    if args.trials < 1 or args.peers < 0 or not args.give_up > 0:
        parser.error("need --trials >= 1, --peers >= 0, --give-up > 0")
    domain = random.randint(101, 200)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    os.environ.update(ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"], ROS_AUTOMATIC_DISCOVERY_RANGE=env["ROS_AUTOMATIC_DISCOVERY_RANGE"])
    import rclpy
    from tog_msgs.msg import GraspIntention

    from tog_ros.common import LATCHED

    peers = [subprocess.Popen([sys.executable, "-c", IDLE], env=env, stdout=subprocess.DEVNULL) for _ in range(args.peers)]
    rclpy.init()
    node = rclpy.create_node("bench_discovery_pub")
    latencies, timeouts = [], 0
    try:
        node.create_publisher(GraspIntention, "/intention", LATCHED).publish(
            GraspIntention(intention=GraspIntention.HANDOFF, object_name="hammer"))
        time.sleep(2.0)  # peers up
        for trial in range(args.trials):
            out = subprocess.run([sys.executable, "-c", SUBSCRIBER, str(args.give_up),
                                  "unclean" if args.unclean else "clean"], env=env,
                                 capture_output=True, text=True, timeout=args.give_up + 30)
            line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else f"error: {out.stderr[-300:]}"
            if line == "timeout":
                timeouts += 1
            else:
                latencies.append(float(line))
            print(f"trial {trial}: {line}", flush=True)
            time.sleep(args.gap)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for p in peers:
            p.send_signal(signal.SIGINT)
        for p in peers:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    ranked = sorted(latencies)
    result = {
        "trials": args.trials, "peers": args.peers, "unclean": args.unclean, "gap_s": args.gap, "timeouts": timeouts,
        "latency_median_s": round(statistics.median(ranked), 3) if ranked else None,
        "latency_p90_s": round(ranked[int(0.9 * (len(ranked) - 1))], 3) if ranked else None,
        "latency_max_s": round(ranked[-1], 3) if ranked else None,
        "share_over_s": {f"{w}": round((sum(x > w for x in ranked) + timeouts) / args.trials, 3)
                         for w in (0.5, 1.5, 3.0, 5.0)},
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
