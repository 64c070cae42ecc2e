"""``ros2 run tog_policy doctor``: check that this machine can run the tog graph.

Checks, in a real rclpy node: the tog_msgs type support loads, DDS discovery is kept on
localhost, and a GraspIntention published on a private topic comes back through Fast DDS
within a deadline. Prints one line per check and exits 0 when all pass, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run tog_policy doctor", description=__doc__.splitlines()[0])
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the round trip")
    args = parser.parse_args(argv)
    failures = 0

    def report(ok: bool, what: str) -> None:
        nonlocal failures
        failures += not ok
        print(f"[{'ok' if ok else 'FAIL'}] {what}")

    discovery = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    report(discovery == "LOCALHOST",
           f"ROS_AUTOMATIC_DISCOVERY_RANGE={discovery or '(unset)'} (expected LOCALHOST; source scripts/env.sh)")
    try:
        import rclpy
        from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
        from tog_msgs.msg import GraspIntention
    except ImportError as exc:
        report(False, f"import rclpy and tog_msgs: {exc} (source scripts/env.sh after make setup)")
        return 1
    report(True, "rclpy and tog_msgs import")

    rclpy.init()
    try:
        node = rclpy.create_node(f"tog_doctor_{os.getpid()}")
        qos = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        topic = f"/tog_doctor_{os.getpid()}"
        received: list[GraspIntention] = []
        node.create_subscription(GraspIntention, topic, received.append, qos)
        pub = node.create_publisher(GraspIntention, topic, qos)
        msg = GraspIntention(intention=GraspIntention.HANDOFF, object_name="hammer")
        start = time.monotonic()
        pub.publish(msg)
        while not received and time.monotonic() - start < args.timeout:
            rclpy.spin_once(node, timeout_sec=0.05)
        ok = bool(received) and received[0].object_name == "hammer" and received[0].intention == 1
        report(ok, f"GraspIntention round trip over DDS "
                   f"({(time.monotonic() - start) * 1e3:.1f} ms)" if ok else
               f"no GraspIntention came back within {args.timeout} s")
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
